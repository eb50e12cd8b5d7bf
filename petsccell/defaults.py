"""petsccell's solver defaults as plain data (no PETSc, no other petsccell module).

What several layers need: the parameter table (``params``: the choices of -cell_solver),
the run identity (``files``: the TS defaults are part of every run's configuration), the
solver choices (``solvers``), the time integration (``run``) and the check for unused
options (``params.unused_options``).  Every value here is a default: the user's PETSc
options always win (``options.OptionsManager`` inserts a default only where the user gave
none).  docs/solvers.md says why each value is what it is.
"""

# the -cell_solver configurations of petsccell/solvers.py (docs/solvers.md), 'auto' first
SOLVER_NAMES = ("auto", "direct", "redundant", "bjacobi", "fieldsplit_additive", "fieldsplit_multiplicative",
                "fieldsplit_symmetric", "fieldsplit_symmetric_direct", "fieldsplit_schur", "fieldsplit_schur_amg")

# relative tolerance of the iterative configurations, by the role of the KSP: the Newton
# iterations stop at rtol 1e-10 (TS, init) and the Arnoldi iteration needs accurate inverses
KSP_RTOL = {"ts": 1e-8, "init": 1e-8, "steady": 1e-10, "eig": 1e-12}
# fieldsplit_symmetric in the time steps: an inexact Newton step (docs/solvers.md)
KSP_RTOL_SYMMETRIC_TS = 1e-5
# ... and its algebraic blocks (flow, myosin) by the transport blocks' ILU/ASM, not by LU
# (benchmarks/README.md, "Issue 16", item 3: what ran in every 2-D run since 2026-12-16)
SYMMETRIC_TS_APPROXIMATE_ALGEBRAIC = True

# the role of a KSP from the end of its options prefix (anything else: the time steps, "ts")
ROLE_BY_PREFIX = (("eig_", "eig"), ("steady_", "steady"), ("init_", "init"))

# petsccell's TS defaults (relative to each field's typical magnitude: a vector atol; the
# accuracy they give is in docs/solvers.md).  Part of every run's configuration (run id).
TS_DEFAULTS = {"ts_rtol": "1e-5", "ts_atol": "1e-5", "ts_adapt_dt_min": "1e-10", "ts_adapt_type": "basic"}

# options of PETSc objects made after the set-up (output projection, steady solves,
# eigenvalues, calibration, sub-solvers built at the first solve, the parallel direct
# solvers' factor options read at the first factorization) or read at exit: not reported as
# unused when the solvers are set up
LATE_PREFIXES = ("output_", "init_fresh_", "output_fresh_", "steady_", "eig_", "calib_", "fieldsplit_",
                 "redundant_", "sub_", "mg_", "options_left", "mat_mumps_", "mat_superlu_dist_")
