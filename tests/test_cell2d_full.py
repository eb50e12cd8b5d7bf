"""The 2-D full model (petsccell.cell2d_full): exact Jacobian, balance laws, symmetries, the
fast-myosin limit in which cell2d is recovered, and the DMDA core on 1 and 2 ranks."""
import numpy as np
import pytest

from petsccell import laws, params
from petsccell.arraycore import ArrayDAE, mode_rates
from petsccell.cell2d import Cell2D
from petsccell.cell2d_full import Cell2DFull
from petsccell.polar import OUTER, Stencil
from test_cell2d import random_cell_state, rel_frob, rotate

FULL = {"Nr": 6, "Nphi": 10, "noise_amp": 0.0, "perturb_sym": 0.2}


def full(values=None, readings=None):
    return Cell2DFull(params.build(dict(FULL, model="cell2d_full", **(values or {})), readings))


def full_state(m, A, rng, vamp=0.05, torn=True):
    """random_cell_state with myosin, and (torn) an edge pressure high enough on three
    columns that the network tension there exceeds the disruption threshold."""
    x = random_cell_state(m, A, rng, vamp)
    f, g = A.unpack(x)
    if torn:
        f["pb"][-1, :3] += 5.0 * m.P.disrupt_T
    return A.pack(f, g)


def test_initial_state_and_declarations():
    m = full()
    f, g = m.initial_fields()
    assert set(f) == {x.name for x in m.FIELDS}
    mf, mb = m.concentrations(f)
    assert np.allclose(mf, m.P.m_f0, rtol=1e-15) and np.allclose(f["Sm_f"], f["S"] * m.P.m_f0, rtol=1e-15)
    e = m.eq
    mb = laws.myosin_bound_star(m.P.a_max * e["theta"], m.P.m_f0, m.P)[0]
    assert e["m_f"] == m.P.m_f0 and e["m_b"] == pytest.approx(mb, rel=1e-14)
    # the contractile stress at rest equals cell2d's psi*(theta) at the same m_f0 (eq. ContractionTheta)
    c = Cell2D(params.build(dict(FULL, model="cell2d"), {"myosin2d": "fixed"}))
    psi_star = laws.contraction_simplified(e["theta"], c.P)[0]
    assert m.P.psi0 * e["theta"] * e["m_b"] == pytest.approx(psi_star, rel=1e-12)
    assert {"myosin", "pi0", "tip2d", "disruption"} <= set(type(m).declared_readings())
    assert "psi_form" not in type(m).declared_readings() and "psi0_tilde" not in type(m).declared_params()
    assert np.allclose(f["psi"], m.P.psi0 * f["theta"] * m.concentrations(f)[1], rtol=1e-14)


