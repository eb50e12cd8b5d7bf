"""The 2-D free-boundary cell (petsccell/cell2d.py) and its Hele-Shaw verification model,
evaluated over natural-order arrays (ArrayState / arraycore.ArrayDAE: no DMDA)."""
import numpy as np
import pytest

from petsccell import laws, params
from petsccell.arraycore import ArrayDAE, edge_rate, mode_rates
from petsccell.cell2d import V_SCALE, Cell2D, HeleShaw
from petsccell.polar import OUTER, Stencil


def rel_frob(A, D):
    return np.linalg.norm(A - D) / max(np.linalg.norm(D), 1e-300)


def order(errs):
    return [np.log2(errs[k] / errs[k + 1]) for k in range(len(errs) - 1)]


# ============================================================================ Hele-Shaw ====
def test_hele_shaw_jacobian_exact():
    """Exact Jacobian (Duals) against central differences, edge, copy and frame rows
    included, at a non-circular state with a nonzero frame velocity and inconsistent U'."""
    m = HeleShaw(6, 10, gamma=1.3, R0=1.0, mode=3, amp=0.2, frame_relax=0.7)
    A = ArrayDAE(m)
    rng = np.random.default_rng(0)
    f, g = m.initial_fields()
    f["p"] = rng.uniform(0.5, 1.5, f["p"].shape)
    f["S"] = f["S"] * (1 + 0.01 * rng.uniform(-1, 1, f["S"].shape))     # copies not yet equal
    g = {"V_x": 0.3, "V_y": -0.2}
    x = A.pack(f, g)
    xd = rng.normal(size=A.n)
    for shift in (0.0, 3.0):
        J = A.jacobian_dense(0.0, x, xd, shift)
        D = A.fd_jacobian(0.0, x, xd, shift)
        assert rel_frob(J, D) < 1e-7
        edge = [A.index(5, j, "S") for j in range(10)]
        assert rel_frob(J[edge], D[edge]) < 1e-7
        assert rel_frob(J[A.nda:], D[A.nda:]) < 1e-7
        assert rel_frob(J[:, A.nda:], D[:, A.nda:]) < 1e-7


def hele_shaw_rate(Nr, Nphi, n, gamma=1.0, R0=1.0, grade=1.0):
    m = HeleShaw(Nr, Nphi, gamma=gamma, R0=R0, grade=grade)
    A = ArrayDAE(m)
    f, g = m.initial_fields()
    x = A.consistent(0.0, A.pack(f, g))
    Am, Bm, _ = A.mode_matrices(0.0, x, n)
    lam, _ = mode_rates(Am, Bm)
    return lam


@pytest.mark.parametrize("grade", [1.0, 4.0])
def test_hele_shaw_mode_decay_second_order(grade):
    """Linear decay rate of edge mode n on the circle against the exact -gamma n (n^2 - 1)
    /R^3 (the mode block of the exact Jacobian: eigenvectors are Fourier modes by rotation
    symmetry), with the observed order on 3 grids, uniform and radially graded; n = 1 (a
    translation) is neutral."""
    gamma, R0 = 2.0, 1.5
    for n in (2, 3, 4):
        exact = -gamma * n * (n * n - 1) / R0**3
        errs = []
        for Nr, Nphi in ((8, 32), (16, 64), (32, 128)):
            lam = hele_shaw_rate(Nr, Nphi, n, gamma, R0, grade)
            assert len(lam) == 1 and abs(lam[0].imag) < 1e-10 * abs(exact)
            errs.append(abs(lam[0].real - exact) / abs(exact))
        o = order(errs)
        assert min(o) > 1.9, (n, errs, o)
        assert errs[-1] < 1e-2
    lam1 = hele_shaw_rate(16, 64, 1, gamma, R0, grade)
    assert np.all(np.abs(lam1) < 1e-9 * gamma / R0**3)


def test_hele_shaw_bdf_area_centroid():
    """A large deformation (mode 3, amplitude 0.3) relaxing under BDF2: the area is a
    linear invariant (drift at round-off), the frame keeps the centroid at the origin, the
    copies of S stay equal, Newton converges in at most 4 iterations per step, and the
    mode amplitude decays."""
    m = HeleShaw(12, 48, gamma=1.0, R0=1.0, mode=3, amp=0.3)
    A = ArrayDAE(m)
    f, g = m.initial_fields()
    x = A.consistent(0.0, A.pack(f, g))
    f0, g0 = A.unpack(x)
    a0 = m.observables(f0, g0)["area"]
    amp = lambda S: 2 * np.abs(np.fft.rfft(np.sqrt(2 * S))[3]) / len(S)
    seen = []

    def cb(t, x):
        f, g = A.unpack(x)
        o = m.observables(f, g)
        seen.append((o["area"] - a0, o["centroid_x"], o["centroid_y"], np.abs(f["S"] - f["S"][-1]).max()))
    t, x, stats = A.bdf(0.0, x, 0.01, 10, order=2, callback=cb)
    s = np.array(seen)
    assert np.abs(s[:, 0]).max() < 1e-13 * a0
    assert np.abs(s[:, 1:3]).max() < 1e-10
    assert np.abs(s[:, 3]).max() < 1e-13
    assert max(stats["newton"]) <= 4
    f, _ = A.unpack(x)
    assert amp(f["S"][-1]) < 0.6 * amp(f0["S"][-1])


def test_hele_shaw_edge_rate_equals_eigenvalue():
    """The quasi-static edge rate (frozen bulk, algebraic unknowns solved) of Hele-Shaw is
    its (only) eigenvalue: the diagnostic used for the cell's edge-mode table."""
    m = HeleShaw(12, 48, gamma=1.0, R0=1.0)
    A = ArrayDAE(m)
    f, g = m.initial_fields()
    x = A.consistent(0.0, A.pack(f, g))
    for n in (2, 3, 5):
        Am, Bm, lab = A.mode_matrices(0.0, x, n)
        lam, _ = mode_rates(Am, Bm)
        assert abs(edge_rate(m, Am, Bm, lab) - lam[0]) < 1e-10 * abs(lam[0])


