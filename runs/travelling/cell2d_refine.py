"""A travelling wave of a `petsccell continue` branch file of any 2-D model (wave/states/I) as
a guess on another grid (NR x NPHI): every field interpolated linearly in rho and periodically in
phi on the cell centres (``studies.travelling_full_refine.interp``, edge-row fields in phi only),
the shape S then scaled by one factor so that the area equals the initial state's (the area the
steady solve holds is the restart's), written as a one-record run file for
`petsccell continue -cell_restart OUT.h5` (which solves the wave at the given parameters first).

    OMP_NUM_THREADS=1 .venv/bin/python runs/travelling/cell2d_refine.py BRANCH.h5 I NR NPHI OUT.h5 -- OPTIONS...

(OPTIONS: the options of the branch, e.g. -options_file options/cell2d.opts; -cell_Nr/-cell_Nphi
and the branch parameter are set here)."""
from petsccell import study

study.init()
from petsccell.studies import travelling_cell2d_refine  # noqa: E402

if __name__ == "__main__":
    travelling_cell2d_refine.main()
