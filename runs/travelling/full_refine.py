"""A travelling wave of a cell2d_full branch file (wave/states/I, grid Nr x Nphi) as the guess of
the wave on another grid (NR x NPHI, the same options): every field interpolated linearly in rho
and periodically in phi on the cell centres, then Newton on the wave (rotation on) at the same
speed with m_f0 free, with the myosin total and the area of the model's initial state there; the wave found is
classified.  Steady states of the steady solver (MUMPS LU), 1 rank.

    OMP_NUM_THREADS=1 .venv/bin/python runs/travelling/full_refine.py BRANCH.h5 I NR NPHI [--out F.h5 | --guess-only F.h5]

(--guess-only: write the interpolated state as a run file, for `petsccell -cell_restart F.h5`)."""
from petsccell import study

study.init()
from petsccell.studies import travelling_full_refine  # noqa: E402

if __name__ == "__main__":
    travelling_full_refine.main()
