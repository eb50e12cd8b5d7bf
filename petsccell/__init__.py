"""petsccell."""
import os

# one BLAS thread per process unless the user says otherwise: PETSc's solvers here gain
# nothing from OpenBLAS threads, whose busy waiting took as much system time as the run's
# own CPU time on 2 cores (cell2d 32 x 64, 2 model minutes: sys 10.8 s -> 0.4 s, same wall)
# and competes with the second MPI rank
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
del _v

__version__ = "0.1.0"
