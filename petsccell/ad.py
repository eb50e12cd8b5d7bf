"""Forward-mode differentiation over a stencil, vectorized with numpy (no PETSc).

A residual row at grid point j depends on a few unknowns: field f at point j + o (a key
``(f, o)``, ``o`` an int in 1-D or a tuple in 2-D) and global unknowns such as v_b (a key
``(name, None)``).  A ``Dual`` holds, for all owned points at once, the value array ``v``
and the partial derivatives with respect to its keys, stacked in one array ``g`` of shape
``(len(keys),) + v.shape``.  Models write their residual once, with numpy operators and the
constitutive laws of ``petsccell.laws`` (whose analytic derivatives enter through
``lift``); evaluated on plain arrays it is the residual, evaluated on Duals it gives the
exact Jacobian blocks dF_f[j]/dU_g[j+o], which the DAE core assembles into one COO matrix.

Cost: an operation on Duals with the same key set is one numpy expression on the stacked
array; with different key sets the union and the index maps into it are computed once per
pair of key sets and cached, so every operation is a handful of numpy calls, whatever the
number of keys or points.  There is no Python loop over grid points or over keys.
"""
from __future__ import annotations

import numpy as np

_INTERN: dict = {}
_UNION: dict = {}


def _korder(k):
    name, o = k
    if o is None:
        return (1, name, ())
    return (0, name, o if isinstance(o, tuple) else (o,))


def _intern(keys):
    return _INTERN.setdefault(keys, keys)


def _union(ka, kb):
    """(keys of the union, index of ka's keys in it, index of kb's keys in it), cached."""
    r = _UNION.get((ka, kb))
    if r is None:
        ku = _intern(tuple(sorted(set(ka) | set(kb), key=_korder)))
        pos = {k: i for i, k in enumerate(ku)}
        ia = np.array([pos[k] for k in ka], dtype=np.intp)
        ib = np.array([pos[k] for k in kb], dtype=np.intp)
        r = (ku, ia, ib)
        _UNION[(ka, kb)] = r
    return r


def _expand(keys, g, ku, idx):
    """g (over ``keys``) scattered into the key set ``ku`` (idx: positions of keys in ku)."""
    if keys is ku:
        return g
    out = np.zeros((len(ku),) + g.shape[1:])
    out[idx] = g
    return out


class Dual:
    __slots__ = ("v", "k", "g")
    __array_priority__ = 1000  # make ndarray <op> Dual dispatch to Dual

    def __init__(self, v, keys=(), g=None):
        if isinstance(keys, dict):          # Dual(v, {key: partial}) (the dict form)
            ks = _intern(tuple(sorted(keys, key=_korder)))
            shape = np.shape(v)
            g = np.array([np.broadcast_to(keys[k], shape) for k in ks]).reshape((len(ks),) + shape)
            keys = ks
        self.v = v
        self.k = keys
        self.g = g

    # -- construction --------------------------------------------------------------------
    @staticmethod
    def seed(v, key, deriv=1.0):
        v = np.asarray(v, dtype=float)
        return Dual(v, _intern((key,)), np.full((1,) + v.shape, float(deriv)))

    @property
    def d(self):
        """The partials as a dict key -> array (for inspection and tests)."""
        return {k: self.g[i] for i, k in enumerate(self.k)}

    @property
    def keys(self):
        return self.k

    # -- arithmetic ------------------------------------------------------------------------
    def _combine(self, o, ga, gb):
        """Dual with value-free combination ga (over self.k) + gb (over o.k)."""
        if self.k is o.k:
            return self.k, ga + gb
        ku, ia, ib = _union(self.k, o.k)
        shape = np.broadcast_shapes(ga.shape[1:], gb.shape[1:])
        g = np.zeros((len(ku),) + shape)
        g[ia] = ga
        g[ib] += gb
        return ku, g

    def __neg__(self):
        return Dual(-self.v, self.k, -self.g)

    def __add__(self, o):
        if isinstance(o, Dual):
            k, g = self._combine(o, self.g, o.g)
            return Dual(self.v + o.v, k, g)
        v = self.v + o
        g = self.g if np.shape(v) == self.v.shape else np.broadcast_to(self.g, (len(self.k),) + np.shape(v))
        return Dual(v, self.k, g)

    __radd__ = __add__

    def __sub__(self, o):
        if isinstance(o, Dual):
            k, g = self._combine(o, self.g, -o.g)
            return Dual(self.v - o.v, k, g)
        v = self.v - o
        g = self.g if np.shape(v) == self.v.shape else np.broadcast_to(self.g, (len(self.k),) + np.shape(v))
        return Dual(v, self.k, g)

    def __rsub__(self, o):
        v = o - self.v
        g = -self.g if np.shape(v) == self.v.shape else np.broadcast_to(-self.g, (len(self.k),) + np.shape(v))
        return Dual(v, self.k, g)

    def __mul__(self, o):
        if isinstance(o, Dual):
            k, g = self._combine(o, self.g * o.v, o.g * self.v)
            return Dual(self.v * o.v, k, g)
        return Dual(self.v * o, self.k, self.g * o)

    __rmul__ = __mul__

    def __truediv__(self, o):
        if isinstance(o, Dual):
            inv = 1.0 / o.v
            q = self.v * inv
            k, g = self._combine(o, self.g * inv, o.g * (-q * inv))
            return Dual(q, k, g)
        inv = 1.0 / o
        return Dual(self.v * inv, self.k, self.g * inv)

    def __rtruediv__(self, o):
        inv = 1.0 / self.v
        q = o * inv
        return Dual(q, self.k, self.g * (-q * inv))

    def __pow__(self, n):
        if isinstance(n, Dual):
            raise TypeError("Dual ** Dual is not supported")
        if n == 2:
            return Dual(self.v * self.v, self.k, self.g * (2.0 * self.v))
        return Dual(self.v**n, self.k, self.g * (n * self.v ** (n - 1)))

    def __getitem__(self, idx):
        if not isinstance(idx, tuple):
            idx = (idx,)
        return Dual(self.v[idx], self.k, self.g[(slice(None),) + idx])

    @property
    def shape(self):
        return self.v.shape

    def __repr__(self):
        return f"Dual(v={self.v!r}, keys={list(map(str, self.k))})"


