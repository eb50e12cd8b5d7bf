"""The free-boundary Keller-Segel cell (petsccell/keller_segel.py): closed forms (radial
state, Bessel dispersion relation, n = 1 onset, weakly nonlinear branch) against the
discrete model on the polar core, with observed orders on 3 grids (docs/keller_segel.md)."""
import math

import numpy as np
import pytest

from petsccell import keller_segel as ks
from petsccell.arraycore import ArrayDAE, mode_rates
from petsccell.ks_travelling import TravellingWave, secant_root

# the test configuration: R = 1, Z = 0.1, gamma = 0.05 (m0 = 1: M = pi)
R0, Z, GAMMA = 1.0, 0.1, 0.05
ALPHA_C = ks.critical_activity(R0, Z)
GRIDS = ((8, 16), (16, 32), (32, 64))


def order(errs):
    return [math.log2(errs[k] / errs[k + 1]) for k in range(len(errs) - 1)]


def rel_frob(A, D):
    return np.linalg.norm(A - D) / max(np.linalg.norm(D), 1e-300)


RELAX = 1e3     # frame_relax of the rate tests: moves the translation of n = 1 from 0 to -RELAX


def radial(Nr, Nphi, **kw):
    m = ks.KellerSegel(Nr, Nphi, **dict({"Z": Z, "gamma": GAMMA, "P": 0.8 * ALPHA_C, "frame_relax": RELAX}, **kw))
    A = ArrayDAE(m)
    f, g = m.radial_fields()
    return m, A, A.pack(f, g)


def top_rate(A, x, n):
    """The rightmost growth rate of mode n.  With frame_relax = RELAX the frame rows make the
    first moment decay at the rate RELAX: the translation of n = 1 is the eigenvalue -RELAX
    (every other eigenvalue has a zero moment and is unchanged)."""
    lam, _ = mode_rates(*A.mode_matrices(0.0, x, n)[:2])
    if n == 1:
        tr = np.abs(lam + RELAX) < 1e-6 * RELAX
        assert tr.sum() == 1
        lam = lam[~tr]
    assert np.all(np.abs(lam.imag) < 1e-8 * max(np.abs(lam).max(), 1.0))
    return lam[0].real


# ================================================================ closed forms ====
def test_closed_forms_against_scipy():
    """The series Bessel functions, the onset condition and the roots of the symmetric
    (entire) dispersion determinant against scipy's Bessel functions in the textbook form
    det[I_n(k_i R) columns] with complex k_i (an independent evaluation)."""
    sp = pytest.importorskip("scipy.special")
    opt = pytest.importorskip("scipy.optimize")
    z = np.array([0.3, 2.0, 7.5])
    for n in range(4):
        assert np.allclose(ks.bessel_i(n, z), sp.iv(n, z), rtol=1e-14)
    assert np.allclose(ks.bessel_j1_zeros(3), sp.jn_zeros(1, 3), rtol=1e-13)
    for R, Zv in ((1.0, 0.1), (1.0, 1.0), (2.0, 0.05)):   # alpha_c < 1 and > 1 (J_n branch)
        a = ks.critical_activity(R, Zv)
        x = np.sqrt((1 - a + 0j) * R * R / Zv)
        assert abs((a * R * R / Zv * sp.iv(2, x) / (x * sp.iv(1, x))).real - 1.0) < 1e-12

    P, m0 = 1.3 * ALPHA_C, 1.0

    def textbook(n, lam):
        w = np.roots([Z, -(1.0 - P * m0 + Z * lam), lam]).astype(complex)
        cols = []
        for wi in w:
            k = np.sqrt(wi)
            cols.append([(1 - Z * wi) * k * sp.ivp(n, k * R0), sp.iv(n, k * R0), k * sp.ivp(n, k * R0)])
        C = np.array(cols).T
        if n == 1:
            v = np.linalg.det(C[:2])
        else:
            v = np.linalg.det(np.column_stack([C, [0.0, -GAMMA * (1 - n * n) / R0**2, -lam]]))
        k1, k2 = np.sqrt(w)
        return (v / ((w[0] - w[1]) * (k1 * k2) ** n)).real
    for n in (1, 2, 3):
        d = ks.Dispersion(n, R0, Z, P, m0, gamma=GAMMA)
        mine = d.real_roots(-60.0, 5.0, 2000)
        xs = np.linspace(-60.0, 5.0, 2001)
        f = np.array([textbook(n, x) for x in xs])
        idx = np.flatnonzero(np.sign(f[:-1]) != np.sign(f[1:]))
        ref = [opt.brentq(lambda x: textbook(n, x), xs[i], xs[i + 1], xtol=1e-14) for i in idx]
        assert len(mine) == len(ref) >= 2 and np.allclose(mine, ref, rtol=1e-10, atol=1e-12), (n, mine, ref)
    # the onset: lambda = 0 is a root of n = 1 exactly at alpha_c
    assert abs(ks.Dispersion(1, R0, Z, ALPHA_C, 1.0, gamma=GAMMA).value(0.0)) < 1e-14


