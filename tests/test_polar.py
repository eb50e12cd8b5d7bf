"""The polar map's geometry and finite-volume operators on a fixed non-circular star
domain: exact identities to round-off, and manufactured solutions with the observed order
on 3 grids (petsccell/polar.py)."""
import numpy as np
import pytest

from petsccell import ad
from petsccell.arraycore import ArrayDAE
from petsccell.fields import Field
from petsccell.layout import ArrayState
from petsccell.model import Model
from petsccell.polar import EAST, FACES, INNER, OUTER, WEST, PolarGrid, Stencil

R0 = 6.0
GRIDS = [(10, 40), (20, 80), (40, 160)]
# the uniform grid and a grid graded towards the edge (centre cell 8x the edge cell's width)
GRADES = pytest.mark.parametrize("grade", [1.0, 8.0])


def star(ph):
    """A fixed star-shaped domain, far from a circle (R varies by +-28 %)."""
    return R0 * (1.0 + 0.2 * np.cos(3 * ph) + 0.08 * np.sin(2 * ph))


def order(errs):
    return [np.log2(errs[k] / errs[k + 1]) for k in range(len(errs) - 1)]


REPORT = []     # (test, quantity, errors, orders): printed by `python tests/test_polar.py`


def assert_order(errs, p, what=""):
    """Observed order p: on the finest pair at least p - 0.2, on every pair at least p - 0.5
    (the coarsest grid of the strongly deformed star is pre-asymptotic)."""
    o = order(errs)
    import inspect
    REPORT.append((inspect.stack()[1].function, what, list(map(float, errs)), o))
    assert o[-1] > p - 0.2 and min(o) > p - 0.5, (what, errs, o)


def state(pg, fields, rng=None):
    names = list(fields)
    return ArrayState(pg.grid(), names, fields), names


def edge_xy(pg, S):
    R = pg.radius(S)
    return R * np.cos(pg.phi), R * np.sin(pg.phi)


def by_column(vals, U):
    """Edge data (Nphi,) as a callable cb(dj) over the owned points."""
    J = U.index[1]
    n = len(vals)
    return lambda dj: vals[(J + dj) % n]


# ---------------------------------------------------------------------- identities ----
@GRADES
def test_area_and_closure_round_off(grade):
    """Sum of the cell areas = sum_j S_j dphi (= the discrete domain's area) to round-off,
    close to the exact area 1/2 int R^2 dphi (midpoint rule: spectral); every cell's four
    normals and the edge polygon's normals sum to zero exactly."""
    pg = PolarGrid(12, 40, grade)
    S = pg.S_of_R(star)
    A = pg.cell_areas(S)
    assert abs(A.sum() - pg.area(S)) <= 1e-14 * pg.area(S)
    exact = 0.5 * R0**2 * 2 * np.pi * (1 + 0.2**2 / 2 + 0.08**2 / 2)
    assert abs(pg.area(S) - exact) <= 1e-12 * exact
    U, _ = state(pg, {"S": np.broadcast_to(S, pg.shape).copy()})
    st = Stencil(pg, U)
    np.testing.assert_allclose(st.area(), A, rtol=1e-14)
    sx = sum(sg * st.normal(f)[0] for f, sg in FACES)
    sy = sum(sg * st.normal(f)[1] for f, sg in FACES)
    scale = np.abs(st.normal(OUTER)[0]).max()
    assert np.abs(sx).max() < 1e-14 * scale and np.abs(sy).max() < 1e-14 * scale
    N = pg.edge_normals(S)
    assert np.abs(N.sum(axis=0)).max() < 1e-13 * np.abs(N).max()
    # the edge face of the stencil is the polygon's
    Nx, Ny = st.N(0)
    np.testing.assert_allclose(Nx[-1], N[:, 0], rtol=0, atol=1e-13 * scale)
    np.testing.assert_allclose(Ny[-1], N[:, 1], rtol=0, atol=1e-13 * scale)