# ============================================================================ Cell2D ====
def cell(values=None, readings=None):
    P = params.build(dict({"Nr": 6, "Nphi": 10, "noise_amp": 0.0, "perturb_sym": 0.2}, **(values or {})),
                     readings)
    return Cell2D(P)


def random_cell_state(m, A, rng, vamp=0.05):
    """Fields around the homogeneous state: theta, integrins +-30 %, random velocities, an
    edge of mode 3 with copies slightly off, p, p_b perturbed, a nonzero frame velocity."""
    f, g = m.initial_fields()
    ph = m.pg.phi
    for k in f:
        if k in ("v_x", "v_y"):
            f[k] = vamp * rng.normal(size=f[k].shape)
        elif k == "S":
            f[k] = f[k] * (1 + 0.05 * np.cos(3 * ph)[None, :]) * (1 + 1e-3 * rng.normal(size=f[k].shape))
        elif k in ("p", "pb"):
            f[k] = f[k] + 0.01 * rng.normal(size=f[k].shape)
        else:
            f[k] = f[k] * (1 + 0.3 * rng.uniform(-1, 1, f[k].shape))
    return A.pack(f, {"V_x": 0.02, "V_y": -0.03, "X_c_x": 0.4, "X_c_y": -1.1})


@pytest.mark.parametrize("values,readings,grid,vamp", [
    ({"noise_amp": 1e-2}, {}, (6, 10), 0.05),
    ({}, {"edge_tension": "constant", "disruption": "none", "rate_sym": "full", "kappa_Gamma": "zero",
          "myosin2d": "fixed", "stress_scale2d": "one"}, (5, 8), 0.05),
    ({"l_m": 2.5}, {"disruption": "constant", "bell_force": "traction"}, (5, 8), 2e-4),
])
def test_cell2d_jacobian_exact(values, readings, grid, vamp):
    """Exact Jacobian (Duals) against central differences of the residual, every row type
    (transport, Stokes, Laplace, the smoothed contractility, edge complementarity,
    NormalFlow, copies), the frame rows and columns and the centroid-path rows (X_c' = V),
    for several readings."""
    m = cell(dict(values, Nr=grid[0], Nphi=grid[1]), readings)
    A = ArrayDAE(m)
    rng = np.random.default_rng(0)
    x = random_cell_state(m, A, rng, vamp)
    xd = 0.01 * rng.normal(size=A.n)
    J = A.jacobian_dense(0.3, x, xd, 2.0)
    D = A.fd_jacobian(0.3, x, xd, 2.0, h=1e-6)
    assert rel_frob(J, D) < 1e-6
    Nr, Nphi = grid
    for name in A.fnames:
        rows = [A.index(i, j, name) for i in range(Nr) for j in range(Nphi)]
        assert rel_frob(J[rows], D[rows]) < 1e-6, name
    edge = [A.index(Nr - 1, j, nm) for j in range(Nphi) for nm in ("S", "pb")]
    assert rel_frob(J[edge], D[edge]) < 1e-6
    assert rel_frob(J[A.nda:], D[A.nda:]) < 1e-6
    assert rel_frob(J[:, A.nda:], D[:, A.nda:]) < 1e-6


def test_cell2d_balance_laws_exact():
    """At any state and any U' (copies of S consistent): the F-actin rows summed with the
    cell areas give d/dt int theta - int R~ + the edge flux of theta (interior fluxes
    cancel, the geometric conservation law holds); the four integrin rows give d/dt (total)
    + edge fluxes (the kinetics sum to zero)."""
    m = cell({"Nr": 7, "Nphi": 12, "noise_amp": 1e-2})
    A = ArrayDAE(m)
    rng = np.random.default_rng(4)
    x = random_cell_state(m, A, rng)
    f, g = A.unpack(x)
    f["S"] = np.broadcast_to(f["S"][-1], f["S"].shape).copy()
    x = A.pack(f, g)
    fd = {k: rng.normal(size=v.shape) * m.sc[k] for k, v in f.items()}
    fd["S"] = np.broadcast_to(fd["S"][-1], fd["S"].shape).copy()
    xd = A.pack(fd, {"V_x": 0.0, "V_y": 0.0, "X_c_x": 0.0, "X_c_y": 0.0})
    t = 0.7
    rows, _ = A.rows(t, x, xd)
    U, Ud = A.states(x, xd)
    st = Stencil(m.pg, U, Ud)
    Aw, Ad = st.area(), st.area_dot()
    # edge volume flux through the outer face (relative to the moving edge), from the
    # extrapolated network velocity, the frame velocity and S'
    Nx, Ny = st.N(0)
    vb = lambda c: (15 * c[-1] - 10 * c[-2] + 3 * c[-3]) / 8
    Nx, Ny = Nx[-1], Ny[-1]
    Sd = fd["S"][-1]
    Vn = g["V_x"] * Nx + g["V_y"] * Ny
    w_v = vb(f["v_x"]) * Nx + vb(f["v_y"]) * Ny - Vn - Sd * m.pg.dphi
    w_s = -Vn - Sd * m.pg.dphi
    w_a = m.P.kappa * (w_v + Vn + Sd * m.pg.dphi) - Vn - Sd * m.pg.dphi
    up = lambda w, cin, cout: np.where(w > 0, w * cin, w * cout)
    eta = m.noise(t)
    R, _ = laws.assembly(f["theta"], m.P)
    R = R + eta * (R + m.P.r * f["theta"])
    lhs = np.sum(Aw * m.sc["theta"] * rows["theta"])
    rhs = np.sum(Aw * fd["theta"] + Ad * f["theta"]) - np.sum(Aw * R) + np.sum(up(w_v, f["theta"][-1], 0.0))
    assert abs(lhs - rhs) < 1e-11 * np.sum(np.abs(Aw * fd["theta"]))
    names = ("c_f", "c_a", "c_s", "c_sa")
    lhs = sum(np.sum(Aw * m.sc[k] * rows[k]) for k in names)
    qf = st.grad_normal(st.field("c_f"), OUTER, lambda dj: m.P.c_f0)[-1]      # grad c_f . N at the edge
    edge = (up(w_s, f["c_f"][-1], m.P.c_f0) - m.P.D_f * qf + up(w_a, f["c_a"][-1], 0.0)
            + up(w_s, f["c_s"][-1], 0.0) + up(w_s, f["c_sa"][-1], 0.0))
    rhs = sum(np.sum(Aw * fd[k] + Ad * f[k]) for k in names) + np.sum(edge)
    assert abs(lhs - rhs) < 1e-11 * sum(np.sum(np.abs(Aw * fd[k])) for k in names)
    # the smoothed contractility: sum A (psi row) = int psi - int psi*(theta) (zero edge flux)
    assert m.l_m2 > 0.0
    psi_star = laws.contraction_simplified(f["theta"], m.P)[0]
    lhs = np.sum(Aw * m.sc["psi"] * rows["psi"])
    rhs = np.sum(Aw * (f["psi"] - psi_star))
    assert abs(lhs - rhs) < 1e-11 * np.sum(Aw * np.abs(f["psi"]))
    assert np.abs(rows["psi"] * m.sc["psi"] - (f["psi"] - psi_star)).max() > 1e-3 * np.abs(f["psi"]).max()