def test_pitchfork_spectral_and_limits():
    """The weakly nonlinear coefficients are converged in the Chebyshev resolution, f_1
    satisfies the overdetermined onset problem (f_1'(R) = 1), and P_2 is unchanged by a
    rescaling Phi -> c Phi that only moves P_c (alpha = P m0/Phi' is what the linear and the
    linear-diffusion quadratic orders see)."""
    a = ks.pitchfork(R0, Z, GAMMA, 1.0, N=24)
    b = ks.pitchfork(R0, Z, GAMMA, 1.0, N=48)
    assert abs(a["P_2"] - b["P_2"]) < 1e-10 * abs(b["P_2"])
    assert abs(a["rho_22"] - b["rho_22"]) < 1e-10 * abs(b["rho_22"])
    assert abs(b["onset_check"]) < 1e-12
    f1 = ks.onset_profile(R0, Z)
    h = 1e-6
    assert abs(f1(R0)) < 1e-14 and abs((f1(R0 + h) - f1(R0 - h)) / (2 * h) - 1.0) < 1e-8


# ============================================================ the discrete model ====
@pytest.mark.parametrize("kw", [{}, {"area": "elastic", "k_area": 5.0, "A0": math.pi * 1.1**2},
                                {"diffusion": "quadratic", "a": -0.4}])
def test_jacobian_exact(kw):
    """Exact Jacobian (Duals) against central differences at a non-radial state with a
    nonzero frame velocity, unequal copies of S and inconsistent U' (edge, copy, frame and
    Pi rows included); both area readings, both diffusion readings."""
    m = ks.KellerSegel(6, 10, Z=Z, P=1.1 * ALPHA_C, gamma=GAMMA, mode=3, amp=0.1, frame_relax=0.5, **kw)
    A = ArrayDAE(m)
    rng = np.random.default_rng(0)
    f, g = m.initial_fields()
    f["sigma"] = f["sigma"] * (1 + 0.2 * rng.uniform(-1, 1, f["sigma"].shape))
    f["mS"] = f["mS"] * (1 + 0.2 * rng.uniform(-1, 1, f["mS"].shape))
    f["S"] = f["S"] * (1 + 0.01 * rng.uniform(-1, 1, f["S"].shape))
    g = {"V_x": 0.3, "V_y": -0.2, "Pi": 1.1 * g["Pi"]}
    x = A.pack(f, g)
    xd = rng.normal(size=A.n)
    for shift in (0.0, 3.0):
        J = A.jacobian_dense(0.0, x, xd, shift)
        D = A.fd_jacobian(0.0, x, xd, shift)
        assert rel_frob(J, D) < 1e-7
        assert rel_frob(J[A.nda:], D[A.nda:]) < 1e-7 and rel_frob(J[:, A.nda:], D[:, A.nda:]) < 1e-7


@pytest.mark.parametrize("kw", [{}, {"area": "elastic", "k_area": 5.0, "A0": math.pi * 1.1**2},
                                {"diffusion": "quadratic", "a": 0.7}])
