"""Test utilities: model construction, random admissible states, short runs."""
import os
import subprocess

import numpy as np
from petsc4py import PETSc

from petsccell import params, study
from petsccell.dae import make
from petsccell.run import Simulation

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PETSCCELL = study.program()          # the petsccell of this Python environment
MPIEXEC = study.mpiexec()            # the launcher of this machine (Open MPI flags only for Open MPI, root)


def model(values=None, readings=None, name="simplified"):
    P = params.build(dict({"model": name, "progress": 0.0}, **(values or {})), readings)
    return make(P, PETSc.COMM_SELF)


def random_state(m, rng, vb=0.03):
    """Fields perturbed around the homogeneous equilibrium (theta in (0, 1), concentrations
    positive), random network velocities (including the tip faces) and a nonzero v_b."""
    X = m.createGlobalVec()
    m.initial_state(X)
    f, g = m.gather(X)
    for k, a in f.items():
        if k == "v":
            f[k] = 0.05 * rng.uniform(-1, 1, a.shape)
        else:
            f[k] = a * (1 + 0.4 * rng.uniform(-1, 1, a.shape))
    g = {name: vb for name in g}
    m.scatter(f, g, X)
    Xd = X.duplicate()
    Xd.setRandom(PETSc.Random().create(PETSc.COMM_SELF))
    return X, Xd


def rel_frob(A, D):
    return np.linalg.norm(A - D) / max(np.linalg.norm(D), 1e-300)


def simulate(values=None, readings=None, comm=None):
    P = params.build(dict({"progress": 0.0}, **(values or {})), readings)
    s = Simulation(P, comm=comm or PETSc.COMM_SELF)
    s.run()
    return s


# The tests check behaviour, not accuracy: they integrate at PETSc's own TS tolerance 1e-4
# (petsccell's default is 1e-5, twice the steps) unless a test gives its own; accuracy is
# checked where it is the point (test_restart, `petsccell convergence -cell_refine_time tol`).
TEST_TS_OPTIONS = "-ts_rtol 1e-4 -ts_atol 1e-4"


def clean_env():
    """The environment without the MPI singleton variables of this (MPI-initialised) test
    process: a child mpiexec must not inherit them; with the tests' TS tolerances."""
    env = {k: v for k, v in os.environ.items() if not k.startswith(("OMPI_", "PMIX_", "PMI_"))}
    env["PETSC_OPTIONS"] = (env.get("PETSC_OPTIONS", "") + " " + TEST_TS_OPTIONS).strip()
    return env


def run_cli(args, n=1, timeout=300, **kw):
    cmd = ([*MPIEXEC, "-n", str(n)] if n > 1 else []) + [PETSCCELL, *args]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=timeout, cwd=kw.get("cwd", ROOT),
                          env=clean_env())


def figure_check(png, shape, run_id=None):
    """A figure petsccell wrote: it decodes to the expected pixel size, every quarter of it
    holds drawing (no missing panel), and it carries the run id of what it shows."""
    import matplotlib.image
    from petsccell import files
    img = matplotlib.image.imread(png)
    assert img.shape[:2] == shape, img.shape
    dark = img[..., :3].mean(axis=2) < 0.5
    h, w = shape
    for q in (dark[:h // 2, :w // 2], dark[:h // 2, w // 2:], dark[h // 2:, :w // 2], dark[h // 2:, w // 2:]):
        assert q.mean() > 0.003, "an empty quarter: a panel is missing"
    if run_id is not None:
        assert files.png_text(png).get(files.RUN_ID_KEY) == run_id


def layout_and_array_residuals(dae, f, g, fd, gd, t=0.3):
    """The model's residual at (f, g) with time derivatives (fd, gd), once on the DMDA layout
    (scattered, evaluated, gathered on rank 0; collective) and once over whole arrays
    (``layout.ArrayState``).  Returns (X, Xd, gathered, rows, grows, names): X and Xd the
    state vectors, ``gathered`` = (fields, globals) of F on rank 0 (None elsewhere)."""
    from petsccell.layout import ArrayState
    m = dae.model
    X, Xd, F = dae.createGlobalVec(), dae.createGlobalVec(), dae.createGlobalVec()
    dae.scatter(f, g, X)
    dae.scatter(fd, gd, Xd)
    dae.eval_residual(t, X, Xd, F)
    got = dae.gather(F)
    F.destroy()
    names = [fl.name for fl in m.FIELDS]
    rows, grows = m.residual(t, ArrayState(m.grid(), names, f, g), ArrayState(m.grid(), names, fd, gd))
    return X, Xd, got, rows, grows, names


def assembled_natural(dae, X, Xd, t=0.3, shift=3.0):
    """The assembled Jacobian dF/dU + shift dF/dU' at (X, Xd), dense on rank 0 (None
    elsewhere), and the permutation from the DMDA order to the natural order
    (``Jd[np.ix_(perm, perm)]`` compares with an ``ArrayDAE`` Jacobian).  Collective."""
    from petsccell.fdcheck import dense_on_zero
    J = dae.matrix().duplicate(copy=False)
    dae.eval_jacobian(t, X, Xd, shift, J, check=True)
    return dense_on_zero(J), dae.layout.natural_permutation()


def fd_check_at(dae, f, g, fd, gd, t=0.3, shift=3.0):
    """``fdcheck.check_jacobian`` of the core at the natural-order arrays (f, g) with time
    derivatives (fd, gd): (analytic, finite-difference) dense on rank 0.  Collective."""
    from petsccell.fdcheck import check_jacobian
    X, Xd = dae.createGlobalVec(), dae.createGlobalVec()
    dae.scatter(f, g, X)
    dae.scatter(fd, gd, Xd)
    return check_jacobian(dae, t, X, Xd, shift)


def perturbed_wave_state(w, seed, omega=0.3, theta_range=None):
    """A state of the wave DAE ``w`` off its initial state (every field and global
    perturbed by a few per cent of its scale, seeded; theta clipped to ``theta_range`` if
    given; the rotation rate ``omega``), its targets set: (X, Xdot = 0) for a Jacobian check."""
    X = w.createGlobalVec()
    w.initial_state(X)
    rng = np.random.default_rng(seed)
    f, g = w.gather(X)
    sc = w.field_scales()
    f = {k: a + 0.02 * sc.get(k, 1.0) * rng.uniform(-1, 1, a.shape) for k, a in f.items()}
    if theta_range is not None and "theta" in f:
        f["theta"] = np.clip(f["theta"], *theta_range)
    g = {k: v + 0.05 * sc.get(k, 1.0) * rng.uniform(-1, 1) for k, v in g.items()}
    g["omega"] = omega
    w.scatter(f, g, X)
    w.set_targets(X)
    Xd = X.duplicate()
    Xd.set(0.0)
    return X, Xd
