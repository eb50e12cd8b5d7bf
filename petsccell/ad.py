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
array; with different key sets the union (the first operand's keys followed by the new
ones, so that nested and disjoint sets need no scatter) and the index maps into it are
computed once per pair of (interned) key sets and cached by identity, so every operation
is one to three numpy calls, whatever the number of keys or points.  There is no Python
loop over grid points or over keys.
"""
from __future__ import annotations

import numpy as np

_INTERN: dict = {}
_UNION: dict = {}
_SEEDS: dict = {}
_SEEDKEYS: dict = {}


def _korder(k):
    name, o = k
    if o is None:
        return (1, name, ())
    return (0, name, o if isinstance(o, tuple) else (o,))


def _intern(keys):
    return _INTERN.setdefault(keys, keys)


_SUB, _SUP, _CAT, _MIX = range(4)


def _contig(idx):
    """A slice for an index array that is a contiguous increasing run, else the array."""
    if len(idx) and idx[-1] - idx[0] == len(idx) - 1 and np.all(np.diff(idx) == 1):
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def _union(ka, kb):
    """How the key sets ka, kb (interned tuples, ka is not kb) combine, cached by identity:
    (keys of the union, mode, plan).  Modes: _SUB kb within ka (union ka, plan: position of
    kb's keys in it, a slice when contiguous); _SUP ka within kb (union kb, position of ka's
    keys); _CAT disjoint (union ka + kb, no plan); _MIX otherwise (union ka + the new keys of
    kb, plan (len(ka), len(union), kb's new keys, kb's common keys, their positions in ka))."""
    key = (id(ka), id(kb))
    r = _UNION.get(key)
    if r is None:
        sa, sb = set(ka), set(kb)
        if sb <= sa:
            pos = {k: i for i, k in enumerate(ka)}
            r = (ka, _SUB, _contig(np.array([pos[k] for k in kb], dtype=np.intp)))
        elif sa <= sb:
            pos = {k: i for i, k in enumerate(kb)}
            r = (kb, _SUP, _contig(np.array([pos[k] for k in ka], dtype=np.intp)))
        elif not (sa & sb):
            r = (_intern(ka + kb), _CAT, None)
        else:
            ku = _intern(ka + tuple(k for k in kb if k not in sa))
            pos = {k: i for i, k in enumerate(ka)}
            new = np.array([i for i, k in enumerate(kb) if k not in sa], dtype=np.intp)
            com = np.array([i for i, k in enumerate(kb) if k in sa], dtype=np.intp)
            r = (ku, _MIX, (len(ka), len(ku), _contig(new), com,
                            np.array([pos[kb[i]] for i in com], dtype=np.intp)))
        _UNION[key] = (ka, kb) + r          # (keeps ka, kb alive: ids stay valid)
        r = _UNION[key]
    return r[2:]


_EXPAND: dict = {}


def _expand(keys, g, ku):
    """g (over ``keys``) scattered into the key set ``ku`` (a superset)."""
    if keys is ku:
        return g
    key = (id(keys), id(ku))
    idx = _EXPAND.get(key)
    if idx is None:
        pos = {k: i for i, k in enumerate(ku)}
        idx = _EXPAND.setdefault(key, (keys, ku, np.array([pos[k] for k in keys], dtype=np.intp)))
    out = np.zeros((len(ku),) + g.shape[1:])
    out[idx[2]] = g
    return out


def _merge(ka, ga, kb, gb, fresh_a=False, fresh_b=False):
    """(keys, partials) of ga (over ka) + gb (over kb); ``fresh_*``: the array is a
    temporary that may be updated in place."""
    if ga.shape[1:] != gb.shape[1:]:
        shape = np.broadcast_shapes(ga.shape[1:], gb.shape[1:])
        if ga.shape[1:] != shape:
            ga = np.broadcast_to(ga, ga.shape[:1] + shape)
            fresh_a = False
        if gb.shape[1:] != shape:
            gb = np.broadcast_to(gb, gb.shape[:1] + shape)
            fresh_b = False
    if ka is kb:
        if fresh_a:
            ga += gb
            return ka, ga
        if fresh_b:
            gb += ga
            return ka, gb
        return ka, ga + gb
    ku, mode, p = _union(ka, kb)
    if mode == _SUB:
        g = ga if fresh_a else ga.copy()
        g[p] += gb
    elif mode == _SUP:
        g = gb if fresh_b else gb.copy()
        g[p] += ga
    elif mode == _CAT:
        g = np.concatenate((ga, gb))
    else:
        na, nu, new, com, pcom = p
        g = np.empty((nu,) + ga.shape[1:])
        g[:na] = ga
        g[na:] = gb[new]
        if len(com):
            g[pcom] += gb[com]
    return ku, g


_new = object.__new__


def _mk(v, k, g):
    """A Dual from its parts, without the checks of the constructor (internal)."""
    d = _new(Dual)
    d.v = v
    d.k = k
    d.g = g
    return d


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
        """v with the partial ``deriv`` with respect to ``key`` (the partials array is
        shared and read-only: operations never update a seed's partials in place)."""
        v = np.asarray(v, dtype=float)
        ck = (v.shape, float(deriv))
        g = _SEEDS.get(ck)
        if g is None:
            g = np.full((1,) + v.shape, float(deriv))
            g.flags.writeable = False
            g = _SEEDS.setdefault(ck, g)
        ks = _SEEDKEYS.get(key)
        if ks is None:
            ks = _SEEDKEYS.setdefault(key, _intern((key,)))
        return _mk(v, ks, g)

    @property
    def d(self):
        """The partials as a dict key -> array (for inspection and tests)."""
        return {k: self.g[i] for i, k in enumerate(self.k)}

    @property
    def keys(self):
        return self.k

    # -- arithmetic ------------------------------------------------------------------------
    def _combine(self, o, ga, gb, fresh=False):
        """(keys, partials) of ga (over self.k) + gb (over o.k); fresh: both temporaries."""
        return _merge(self.k, ga, o.k, gb, fresh, fresh)

    def __neg__(self):
        return _mk(-self.v, self.k, -self.g)

    def __add__(self, o):
        if isinstance(o, Dual):
            if self.k is o.k and self.g.shape == o.g.shape:
                return _mk(self.v + o.v, self.k, self.g + o.g)
            k, g = _merge(self.k, self.g, o.k, o.g)
            return _mk(self.v + o.v, k, g)
        v = self.v + o
        g = self.g if np.shape(v) == self.v.shape else np.broadcast_to(self.g, (len(self.k),) + np.shape(v))
        return _mk(v, self.k, g)

    __radd__ = __add__

    def __sub__(self, o):
        if isinstance(o, Dual):
            if self.k is o.k and self.g.shape == o.g.shape:
                return _mk(self.v - o.v, self.k, self.g - o.g)
            k, g = _merge(self.k, self.g, o.k, -o.g, False, True)
            return _mk(self.v - o.v, k, g)
        v = self.v - o
        g = self.g if np.shape(v) == self.v.shape else np.broadcast_to(self.g, (len(self.k),) + np.shape(v))
        return _mk(v, self.k, g)

    def __rsub__(self, o):
        v = o - self.v
        g = -self.g if np.shape(v) == self.v.shape else np.broadcast_to(-self.g, (len(self.k),) + np.shape(v))
        return _mk(v, self.k, g)

    def __mul__(self, o):
        if isinstance(o, Dual):
            ga = self.g * o.v
            gb = o.g * self.v
            if self.k is o.k and ga.shape == gb.shape:
                ga += gb
                return _mk(self.v * o.v, self.k, ga)
            k, g = _merge(self.k, ga, o.k, gb, True, True)
            return _mk(self.v * o.v, k, g)
        return _mk(self.v * o, self.k, self.g * o)

    __rmul__ = __mul__

    def __truediv__(self, o):
        if isinstance(o, Dual):
            inv = 1.0 / o.v
            q = self.v * inv
            k, g = self._combine(o, self.g * inv, o.g * (-q * inv), True)
            return _mk(q, k, g)
        inv = 1.0 / o
        return _mk(self.v * inv, self.k, self.g * inv)

    def __rtruediv__(self, o):
        inv = 1.0 / self.v
        q = o * inv
        return _mk(q, self.k, self.g * (-q * inv))

    def __pow__(self, n):
        if isinstance(n, Dual):
            raise TypeError("Dual ** Dual is not supported")
        if n == 2:
            return _mk(self.v * self.v, self.k, self.g * (2.0 * self.v))
        return _mk(self.v**n, self.k, self.g * (n * self.v ** (n - 1)))

    def __getitem__(self, idx):
        if not isinstance(idx, tuple):
            idx = (idx,)
        return _mk(self.v[idx], self.k, self.g[(slice(None),) + idx])

    @property
    def shape(self):
        return self.v.shape

    def __repr__(self):
        return f"Dual(v={self.v!r}, keys={list(map(str, self.k))})"


# ---- helpers that work on plain arrays and on Duals -------------------------------------
def value(x):
    return x.v if isinstance(x, Dual) else x


_LIFT: dict = {}


def _lift_plan(keysets):
    """(union, positions of each key set in it) of several key sets, cached by identity;
    the union in the order successive merges give (each set's new keys appended)."""
    key = tuple(map(id, keysets))
    r = _LIFT.get(key)
    if r is None:
        ku = keysets[0]
        for kb in keysets[1:]:
            if kb is not ku:
                ku = _union(ku, kb)[0]
        pos = {k: i for i, k in enumerate(ku)}
        plans = tuple(_contig(np.array([pos[k] for k in ks], dtype=np.intp)) for ks in keysets)
        r = _LIFT[key] = (keysets, ku, plans)        # (keeps the sets alive: ids stay valid)
    return r[1], r[2]


def lift(vd, *args):
    """Chain rule for a law evaluated on the values: ``vd = (value, dvalue/darg1, ...)`` as
    returned by the laws, ``args`` the (Dual or plain) arguments."""
    val, ders = vd[0], vd[1:]
    duals = [(der, a) for der, a in zip(ders, args) if isinstance(a, Dual)]
    if not duals:
        return val
    parts = [a.g * der for der, a in duals]
    shape = parts[0].shape[1:]
    if len(parts) > 2 and all(g.shape[1:] == shape for g in parts):
        # several arguments: one array over the union of their keys, no intermediate unions
        ku, plans = _lift_plan(tuple(a.k for _, a in duals))
        g = np.zeros((len(ku),) + shape)
        for gi, p in zip(parts, plans):
            g[p] += gi
        out = _mk(val, ku, g)
    else:
        out = _mk(val, duals[0][1].k, parts[0])
        for (_, a), gi in zip(duals[1:], parts[1:]):
            k, g = _merge(out.k, out.g, a.k, gi, True, True)
            out = _mk(val, k, g)
    if np.shape(val) != out.g.shape[1:]:
        out = _mk(np.broadcast_to(val, out.g.shape[1:]) * 1.0, out.k, out.g)
    return out


def where(mask, a, b):
    """Pointwise select: ``a`` where mask, else ``b`` (values and partials)."""
    da, db = isinstance(a, Dual), isinstance(b, Dual)
    if not (da or db):
        return np.where(mask, a, b)
    v = np.where(mask, a.v if da else a, b.v if db else b)
    shape = v.shape
    if da and db:
        ga, gb = a.g, b.g
        if ga.shape[1:] != shape:
            ga = np.broadcast_to(ga, ga.shape[:1] + shape)
        if gb.shape[1:] != shape:
            gb = np.broadcast_to(gb, gb.shape[:1] + shape)
        if a.k is b.k:
            return _mk(v, a.k, np.where(mask, ga, gb))
        # one fresh array over the union: b's partials in place, then a's copied in where
        # mask holds and the rows a lacks zeroed there (no expanded copies of both)
        ku, mode, p = _union(a.k, b.k)
        mask = np.asarray(mask, dtype=bool)
        if mode == _SUP:                      # ku = b's keys, a's keys at positions p
            out = np.array(gb)
            np.copyto(out, 0.0, where=mask)
            if isinstance(p, slice):
                np.copyto(out[p], ga, where=mask)
            else:
                rows = out[p]
                np.copyto(rows, ga, where=mask)
                out[p] = rows
            return _mk(v, ku, out)
        na = len(a.k)                         # ku starts with a's keys
        out = _expand(b.k, gb, ku)
        if out is gb:
            out = np.array(gb)
        np.copyto(out[:na], ga, where=mask)
        if na < len(ku):
            np.copyto(out[na:], 0.0, where=mask)
        return _mk(v, ku, out)
    if da:
        return _mk(v, a.k, np.where(mask, a.g, 0.0))
    return _mk(v, b.k, np.where(mask, 0.0, b.g))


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
    # = pos(w) c_left + neg(w) c_right, values and partials (H(0) = 0), in two operations
    return w * where(value(w) > 0.0, c_left, c_right)