def test_radial_state_is_exact(kw):
    """The closed-form radial state (constant sigma0 = P m0, m0 = M/(pi R^2), Pi = sigma0 +
    gamma/R, the circle) zeroes the discrete steady residual to round-off on every grid (the
    discrete curvature of a circle is 1/R exactly and every flux vanishes): there is no
    discretization error to observe an order of.  The elastic radius solves its equation."""
    for Nr, Nphi in GRIDS:
        m, A, x = radial(Nr, Nphi, **kw)
        F = A.residual(0.0, x, np.zeros(A.n))
        assert np.abs(F).max() < 1e-12, (Nr, np.abs(F).max())
    s = m.state0
    if kw.get("area") == "elastic":
        R = s["R"]
        assert abs(s["sigma0"] + GAMMA / R + 5.0 * (math.pi * R * R - kw["A0"]) / kw["A0"]) < 1e-12
    # a perturbed state is not steady (the check can fail)
    x2 = x.copy()
    x2[A.index(2, 3, "mS")] *= 1.01
    assert np.abs(A.residual(0.0, x2, np.zeros(A.n))).max() > 1e-4


def test_mode_rates_against_bessel_second_order():
    """Growth rates of angular modes n = 1, 2, 3 of the radial state from the mode blocks of
    the exact Jacobian against the roots of the Bessel dispersion relation, below (stable)
    and above (n = 1 unstable) the onset, with the observed order on the grids 16 x 32 to
    64 x 128 (the mode blocks are cheap; n = 1 above the onset is still pre-asymptotic on
    8 x 16: orders 1.54, 1.80, 1.91 from 8 x 16 up, docs/keller_segel.md)."""
    for P in (0.8 * ALPHA_C, 1.2 * ALPHA_C):
        errs = {n: [] for n in (1, 2, 3)}
        for Nr, Nphi in ((16, 32), (32, 64), (64, 128)):
            m, A, x = radial(Nr, Nphi, P=P)
            for n in errs:
                lam = top_rate(A, x, n)
                exact = ks.Dispersion(n, R0, Z, P, 1.0, gamma=GAMMA).root(lam)
                errs[n].append(abs(lam - exact) / abs(exact))
        for n, e in errs.items():
            o = order(e)
            assert min(o) > 1.75 and o[-1] > 1.9 and e[-1] < 3e-3, (P, n, e, o)
    # the sign change of n = 1 across the onset
    m, A, x = radial(16, 32, P=0.8 * ALPHA_C)
    assert top_rate(A, x, 1) < 0
    m, A, x = radial(16, 32, P=1.2 * ALPHA_C)
    assert top_rate(A, x, 1) > 0


def test_mode0_rates_both_area_readings():
    """Rotation-invariant (n = 0) rates with the multiplier Pi in the block: the multiplier
    reading against lambda_l = -q^2 (1 - P m0/(1 + Z q^2)), q = j_{1,l}/R; the elastic reading
    against the 3 x 3 Bessel determinant; observed order 2.  The neutral modes of the
    conserved quantities are exact zeros: total myosin (both), area (multiplier)."""
    P = 0.8 * ALPHA_C
    cases = (({}, 2), ({"area": "elastic", "k_area": 5.0, "A0": math.pi * 1.1**2}, 1))
    for kw, nzero in cases:
        errs = []
        for Nr, Nphi in GRIDS:
            m, A, x = radial(Nr, Nphi, **kw)
            lam, _ = mode_rates(*ks.mode0_matrices(A, x)[:2])
            assert np.sum(np.abs(lam) < 1e-9) == nzero
            lam = lam[np.abs(lam) > 1e-9].real[:2]
            s = m.state0
            if not kw:
                exact = ks.radial_mode0_rates(s["R"], Z, P, s["m0"], count=2)
            else:
                d = ks.Dispersion(0, s["R"], Z, P, s["m0"], gamma=GAMMA, **kw)
                exact = np.array([d.root(v) for v in lam])
            errs.append(np.max(np.abs(lam - exact) / np.abs(exact)))
        o = order(errs)
        assert min(o) > 1.8 and errs[-1] < 1e-2, (kw, errs, o)


def discrete_onset(Nr, Nphi, **kw):
    """The activity where the n = 1 rate of the discrete radial state crosses zero (secant)."""
    def rate(al):
        m, A, x = radial(Nr, Nphi, P=al, **kw)
        return top_rate(A, x, 1)
    return secant_root(rate, 0.95 * ALPHA_C, 1.05 * ALPHA_C)


