"""Shared fixtures: PETSc initialised once per test process (only the tests' TS tolerances)."""
import os
import sys

import petsc4py

# the tests' TS tolerances (helpers.TEST_TS_OPTIONS); unused in a session without a time integration
petsc4py.init([sys.argv[0], "-ts_rtol", "1e-4", "-ts_atol", "1e-4", "-options_left", "0"])

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VENV_BIN = os.path.join(ROOT, ".venv", "bin")