@pytest.mark.parametrize("values,readings,vamp", [
    ({"noise_amp": 1e-2}, {}, 0.05),
    # a radially graded grid (centre cell 6x the edge cell's width)
    ({"noise_amp": 1e-2, "grade_r": 6.0}, {}, 0.05),
    ({}, {"disruption": "none", "tip_theta": "cell", "tip_resistance": "cell", "edge_tension": "constant"}, 0.05),
    # the traction load: small velocities (as in test_cell2d), else exp(rho c_sa |F_c|) makes
    # the integrin rows so large that the differences are round-off
    ({}, {"disruption": "constant", "tip2d": "off", "bell_force": "traction", "stress_scale2d": "one"}, 2e-4),
    # the edge drag, the Dirichlet edge of the smoothed contractility, the pulse protocol
    # (myosin activation and polymerization stimulus in x < 0 during [0, 1) min)
    ({"edge_drag": 20.0, "pulse_rate": 2.0, "pulse_poly": 1.5, "pulse_duration": 1.0, "pulse_x0": 0.0},
     {"psi_edge2d": "source", "integrin_init2d": "local"}, 0.05),
])
def test_full2d_jacobian_exact(values, readings, vamp):
    """Exact Jacobian against central differences, every row kind: transport (theta with the
    sticky/torn inflow, m_b, integrins), m_f diffusion-transport with the Darcy cytosol flux,
    Stokes with psi0 theta m_b, Laplace, the edge complementarity (sticky and torn-off
    columns), NormalFlow, the copies of S, the frame and path rows."""
    m = full(values, readings)
    A = ArrayDAE(m)
    rng = np.random.default_rng(1)
    x = full_state(m, A, rng, vamp)
    f, g = A.unpack(x)
    E = m.edge_diagnostics(f, g)
    if readings.get("disruption", "aB") != "none":
        assert 0 < np.sum(~E["sticky"]) < m.pg.Nphi          # both kinds of edge points
    xd = 0.01 * rng.normal(size=A.n)
    J = A.jacobian_dense(0.3, x, xd, 2.0)
    # central differences at three steps, entrywise the closest: a random state has faces
    # where an upwind direction or the sticky switch is within one step (that entry is off at
    # that step only), and the frame columns' round-off falls with the step; a wrong exact
    # entry disagrees with all three.  The graded grid's random state has a few entries whose
    # smoothed switch (Bell, upwind) is steep on the scale of these steps (measured: its
    # differences converge to the exact entry only from h = 1e-7 on), hence two smaller steps
    # for that case
    steps = (1e-5, 3e-6, 1e-6) + ((1e-7, 1e-8) if values.get("grade_r", 1.0) != 1.0 else ())
    Ds = [A.fd_jacobian(0.3, x, xd, 2.0, h=h) for h in steps]
    D = Ds[0].copy()
    for Dh in Ds[1:]:
        D = np.where(np.abs(Dh - J) < np.abs(D - J), Dh, D)
    assert rel_frob(J, D) < 1e-6
    Nr, Nphi = m.pg.shape
    for name in A.fnames:
        rows = [A.index(i, j, name) for i in range(Nr) for j in range(Nphi)]
        assert rel_frob(J[rows], D[rows]) < 1e-6, name
    edge = [A.index(Nr - 1, j, nm) for j in range(Nphi) for nm in ("S", "pb", "theta", "Sm_f", "Sm_b")]
    assert rel_frob(J[edge], D[edge]) < 1e-6
    assert rel_frob(J[A.nda:], D[A.nda:]) < 1e-6 and rel_frob(J[:, A.nda:], D[:, A.nda:]) < 1e-6
    # and the three steps agree with each other away from those few entries
    assert np.mean(np.abs(Ds[1] - Ds[2]) > 1e-4 * np.abs(Ds[1]).max()) < 1e-3


@pytest.mark.parametrize("grade", [1.0, 6.0])
def test_full2d_balance_laws_exact(grade):
    """At any state and U' (copies of S consistent), the rows summed with the cell areas give:
    F-actin: d/dt int theta - int R + the edge flux (inflow theta_in at sticky columns, 0 at
    torn-off ones); myosin (unknowns the contents S m): sum_ij 2 rho_i drho dphi (S m)' + the
    edge outflow of m_b (m_f has zero flux, the reactions cancel): a linear invariant;
    integrins: d/dt total + the edge fluxes."""
    m = full({"Nr": 7, "Nphi": 12, "grade_r": grade})
    A = ArrayDAE(m)
    rng = np.random.default_rng(4)
    x = full_state(m, A, rng)
    f, g = A.unpack(x)
    f["S"] = np.broadcast_to(f["S"][-1], f["S"].shape).copy()
    x = A.pack(f, g)
    fd = {k: rng.normal(size=v.shape) * m.sc[k] for k, v in f.items()}
    fd["S"] = np.broadcast_to(fd["S"][-1], fd["S"].shape).copy()
    xd = A.pack(fd, {k: 0.0 for k in g})
    rows, _ = A.rows(0.7, x, xd)
    U, Ud = A.states(x, xd)
    st = Stencil(m.pg, U, Ud)
    Aw, Ad = st.area(), st.area_dot()
    Nx, Ny = (a[-1] for a in st.N(0))
    if grade == 1.0:
        vb = lambda c: (15 * c[-1] - 10 * c[-2] + 3 * c[-3]) / 8
    else:           # the quadratic through the last three cell centres, at rho = 1
        x0, x1, x2 = m.pg.rho[-1], m.pg.rho[-2], m.pg.rho[-3]
        L = lambda a, b, c: (1 - b) * (1 - c) / ((a - b) * (a - c))
        vb = lambda c: L(x0, x1, x2) * c[-1] + L(x1, x0, x2) * c[-2] + L(x2, x0, x1) * c[-3]
    Sd = fd["S"][-1]
    Vn = g["V_x"] * Nx + g["V_y"] * Ny
    w_v = vb(f["v_x"]) * Nx + vb(f["v_y"]) * Ny - Vn - Sd * m.pg.dphi
    up = lambda w, cin, cout: np.where(w > 0, w * cin, w * cout)
    sticky = m.edge_diagnostics(f, g)["sticky"]
    assert sticky.any() and not sticky.all()
    R, _ = laws.assembly(f["theta"], m.P)
    lhs = np.sum(Aw * m.sc["theta"] * rows["theta"])
    rhs = (np.sum(Aw * fd["theta"] + Ad * f["theta"]) - np.sum(Aw * R)
           + np.sum(up(w_v, f["theta"][-1], np.where(sticky, m.P.theta_in, 0.0))))
    assert abs(lhs - rhs) < 1e-11 * np.sum(np.abs(Aw * fd["theta"]))
    rf = m.pg.rho_faces
    c = (rf[1:, None] ** 2 - rf[:-1, None] ** 2) * m.pg.dphi           # A = c S (sectors)
    if grade == 1.0:
        assert np.allclose(c, 2.0 * m.pg.rho[:, None] * m.pg.drho * m.pg.dphi, rtol=1e-14)
    mb_edge = (f["Sm_b"] / f["S"])[-1]
    lhs = np.sum(Aw * (m.sc["m_f"] * rows["Sm_f"] + m.sc["m_b"] * rows["Sm_b"]))
    rhs = np.sum(c * (fd["Sm_f"] + fd["Sm_b"])) + np.sum(up(w_v, mb_edge, 0.0))
    assert abs(lhs - rhs) < 1e-11 * np.sum(np.abs(c * (fd["Sm_f"] + fd["Sm_b"])))
    names = ("c_f", "c_a", "c_s", "c_sa")
    w_s = -Vn - Sd * m.pg.dphi
    w_a = m.P.kappa * (w_v + Vn + Sd * m.pg.dphi) - Vn - Sd * m.pg.dphi
    qf = st.grad_normal(st.field("c_f"), OUTER, lambda dj: m.P.c_f0)[-1]
    edge = (up(w_s, f["c_f"][-1], m.P.c_f0) - m.P.D_f * qf + up(w_a, f["c_a"][-1], 0.0)
            + up(w_s, f["c_s"][-1], 0.0) + up(w_s, f["c_sa"][-1], 0.0))
    lhs = sum(np.sum(Aw * m.sc[k] * rows[k]) for k in names)
    rhs = sum(np.sum(Aw * fd[k] + Ad * f[k]) for k in names) + np.sum(edge)
    assert abs(lhs - rhs) < 1e-11 * sum(np.sum(np.abs(Aw * fd[k])) for k in names)