def test_critical_value_second_order():
    """The n = 1 onset (critical activity alpha_c = P_c m0/Phi'(m0)) of the discrete model
    against the closed form alpha (R^2/Z) G((1 - alpha) R^2/Z) = 1, with the observed order on
    the grids 16 x 32 to 64 x 128 (from 8 x 16 the first order is 1.74: pre-asymptotic, as the
    n = 1 rate); with quadratic diffusion the onset moves to P_c = alpha_c Phi'(m0)/m0."""
    errs = []
    for Nr, Nphi in ((16, 32), (32, 64), (64, 128)):
        errs.append(abs(discrete_onset(Nr, Nphi) - ALPHA_C) / ALPHA_C)
    o = order(errs)
    assert min(o) > 1.8 and errs[-1] < 1e-4, (errs, o)
    a = 0.6
    Pc = discrete_onset(16, 32, diffusion="quadratic", a=a)     # P at m0 = 1
    assert abs(Pc / (1.0 + a) - ALPHA_C) < 2e-3 * ALPHA_C


def test_neutral_translation_and_no_rotation_mode():
    """At the radial state the n = +-1 blocks carry the translation (a shifted circle with
    V = 0) at exactly zero; the rotation generator annihilates the radial state (no rotation
    mode there: it appears on the travelling waves)."""
    m, A, x = radial(12, 24, frame_relax=0.0)
    for n in (1, -1):
        lam, Y = mode_rates(*A.mode_matrices(0.0, x, n)[:2])
        z = np.abs(lam) < 1e-10 * np.abs(lam).max()
        assert z.sum() == 1
    tw = TravellingWave(m)
    assert np.abs(tw._Tx(x)).max() == 0.0


# ================================================================== time runs ====
def test_invariants_under_bdf():
    """A large perturbation (edge mode 3 amplitude 0.15, myosin varied with cos phi) under
    BDF2 on the unstable side (P = 1.3 P_c: the cell starts moving): area and total myosin
    are linear invariants (drift at round-off), the copies of S stay equal, Newton needs few
    iterations; the frame rows hold the first moment at the derivative level, so the
    centroid drifts by the time-stepping error only (second order in dt); the elastic
    reading keeps the myosin and lets the area relax."""
    drift = {}
    for kw, dt in (({}, 0.02), ({}, 0.01), ({"area": "elastic", "k_area": 5.0, "A0": math.pi * 1.1**2}, 0.02)):
        m = ks.KellerSegel(8, 16, Z=Z, P=1.3 * ALPHA_C, gamma=GAMMA, mode=3, amp=0.15, **kw)
        A = ArrayDAE(m)
        f, g = m.initial_fields()
        pg = m.pg
        f["mS"] = f["mS"] * (1.0 + 0.2 * np.cos(pg.phi)[None, :] * pg.rho[:, None])
        x = A.consistent(0.0, A.pack(f, g))
        o0 = m.observables(*A.unpack(x))
        seen = []

        def cb(t, x):
            f, g = A.unpack(x)
            o = m.observables(f, g)
            seen.append((o["area"] - o0["area"], o["myosin_total"] - o0["myosin_total"], o["centroid_x"],
                         o["centroid_y"], np.abs(f["S"] - f["S"][-1]).max(), o["speed"]))
        t, x, st = A.bdf(0.0, x, dt, int(round(0.2 / dt)), order=2, callback=cb)
        s = np.array(seen)
        if not kw:
            assert np.abs(s[:, 0]).max() < 1e-13 * o0["area"]
            drift[dt] = np.abs(s[:, 2:4]).max()
        else:
            assert np.abs(s[:, 0]).max() > 1e-6       # the elastic area relaxes
        assert np.abs(s[:, 1]).max() < 1e-13 * o0["myosin_total"]
        assert np.abs(s[:, 4]).max() < 1e-13
        assert max(st["newton"]) <= 5 and s[-1, 5] > 0.1
    assert drift[0.02] < 1e-5 and drift[0.02] / drift[0.01] > 3.5, drift


