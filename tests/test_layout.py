"""The DAE core on every layout: the 1-D and 2-D DMDA layouts against whole-array
evaluation (``layout.ArrayState``) and finite differences, on 1 and 2 ranks
(tests/mpi_checks.py), and the layout's own index maps."""
import os
import subprocess
import sys

import numpy as np
import pytest
from petsc4py import PETSc

from helpers import MPIEXEC, ROOT, clean_env

PY = os.path.join(ROOT, ".venv", "bin", "python")
SCRIPT = os.path.join(ROOT, "tests", "mpi_checks.py")


def run_check(name, n):
    cmd = ([*MPIEXEC, "-n", str(n)] if n > 1 else []) + [PY, SCRIPT, name]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=300, cwd=ROOT, env=clean_env())
    assert r.returncode == 0 and f"ok {name}" in r.stdout, r.stdout[-2000:] + r.stderr[-2000:]
    return r.stdout


@pytest.mark.parametrize("n", [1, 2])
@pytest.mark.parametrize("name", ["toy2d", "jacobian_simplified", "jacobian_full"])
def test_core_checks_on_ranks(name, n):
    """Residual = whole-array residual, Jacobian = FD = whole-array Duals (2-D), Jacobian
    = FD (1-D models, off-process rows and columns included) on 1 and 2 ranks."""
    run_check(name, n)


def test_steady_solve_with_conserved_multiplier_two_ranks_equal_one():
    a = run_check("steady_multiplier", 1).split()
    b = run_check("steady_multiplier", 2).split()
    va = [float(a[a.index(k) + 1]) for k in ("theta_mid", "p0")]
    vb = [float(b[b.index(k) + 1]) for k in ("theta_mid", "p0")]
    np.testing.assert_allclose(vb, va, rtol=1e-11)


def test_array_state_matches_dmda_state_and_offsets_wrap():
    """ArrayState (no PETSc) and the DMDA state agree at every offset of the box stencil,
    including the periodic wrap in dim 1 and the edge copies in dim 0."""
    sys.path.insert(0, os.path.dirname(__file__))
    from toy2d import Toy2D
    from petsccell.dae import DAE
    from petsccell.layout import ArrayState
    m = Toy2D((5, 7))
    dae = DAE(m, PETSc.COMM_SELF)
    f = {"a": np.arange(35.0).reshape(5, 7), "b": -np.arange(35.0).reshape(5, 7)}
    X = dae.createGlobalVec()
    dae.scatter(f, {"G": 1.5}, X)
    U = dae.state(X)
    A = ArrayState(m.grid(), ["a", "b"], f, {"G": 1.5})
    for di in range(-2, 3):
        for dj in range(-2, 3):
            np.testing.assert_array_equal(U.C("a", (di, dj)), A.C("a", (di, dj)))
    a = f["a"]
    np.testing.assert_array_equal(U.C("a", (0, 1))[:, -1], a[:, 0])      # periodic in j
    np.testing.assert_array_equal(U.C("a", (-1, 0))[0], a[0])            # edge copy in i
    assert U.G("G") == 1.5
    with pytest.raises(ValueError):
        U.C("a", (3, 0))                                                  # beyond the width


@pytest.mark.parametrize("names", [["a"], ["a", "b"]])
def test_gathered_fields_are_fresh_arrays(names):
    """gather returns the state in natural order as arrays of its own: a later change of
    the Vec (or another gather) does not change them (one dof: the PETSc array itself
    must not be handed out)."""
    sys.path.insert(0, os.path.dirname(__file__))
    from toy2d import Toy2D
    from petsccell.layout import DMDALayout
    m = Toy2D((5, 7))
    L = DMDALayout(m.grid(), names, 1, PETSc.COMM_SELF)
    X = PETSc.Vec().createSeq(L.ntot, comm=PETSc.COMM_SELF)
    vals = np.arange(L.ntot, dtype=float)
    X.getArray()[:] = vals
    pts, gv = L.gather_points(X)
    assert pts.shape == (5, 7, len(names)) and gv[0] == vals[-1]
    for k in range(len(names)):      # natural order: the first index fastest, the dof innermost
        np.testing.assert_array_equal(pts[..., k], vals[:-1].reshape(7, 5, len(names))[..., k].T)
    keep = pts.copy()
    X.set(-1.0)
    L.gather_points(X)
    np.testing.assert_array_equal(pts, keep)