@GRADES
def test_geometric_conservation_law(grade):
    """A uniform field stays uniform under any edge motion S' and a uniform velocity (the
    frame): the transport sum equals -A'/A c exactly (sector areas, mesh fluxes rho_f^2 S'
    dphi, polygon normals)."""
    rng = np.random.default_rng(1)
    pg = PolarGrid(10, 24, grade)
    S = pg.S_of_R(star)
    Sd = rng.uniform(-1, 1, pg.Nphi)
    U, _ = state(pg, {"S": np.broadcast_to(S, pg.shape).copy(), "c": np.full(pg.shape, 2.5)})
    Ud, _ = state(pg, {"S": np.broadcast_to(Sd, pg.shape).copy(), "c": np.zeros(pg.shape)})
    st = Stencil(pg, U, Ud)
    Vx, Vy = 0.7, -0.3
    w = lambda f: Vx * st.normal(f)[0] + Vy * st.normal(f)[1] - st.mesh_flux(f)
    T = st.transport(st.field("c"), w, cout=2.5)
    lhs = st.area_dot() * 2.5 + T           # d/dt (A c) + fluxes with c' = 0
    assert np.abs(lhs).max() < 1e-13 * np.abs(st.area_dot() * 2.5).max()


@GRADES
def test_discrete_divergence_theorem(grade):
    """sum over cells of the face sums of any fields = sum of the edge fluxes (interior
    faces cancel), for the divergence, diffusion and transport operators, to round-off."""
    rng = np.random.default_rng(2)
    pg = PolarGrid(9, 20, grade)
    S = pg.S_of_R(star)
    f = {"S": np.broadcast_to(S, pg.shape).copy(), "vx": rng.normal(size=pg.shape),
         "vy": rng.normal(size=pg.shape), "c": rng.normal(size=pg.shape), "k": rng.uniform(1, 2, pg.shape)}
    U, _ = state(pg, f)
    fd = {k: rng.normal(size=pg.shape) for k in f}
    fd["S"] = np.broadcast_to(rng.normal(size=pg.Nphi), pg.shape).copy()   # S' of the copies
    Ud, _ = state(pg, fd)
    st = Stencil(pg, U, Ud)
    vx, vy, c, k = st.field("vx"), st.field("vy"), st.field("c"), st.field("k")
    cbv = rng.normal(size=pg.Nphi)
    cb = by_column(cbv, U)
    div = st.divergence(vx, vy)
    nx, ny = st.normal(OUTER)
    edge = st.face_value(vx, OUTER) * nx + st.face_value(vy, OUTER) * ny
    assert abs(div.sum() - edge[-1].sum()) < 1e-12 * np.abs(edge).sum()
    dif = st.diffusion(c, k=k, cb=cb)
    q = st.face_value(k, OUTER) * st.grad_normal(c, OUTER, cb)
    assert abs(dif.sum() - q[-1].sum()) < 1e-12 * np.abs(q).sum()
    w = lambda fc: st.rel_flux(vx, vy, fc)
    tr = st.transport(c, w, cout=0.3)
    ef = ad.upwind_flux(w(OUTER), c(0, 0), 0.3)
    assert abs(tr.sum() - ef[-1].sum()) < 1e-12 * np.abs(ef).sum()


def test_curvature_and_tangents():
    """Edge curvature of the star against the exact curvature (second order); the
    curvature forces (t_{j+1} - t_{j-1})/2 sum to zero exactly."""
    errs, ferr = [], []
    for Nr, Nphi in GRIDS:
        pg = PolarGrid(Nr, Nphi)
        S = pg.S_of_R(star)
        ph = pg.phi
        R = star(ph)
        R1 = R0 * (-0.6 * np.sin(3 * ph) + 0.16 * np.cos(2 * ph))
        R2 = R0 * (-1.8 * np.cos(3 * ph) - 0.32 * np.sin(2 * ph))
        exact = (R**2 + 2 * R1**2 - R * R2) / (R**2 + R1**2) ** 1.5
        errs.append(np.abs(pg.curvature(S) - exact).max() / np.abs(exact).max())
        U, _ = state(pg, {"S": np.broadcast_to(S, pg.shape).copy()})
        st = Stencil(pg, U)
        np.testing.assert_allclose(st.curvature(0)[-1], pg.curvature(S), rtol=1e-13)
        fx, fy = st.curvature_force()
        assert abs(fx[-1].sum()) < 1e-13 and abs(fy[-1].sum()) < 1e-13
        # (t_{j+1} - t_{j-1})/2 ~ -kappa nu |dx| over the face: compare with -kappa N_j
        N = pg.edge_normals(S)
        ferr.append(np.hypot(fx[-1] + exact * N[:, 0], fy[-1] + exact * N[:, 1]).max() / np.abs(N).max())
    assert_order(errs, 2, "curvature")
    assert_order(ferr, 2, "curvature force")