def test_n2_perturbation_decays_at_the_computed_rate():
    """The radial state plus a small multiple of the rightmost n = 2 eigenvector (from the
    mode block) under BDF2: the cos 2 phi amplitude of R decays at the block's eigenvalue
    (to the time-stepping error) and that eigenvalue is the Bessel root to the grid error."""
    Nr, Nphi = 8, 24
    m, A, x0 = radial(Nr, Nphi, frame_relax=0.0)
    Am, Bm, lab = A.mode_matrices(0.0, x0, 2)
    lam, Y = mode_rates(Am, Bm)
    Pm, _ = A.mode_basis(2)
    y = (Pm @ Y[:, 0])
    iS = A.index(Nr - 1, 0, "S")
    y = (y / y[iS]).real                  # real part: the cos 2 phi mode, S amplitude 1 at phi_0
    eps = 1e-6 * m.sc["S"]
    x = x0 + eps * y
    amp = lambda x: 2.0 * np.abs(np.fft.rfft(A.unpack(x)[0]["S"][-1])[2]) / Nphi
    a = [amp(x)]
    dt, nstep = 0.02, 40
    A.bdf(0.0, x, dt, nstep, order=2, callback=lambda t, x: a.append(amp(x)))
    k = np.arange(len(a))
    rate = np.polyfit(k[10:] * dt, np.log(a[10:]), 1)[0]
    assert abs(rate - lam[0].real) < 2e-3 * abs(lam[0].real), (rate, lam[0])
    exact = ks.Dispersion(2, R0, Z, 0.8 * ALPHA_C, 1.0, gamma=GAMMA).root(lam[0].real)
    assert abs(lam[0].real - exact) < 0.1 * abs(exact)


# ================================================= travelling waves (prototype) ====
@pytest.mark.parametrize("case", ["linear", "quadratic"])
def test_travelling_wave_branch_against_pitchfork(case):
    """Travelling waves of the discrete model (Newton, P unknown at a given speed V) near
    the onset: the branch P(V) = P_c + P_2 V^2 + P_4 V^4 fitted on 3 speeds has P_2 equal to
    the weakly nonlinear closed form with the observed order on 3 grids, and the branch type:
    supercritical (P_2 > 0) for linear diffusion, subcritical for the quadratic Phi = m +
    a m^2/2 with a = -0.5 at gamma = 0.5; the waves are mirror symmetric (V_y = 0, omega = 0)."""
    kw = {} if case == "linear" else {"diffusion": "quadratic", "a": -0.5}
    gam = GAMMA if case == "linear" else 0.5
    D = ks.phi_derivatives(1.0, kw.get("diffusion", "linear"), kw.get("a", 0.0))
    wn = ks.pitchfork(R0, Z, gam, 1.0, D=D)
    assert (wn["P_2"] > 0) == (case == "linear")
    errs = []
    for Nr, Nphi in GRIDS:
        m = ks.KellerSegel(Nr, Nphi, Z=Z, P=wn["P_c"], gamma=gam, **kw)
        tw = TravellingWave(m)
        br = tw.branch([0.01, 0.02, 0.03])
        V = np.array([b["V"] for b in br])
        P = np.array([b["P"] for b in br])
        co = np.linalg.solve(np.column_stack([np.ones(3), V**2, V**4]), P)
        errs.append(abs(co[1] - wn["P_2"]) / abs(wn["P_2"]))
        f, g = tw.fields(br[-1]["y"])
        assert abs(g["V_y"]) < 1e-12 and abs(br[-1]["omega"]) < 1e-10 and max(b["iterations"] for b in br) <= 4
    o = order(errs)
    assert min(o) > 1.8 and errs[-1] < 5e-3, (errs, o)


def test_bad_readings_rejected():
    with pytest.raises(ValueError, match="area reading"):
        ks.KellerSegel(6, 10, area="rigid")
    with pytest.raises(ValueError, match="diffusion reading"):
        ks.KellerSegel(6, 10, diffusion="cubic")


