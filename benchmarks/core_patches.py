"""Prototypes of changes to the core files (dae.py, run.py) that this helper does not own:
each is a function with the same interface as the core's, installed by monkeypatching for a
measurement (``install(name)`` / ``uninstall(name)``), with the patch for the lead written in
benchmarks/README.md ("Python overhead per Newton iteration").

* ``gather_points``: ``DMDALayout.gather_points`` without the per-call ``createNaturalVec``
  and ``Scatter.toZero`` (made once per layout and kept).
* ``write``: ``Simulation._write`` with one finiteness check of the gathered point array
  instead of one per field (the same checks and results otherwise).
* ``ijacobian``: ``DAE.ijacobian`` without the ``KSPReset`` after a growth of the Jacobian's
  pattern.  PETSc 3.26's PCFIELDSPLIT sets its sub-KSPs from the options database only once
  (``jac->suboptionsset``): after a ``KSPReset`` the recreated sub-KSPs keep PETSc's defaults
  (preonly + ILU), so every block of ``-cell_solver fieldsplit_symmetric`` is ILU from the
  first pattern growth on (the second Jacobian of a 2-D run), the LU of the flow and myosin
  blocks is lost.  Without the reset, PCSetUp sees the matrix's new nonzero state and redoes
  the symbolic set-up itself (DIFFERENT_NONZERO_PATTERN), keeping the configured sub-solvers.
"""
from __future__ import annotations

import numpy as np

from petsccell import study

PETSc = study.init()

from petsccell import dae as _dae  # noqa: E402
from petsccell import run as _run  # noqa: E402

_ORIG = {"gather_points": _dae.DMDALayout.gather_points, "write": _run.Simulation._write,
         "ijacobian": _dae.DAE.__dict__["ijacobian"]}


def gather_points(self, X):
    """On rank 0: (point values in natural order, global values); None elsewhere (collective)."""
    cache = getattr(self, "_gather_cache", None)
    if cache is None:
        nat = self.da.createNaturalVec()
        sc, out = PETSc.Scatter.toZero(nat)
        cache = self._gather_cache = (nat, sc, out)
    nat, sc, out = cache
    self._gvec.getArray()[:] = X.getArray(readonly=True)[:self.n_own * self.dof]
    self.da.globalToNatural(self._gvec, nat)
    sc.scatter(nat, out, False, PETSc.Scatter.Mode.FORWARD)
    gv = self.globals_of(X)
    if self.rank != 0:
        return None
    a = out.getArray(readonly=True).reshape(self.shape[::-1] + (self.dof,))
    if self.dim > 1:
        a = a.transpose(tuple(range(self.dim - 1, -1, -1)) + (self.dim,))
    return np.array(a), gv


def write(self, t, X):
    dae = self.model
    data = dae.gather(X)
    head = None
    if data is not None:
        f, g = data
        if not (np.isfinite(np.fromiter(g.values(), float, len(g))).all()
                and all(np.isfinite(a).all() for a in f.values())):
            self.failure = f"non-finite state at t = {t:.6g} min"
        obs = dae.model.observables(f, g)
        stop = dae.model.stop_reason(t, f, g)
        if stop and self.failure is None:
            self.failure = stop
        diag = dae.model.diagnostics(f, g)
        for k, v in diag.items():
            if np.ndim(v) == 0:
                self.diag.setdefault(k, []).append(float(v))
        if self.writer is not None:
            ts = getattr(self, "ts", None)
            self.writer.write(t, f, g, obs, diag, dt=ts.getTimeStep() if ts is not None else float("nan"))
        head = obs[dae.model.headline]
    if self.comm.getSize() > 1:
        mpi = self.comm.tompi4py()
        head, self.failure = mpi.bcast((head, self.failure), root=0)
    self.records.append((t, head))


def ijacobian(ts, t, X, Xdot, shift, J, Pm):
    dae = ts.getDM().getAppCtx()
    dae.eval_jacobian(t, X, Xdot, shift, Pm)       # a grown pattern: PCSetUp notices it itself
    if J.handle != Pm.handle:
        J.assemble()


_NEW = {"gather_points": gather_points, "write": write, "ijacobian": staticmethod(ijacobian)}
_WHERE = {"gather_points": (_dae.DMDALayout, "gather_points"), "write": (_run.Simulation, "_write"),
          "ijacobian": (_dae.DAE, "ijacobian")}


def install(*names):
    for n in names or _NEW:
        cls, attr = _WHERE[n]
        setattr(cls, attr, _NEW[n])


def uninstall(*names):
    for n in names or _NEW:
        cls, attr = _WHERE[n]
        setattr(cls, attr, _ORIG[n])