@GRADES
def test_face_gradient_second_order(grade):
    """Cartesian gradients at interior rho-faces and phi-faces (cross terms included) and
    at the edge face with Dirichlet data: second order on the star."""
    c_ex = lambda x, y: np.cos(0.3 * x + 0.3) * np.exp(0.2 * y)
    g_ex = lambda x, y: (-0.3 * np.sin(0.3 * x + 0.3) * np.exp(0.2 * y), 0.2 * c_ex(x, y))
    errs = {"r": [], "p": [], "edge": []}
    for Nr, Nphi in GRIDS:
        pg = PolarGrid(Nr, Nphi, grade)
        S = pg.S_of_R(star)
        x, y = pg.centres(S)
        U, _ = state(pg, {"S": np.broadcast_to(S, pg.shape).copy(), "c": c_ex(x, y)})
        st = Stencil(pg, U)
        R = pg.radius(S)
        xb, yb = edge_xy(pg, S)
        cb = by_column(c_ex(xb, yb), U)
        rho, phi = pg.rho[:, None], pg.phi[None, :]
        # rho-face between rows i, i+1 at phi_j; phi-face at phi_{j+1/2} (R = mean of columns)
        rf = pg.rho_faces[1:, None]
        xr = rf * R[None, :] * np.cos(phi)
        yr = rf * R[None, :] * np.sin(phi)
        Rh = 0.5 * (R + np.roll(R, -1))
        php = phi + 0.5 * pg.dphi
        xp, yp = rho * Rh[None, :] * np.cos(php), rho * Rh[None, :] * np.sin(php)
        gx, gy = st.grad(st.field("c"), OUTER, cb)
        ex, ey = g_ex(xr, yr)
        e = np.hypot(gx - ex, gy - ey)
        errs["r"].append(e[:-1].max())
        errs["edge"].append(e[-1].max())
        gx, gy = st.grad(st.field("c"), EAST, cb)
        ex, ey = g_ex(xp, yp)
        errs["p"].append(np.hypot(gx - ex, gy - ey).max())
    for k, v in errs.items():
        assert_order(v, 2, k)


# --------------------------------------------------------- manufactured solutions ----
class Probe(Model):
    """A model whose residual is one operator applied to unknown 'u' fields minus a
    manufactured source; given fields carry the coefficients."""

    def __init__(self, pg, unknowns, given, residual):
        self.pg = pg
        self.FIELDS = tuple(Field(n, "", "", kind="algebraic") for n in unknowns) + \
            tuple(Field(n, "", "") for n in given)
        self._res = residual
        self.given = given

    def grid(self):
        return self.pg.grid()

    def residual(self, t, U, Ud):
        rows = self._res(Stencil(self.pg, U, Ud), U)
        for n in self.given:
            rows[n] = U.C(n) - U.C(n)
        return rows, {}


def solve_probe(pg, unknowns, given, residual):
    m = Probe(pg, unknowns, given, residual)
    A = ArrayDAE(m)
    f = dict(given)
    for n in unknowns:
        f[n] = np.zeros(pg.shape)
    x = A.consistent(0.0, A.pack(f, {}))
    return A.unpack(x)[0]


def l2(pg, S, e):
    w = pg.cell_areas(S)
    return float(np.sqrt(np.sum(w * e * e) / w.sum()))