@pytest.mark.parametrize("values,readings", [
    ({}, {}),
    # with the edge drag the substrate friction balances the drag (the observable includes it);
    # the myosin pulse moves m_f to m_b and keeps the total
    ({"edge_drag": 20.0, "pulse_rate": 3.0, "pulse_duration": 1.0, "pulse_x0": -1.0}, {"psi_edge2d": "source"}),
])
def test_full2d_invariants_under_bdf(values, readings):
    """BDF2 from a deformed, perturbed start: area and total myosin constant to round-off (the
    edge never lets m_b out: V_in >= 0), the copies of S equal, V_in >= 0, ZeroForce closes."""
    m = full(dict({"Nr": 8, "Nphi": 16, "noise_amp": 1e-2}, **values), readings)
    A = ArrayDAE(m)
    f, g = m.initial_fields()
    f["S"] = f["S"] * (1 + 0.05 * np.cos(2 * m.pg.phi))[None, :]
    x = A.consistent(0.0, A.pack(f, g))
    o0 = m.observables(*A.unpack(x))
    seen = []
    A.bdf(0.0, x, 0.05, 4, order=2, callback=lambda t, x: seen.append(A.unpack(x)))
    for f, g in seen:
        o = m.observables(f, g)
        assert abs(o["area"] - o0["area"]) < 1e-13 * o0["area"]
        assert abs(o["myosin_total"] - o0["myosin_total"]) < 1e-12 * o0["myosin_total"]
        assert np.abs(f["S"] - f["S"][-1]).max() < 1e-12 * f["S"].max()
        assert m.edge_diagnostics(f, g)["V_in"].min() > -1e-10
        assert o["force_balance_rel"] < 1e-9
    assert abs(seen[-1][1]["V_x"]) + abs(seen[-1][1]["V_y"]) > 0


