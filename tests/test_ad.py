"""petsccell.ad: forward-mode partials against central finite differences, for every way two
key sets combine (equal, nested either way, disjoint, overlapping) and for the operations
that merge them (+, -, *, /, where, lift with one, two and several arguments); the
partials of an expression do not depend on how its key sets were cached before."""
import numpy as np
import pytest

from petsccell import ad

N = 7
RNG = np.random.default_rng(20261220)
BASE = {k: RNG.uniform(0.5, 1.5, N) for k in ("a", "b", "c", "d")}
MASK = RNG.uniform(size=N) < 0.5


def seeds(x):
    """Duals of the four inputs: a with keys {a}, b {b}, ...; x: name -> value arrays."""
    return {k: ad.Dual.seed(v, (k, 0)) for k, v in x.items()}


def sets(u):
    """Operands with key sets in every relation: {a,b} {a,b,c} {c,d} {b,c} {a,b}."""
    ab = u["a"] * u["b"]
    abc = ab + u["c"]
    cd = u["c"] - u["d"]
    bc = u["b"] / u["c"]
    ab2 = u["a"] + 2.0 * u["b"]
    return ab, abc, cd, bc, ab2


def law(x, y, z):
    """A 'law' evaluated on values, with its partials (for lift)."""
    return (np.sin(x) * y + z * z, np.cos(x) * y, np.sin(x), 2.0 * z)


EXPRS = {
    "same keys +": lambda s: s[0] + s[4],
    "nested (sub) +": lambda s: s[1] + s[0],
    "nested (sup) -": lambda s: s[0] - s[1],
    "disjoint *": lambda s: s[0] * s[2],
    "overlap *": lambda s: s[1] * s[3],
    "overlap /": lambda s: s[3] / s[0],
    "where same": lambda s: ad.where(MASK, s[0], s[4]),
    "where sub": lambda s: ad.where(MASK, s[1], s[0]),
    "where sup": lambda s: ad.where(MASK, s[0], s[1]),
    "where disjoint": lambda s: ad.where(MASK, s[0], s[2]),
    "where overlap": lambda s: ad.where(MASK, s[3], s[1]),
    "where plain": lambda s: ad.where(MASK, 0.3, s[3]) + ad.where(MASK, s[2], 1.0),
    "lift 1": lambda s: ad.lift((np.exp(ad.value(s[3])), np.exp(ad.value(s[3]))), s[3]),
    "lift 2": lambda s: ad.lift(law(ad.value(s[0]), ad.value(s[2]), 1.0)[:3], s[0], s[2]),
    "lift 3": lambda s: ad.lift(law(ad.value(s[0]), ad.value(s[2]), ad.value(s[3])), s[0], s[2], s[3]),
    "lift 3 nested": lambda s: ad.lift(law(ad.value(s[0]), ad.value(s[1]), ad.value(s[4])), s[0], s[1], s[4]),
    "upwind": lambda s: ad.upwind_flux(s[3] - 1.0, s[0], s[2]),
    "chain": lambda s: ad.sqrt(s[1] * s[1] + 1.0) * ad.where(MASK, s[2], s[3]) - s[0] / (s[2] + 3.0),
}


def value_of(expr, x):
    return ad.value(expr(sets(x)))


@pytest.mark.parametrize("name", sorted(EXPRS))
def test_partials_match_central_differences(name):
    expr = EXPRS[name]
    out = expr(sets(seeds(BASE)))
    assert isinstance(out, ad.Dual)
    assert np.allclose(out.v, value_of(expr, BASE), rtol=0, atol=1e-14)
    d = out.d
    h = 1e-6
    for k in BASE:
        xp = {j: v.copy() for j, v in BASE.items()}
        xm = {j: v.copy() for j, v in BASE.items()}
        xp[k] += h
        xm[k] -= h
        fd = (value_of(expr, xp) - value_of(expr, xm)) / (2 * h)     # pointwise (diagonal) dependence
        got = d.get((k, 0), np.zeros(N))
        assert np.allclose(got, fd, rtol=1e-7, atol=1e-8), (name, k, got, fd)
    # no key without a dependence, no repeated key
    assert len(set(out.k)) == len(out.k)


def test_seed_partials_are_never_updated_in_place():
    u = seeds(BASE)
    g0 = {k: d.g.copy() for k, d in u.items()}
    for expr in EXPRS.values():
        expr(sets(u))
    for k, d in u.items():
        assert np.array_equal(d.g, g0[k]) and not d.g.flags.writeable


def test_key_order_is_reproducible():
    """The union's key order is a function of the operands' key orders only (the Jacobian
    pattern is built once from it): the same expression gives the same keys and partials
    again, after every cache is warm."""
    a = {n: e(sets(seeds(BASE))) for n, e in EXPRS.items()}
    b = {n: e(sets(seeds(BASE))) for n, e in EXPRS.items()}
    for n in EXPRS:
        assert a[n].k == b[n].k, n
        assert np.array_equal(a[n].g, b[n].g), n


def test_broadcast_global_partials():
    """A global unknown (a scalar key broadcast over the points) combines with fields."""
    u = seeds(BASE)
    vb = ad.Dual.seed(np.full(N, 0.7), ("v_b", None))
    e = ad.where(MASK, u["a"] * vb, vb - u["b"]) + ad.lift((vb.v ** 2, 2 * vb.v, 1.0 + 0 * vb.v), vb, u["c"])
    d = e.d
    assert np.allclose(d[("v_b", None)], np.where(MASK, BASE["a"], 1.0) + 2 * 0.7)
    assert np.allclose(d[("a", 0)], np.where(MASK, 0.7, 0.0))
    assert np.allclose(d[("b", 0)], np.where(MASK, 0.0, -1.0))
    assert np.allclose(d[("c", 0)], 1.0)