# ---- helpers that work on plain arrays and on Duals -------------------------------------
def value(x):
    return x.v if isinstance(x, Dual) else x


def lift(vd, *args):
    """Chain rule for a law evaluated on the values: ``vd = (value, dvalue/darg1, ...)`` as
    returned by the laws, ``args`` the (Dual or plain) arguments."""
    val, ders = vd[0], vd[1:]
    out = None
    for der, a in zip(ders, args):
        if not isinstance(a, Dual):
            continue
        term = Dual(val, a.k, a.g * der)
        if out is None:
            out = term
        else:
            k, g = out._combine(term, out.g, term.g)
            out = Dual(val, k, g)
    if out is None:
        return val
    if np.shape(val) != out.g.shape[1:]:
        out = Dual(np.broadcast_to(val, out.g.shape[1:]) * 1.0, out.k, out.g)
    return out


def where(mask, a, b):
    """Pointwise select: ``a`` where mask, else ``b`` (values and partials)."""
    if not isinstance(a, Dual) and not isinstance(b, Dual):
        return np.where(mask, a, b)
    av, bv = value(a), value(b)
    v = np.where(mask, av, bv)
    shape = v.shape
    if isinstance(a, Dual) and isinstance(b, Dual):
        if a.k is b.k:
            return Dual(v, a.k, np.where(mask, a.g, b.g))
        ku, ia, ib = _union(a.k, b.k)
        ga = _expand(a.k, np.broadcast_to(a.g, (len(a.k),) + shape), ku, ia)
        gb = _expand(b.k, np.broadcast_to(b.g, (len(b.k),) + shape), ku, ib)
        return Dual(v, ku, np.where(mask, ga, gb))
    if isinstance(a, Dual):
        return Dual(v, a.k, np.where(mask, a.g, 0.0))
    return Dual(v, b.k, np.where(mask, 0.0, b.g))


def pos(x):
    """max(x, 0) with derivative H(x) (H(0) = 0)."""
    v = value(x)
    return lift((np.maximum(v, 0.0), np.asarray(v > 0.0, dtype=float)), x)


def neg(x):
    """min(x, 0) with derivative 1 - H(x)."""
    v = value(x)
    return lift((np.minimum(v, 0.0), np.asarray(v <= 0.0, dtype=float)), x)


def minimum(a, b):
    """min(a, b) with the derivative of the selected branch (semismooth Newton = active set)."""
    return where(value(a) <= value(b), a, b)


def maximum(a, b):
    """max(a, b) with the derivative of the selected branch."""
    return where(value(a) >= value(b), a, b)


def absolute(x):
    """|x| with derivative sign(x) (sign(0) = 0)."""
    v = value(x)
    return lift((np.abs(v), np.sign(v)), x)


def sqrt(x):
    v = np.sqrt(value(x))
    return lift((v, 0.5 / v), x)


def exp(x):
    v = np.exp(value(x))
    return lift((v, v), x)


def log(x):
    v = value(x)
    return lift((np.log(v), 1.0 / v), x)


def sin(x):
    v = value(x)
    return lift((np.sin(v), np.cos(v)), x)


def cos(x):
    v = value(x)
    return lift((np.cos(v), -np.sin(v)), x)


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