def test_pulse_protocol_region_and_window():
    """The 2-D pulse acts in the cells with x - X_c < pulse_x0 and during [start, start +
    duration) only: outside the window the residual is that of the model without a pulse;
    inside, the myosin rows differ exactly in the region (the binding term pulse_rate m_f moves
    free to bound myosin: the two rows change by the same amount with opposite signs, scaled),
    and the polymerization stimulus changes the complementarity row only at sticky edge
    points of the region.  The switch times are breakpoints of the run."""
    pv = {"pulse_rate": 4.0, "pulse_poly": 2.0, "pulse_start": 1.0, "pulse_duration": 0.5, "pulse_x0": -2.0}
    m, m0 = full(pv), full()
    assert m.breakpoints() == [1.0, 1.5] and m0.breakpoints() == []
    A, A0 = ArrayDAE(m), ArrayDAE(m0)
    rng = np.random.default_rng(8)
    x = full_state(m, A, rng, torn=False)
    xd = 0.01 * rng.normal(size=A.n)
    for t in (0.99, 1.5, 2.0):
        assert np.array_equal(A.residual(t, x, xd), A0.residual(t, x, xd)), t
    r, r0 = A.rows(1.2, x, xd)[0], A0.rows(1.2, x, xd)[0]
    f, _ = A.unpack(x)
    xs, _ = m.pg.centres(f["S"][-1])
    region = xs < -2.0
    assert 0 < region.sum() < region.size
    for k in ("Sm_f", "Sm_b"):
        d = r[k] - r0[k]
        assert np.all(d[~region] == 0.0) and np.all(d[region] != 0.0), k
    mf = f["Sm_f"] / f["S"]
    np.testing.assert_allclose((r["Sm_f"] - r0["Sm_f"])[region] * m.sc["m_f"], 4.0 * mf[region], rtol=1e-12)
    np.testing.assert_allclose((r["Sm_b"] - r0["Sm_b"])[region] * m.sc["m_b"], -4.0 * mf[region], rtol=1e-12)
    dpb = (r["pb"] - r0["pb"])[-1]
    sticky = m.edge_diagnostics(f, {k: 0.0 for k in A.gnames} | A.unpack(x)[1])["sticky"]
    assert np.all(dpb[~region[-1]] == 0.0) and np.any(dpb[region[-1] & sticky] != 0.0)
    for k in set(r) - {"Sm_f", "Sm_b", "pb"}:
        assert np.array_equal(r[k], r0[k]), k


@pytest.mark.parametrize("mirror", [False, True])
def test_full2d_rotation_and_mirror_equivariance(mirror):
    m = full({"Nr": 6, "Nphi": 12})
    A = ArrayDAE(m)
    rng = np.random.default_rng(5)
    x = full_state(m, A, rng)
    xd = 0.01 * rng.normal(size=A.n)
    F = A.residual(0.0, x, xd)
    Fr = A.residual(0.0, rotate(A, m, x, 4, mirror), rotate(A, m, xd, 4, mirror))
    assert np.abs(Fr - rotate(A, m, F, 4, mirror)).max() < 1e-11 * np.abs(F).max()


def test_full2d_radial_symmetry_preserved():
    m = full({"Nr": 8, "Nphi": 16, "perturb_sym": 0.3})
    A = ArrayDAE(m)
    f, g = m.initial_fields()
    x = A.consistent(0.0, A.pack(f, g))
    _, x, _ = A.bdf(0.0, x, 0.1, 4, order=2)
    f, g = A.unpack(x)
    for k in ("theta", "Sm_f", "Sm_b", "c_f", "c_a", "c_s", "c_sa", "p", "pb", "psi", "S"):
        a = f[k]
        assert np.abs(a - a[:, :1]).max() <= 1e-12 * max(np.abs(a).max(), 1e-300), k
    ph = m.pg.phi[None, :]
    vr = f["v_x"] * np.cos(ph) + f["v_y"] * np.sin(ph)
    vphi = -f["v_x"] * np.sin(ph) + f["v_y"] * np.cos(ph)
    assert np.abs(vr).max() > 1e-6 and np.abs(vphi).max() < 1e-12 * np.abs(vr).max()
    assert abs(g["V_x"]) + abs(g["V_y"]) < 1e-14