def test_cell2d_area_centroid_totals_under_bdf():
    """BDF2 steps with noise on a deformed start whose centroid is off the frame origin: the
    area is constant to round-off (a linear invariant), the frame pulls the centroid to the
    origin at the rate -cell_frame_relax (here 1/min: |c(t)| = |c(0)| e^{-t}), the copies of
    S stay equal, V_in >= 0, and the force balance (ZeroForce) closes to round-off."""
    m = cell({"Nr": 8, "Nphi": 16, "noise_amp": 1e-2})
    A = ArrayDAE(m)
    f, g = m.initial_fields()
    f["S"] = f["S"] * (1 + 0.1 * np.cos(2 * m.pg.phi) + 0.05 * np.sin(3 * m.pg.phi))[None, :]
    x = A.consistent(0.0, A.pack(f, g))
    f0, g0 = A.unpack(x)
    o0 = m.observables(f0, g0)
    c0 = np.hypot(o0["centroid_x"], o0["centroid_y"])
    assert c0 > 1e-3
    seen = []
    A.bdf(0.0, x, 0.2, 5, order=2, callback=lambda t, x: seen.append((t, A.unpack(x))))
    for t, (f, g) in seen:
        o = m.observables(f, g)
        assert abs(o["area"] - o0["area"]) < 1e-13 * o0["area"]
        c = np.hypot(o["centroid_x"], o["centroid_y"])
        assert abs(c / c0 - np.exp(-t)) < 0.02
        assert np.abs(f["S"] - f["S"][-1]).max() < 1e-12 * f["S"].max()
        e = m.edge_diagnostics(f, g)
        assert e["V_in"].min() > -1e-10
        assert o["force_balance_rel"] < 1e-10      # constant tension part: exact; see docs


def rotate(A, m, x, k, mirror=False):
    """The state x rotated by k columns (angle 2 pi k/Nphi), or mirrored phi -> -phi."""
    f, g = A.unpack(x)
    N = m.pg.Nphi
    if mirror:
        idx = (N - 1 - np.arange(N)) % N
        out = {n: a[:, idx] for n, a in f.items()}
        out["v_y"] = -out["v_y"]
        return A.pack(out, {"V_x": g["V_x"], "V_y": -g["V_y"], "X_c_x": g["X_c_x"], "X_c_y": -g["X_c_y"]})
    a = 2 * np.pi * k / N
    c, s = np.cos(a), np.sin(a)
    out = {n: np.roll(v, k, axis=1) for n, v in f.items()}
    vx, vy = out["v_x"], out["v_y"]
    out["v_x"], out["v_y"] = c * vx - s * vy, s * vx + c * vy
    return A.pack(out, {"V_x": c * g["V_x"] - s * g["V_y"], "V_y": s * g["V_x"] + c * g["V_y"],
                        "X_c_x": c * g["X_c_x"] - s * g["X_c_y"], "X_c_y": s * g["X_c_x"] + c * g["X_c_y"]})


@pytest.mark.parametrize("mirror", [False, True])
def test_cell2d_rotation_and_mirror_equivariance(mirror):
    """Rotating the data by 2 pi k/Nphi (scalars shift, Cartesian vectors rotate) rotates the
    residual exactly (to round-off); so does the mirror phi -> -phi, v_y -> -v_y."""
    m = cell({"Nr": 6, "Nphi": 12})
    A = ArrayDAE(m)
    rng = np.random.default_rng(5)
    x = random_cell_state(m, A, rng)
    xd = 0.01 * rng.normal(size=A.n)
    F = A.residual(0.0, x, xd)
    Fr = A.residual(0.0, rotate(A, m, x, 4, mirror), rotate(A, m, xd, 4, mirror))
    assert np.abs(Fr - rotate(A, m, F, 4, mirror)).max() < 1e-11 * np.abs(F).max()


def test_cell2d_radial_symmetry_preserved():
    """A radially symmetric start (theta larger in the centre, circle, no noise) stays
    radially symmetric under BDF2: every phi column equal to round-off, v radial, V = 0."""
    m = cell({"Nr": 8, "Nphi": 16, "perturb_sym": 0.3})
    A = ArrayDAE(m)
    f, g = m.initial_fields()
    x = A.consistent(0.0, A.pack(f, g))
    _, x, _ = A.bdf(0.0, x, 0.25, 4, order=2)
    f, g = A.unpack(x)
    for k in ("theta", "c_f", "c_a", "c_s", "c_sa", "p", "pb", "psi", "S"):
        a = f[k]
        assert np.abs(a - a[:, :1]).max() <= 1e-12 * max(np.abs(a).max(), 1e-300), k
    ph = m.pg.phi[None, :]
    vr = f["v_x"] * np.cos(ph) + f["v_y"] * np.sin(ph)
    vphi = -f["v_x"] * np.sin(ph) + f["v_y"] * np.cos(ph)
    assert np.abs(vr).max() > 1e-6                      # a flow exists, and it is radial
    assert np.abs(vphi).max() < 1e-12 * np.abs(vr).max()
    assert abs(g["V_x"]) + abs(g["V_y"]) < 1e-14


