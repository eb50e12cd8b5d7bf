"""Forward-mode differentiation over a stencil, vectorized with numpy (no PETSc).

A residual row at grid point j depends on a few unknowns: field f at point j + o (a key
``(f, o)``) and global unknowns such as v_b (a key ``(name, None)``).  A ``Dual`` holds,
for all owned points at once, the value array and one partial-derivative array per key.
Models write their residual once, with numpy operators and the constitutive laws of
``petsccell.laws`` (whose analytic derivatives enter through ``lift``); evaluated on plain
arrays it is the residual, evaluated on Duals it gives the exact Jacobian blocks
dF_f[j]/dU_g[j+o], which the DAE core assembles into one COO matrix.  There is no Python
loop over grid points: each operation is a handful of numpy operations over all points.
"""
from __future__ import annotations

import numpy as np


class Dual:
    __slots__ = ("v", "d")
    __array_priority__ = 1000  # make ndarray <op> Dual dispatch to Dual

    def __init__(self, v, d=None):
        self.v = v
        self.d = d if d is not None else {}

    # -- construction --------------------------------------------------------------------
    @staticmethod
    def seed(v, key):
        return Dual(v, {key: np.ones_like(v)})

    # -- arithmetic ------------------------------------------------------------------------
    def _scaled(self, s):
        return {k: s * g for k, g in self.d.items()}

    def __neg__(self):
        return Dual(-self.v, {k: -g for k, g in self.d.items()})

    def __add__(self, o):
        if isinstance(o, Dual):
            d = dict(self.d)
            for k, g in o.d.items():
                d[k] = d[k] + g if k in d else g
            return Dual(self.v + o.v, d)
        return Dual(self.v + o, dict(self.d))

    __radd__ = __add__

    def __sub__(self, o):
        if isinstance(o, Dual):
            d = dict(self.d)
            for k, g in o.d.items():
                d[k] = d[k] - g if k in d else -g
            return Dual(self.v - o.v, d)
        return Dual(self.v - o, dict(self.d))

    def __rsub__(self, o):
        return Dual(o - self.v, {k: -g for k, g in self.d.items()})

    def __mul__(self, o):
        if isinstance(o, Dual):
            d = self._scaled(o.v)
            for k, g in o.d.items():
                d[k] = d[k] + self.v * g if k in d else self.v * g
            return Dual(self.v * o.v, d)
        return Dual(self.v * o, self._scaled(o))

    __rmul__ = __mul__

    def __truediv__(self, o):
        if isinstance(o, Dual):
            inv = 1.0 / o.v
            q = self.v * inv
            d = self._scaled(inv)
            for k, g in o.d.items():
                t = -q * inv * g
                d[k] = d[k] + t if k in d else t
            return Dual(q, d)
        return Dual(self.v / o, self._scaled(1.0 / o))

    def __rtruediv__(self, o):
        inv = 1.0 / self.v
        return Dual(o * inv, self._scaled(-o * inv * inv))

    def __pow__(self, n):
        if isinstance(n, Dual):
            raise TypeError("Dual ** Dual is not supported")
        return Dual(self.v**n, self._scaled(n * self.v ** (n - 1)))

    def __getitem__(self, idx):
        return Dual(self.v[idx], {k: g[idx] for k, g in self.d.items()})

    def __repr__(self):
        return f"Dual(v={self.v!r}, keys={sorted(map(str, self.d))})"


# ---- helpers that work on plain arrays and on Duals -------------------------------------
def value(x):
    return x.v if isinstance(x, Dual) else x


def lift(vd, *args):
    """Chain rule for a law evaluated on the values: ``vd = (value, dvalue/darg1, ...)`` as
    returned by the laws, ``args`` the (Dual or plain) arguments."""
    val, ders = vd[0], vd[1:]
    if not any(isinstance(a, Dual) for a in args):
        return val
    d = {}
    for der, a in zip(ders, args):
        if not isinstance(a, Dual):
            continue
        for k, g in a.d.items():
            t = der * g
            d[k] = d[k] + t if k in d else t
    return Dual(val, d)


def where(mask, a, b):
    """Pointwise select: ``a`` where mask, else ``b`` (values and partials)."""
    if not isinstance(a, Dual) and not isinstance(b, Dual):
        return np.where(mask, a, b)
    av, bv = value(a), value(b)
    n = np.shape(mask)
    d = {}
    ad = a.d if isinstance(a, Dual) else {}
    bd = b.d if isinstance(b, Dual) else {}
    for k in set(ad) | set(bd):
        ga = ad.get(k, 0.0)
        gb = bd.get(k, 0.0)
        d[k] = np.where(mask, ga, gb) * np.ones(n)
    return Dual(np.where(mask, av, bv) * np.ones(n), d)


def pos(x):
    """max(x, 0) with derivative H(x) (H(0) = 0)."""
    v = value(x)
    return lift((np.maximum(v, 0.0), np.asarray(v > 0.0, dtype=float)), x)


def neg(x):
    """min(x, 0) with derivative 1 - H(x)."""
    v = value(x)
    return lift((np.minimum(v, 0.0), np.asarray(v <= 0.0, dtype=float)), x)


def upwind_flux(w, c_left, c_right, eps=0.0):
    """Upwind flux of a cell quantity c through a face with velocity w:
    w c_left if w > 0 else w c_right (eps = 0), or the smooth form
    w (c_l + c_r)/2 - |w|_eps (c_r - c_l)/2 with |w|_eps = sqrt(w^2 + eps^2) - eps."""
    if eps > 0.0:
        wv = value(w)
        s = np.sqrt(wv * wv + eps * eps)
        aw = lift((s - eps, wv / s), w)
        return 0.5 * w * (c_left + c_right) - 0.5 * aw * (c_right - c_left)
    return pos(w) * c_left + neg(w) * c_right