def star_grids(grade=1.0):
    """For each grid of GRIDS: the polar grid on the star, its S, the cell centres (x, y) and
    the edge points (xb, yb)."""
    for Nr, Nphi in GRIDS:
        pg = PolarGrid(Nr, Nphi, grade)
        S = pg.S_of_R(star)
        x, y = pg.centres(S)
        xb, yb = edge_xy(pg, S)
        yield pg, S, x, y, xb, yb


@GRADES
def test_poisson_variable_coefficient_mms(grade):
    """div(k grad c) = f with Dirichlet data on the star: second-order solution error (max
    and L2) although the truncation error at the pole row is O(1) (the map is singular
    there); no pole condition."""
    c_ex = lambda x, y: np.cos(0.3 * x + 0.3) * np.exp(0.2 * y)
    k_ex = lambda x, y: 1 + 0.02 * x * x + 0.05 * y

    def src(x, y):
        c = c_ex(x, y)
        cx, cy = -0.3 * np.sin(0.3 * x + 0.3) * np.exp(0.2 * y), 0.2 * c
        return k_ex(x, y) * (-0.05) * c + 0.04 * x * cx + 0.05 * cy
    emax, el2 = [], []
    for pg, S, x, y, xb, yb in star_grids(grade):
        def res(st, U):
            cb, kb = by_column(c_ex(xb, yb), U), by_column(k_ex(xb, yb), U)
            return {"c": st.diffusion(st.field("c"), k=st.field("k"), cb=cb, kb=kb) - st.area() * src(x, y)}
        f = solve_probe(pg, ["c"], {"S": np.broadcast_to(S, pg.shape).copy(), "k": k_ex(x, y)}, res)
        e = f["c"] - c_ex(x, y)
        emax.append(np.abs(e).max())
        el2.append(l2(pg, S, e))
    assert_order(emax, 2, "max")
    assert_order(el2, 2, "L2")


def test_graded_grid_resolves_an_edge_layer():
    """What the radial grading is for: Laplace c = f on a disc with an edge layer c =
    exp((r - R)/delta), delta = R/60 (as the integrin and myosin layers of the 2-D cell, 0.1 um
    at R = 6 um).  At equal Nr the graded grid (grade 16) is at least 5x more accurate than
    the uniform one, and second order on refinement at fixed grade."""
    delta = R0 / 60.0
    c_ex = lambda r: np.exp((r - R0) / delta)
    src = lambda r: c_ex(r) * (1.0 / delta**2 + 1.0 / (delta * r))
    errs = {}
    for grade in (1.0, 16.0):
        errs[grade] = []
        for Nr in (16, 32, 64):
            pg = PolarGrid(Nr, Nr, grade)
            S = np.full(pg.Nphi, 0.5 * R0**2)
            x, y = pg.centres(S)
            r = np.hypot(x, y)

            def res(st, U):
                return {"c": st.diffusion(st.field("c"), cb=1.0) - st.area() * src(r)}
            f = solve_probe(pg, ["c"], {"S": np.broadcast_to(S, pg.shape).copy()}, res)
            errs[grade].append(np.abs(f["c"] - c_ex(r)).max())
    for k in range(3):
        assert errs[16.0][k] < errs[1.0][k] / 5, (errs, k)
    assert_order(errs[16.0], 2, "graded edge layer, max")