def algebraic_block(m, A, x):
    fix = ~A.algebraic_mask()
    fix[A.nda:] = True                   # frame velocity held too: the (v, p, p_b) block
    r, c, v = A.jacobian_coo(0.0, x, np.zeros(A.n), 0.0)
    keep = np.flatnonzero(~fix)
    pos = np.full(A.n, -1)
    pos[keep] = np.arange(len(keep))
    sel = (pos[r] >= 0) & (pos[c] >= 0)
    J = np.zeros((len(keep), len(keep)))
    np.add.at(J, (pos[r[sel]], pos[c[sel]]), v[sel])
    return J, keep


TABLE_SCALE = {"stress_scale2d": "one", "myosin2d": "fixed"}     # the predecessor's tables ...
TABLE_VALUES = {"tau_Gamma": 0.05, "disrupt_T": 0.05}             # ... and its tension and threshold


@pytest.mark.parametrize("values,readings", [(TABLE_VALUES, TABLE_SCALE), ({}, None)])
def test_cell2d_no_spurious_pressure_mode(values, readings):
    """Collocated (v, p): the Darcy/Laplace row carries a compact pressure Laplacian, so the
    checkerboard p_ij = (-1)^(i+j) is no near-null vector of the (v, p, p_b, psi) block: its
    residual is far above the smallest singular value, the singular vector of the smallest
    singular value has no checkerboard content, and the smallest singular value does not
    collapse under refinement (6x12 -> 12x24: like a Laplacian, ~1/4 per halving); at the
    table's stress scale (where it was first measured) and at the defaults (x400,
    smoothed).  The control (varphi -> infinity) at the table's scale."""
    smin = []
    for Nr, Nphi in ((6, 12), (12, 24)):
        m = cell(dict(values, Nr=Nr, Nphi=Nphi), readings)
        A = ArrayDAE(m)
        f, g = m.initial_fields()
        x = A.consistent(0.0, A.pack(f, g))
        Jaa, keep = algebraic_block(m, A, x)
        _, s, Vt = np.linalg.svd(Jaa)
        smin.append(s[-1])
        ip = np.array([A.fnames[k % A.nf] == "p" for k in keep])
        I, J = np.divmod(keep // A.nf, Nphi)
        cb = np.where(ip, (-1.0) ** (I + J), 0.0)
        cb /= np.linalg.norm(cb)
        assert np.linalg.norm(Jaa @ cb) > 20 * s[-1]
        v = Vt[-1]
        assert abs(v[ip] @ cb[ip]) < 0.1 * np.linalg.norm(v)
    assert smin[1] > smin[0] / 8
    # the test sees the mode where it exists: with k = (1 - theta)/(varphi theta) -> 0
    # (varphi = 2e6, the incompressible limit of collocated v, p) the checkerboard is the
    # near-null vector
    m = cell(dict(TABLE_VALUES, Nr=6, Nphi=12, varphi=2e6), TABLE_SCALE)
    A = ArrayDAE(m)
    f, g = m.initial_fields()
    x = A.consistent(0.0, A.pack(f, g))
    Jaa, keep = algebraic_block(m, A, x)
    v = np.linalg.svd(Jaa)[2][-1]
    ip = np.array([A.fnames[k % A.nf] == "p" for k in keep])
    I, J = np.divmod(keep // A.nf, 12)
    cb = (-1.0) ** (I[ip] + J[ip])
    assert abs(v[ip] @ cb) / np.linalg.norm(cb) > 0.9 * np.linalg.norm(v)


def edge_rate_table(grids, ns, values=None, tensions=("constant", "laplace"), readings=TABLE_SCALE):
    """{(tension, Nr): [quasi-static edge rate of mode n for n in ns]} at the attached
    homogeneous circle (a steady state: disrupt_T = 0.5 Pa at the table's stress scale, 1e5
    Pa at x400, keeps every edge point attached)."""
    table = {}
    old = readings.get("stress_scale2d") == "one"
    base = dict(TABLE_VALUES, disrupt_T=0.5) if old else {"disrupt_T": 1e5}
    for tension in tensions:
        for Nr, Nphi in grids:
            m = cell(dict(base, Nr=Nr, Nphi=Nphi, perturb_sym=0.0, **(values or {})),
                     dict(readings, edge_tension=tension))
            A = ArrayDAE(m)
            f, g = m.initial_fields()
            x = A.consistent(0.0, A.pack(f, g))
            assert np.abs(A.residual(0.0, x, np.zeros(A.n))).max() < 1e-10     # steady (Newton tol 1e-11)
            table[tension, Nr] = [edge_rate(m, *A.mode_matrices(0.0, x, n, vector=[("v_x", "v_y")])).real
                                  for n in ns]
    return table


def test_cell2d_edge_mode_rates_tension_readings():
    """Edge-mode growth rates against wavenumber (quasi-static edge rate at the attached
    homogeneous circle, a steady state) on 3 grids, for both tension readings, at the table's
    stress scale with a friction layer the grids resolve (Phi0 = 2e-4): the printed constant
    tension leaves every edge mode exactly neutral at every n and every resolution (every
    shape is a steady state: nothing damps short edge waves); the Laplace pressure damps
    them, more strongly with n, and the rates converge at fixed n."""
    table = edge_rate_table(((6, 24), (12, 48), (24, 96)), (2, 3, 4, 8), {"Phi0": 2e-4})
    for Nr in (6, 12, 24):
        assert np.all(np.abs(table["constant", Nr]) < 1e-14)
        lam = np.array(table["laplace", Nr])
        assert np.all(lam < 0) and np.all(np.diff(lam) < 0)
    d1 = np.abs(np.subtract(table["laplace", 12], table["laplace", 6]))
    d2 = np.abs(np.subtract(table["laplace", 24], table["laplace", 12]))
    assert np.all(d2[:3] < 0.5 * d1[:3])


WELL_POSED = {"m_f0": 30.0, "tau_Gamma": 25.0}      # the experiment's contractility and tension


def leading_rates(grid, ns, values=None, readings=None):
    """Rightmost eigenvalue [1/min] of angular mode n (the neutral area mode of n = 0
    skipped) at the attached homogeneous circle (disrupt_T = 1e5 Pa: a steady state)."""
    Nr, Nphi = grid
    m = cell(dict({"Nr": Nr, "Nphi": Nphi, "disrupt_T": 1e5, "perturb_sym": 0.0}, **(values or {})), readings)
    A = ArrayDAE(m)
    f, g = m.initial_fields()
    x = A.consistent(0.0, A.pack(f, g))
    assert np.abs(A.residual(0.0, x, np.zeros(A.n))).max() < 1e-10
    out = []
    for n in ns:
        lam = mode_rates(*A.mode_matrices(0.0, x, n, vector=[("v_x", "v_y")])[:2])[0]
        out.append(lam[np.abs(lam) > 1e-9][0].real)
    return np.array(out), m


def test_cell2d_contractility_cutoff_well_posed():
    """The reading -cell_myosin2d: with the printed pointwise contractility (fixed) the
    rightmost growth rates of the angular modes keep rising under refinement (no short-wave
    cutoff: n = 8 by more than 0.3/min per halving of the grid), with the smoothed
    contractility (l_m = 1 um) they converge (the change per halving shrinks by at least 2
    at every n of the unstable band, and n = 8, beyond it, stays within 0.05/min of zero),
    on 6x24, 12x48, 24x96 at the x400 stress scale.  The continuum rate
    ``bulk_rate`` has a maximum at a finite k and is negative beyond its band."""
    ns = (0, 1, 2, 4, 6, 8)
    grids = ((6, 24), (12, 48), (24, 96))
    fixed = [leading_rates(g, ns, WELL_POSED, {"myosin2d": "fixed"})[0] for g in grids]
    smooth = [leading_rates(g, ns, WELL_POSED)[0] for g in grids]
    assert np.all(np.diff([r[-1] for r in fixed]) > 0.3)
    # in the unstable band (n <= 6) the change per halving shrinks; beyond it (n = 8) the
    # rate stays near zero on every grid (no grid-scale growth)
    d1, d2 = np.abs(smooth[1] - smooth[0])[:-1], np.abs(smooth[2] - smooth[1])[:-1]
    assert np.all(d2 < 0.5 * d1), (d1, d2)
    assert max(abs(r[-1]) for r in smooth) < 0.05
    m = leading_rates((6, 24), (0,), WELL_POSED)[1]
    k = np.linspace(0.01, 20.0, 4000)
    lam = m.bulk_rate(k)
    assert 0.1 < k[np.argmax(lam)] < 2.0 and lam.max() > 0 and lam[-1] < 0
    mf = cell(dict(WELL_POSED, Nr=6, Nphi=24), {"myosin2d": "fixed"})
    assert np.all(np.diff(mf.bulk_rate(k)) > 0)


def test_cell2d_smoothing_operator_second_order():
    """(1 - l^2 Laplace) psi = f with zero flux through the edge (the smoothed
    contractility row) on a circle of radius 6 um, exact solution psi = cos(pi r/R) + g(r)
    cos 2 phi, g = (r/R)^2 (3 - 2 r/R) (psi_r = 0 at r = R): max error second order on 3
    grids."""
    R, l = 6.0, 1.0
    errs = []
    for Nr, Nphi in ((8, 32), (16, 64), (32, 128)):
        m = cell({"Nr": Nr, "Nphi": Nphi, "l_m": l, "R_cell": R})
        pg = m.pg
        x, y = pg.centres(np.full(Nphi, 0.5 * R * R))
        r, ph = np.hypot(x, y), np.arctan2(y, x)
        q = r / R
        g = q * q * (3.0 - 2.0 * q)
        g1 = (6.0 * q - 6.0 * q * q) / R
        g2 = (6.0 - 12.0 * q) / R**2
        exact = np.cos(np.pi * q) + g * np.cos(2 * ph)
        lap = (-(np.pi / R) ** 2 * np.cos(np.pi * q) - (np.pi / R) * np.sin(np.pi * q) / r
               + (g2 + g1 / r - 4.0 * g / r**2) * np.cos(2 * ph))
        rhs = exact - l * l * lap
        from petsccell.layout import ArrayState
        names = [fl.name for fl in m.FIELDS]
        f, _ = m.initial_fields()

        def rows(psi, dual=False):
            f["psi"] = psi
            U = ArrayState(m.grid(), names, f, dual=dual)
            return m.smoothing(Stencil(pg, U), lambda di, dj: U.C("psi", (di, dj)), rhs)
        J = np.zeros((pg.Nr * pg.Nphi,) * 2)
        d = rows(np.zeros(pg.shape), dual=True)
        I, Jj = np.meshgrid(np.arange(pg.Nr), np.arange(pg.Nphi), indexing="ij")
        for kk, (name, o) in enumerate(d.k):
            if name != "psi":
                continue
            ii, jj = I + o[0], (Jj + o[1]) % pg.Nphi
            ok = (ii >= 0) & (ii < pg.Nr) & (d.g[kk] != 0)
            np.add.at(J, ((I * pg.Nphi + Jj)[ok], (ii * pg.Nphi + jj)[ok]), d.g[kk][ok])
        b = -rows(np.zeros(pg.shape))
        psi = np.linalg.solve(J, b.ravel()).reshape(pg.shape)
        errs.append(np.abs(psi - exact).max())
    o = order(errs)
    assert min(o) > 1.8 and errs[-1] < 5e-3, (errs, o)


def test_cell2d_centroid_path_under_bdf():
    """The differential globals X_c (the frame origin in the lab frame) are held by the
    consistent initialization and then move with the frame velocity; the model is
    translation invariant: a run started at another X_c has the same fields and V at every
    step and X_c shifted by the start's difference, and its /centroid and /grid/x, /grid/y
    diagnostics are shifted by it too (area unchanged).  Fails if X_c leaks into the
    physics rows or the lab-frame diagnostics ignore it."""
    m = cell({"Nr": 8, "Nphi": 16, "noise_amp": 5e-2})
    A = ArrayDAE(m)
    f, g = m.initial_fields()
    f["S"] = f["S"] * (1 + 0.1 * np.cos(2 * m.pg.phi) + 0.05 * np.sin(m.pg.phi))[None, :]
    shift = np.array([1.5, -0.5])
    runs = []
    for X0 in (np.zeros(2), shift):
        x = A.consistent(0.0, A.pack(f, dict(g, X_c_x=X0[0], X_c_y=X0[1])))
        f0, g0 = A.unpack(x)
        assert (g0["X_c_x"], g0["X_c_y"]) == tuple(X0) and abs(g0["V_x"]) + abs(g0["V_y"]) > 1e-8
        seen = [A.unpack(x)]
        A.bdf(0.0, x, 0.1, 4, order=2, callback=lambda t, x: seen.append(A.unpack(x)))
        runs.append(seen)
    scale = max(np.abs(fs).max() for fs in runs[0][-1][0].values())
    for (fa, ga), (fb, gb) in zip(*runs):
        assert max(np.abs(fa[k] - fb[k]).max() for k in fa) <= 1e-12 * scale
        assert abs(ga["V_x"] - gb["V_x"]) + abs(ga["V_y"] - gb["V_y"]) <= 1e-12 * m.sc["V_x"]
        assert np.allclose([gb["X_c_x"] - ga["X_c_x"], gb["X_c_y"] - ga["X_c_y"]], shift, rtol=0, atol=1e-12)
    (fa, ga), (fb, gb) = runs[0][-1], runs[1][-1]
    assert abs(ga["X_c_x"]) + abs(ga["X_c_y"]) > 1e-8                  # the path moved
    da, db = m.diagnostics(fa, ga), m.diagnostics(fb, gb)
    assert np.allclose(db["centroid"] - da["centroid"], shift, rtol=0, atol=1e-12)
    assert np.allclose(db["grid/x"] - da["grid/x"], shift[0], rtol=0, atol=1e-12)
    assert np.allclose(db["grid/y"] - da["grid/y"], shift[1], rtol=0, atol=1e-12)
    assert da["grid/x"].shape == (9, 17) and np.allclose(da["grid/x"][:, -1], da["grid/x"][:, 0])
    assert abs(db["area"] - da["area"]) <= 1e-13 * da["area"]


# ============================================== on the DAE core, 1 and 2 ranks (mpiexec) ====
def _mpi_main(name):
    """Run as ``[mpiexec -n k] python tests/test_cell2d.py NAME``: checks on the DMDA layout
    of the core; prints 'ok NAME' (and numbers) on rank 0."""
    import sys

    import petsc4py
    petsc4py.init([sys.argv[0]])
    from petsc4py import PETSc

    from petsccell.dae import make
    from petsccell.run import Simulation
    comm = PETSc.COMM_WORLD
    rank = comm.getRank()
    if name == "core":
        P = params.build({"model": "cell2d", "Nr": 6, "Nphi": 10, "noise_amp": 1e-2, "perturb_sym": 0.2})
        dae = make(P, comm)
        m = dae.model
        A = ArrayDAE(m)
        x = random_cell_state(m, A, np.random.default_rng(0))
        f, g = A.unpack(x)
        fd, gd = A.unpack(0.01 * np.random.default_rng(1).normal(size=A.n))
        from helpers import assembled_natural, fd_check_at, layout_and_array_residuals
        X, Xd, got, rows, grows, names = layout_and_array_residuals(dae, f, g, fd, gd)
        # the assembled Jacobian (DMDA order) = the whole-array Dual Jacobian (natural order)
        Jd, perm = assembled_natural(dae, X, Xd)
        # and finite differences of the core's residual on a smaller grid (edge, copy and
        # frame rows included)
        P2 = params.build({"model": "cell2d", "Nr": 4, "Nphi": 8, "noise_amp": 1e-2, "perturb_sym": 0.2})
        dae2 = make(P2, comm)
        A2 = ArrayDAE(dae2.model)
        f2, g2 = A2.unpack(random_cell_state(dae2.model, A2, np.random.default_rng(2)))
        fd2, gd2 = A2.unpack(0.01 * np.random.default_rng(3).normal(size=A2.n))
        res = fd_check_at(dae2, f2, g2, fd2, gd2)
        if rank == 0:
            gf, gg = got
            e = max(np.abs(gf[k] - rows[k]).max() / max(np.abs(rows[k]).max(), 1e-300) for k in names)
            eg = max(abs(gg[k] - np.sum(grows[k])) for k in gg)
            Ja = A.jacobian_dense(0.3, A.pack(f, g), A.pack(fd, gd), 3.0)
            ea = rel_frob(Jd[np.ix_(perm, perm)], Ja)
            Aj, D = res
            ej = rel_frob(Aj, D)
            nda = dae2.nda
            eglob = max(rel_frob(Aj[nda:], D[nda:]), rel_frob(Aj[:, nda:], D[:, nda:]))
            assert e < 1e-13 and eg < 1e-13 and ea < 1e-14 and ej < 1e-6 and eglob < 1e-6, (e, eg, ea, ej, eglob)
            print(f"ok core residual {e:.1e} assembled {ea:.1e} fd {ej:.1e}", flush=True)
    elif name == "run":
        P = params.build({"model": "cell2d", "Nr": 8, "Nphi": 16, "noise_amp": 0.05, "perturb_sym": 0.2,
                          "t_final": 0.5, "progress": 0.0, "seed": 7})
        # Newton to 1e-10 (the model's default is 1e-6): the comparison is of the domain
        # decomposition, not of where two inexact Newton iterations happen to stop
        PETSc.Options().setValue("snes_rtol", "1e-10")
        s = Simulation(P, comm=comm, log=lambda *a, **k: None)
        st = s.run()
        o = s.dae.observables(s.X)
        if rank == 0:
            print("ok run " + " ".join(f"{k} {float(v):.17g}" for k, v in o.items())
                  + f" steps {st['steps']} newton {st['newton_its']}", flush=True)


def _run_mpi(name, n):
    import os
    import subprocess
    import sys
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from helpers import MPIEXEC, ROOT, clean_env
    py = os.path.join(ROOT, ".venv", "bin", "python")
    cmd = ([*MPIEXEC, "-n", str(n)] if n > 1 else []) + [py, os.path.abspath(__file__), name]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT, env=clean_env())
    assert r.returncode == 0 and f"ok {name}" in r.stdout, r.stdout[-2000:] + r.stderr[-2000:]
    line = [ln for ln in r.stdout.splitlines() if ln.startswith(f"ok {name}")][0].split()
    return line


@pytest.mark.mpi
@pytest.mark.parametrize("n", [1, 2])
def test_cell2d_on_the_core(n):
    """On the DMDA layout (1 and 2 ranks): residual = whole-array residual (the seeded noise
    included: generated in natural order), the assembled Jacobian = the whole-array Dual
    Jacobian, and = central FD of the core's residual with edge and frame rows (4 x 8)."""
    _run_mpi("core", n)


@pytest.mark.mpi
def test_cell2d_two_ranks_equal_one():
    """A short TS BDF run with noise (same seed): every observable on 2 ranks equals 1 rank
    to solver tolerance; Newton takes at most 3 iterations per step on average."""
    a, b = _run_mpi("run", 1), _run_mpi("run", 2)
    va = dict(zip(a[2::2], map(float, a[3::2])))
    vb = dict(zip(b[2::2], map(float, b[3::2])))
    assert va["steps"] == vb["steps"] and va["newton"] <= 3 * va["steps"]
    for k in ("speed", "V_x", "V_y", "area", "actin_total", "integrin_total"):
        assert abs(va[k] - vb[k]) <= 1e-9 * max(abs(va[k]), 1e-3 * V_SCALE), (k, va[k], vb[k])
    assert va["speed"] > 0


def _wellposed(values=WELL_POSED):
    """`python tests/test_cell2d.py wellposed ['{"m_f0": 40}']`: the well-posedness tables of
    docs/cell2d.md for the experiment's readings (x400, Laplace tension) with the printed
    (fixed) and the smoothed contractility: the continuum growth rate against k, the
    rightmost discrete eigenvalue of angular mode n on 3 grids, the edge-mode table."""
    grids = ((8, 32), (16, 64), (32, 128))
    ks = (0.25, 0.5, 0.64, 0.75, 1.0, 1.5, 2.0, 3.0, 5.0, 10.0, 30.0)
    print(f"parameters {values}")
    for rd in ("fixed", "smoothed"):
        m = cell(dict(values, Nr=6, Nphi=24), {"myosin2d": rd})
        kk = np.linspace(1e-3, 50.0, 50000)
        lam = m.bulk_rate(kk)
        band = kk[lam > 0]
        print(f"continuum lambda(k) [1/min], myosin2d {rd} (l_m = {np.sqrt(m.l_m2):g} um); k [1/um] = "
              + " ".join(map(str, ks)))
        print("   " + " ".join(f"{v:+.3f}" for v in m.bulk_rate(np.array(ks)))
              + f"   max {lam.max():+.3f} at k = {kk[np.argmax(lam)]:.2f}"
              + (f", band {band.min():.2f}-{band.max():.2f}" if len(band) else ", no band"))
    ns = (0, 1, 2, 3, 4, 6, 8, 12, 16)
    for rd in ("fixed", "smoothed"):
        print(f"rightmost eigenvalue of angular mode n [1/min], attached homogeneous circle, myosin2d {rd}; n = "
              + " ".join(map(str, ns)), flush=True)
        for gr in grids:
            lam = leading_rates(gr, ns, values, {"myosin2d": rd})[0]
            print(f"  {gr[0]}x{gr[1]}: " + " ".join(f"{v:+.4f}" for v in lam), flush=True)
    ns = (2, 3, 4, 8, 16, 32)
    t = edge_rate_table(grids, ns, values, readings={})
    print("edge-mode rates [1/min] (quasi-static), myosin2d smoothed, x400; n = " + " ".join(map(str, ns)))
    for (ten, Nr), lam in t.items():
        print(f"  {ten:8s} {Nr}x{4 * Nr}: " + " ".join(f"{x:+.3e}" if k < 4 * Nr // 2 + 1 else "    -     "
                                                      for x, k in zip(lam, ns)), flush=True)


def _tables():
    """`python tests/test_cell2d.py tables`: the numbers quoted in docs/cell2d.md (the
    predecessor's tables at the table's stress scale; `wellposed` for the chosen readings)."""
    gamma, R0 = 2.0, 1.5
    print("Hele-Shaw (gamma = 2, R = 1.5): relative error of the decay rate of edge mode n")
    for n in (1, 2, 3, 4):
        ex = -gamma * n * (n * n - 1) / R0**3
        e = []
        for Nr, Nphi in ((8, 32), (16, 64), (32, 128)):
            lam = hele_shaw_rate(Nr, Nphi, n, gamma, R0)[0].real
            e.append(abs(lam - ex) / abs(ex) if ex else abs(lam))
        print(f"  n = {n}: " + " ".join(f"{x:.3e}" for x in e) + ("  orders " + " ".join(f"{x:.2f}" for x in order(e))
                                                                 if n > 1 else "  (absolute, 1/min)"))
    ns = (2, 3, 4, 8, 16, 32)
    for label, vals in (("Phi0 = 2e-4 (friction layer resolved)", {"Phi0": 2e-4}), ("Phi0 = 0.02 (table)", {})):
        grids = ((8, 32), (16, 64), (32, 128))
        t = edge_rate_table(grids, ns, vals)
        print(f"edge-mode rates [1/min], {label}, stress_scale2d one, myosin2d fixed; n = " + " ".join(map(str, ns)))
        for (ten, Nr), lam in t.items():
            print(f"  {ten:8s} {Nr}x{4 * Nr}: " + " ".join(f"{x:+.3e}" if k < 4 * Nr // 2 + 1 else "    -     "
                                                          for x, k in zip(lam, ns)))

    ns = (2, 4, 6, 8, 12, 16, 24)
    print("rightmost eigenvalue of angular mode n [1/min] at the attached homogeneous circle (table "
          "parameters, laplace); n = " + " ".join(map(str, ns)))
    for Nr, Nphi in ((8, 32), (16, 64), (32, 128)):
        m = cell(dict(TABLE_VALUES, Nr=Nr, Nphi=Nphi, disrupt_T=0.5, perturb_sym=0.0), TABLE_SCALE)
        A = ArrayDAE(m)
        f, g = m.initial_fields()
        x = A.consistent(0.0, A.pack(f, g))
        lam = [mode_rates(*A.mode_matrices(0.0, x, n, vector=[("v_x", "v_y")])[:2])[0][0].real for n in ns]
        print(f"  {Nr}x{Nphi}: " + " ".join(f"{v:+.3e}" for v in lam))

    print("(v, p, p_b) block at the homogeneous circle: smallest singular value, |J cb| of the unit "
          "pressure checkerboard, checkerboard content of the smallest singular vector")
    for varphi in (2.0, 2e6):
        for Nr, Nphi in ((6, 12), (12, 24)):
            m = cell(dict(TABLE_VALUES, Nr=Nr, Nphi=Nphi, varphi=varphi), TABLE_SCALE)
            A = ArrayDAE(m)
            f, g = m.initial_fields()
            x = A.consistent(0.0, A.pack(f, g))
            Jaa, keep = algebraic_block(m, A, x)
            _, sv, Vt = np.linalg.svd(Jaa)
            ip = np.array([A.fnames[k % A.nf] == "p" for k in keep])
            I, J = np.divmod(keep // A.nf, Nphi)
            cb = np.where(ip, (-1.0) ** (I + J), 0.0)
            cb /= np.linalg.norm(cb)
            v = Vt[-1]
            print(f"  varphi = {varphi:g}, {Nr}x{Nphi}: s_min {sv[-1]:.3e}  |J cb| {np.linalg.norm(Jaa @ cb):.3e}  "
                  f"content {abs(v[ip] @ cb[ip]) / np.linalg.norm(v):.3f}")


def _perf():
    """`python tests/test_cell2d.py perf`: cost of one residual and one Dual (Jacobian)
    evaluation over whole arrays (ArrayState) and on the core (1 rank), best of 3."""
    import time

    from petsc4py import PETSc

    from petsccell.layout import ArrayState
    from petsccell.dae import make

    def best(fn, n=3):
        ts = []
        for _ in range(n):
            t0 = time.perf_counter()
            fn()
            ts.append(time.perf_counter() - t0)
        return min(ts)
    for Nr, Nphi in ((32, 64), (64, 128)):
        P = params.build({"model": "cell2d", "Nr": Nr, "Nphi": Nphi, "perturb_sym": 0.1, "noise_amp": 1e-3})
        dae = make(P, PETSc.COMM_SELF)
        m = dae.model
        X = dae.createGlobalVec()
        dae.initial_state(X)
        dae.solve_algebraic(0.0, X)
        Xd, F = X.duplicate(), X.duplicate()
        Xd.set(0.0)
        f, g = dae.gather(X)
        names = [x.name for x in m.FIELDS]
        fd = {k: np.zeros(m.pg.shape) for k in names}
        tr = best(lambda: m.residual(0.1, ArrayState(m.grid(), names, f, g), ArrayState(m.grid(), names, fd, g)))
        td = best(lambda: m.residual(0.1, ArrayState(m.grid(), names, f, g, dual=True),
                                     ArrayState(m.grid(), names, fd, g, dual=True, deriv=2.0)))
        tcr = best(lambda: dae.eval_residual(0.1, X, Xd, F))
        J = dae.matrix().duplicate(copy=False)
        tcj = best(lambda: dae.eval_jacobian(0.1, X, Xd, 2.0, J))
        print(f"{Nr}x{Nphi} ({dae.ntot} unknowns): ArrayState residual {tr * 1e3:.0f} ms, Dual {td * 1e3:.0f} ms; "
              f"core eval_residual {tcr * 1e3:.0f} ms, eval_jacobian {tcj * 1e3:.0f} ms; "
              f"Jacobian nonzeros {J.getInfo()['nz_used']:.0f}", flush=True)
        if Nr == 32:
            ksp = PETSc.KSP().create(comm=PETSc.COMM_SELF)
            ksp.setOperators(J)
            ksp.setType("preonly")
            ksp.getPC().setType("lu")
            t0 = time.perf_counter()
            ksp.setUp()
            print(f"   one LU factorization (PETSc native, nd ordering): {time.perf_counter() - t0:.1f} s, "
                  f"factor nonzeros {ksp.getPC().getFactorMatrix().getInfo()['nz_used']:.0f}", flush=True)


if __name__ == "__main__":
    import sys as _sys
    if _sys.argv[1] in ("tables", "perf", "wellposed"):
        import petsc4py
        petsc4py.init([_sys.argv[0]])
        if _sys.argv[1] == "wellposed":
            import json
            _wellposed(dict(WELL_POSED, **json.loads(_sys.argv[2])) if len(_sys.argv) > 2 else WELL_POSED)
        else:
            _tables() if _sys.argv[1] == "tables" else _perf()
    else:
        _mpi_main(_sys.argv[1])


def test_smooth_mode_noise_is_the_same_field_on_every_grid():
    """-cell_noise2d modes: the seeded noise is one smooth function of (rho, phi, t), so on
    refinement its samples converge (second order at a fixed point, as the cell centres
    move towards it) and its RMS over the disc converges to the amplitude times the mode
    average; white noise per cell has no grid limit (its value at a point is a new draw)."""
    def noise(N, reading="modes"):
        m = cell({"Nr": N, "Nphi": 2 * N, "noise_amp": 1e-3, "seed": 3}, {"noise2d": reading})
        e = m.noise(1.3)
        Aw = m.pg.cell_areas(np.full(m.pg.Nphi, 18.0))
        # bilinear value at (rho, phi) = (0.5, 1 rad) from the cell-centred samples
        fi, fj = 0.5 * N - 0.5, 1.0 / m.pg.dphi - 0.5
        i, j = int(fi), int(fj)
        a, b = fi - i, fj - j
        v = (1 - a) * (1 - b) * e[i, j] + a * (1 - b) * e[i + 1, j] + (1 - a) * b * e[i, j + 1] + a * b * e[i + 1, j + 1]
        return v, np.sqrt(np.sum(Aw * e**2) / Aw.sum())
    vals = [noise(N) for N in (16, 32, 64, 128)]
    d = np.abs(np.diff([v for v, _ in vals]))
    assert np.all(d[1:] < 0.5 * d[:-1]), d                       # converging (about 4x per halving)
    rms = [r for _, r in vals]
    assert abs(rms[-1] - rms[-2]) < 2e-3 * rms[-1] and 5e-4 < rms[-1] < 1.5e-3
    white = [noise(N, "cells")[0] for N in (32, 64, 128)]
    assert abs(white[2] - white[1]) > 10 * d[-1]                 # no limit: a new draw on each grid
