"""Consistency of a computed travelling wave with time stepping (issue 15, item 4): the wave
state i of a `petsccell continue` branch file (<stem>.h5, wave/states/<i>) as the initial
state of a TS run (`petsccell -cell_restart`), unperturbed if it was computed stable, else
perturbed along its rightmost (unstable) mode by `--eps` times the speed; the speed's drift
or the growth rate of |V(t) - V*| fitted from the run, against the computed eigenvalue.

    OMP_NUM_THREADS=1 .venv/bin/python runs/travelling_ts.py BRANCH.h5 I [--save RUN.h5] -- PETSCCELL_OPTIONS...

(the options that built the branch, e.g. -options_file options/cell2d.opts -cell_Nr 16
-cell_Nphi 32).  Prints one markdown row.  Values at times of a TS run.  With --save the
state is only written as a one-record run file (a -cell_restart for `petsccell continue`)."""
from petsccell import study

study.init()
from petsccell.studies import travelling_ts  # noqa: E402

if __name__ == "__main__":
    travelling_ts.main()