@GRADES
@pytest.mark.parametrize("sym", ["half", "full"])
def test_stokes_mms(sym, grade):
    """div(eta E(v)) + grad q - Phi v = f with variable eta, the total traction given on
    the edge (the Neumann-type condition of the cell), Cartesian v at the cell centres:
    second-order solution error on the star, for both symmetrized rates."""
    a, b, Phi = 0.25, 0.15, 0.7
    fs = 0.5 if sym == "half" else 1.0
    vx_ex = lambda x, y: np.sin(a * x) * np.cos(b * y)
    vy_ex = lambda x, y: np.cos(a * x + 0.2) * np.sin(b * y + 0.1)
    eta_ex = lambda x, y: 1.0 + 0.02 * x * x + 0.01 * y * y
    q_ex = lambda x, y: 0.3 * np.cos(0.2 * x) * np.sin(0.1 * y)

    def stress(x, y):
        vxx, vxy = a * np.cos(a * x) * np.cos(b * y), -b * np.sin(a * x) * np.sin(b * y)
        vyx, vyy = -a * np.sin(a * x + 0.2) * np.sin(b * y + 0.1), b * np.cos(a * x + 0.2) * np.cos(b * y + 0.1)
        e, q = eta_ex(x, y), q_ex(x, y)
        return e * 2 * fs * vxx + q, e * fs * (vxy + vyx), e * 2 * fs * vyy + q

    def divstress(x, y, h=1e-5):       # of the exact stress, central differences (1e-10)
        xxp, xyp, _ = stress(x + h, y)
        xxm, xym, _ = stress(x - h, y)
        _, yxp, yyp = stress(x, y + h)
        _, yxm, yym = stress(x, y - h)
        return (xxp - xxm + yxp - yxm) / (2 * h), (xyp - xym + yyp - yym) / (2 * h)
    emax, el2 = [], []
    for pg, S, x, y, xb, yb in star_grids(grade):
        sxx, sxy, syy = stress(xb, yb)
        N = pg.edge_normals(S)
        fx, fy = divstress(x, y)

        def res(st, U):
            tx = by_column(sxx * N[:, 0] + sxy * N[:, 1], U)(0)
            ty = by_column(sxy * N[:, 0] + syy * N[:, 1], U)(0)
            Fx, Fy = st.stress_divergence(st.field("vx"), st.field("vy"), st.field("eta"), st.field("q"),
                                          sym=sym, edge=(tx, ty))
            A = st.area()
            return {"vx": Fx - A * Phi * U.C("vx") - A * (fx - Phi * vx_ex(x, y)),
                    "vy": Fy - A * Phi * U.C("vy") - A * (fy - Phi * vy_ex(x, y))}
        f = solve_probe(pg, ["vx", "vy"], {"S": np.broadcast_to(S, pg.shape).copy(), "eta": eta_ex(x, y),
                                            "q": q_ex(x, y)}, res)
        e = np.hypot(f["vx"] - vx_ex(x, y), f["vy"] - vy_ex(x, y))
        emax.append(e.max())
        el2.append(l2(pg, S, e))
    # max norm: the edge row (one-sided rho-derivatives of v, traction data) is still
    # pre-asymptotic here (orders 1.52, 1.79; 1.75, 1.89 on 16x64 .. 64x256): p = 1.8
    assert_order(emax, 1.8, "max")
    assert_order(el2, 2, "L2")