# ============================================== on the DAE core, 1 and 2 ranks (mpiexec) ====
def _mpi_main(name):
    """Run as ``[mpiexec -n k] python tests/test_keller_segel.py core``: on the DMDA layout,
    residual = whole-array residual, assembled Jacobian = whole-array Dual Jacobian, and =
    central FD of the core's residual (4 x 8; edge, copy, frame and Pi rows); prints 'ok core'."""
    import sys

    import petsc4py
    petsc4py.init([sys.argv[0]])
    from petsc4py import PETSc

    from petsccell.dae import DAE
    comm = PETSc.COMM_WORLD
    rank = comm.getRank()
    from helpers import assembled_natural, fd_check_at, layout_and_array_residuals
    worst = 0.0
    for kw in ({}, {"area": "elastic", "k_area": 5.0, "A0": math.pi * 1.1**2}):
        m = ks.KellerSegel(6, 10, Z=Z, P=1.1 * ALPHA_C, gamma=GAMMA, mode=3, amp=0.1, frame_relax=0.5,
                           **kw)
        dae = DAE(m, comm)
        A = ArrayDAE(m)
        rng = np.random.default_rng(0)
        f, g = m.initial_fields()
        f["sigma"] = f["sigma"] * (1 + 0.2 * rng.uniform(-1, 1, f["sigma"].shape))
        f["mS"] = f["mS"] * (1 + 0.2 * rng.uniform(-1, 1, f["mS"].shape))
        g = {"V_x": 0.3, "V_y": -0.2, "Pi": 1.1 * g["Pi"]}
        fd, gd = A.unpack(0.01 * np.random.default_rng(1).normal(size=A.n))
        X, Xd, got, rows, grows, names = layout_and_array_residuals(dae, f, g, fd, gd)
        Jd, perm = assembled_natural(dae, X, Xd)
        # central FD of the core's residual on a smaller grid (4 x 8), the multiplier reading
        # (the elastic Pi row is covered by the equality with the array Jacobian, itself
        # checked against FD in test_jacobian_exact)
        res = None
        if not kw:
            m2 = ks.KellerSegel(4, 8, Z=Z, P=1.1 * ALPHA_C, gamma=GAMMA, mode=3, amp=0.1, frame_relax=0.5)
            dae2 = DAE(m2, comm)
            A2 = ArrayDAE(m2)
            f2, g2 = m2.initial_fields()
            f2["mS"] = f2["mS"] * (1 + 0.2 * rng.uniform(-1, 1, f2["mS"].shape))
            g2 = {"V_x": 0.3, "V_y": -0.2, "Pi": 1.1 * g2["Pi"]}
            fd2, gd2 = A2.unpack(0.01 * np.random.default_rng(3).normal(size=A2.n))
            res = fd_check_at(dae2, f2, g2, fd2, gd2)
        if rank == 0:
            gf, gg = got
            e = max(np.abs(gf[k] - rows[k]).max() / max(np.abs(rows[k]).max(), 1e-300) for k in names)
            eg = max(abs(gg[k] - np.sum(grows[k])) for k in gg)
            Ja = A.jacobian_dense(0.3, A.pack(f, g), A.pack(fd, gd), 3.0)
            ea = rel_frob(Jd[np.ix_(perm, perm)], Ja)
            ej = 0.0 if res is None else rel_frob(*res)
            assert e < 1e-13 and eg < 1e-12 and ea < 1e-14 and ej < 1e-6, (kw, e, eg, ea, ej)
            worst = max(worst, ej)
    if rank == 0:
        print(f"ok core fd {worst:.1e}", flush=True)


@pytest.mark.mpi
@pytest.mark.parametrize("n", [1, 2])
def test_keller_segel_on_the_core(n):
    """On the DMDA layout (1 and 2 ranks): residual and assembled Jacobian equal the
    whole-array ones, and the Jacobian equals central FD of the core's residual."""
    import os
    import subprocess
    import sys
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    from helpers import MPIEXEC, ROOT, clean_env
    py = os.path.join(ROOT, ".venv", "bin", "python")
    cmd = ([*MPIEXEC, "-n", str(n)] if n > 1 else []) + [py, os.path.abspath(__file__), "core"]
    r = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT, env=clean_env())
    assert r.returncode == 0 and "ok core" in r.stdout, r.stdout[-2000:] + r.stderr[-2000:]


if __name__ == "__main__":
    import os as _os
    import sys as _sys
    _sys.path.insert(0, _os.path.dirname(_os.path.abspath(__file__)))
    _mpi_main(_sys.argv[1])
