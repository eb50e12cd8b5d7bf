"""Shared fixtures: PETSc initialised once per test process (no command-line options)."""
import os
import sys

import petsc4py

petsc4py.init([sys.argv[0], "-ts_rtol", "1e-4", "-ts_atol", "1e-4"])   # helpers.TEST_TS_OPTIONS

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
VENV_BIN = os.path.join(ROOT, ".venv", "bin")