@GRADES
def test_transport_mms_first_order(grade):
    """Upwind transport div(c u) with the mesh-velocity flux of a moving edge (S' != 0)
    and the GCL term: the J-weighted form (A c)' + sum of fluxes = A (c' + div(c (u - x_t)) +
    c div x_t) is consistent, first order (upwind) in L1, on the star."""
    c_ex = lambda x, y: 1.0 + 0.5 * np.sin(0.3 * x) * np.cos(0.2 * y)
    u_ex = lambda x, y: (0.4 + 0.1 * y, -0.2 + 0.05 * x * np.cos(0.1 * y))

    def divcu(x, y, h=1e-5):
        f = lambda x, y: (c_ex(x, y) * u_ex(x, y)[0], c_ex(x, y) * u_ex(x, y)[1])
        return (f(x + h, y)[0] - f(x - h, y)[0] + f(x, y + h)[1] - f(x, y - h)[1]) / (2 * h)
    errs = []
    for Nr, Nphi in GRIDS:
        pg = PolarGrid(Nr, Nphi, grade)
        S = pg.S_of_R(star)
        Sd = 0.3 * S * np.cos(2 * pg.phi)          # S' of a moving edge
        x, y = pg.centres(S)
        ux, uy = u_ex(x, y)
        U, _ = state(pg, {"S": np.broadcast_to(S, pg.shape).copy(), "c": c_ex(x, y), "ux": ux, "uy": uy})
        Ud, _ = state(pg, {"S": np.broadcast_to(Sd, pg.shape).copy(), "c": np.zeros(pg.shape),
                           "ux": np.zeros(pg.shape), "uy": np.zeros(pg.shape)})
        st = Stencil(pg, U, Ud)
        xb, yb = edge_xy(pg, S)
        ub = (by_column(u_ex(xb, yb)[0], U), by_column(u_ex(xb, yb)[1], U))
        w = lambda f: st.rel_flux(st.field("ux"), st.field("uy"), f, ub if f == OUTER else None)
        T = st.transport(st.field("c"), w, cout=by_column(c_ex(xb, yb), U)(0))
        # the mesh moves with x_t = rho R' e_r: div(c x_t) enters through the mesh fluxes; the
        # exact value of (A c)'/A + fluxes/A for c' = 0 is div(c u) - (x_t . grad c)
        rho = pg.rho[:, None]
        R = pg.radius(S)[None, :]
        Rt = (Sd / pg.radius(S))[None, :]
        h = 1e-5
        xt = rho * Rt * np.cos(pg.phi)[None, :], rho * Rt * np.sin(pg.phi)[None, :]
        gcx = (c_ex(x + h, y) - c_ex(x - h, y)) / (2 * h)
        gcy = (c_ex(x, y + h) - c_ex(x, y - h)) / (2 * h)
        exact = divcu(x, y) - (xt[0] * gcx + xt[1] * gcy)
        disc = (st.area_dot() * U.C("c") + T) / st.area()
        errs.append(np.sum(np.abs(disc - exact) * pg.cell_areas(S)) / pg.area(S))
    assert_order(errs, 1, "L1")


@GRADES
def test_stencil_reaches_only_width_two(grade):
    """Every operator's Jacobian stays in the box stencil of width 2 with S read only at
    offsets (0, dj) (the copies): checked by differentiating on Duals."""
    pg = PolarGrid(6, 12, grade)
    rng = np.random.default_rng(3)
    S = pg.S_of_R(star)
    f = {"S": np.broadcast_to(S, pg.shape).copy(), "c": rng.normal(size=pg.shape),
         "vx": rng.normal(size=pg.shape), "vy": rng.normal(size=pg.shape)}
    U = ArrayState(pg.grid(), list(f), f, dual=True)
    Ud = ArrayState(pg.grid(), list(f), {k: np.zeros(pg.shape) for k in f}, dual=True)
    st = Stencil(pg, U, Ud)
    c, vx, vy = st.field("c"), st.field("vx"), st.field("vy")
    outs = [st.diffusion(c, k=c), st.divergence(vx, vy),
            st.transport(c, lambda fc: st.rel_flux(vx, vy, fc)),
            *st.stress_divergence(vx, vy, c, c), st.curvature(1), *st.curvature_force()]
    for o in outs:
        for name, off in o.k:
            assert max(abs(off[0]), abs(off[1])) <= 2
            if name == "S":
                assert off[0] == 0


if __name__ == "__main__":
    import sys

    import petsc4py
    petsc4py.init([sys.argv[0]])
    print("grids (Nr x Nphi):", " ".join(f"{a}x{b}" for a, b in GRIDS), "; star R = 6 (1 + 0.2 cos 3phi + 0.08 sin 2phi)")
    fns = [test_curvature_and_tangents]
    for g in (1.0, 8.0):
        fns += [lambda g=g: test_face_gradient_second_order(g), lambda g=g: test_poisson_variable_coefficient_mms(g),
                lambda g=g: test_stokes_mms("half", g), lambda g=g: test_stokes_mms("full", g),
                lambda g=g: test_transport_mms_first_order(g)]
    for fn in fns:
        fn()
    for name, what, e, o in REPORT:
        print(f"{name:42s} {what:16s} errors " + " ".join(f"{x:.3e}" for x in e) + "  orders " +
              " ".join(f"{x:.2f}" for x in o))
