"""The last record of a cell2d_full TS run file (a moving state) as the guess of a travelling
wave on the same grid: rotated so that V is along +x, then Newton with the speed held at the
record's and m_f0 free (WaveSolver.solve_at_speed), then (optionally) natural steps back to the
run's m_f0 at fixed parameters; each wave classified; --out writes the wave as a run file (a
-cell_restart for `petsccell continue`).  Steady states of the steady solver (MUMPS LU), 1 rank.

    OMP_NUM_THREADS=1 .venv/bin/python runs/travelling/full_from_run.py RUN.h5 NR NPHI M_F0 [--speeds V1,V2,...] [--back] [--out W.h5]"""
from petsccell import study

study.init()
from petsccell.studies import travelling_full_from_run  # noqa: E402

if __name__ == "__main__":
    travelling_full_from_run.main()
