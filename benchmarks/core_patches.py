"""The prototype of a change to petsccell/layout.py (not this helper's file), installed by
monkeypatching for a measurement (``install(name)`` / ``uninstall(name)``; bench_overhead.py):

* ``gather_points``: ``DMDALayout.gather_points`` without the per-call ``createNaturalVec``
  and ``Scatter.toZero`` (made once per layout and kept).

Ported into the core on 2026-12-20 and removed from here: ``write`` (one finiteness check
and one broadcast per record: ``run.Simulation._write``) and ``ijacobian`` (no KSPReset on a
pattern growth: ``dae.DAE.ijacobian`` with ``-cell_pc_reset 0``; the default keeps the reset).
"""
from __future__ import annotations

import numpy as np

from petsccell import study

PETSc = study.init()

from petsccell import layout as _layout  # noqa: E402

_ORIG = {"gather_points": _layout.DMDALayout.gather_points}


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


_NEW = {"gather_points": gather_points}
_WHERE = {"gather_points": (_layout.DMDALayout, "gather_points")}


def install(*names):
    for n in names or _NEW:
        cls, attr = _WHERE[n]
        setattr(cls, attr, _NEW[n])


def uninstall(*names):
    for n in names or _NEW:
        cls, attr = _WHERE[n]
        setattr(cls, attr, _ORIG[n])