def test_bulk_dispersion_limits():
    """The plane-wave linearization (bulk_matrix) against its closed-form limits: k -> 0 the
    kinetics alone (R', the conserved myosin 0, -(alpha_m a + delta_m)); k -> infinity with
    the smoothed contractility the F-actin mode R' - sigma'/mu (no short-wave growth), with
    the pointwise contractility R' + (psi0 m_b - sigma')/mu... coupled to the bound myosin,
    which stays positive: the printed law has no short-wave cutoff, whatever D_m."""
    m = full({"m_f0": 10.0})
    P, e = m.P, m.eq
    th, a = e["theta"], P.a_max * e["theta"]
    dR = laws.assembly(th, P)[1]
    dsig = laws.swelling(th, P)[1]
    dm = laws.myosin_unbinding_quadratic(a, P)[0]
    lam0 = np.sort(np.linalg.eigvals(m.bulk_matrix(np.array([1e-8])))[0].real)
    assert np.allclose(lam0, np.sort([dR, 0.0, -(P.alpha_m * a + dm)]), atol=1e-9)
    laminf = np.linalg.eigvals(m.bulk_matrix(np.array([1e4])))[0].real      # (D_m k^2 stiff: not 1e6)
    assert np.isclose(laminf.max(), dR - dsig / P.mu, rtol=1e-6)
    fixed = full({"m_f0": 10.0}, {"myosin2d": "fixed"})
    big = fixed.bulk_rate(np.array([1e3, 1e4, 1e5]))
    assert np.all(big > 0.1) and np.ptp(big) < 1e-3 * big.max()
    for Dm in (0.05, 5.0, 500.0):              # the free myosin's diffusivity does not change the limit
        other = full({"m_f0": 10.0, "D_m": Dm}, {"myosin2d": "fixed"}).bulk_rate(np.array([1e4]))
        assert np.isclose(other[0], big[1], rtol=1e-4)


def leading_rates(m, ns):
    A = ArrayDAE(m)
    f, g = m.initial_fields()
    x = A.consistent(0.0, A.pack(f, g))
    out = []
    for n in ns:
        Am, Bm, _ = A.mode_matrices(0.0, x, n)
        lam, _ = mode_rates(Am, Bm)
        out.append(lam[0].real)
    return np.array(out)


@pytest.mark.parametrize("contractility", ["fixed", "smoothed"])
def test_fast_myosin_limit_is_cell2d(contractility):
    """Myosin binding, unbinding and diffusion F times faster (alpha_m, delta_m0, D_m x F: m_b*
    unchanged) and no tip polymerization: the growth rates of the angular modes n = 1, 2, 3
    at the attached homogeneous circle approach those of cell2d (m_f = m_f0, m_b = m_b*(theta))
    as 1/F, with the same -cell_myosin2d reading in both (pointwise, or smoothed over l_m; the
    limit was first checked against 'fixed' while the full model's default was 'smoothed':
    that comparison does not converge, error 0.55/min) (observed order 1; from F ~ 1e3 on: at
    F = 100 the rates are still twice cell2d's, the kinetics then being as fast as the growth)."""
    base = {"Nr": 8, "Nphi": 16, "perturb_sym": 0.0, "m_f0": 30.0}
    ref = leading_rates(Cell2D(params.build(dict(base, model="cell2d"), {"myosin2d": contractility})), (1, 2, 3))
    P0 = params.build(dict(base, model="cell2d_full"))
    errs = []
    for F in (1e3, 1e4, 1e5):
        m = Cell2DFull(params.build(dict(base, model="cell2d_full", alpha_m=P0.alpha_m * F,
                                         delta_m0=P0.delta_m0 * F, D_m=P0.D_m * F), {"tip2d": "off", "myosin2d": contractility}))
        errs.append(np.abs(leading_rates(m, (1, 2, 3)) - ref).max())
    o = np.log10(np.array(errs[:-1]) / np.array(errs[1:]))
    assert np.all(np.abs(o - 1.0) < 0.15), (errs, o)
    assert errs[-1] < 1e-2 * np.abs(ref).max()


