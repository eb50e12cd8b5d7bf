"""Grids and layouts: every index map of the DAE core lives here.

A model declares its grid (``Grid1D``, ``Grid2D``); the DAE core turns it into a layout on
a PETSc DMDA (``DMDALayout``, in ``petsccell.dae``'s PETSc half).  A residual sees the
unknowns through a ``State``: ``U.C(name, offset)`` is a field at the owned points shifted
by a stencil offset, ``U.G(name)`` a global unknown, ``U.index`` the grid indices of the
owned points.  ``ArrayState`` is the same interface over whole natural-order arrays, with
no PETSc: tests evaluate a model's residual (and its exact Jacobian) with it.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import ad


@dataclass(frozen=True)
class Grid1D:
    """N cells on a line: a DMDA of N+1 points; location "cell" = points 0..N-1, "face" =
    points 0..N."""
    N: int
    stencil_width: int = 1

    @property
    def shape(self):
        return (self.N + 1,)

    @property
    def periodic(self):
        return (False,)

    def location_shape(self, loc):
        if loc == "cell":
            return (self.N,)
        if loc == "face":
            return (self.N + 1,)
        raise ValueError(f"Grid1D has no location '{loc}'")


@dataclass(frozen=True)
class Grid2D:
    """A logically rectangular grid of shape (N0, N1), periodic in the dims flagged; every
    field lives on every point (location "cell").  stencil "box" (all offsets with
    |di|, |dj| <= width) or "star"."""
    shape: tuple
    periodic: tuple = (False, True)
    stencil_width: int = 2
    stencil: str = "box"

    def location_shape(self, loc):
        if loc == "cell":
            return tuple(self.shape)
        raise ValueError(f"Grid2D has no location '{loc}'")


def as_offset(o, dim):
    """Normalize a stencil offset: an int in 1-D, a tuple of ints in 2-D."""
    if dim == 1:
        if isinstance(o, tuple):
            (o,) = o
        return int(o)
    if not isinstance(o, tuple) or len(o) != dim:
        if o == 0:
            return (0,) * dim
        raise ValueError(f"a {dim}-D offset must be a tuple of {dim} ints, got {o!r}")
    return tuple(int(x) for x in o)


def offset_tuple(o):
    return o if isinstance(o, tuple) else (o,)


class StateBase:
    """Common part of the states seen by a residual: ``C``, ``G``, ``index``, ``shape``.

    Subclasses provide ``self._pad`` (array of shape owned_shape + 2 sw per dim, plus a
    trailing field axis), ``self.fidx``, ``self.sw``, ``self.dim``, ``self.gvals``,
    ``self.index``, ``self.shape``."""

    def _setup(self, dual, deriv):
        self.dual, self.deriv = dual, deriv
        self._cache = {}

    def C(self, name, o=0):
        c = self._cache.get((name, o))
        if c is not None:
            return c
        raw = (name, o)
        o = as_offset(o, self.dim)
        key = (name, o)
        ot = offset_tuple(o)
        s = self.sw
        if any(abs(x) > s for x in ot):
            raise ValueError(f"offset {o} exceeds the stencil width {s}")
        sl = tuple(slice(s + x, s + x + n) for x, n in zip(ot, self.shape))
        v = self._pad[sl + (self.fidx[name],)]
        if self.dual:
            v = ad.Dual.seed(v, key, self.deriv)
        self._cache[raw] = v
        return v

    def G(self, name):
        v = self.gvals[name]
        if self.dual:
            return ad.Dual.seed(np.full(self.shape, v), (name, None), self.deriv)
        return v

    def Gvalue(self, name):
        return self.gvals[name]


def pad_array(a, sw, periodic):
    """Pad the leading dims of ``a`` by ``sw``: periodic wrap where flagged, else edge copies."""
    for d, per in enumerate(periodic):
        w = [(0, 0)] * a.ndim
        w[d] = (sw, sw)
        a = np.pad(a, w, mode="wrap" if per else "edge")
    return a


class ArrayState(StateBase):
    """A ``State`` over whole natural-order arrays (every point owned), no PETSc.

    ``fields``: name -> array in its location's shape (padded to the grid's point shape
    with the field's ``fill`` value); ``globals_``: name -> float."""

    def __init__(self, grid, field_names, fields, globals_=None, dual=False, deriv=1.0, fill=None):
        self.grid = grid
        self.dim = len(grid.shape)
        self.sw = grid.stencil_width
        self.shape = tuple(grid.shape)
        self.fidx = {n: k for k, n in enumerate(field_names)}
        arr = np.empty(self.shape + (len(field_names),))
        for n, k in self.fidx.items():
            a = np.asarray(fields[n], dtype=float)
            full = np.full(self.shape, (fill or {}).get(n, 1.0))
            full[tuple(slice(0, m) for m in a.shape)] = a
            arr[..., k] = full
        self._pad = pad_array(arr, self.sw, grid.periodic)
        self.gvals = dict(globals_ or {})
        self.index = tuple(np.meshgrid(*[np.arange(n) for n in self.shape], indexing="ij"))
        self._setup(dual, deriv)