# ============================================== on the DAE core, 1 and 2 ranks (mpiexec) ====
def _mpi_main(name):
    import sys

    import petsc4py
    petsc4py.init([sys.argv[0]])
    from petsc4py import PETSc

    from helpers import assembled_natural, fd_check_at, layout_and_array_residuals
    from petsccell.dae import make
    from petsccell.run import Simulation
    comm = PETSc.COMM_WORLD
    rank = comm.getRank()
    if name == "core":
        P = params.build(dict(FULL, model="cell2d_full", noise_amp=1e-2))
        dae = make(P, comm)
        m = dae.model
        A = ArrayDAE(m)
        x = full_state(m, A, np.random.default_rng(0))
        f, g = A.unpack(x)
        fd, gd = A.unpack(0.01 * np.random.default_rng(1).normal(size=A.n))
        X, Xd, got, rows, grows, names = layout_and_array_residuals(dae, f, g, fd, gd)
        Jd, perm = assembled_natural(dae, X, Xd)
        # the finite-difference check on a radially graded grid (centre cell 5x the edge cell)
        P2 = params.build(dict(FULL, model="cell2d_full", Nr=4, Nphi=8, noise_amp=1e-2, grade_r=5.0))
        dae2 = make(P2, comm)
        A2 = ArrayDAE(dae2.model)
        f2, g2 = A2.unpack(full_state(dae2.model, A2, np.random.default_rng(2)))
        fd2, gd2 = A2.unpack(0.01 * np.random.default_rng(3).normal(size=A2.n))
        res = fd_check_at(dae2, f2, g2, fd2, gd2)
        if rank == 0:
            gf, gg = got
            e = max(np.abs(gf[k] - rows[k]).max() / max(np.abs(rows[k]).max(), 1e-300) for k in names)
            # the global rows are sums over the points (summed in another order on 2 ranks)
            eg = max(abs(gg[k] - np.sum(grows[k])) / max(np.sum(np.abs(grows[k])), 1e-300) for k in gg)
            ea = rel_frob(Jd[np.ix_(perm, perm)], A.jacobian_dense(0.3, A.pack(f, g), A.pack(fd, gd), 3.0))
            Aj, D = res
            ej = rel_frob(Aj, D)
            assert e < 1e-13 and eg < 1e-13 and ea < 1e-14 and ej < 1e-6, (e, eg, ea, ej)
            print(f"ok core residual {e:.1e} assembled {ea:.1e} fd {ej:.1e}", flush=True)
    elif name == "run":
        P = params.build(dict(FULL, model="cell2d_full", Nr=8, Nphi=16, noise_amp=0.05, t_final=0.3,
                              progress=0.0, seed=7))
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
    from helpers import MPIEXEC, ROOT, clean_env
    py = os.path.join(ROOT, ".venv", "bin", "python")
    cmd = ([*MPIEXEC, "-n", str(n)] if n > 1 else []) + [py, os.path.abspath(__file__), name]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT, env=clean_env())
    assert r.returncode == 0 and f"ok {name}" in r.stdout, r.stdout[-2000:] + r.stderr[-2000:]
    return [ln for ln in r.stdout.splitlines() if ln.startswith(f"ok {name}")][0].split()


@pytest.mark.mpi
@pytest.mark.parametrize("n", [1, 2])
def test_full2d_on_the_core(n):
    """On the DMDA layout (1 and 2 ranks): residual = whole-array residual, assembled
    Jacobian = whole-array Dual Jacobian, and = central FD of the core's residual (4 x 8)."""
    _run_mpi("core", n)


@pytest.mark.mpi
def test_full2d_two_ranks_equal_one():
    a, b = _run_mpi("run", 1), _run_mpi("run", 2)
    va = dict(zip(a[2::2], map(float, a[3::2])))
    vb = dict(zip(b[2::2], map(float, b[3::2])))
    assert va["steps"] == vb["steps"]
    for k in ("speed", "area", "actin_total", "integrin_total", "myosin_total"):
        assert abs(va[k] - vb[k]) <= 1e-9 * max(abs(va[k]), 1e-4), (k, va[k], vb[k])


if __name__ == "__main__":
    import os
    import sys
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    _mpi_main(sys.argv[1])


def test_edge_integrin_layer_flux_and_rest_limit():
    """The integrins behind a protruding edge (rest2d.edge_integrin_layer): the reactions
    sum to zero, so the total integrin flux V c_tot - D_f c_f' through every face is the same
    (= what the edge lets in: V c_f0 plus the reservoir's diffusive flux) to round-off; at V -> 0
    the unloaded equilibrium with c_f = c_f0; the fresh substrate behind a fast edge carries
    less bound integrin (c_sa(x) < c_sa* everywhere) and c_f0 only scales it."""
    from petsccell.rest2d import edge_integrin_layer
    m = full()
    P, e = m.P, m.eq
    V, N, L = 0.2, 200, 8.0
    x, c = edge_integrin_layer(P, V, L=L, N=N)
    h = L / N
    tot = c["c_f"] + c["c_a"] + c["c_s"] + c["c_sa"]
    inner = V * tot[:-1] - P.D_f * np.diff(c["c_f"]) / h                  # faces 1..N-1
    edge = V * P.c_f0 - P.D_f * (c["c_f"][0] - P.c_f0) / (0.5 * h)          # the edge face
    np.testing.assert_allclose(inner, edge, rtol=1e-10)
    np.testing.assert_allclose(V * tot[-1], edge, rtol=1e-10)              # zero c_f gradient at x = L
    assert np.all(c["c_sa"] < e["c_sa"]) and c["c_sa"][-1] < 0.5 * e["c_sa"]
    _, c0 = edge_integrin_layer(P, 1e-6, L=L, N=N)
    for k in ("c_f", "c_a", "c_s", "c_sa"):
        np.testing.assert_allclose(c0[k][N // 2:], e[k], rtol=1e-3)
    import copy
    Q = copy.copy(P)
    Q.c_f0 = 10.0 * P.c_f0
    _, c10 = edge_integrin_layer(Q, V, L=L, N=N)
    np.testing.assert_allclose(c10["c_sa"], 10.0 * c["c_sa"], rtol=1e-10)


def test_rest_state_is_steady_symmetric_and_conserving():
    """The homogeneous circle is not a steady state of the full model (its sticky edge
    polymerizes: V_in > 0, a retrograde flow); rest_state finds the steady one: residual at
    U' = 0 to round-off, rotation invariant, the area and the total myosin those of the start,
    V = 0; embedded on a wider grid and polished it stays steady; its angular rates do not
    depend on the sign of a round-off frame velocity (the smooth upwind linearization at the
    zero fluxes of the substrate-carried integrins), while the exact upwind Jacobian does."""
    from petsccell.rest2d import angular_rates, embed_rotation_invariant, rest_state
    vals = {"Nr": 6, "Nphi": 8, "perturb_sym": 0.1, "mu": 2.5, "m_f0": 3.0}
    m = full(vals)
    A = ArrayDAE(m)
    x0 = A.consistent(0.0, A.pack(*m.initial_fields()), tol=1e-9)
    f0, g0 = A.unpack(x0)
    assert m.edge_diagnostics(f0, g0)["V_in"].min() > 0.05          # the circle polymerizes at its edge
    assert np.abs(A.residual(0.0, x0, np.zeros(A.n))[:A.nda]).max() > 1e-3
    A, x, _ = rest_state(m)
    F = A.residual(0.0, x, np.zeros(A.n))
    assert np.abs(F).max() < 1e-8
    f, g = A.unpack(x)
    o, o0 = m.observables(f, g), m.observables(f0, g0)
    # conserved to the Newton tolerance of the last (dt = 1e9 min) steps: ~1e-12 relative
    assert abs(o["area"] - o0["area"]) < 1e-10 * o0["area"]
    assert abs(o["myosin_total"] - o0["myosin_total"]) < 1e-10 * o0["myosin_total"]
    for k in ("theta", "Sm_f", "Sm_b", "c_sa", "p", "S"):
        assert np.abs(f[k] - f[k][:, :1]).max() <= 1e-9 * np.abs(f[k]).max(), k
    assert abs(g["V_x"]) + abs(g["V_y"]) < 1e-12
    w = full(dict(vals, Nphi=16))
    Aw, xw, _ = rest_state(w, x=embed_rotation_invariant(m, f, g, w), dt0=1e9)
    assert np.abs(Aw.residual(0.0, xw, np.zeros(Aw.n))).max() < 1e-8
    fw, gw = Aw.unpack(xw)
    rates = []
    for s in (1.0, -1.0):
        y = Aw.pack(fw, dict(gw, V_x=s * 1e-19, V_y=0.0))
        rates.append((angular_rates(Aw, y, [1])[1][0].real, angular_rates(Aw, y, [1], eps=0)[1][0].real))
    assert abs(rates[0][0] - rates[1][0]) < 1e-9 and abs(rates[0][1] - rates[1][1]) > 1e-4, rates


@pytest.mark.parametrize("grade", [1.0, 8.0])
def test_rest_family_is_path_independent(grade):
    """rest2d's myosin total is the model's observable on uniform and graded grids, and the
    rest state at one m_f0 is the same whether computed from scratch or continued from
    another m_f0 (with_myosin_total: m_f0 enters only through the total).  On a graded grid
    with uniform-grid weights the continued state had another total: the rate at 3 uM came
    out -0.00071 instead of -0.00180/min (16 x 16, grade 16)."""
    from petsccell.rest2d import RestFamily, myosin_total, with_myosin_total
    make = lambda Nr, Nphi, mf: full({"Nr": Nr, "Nphi": Nphi, "m_f0": mf, "grade_r": grade, "perturb_sym": 0.0})
    m = make(6, 8, 2.0)
    A = ArrayDAE(m)
    x = A.pack(*m.initial_fields())
    f, g = A.unpack(x)
    assert myosin_total(A, x) == pytest.approx(m.observables(f, g)["myosin_total"], rel=1e-13)
    y = with_myosin_total(A, x, 1.5 * myosin_total(A, x))
    assert myosin_total(A, y) == pytest.approx(1.5 * myosin_total(A, x), rel=1e-13)
    fresh = RestFamily(make, 6, 8)
    cont = RestFamily(make, 6, 8)
    cont.state(2.0)
    _, xa = fresh.state(3.0)
    Ac, xc = cont.state(3.0)
    assert np.abs(xa - xc).max() < 1e-7 * np.abs(xa).max()
    assert abs(fresh.rate(3.0) - cont.rate(3.0)) < 1e-8


@pytest.mark.parametrize("vector", [None, ()])
def test_mode_blocks_are_eigenvalues_of_the_whole_linearization(vector):
    """At a rotation-invariant state (the consistent radial start, 4 x 8) every rate of the
    angular mode blocks n = -3..4 is an eigenvalue of the whole linearization (dense), when
    v is treated as the vector it is (``Field.vector``, the default); with v_x, v_y taken as
    scalars (vector=()) the blocks are not invariant subspaces and their rates are not
    eigenvalues (the defect rest2d.angular_rates had until 2026-12-20)."""
    m = full({"Nr": 4, "Nphi": 8, "perturb_sym": 0.2, "noise_amp": 0.0, "upwind_eps": 1e-9})
    A = ArrayDAE(m)
    f, g = m.initial_fields()
    x = A.consistent(0.0, A.pack(f, g))
    z = np.zeros(A.n)
    J0 = A.jacobian_dense(0.0, x, z, 0.0)
    whole = mode_rates(J0, A.jacobian_dense(0.0, x, z, 1.0) - J0)[0]
    modes = np.concatenate([mode_rates(*A.mode_matrices(0.0, x, n, vector=vector)[:2])[0] for n in range(-3, 5)])
    scale = np.abs(whole).max()
    miss = np.array([np.abs(whole - lam).min() for lam in modes]) / scale
    # (relative to the largest rate: the dense solve of the clustered slow integrin modes is
    # accurate to ~ sqrt(eps); with the exact upwind tie-break at zero fluxes, upwind_eps 0,
    # the blocks are not invariant either: round-off picks the branch per column)
    if vector is None:
        assert miss.max() < 1e-6, miss.max()
    else:
        assert miss.max() > 1e-4, miss.max()


def test_onset_secant_on_rest_states_matches_the_branch_point_tool():
    """rest2d.rate_crossing on RestFamily (rest states warm-started across m_f0 with the myosin
    total of each m_f0's initial state, projected on n = 0) locates the n = 1 onset of
    options/cell2d_full.opts on 8 x 16 where the branch-point tool (travelling.locate_crossing,
    the DMDA core's restricted Arnoldi) does: 2.26450 uM (docs/cell2d.md) to 1e-4 uM; the
    dense rate there is zero to 1e-8/min, the rest states are steady and have the target
    myosin totals, and a cold rest state at the onset is the warm-started one."""
    from petsccell.rest2d import RestFamily, myosin_total, rate_crossing, rest_state
    from petsccell.studies.cell2d_full import maker_mf
    make = maker_mf([])
    fam = RestFamily(make, 8, 16)
    c, slope, k = rate_crossing(fam, 2.2, 2.4)
    assert abs(c - 2.26450) < 1e-4, c
    assert 3e-3 < slope < 7e-3 and k <= 12
    assert abs(fam.rate(c).real) < 1e-8
    for mf, (A, x) in fam.states.items():
        m = A.model
        assert np.abs(A.residual(0.0, x, np.zeros(A.n))).max() < 1e-8
        target = myosin_total(A, A.pack(*m.initial_fields()))
        # the steps of 1e9 min keep the totals to the Newton tolerance times the step (measured
        # 2e-8 relative: 5e-8 uM of m_f0, far below the 1e-4 uM asserted for the onset)
        assert abs(myosin_total(A, x) - target) < 1e-7 * target, mf
    # the warm start is not what sets the answer: a cold rest state at c
    m = make(8, 16, c)
    Ac, xc, _ = rest_state(m)
    A, x = fam.state(c)
    assert np.abs(xc - x).max() < 1e-6 * np.abs(x).max()
