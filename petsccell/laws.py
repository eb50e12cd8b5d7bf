"""Constitutive laws of the Alt-Bock-Moehl model: pure numpy, no PETSc.

Every law returns ``(value, derivative)`` (partial derivatives for two-argument laws),
vectorized over numpy arrays.  ``P`` is a resolved parameter set (``petsccell.params``).
Equation labels refer to ../shared/paper/alt_bock_moehl_2010.tex.
Units: um, min, uM, Pa.
"""
from __future__ import annotations

import numpy as np


# ---- F-actin assembly: eqs. (Assembly), (BarbedEnds) --------------------------------
def barbed_ends(theta, P):
    """B(theta) = (eps + nu0 theta/(K_a/a_max + theta))/omega  [1]."""
    k = P.K_a / P.a_max
    B = (P.epsilon + P.nu0 * theta / (k + theta)) / P.omega
    dB = P.nu0 * k / (k + theta) ** 2 / P.omega
    return B, dB


def assembly(theta, P):
    """R(theta) = s_R (k_on a_g - k_off) B(theta) - r theta  [1/min].

    s_R = P.R_factor is the reading -cell_R_scale (1, 1/a_max or 1/a_max^2)."""
    B, dB = barbed_ends(theta, P)
    c = P.R_factor * (P.k_on * P.a_g - P.k_off)
    return c * B - P.r * theta, c * dB - P.r


# ---- stresses: eqs. (Stress), (Contraction), (Swelling), (ContractionTheta) --------------
def swelling(theta, P):
    """sigma(theta) = sigma0 |ln(1 - theta)|  [Pa], 0 <= theta < 1."""
    return -P.sigma0 * np.log1p(-theta), P.sigma0 / (1.0 - theta)


def contraction(theta, m_b, P):
    """psi(theta, m_b) = psi0 theta m_b  [Pa]  -> (psi, dpsi/dtheta, dpsi/dm_b)."""
    return P.psi0 * theta * m_b, P.psi0 * m_b, P.psi0 * theta


def contraction_exp(theta, P):
    """Simplified model, Sec. 4.3: psi = psi~0 theta^2 exp(-2 theta/theta_opt)  [Pa]."""
    e = np.exp(-2.0 * theta / P.theta_opt)
    return (P.psi0_tilde * theta**2 * e,
            P.psi0_tilde * (2.0 * theta - 2.0 * theta**2 / P.theta_opt) * e)


def contraction_hill(theta, P):
    """eq. (ContractionTheta) shape: psi = psi~0 theta^2/(1 + theta^2/theta_opt^2)  [Pa]."""
    q = 1.0 + (theta / P.theta_opt) ** 2
    return P.psi0_tilde * theta**2 / q, P.psi0_tilde * 2.0 * theta / q**2


def contraction_simplified(theta, P):
    """psi(theta) of the simplified model per the reading -cell_psi_form."""
    if P.readings["psi_form"] == "hill":
        return contraction_hill(theta, P)
    return contraction_exp(theta, P)


def stress_simplified(theta, P):
    """S(theta) = psi(theta) - sigma(theta)  [Pa] (eq. Stress with m_b slaved to theta)."""
    psi, dpsi = contraction_simplified(theta, P)
    sig, dsig = swelling(theta, P)
    return psi - sig, dpsi - dsig


# ---- myosin: eqs. (delta-m), (MyosinStar) ---------------------------------------------
def myosin_unbinding_quadratic(a, P):
    """delta_m(a) = delta_m0 (1 + a^2/a_opt^2)  [1/min] (eq. delta-m)."""
    return P.delta_m0 * (1.0 + (a / P.a_opt) ** 2), P.delta_m0 * 2.0 * a / P.a_opt**2


def myosin_unbinding_exp(a, P, sign=-1.0):
    """delta_m(a) = delta_m0 exp(sign 2a/a_opt)  [1/min] (Sec. 4.3: sign = -1 as printed;
    sign = +1 is the one consistent with psi ~ theta^2 exp(-2 theta/theta_opt))."""
    e = np.exp(sign * 2.0 * a / P.a_opt)
    return P.delta_m0 * e, P.delta_m0 * e * sign * 2.0 / P.a_opt


def myosin_bound_star(a, m_f, P, delta=myosin_unbinding_quadratic):
    """m_b* = alpha_m a m_f/delta_m(a)  [uM] (eq. MyosinStar) -> (m_b*, dm_b*/da)."""
    d, dd = delta(a, P)
    mb = P.alpha_m * a * m_f / d
    return mb, P.alpha_m * m_f * (d - a * dd) / d**2


# ---- tip laws (Sec. 3, Sec. 4.2 item 2) -------------------------------------------------
def tip_bound_actin(a, P):
    """a^B(a): the pseudo-equilibrium of Sec. 4.2,
    2 a^B = A - sqrt((A-a)^2 + 2(A+a)K^2/a + (K^2/a)^2) + K^2/a + a   [uM],
    i.e. the smaller root of x^2 - (A + a + q) x + A a = 0 with q = K^2/a.  Evaluated in the
    cancellation-free form x = 2 A a/(s + sqrt(s^2 - 4 A a)), s = A + a + q."""
    A, K2 = P.A, P.K**2
    q = K2 / a
    s = A + a + q
    root = np.sqrt(s * s - 4.0 * A * a)
    x = 2.0 * A * a / (s + root)
    dq = -K2 / a**2
    dx = ((1.0 + dq) * x - A) / (2.0 * x - s)      # implicit differentiation
    return x, dx


def tip_clamp_actin(a, P):
    """a^c = ac_ratio a^B  [uM]."""
    aB, daB = tip_bound_actin(a, P)
    return P.ac_ratio * aB, P.ac_ratio * daB


def tip_free_ends(a, P):
    """a^f = alpha0_f Arp0 a^F/(K_a + a^F), a^F = a - a^B  [uM]."""
    aB, daB = tip_bound_actin(a, P)
    aF, daF = a - aB, 1.0 - daB
    c = P.alpha0_f * P.Arp0
    return c * aF / (P.K_a + aF), c * P.K_a / (P.K_a + aF) ** 2 * daF


def ratchet_pressure(a, P):
    """p^f = pi0^f a^f  [Pa] (eq. Ratchet)."""
    af, daf = tip_free_ends(a, P)
    return P.pi0_f * af, P.pi0_f * daf


def clamp_pressure(a, P):
    """p^c = pi0^c a^c  [Pa] (eq. Ratchet2)."""
    ac, dac = tip_clamp_actin(a, P)
    return P.pi0_c * ac, P.pi0_c * dac


def tip_resistance(m_b, P):
    """mu_Gamma(m_b) = mu_Gamma0 (1 + mu_Gamma_mb m_b)  [Pa min/um] (Sec. 4.2 item 2)."""
    return P.mu_Gamma0 * (1.0 + P.mu_Gamma_mb * m_b), P.mu_Gamma0 * P.mu_Gamma_mb * np.ones_like(m_b)


# ---- integrins: Bell factors of eqs. (dtca)-(dtcsa) ---------------------------------------
def smooth_abs(x, eps):
    """|x| (eps = 0) or sqrt(x^2 + eps^2) - eps, and its derivative (sign(0) = 0)."""
    if eps > 0.0:
        s = np.sqrt(x * x + eps * eps)
        return s - eps, x / s
    return np.abs(x), np.sign(x)


def bell(F, rho, eps=0.0):
    """exp(rho |F|) and its derivative with respect to F."""
    a, da = smooth_abs(F, eps)
    e = np.exp(rho * a)
    return e, rho * da * e


def integrin_kinetics(c_f, c_a, c_s, c_sa, a, F_c, P):
    """Reaction terms of eqs. (dtcf)-(dtcsa) [1/(um^2 min)] and their partial derivatives.

    Returns (K, dK) with K = (K_f, K_a, K_s, K_sa) and dK[i] a dict of partials of K_i with
    respect to 'c_f', 'c_a', 'c_s', 'c_sa', 'a', 'F'."""
    eb, deb = bell(F_c, P.rho_beta, P.bell_eps)
    eg, deg = bell(F_c, P.rho_gamma, P.bell_eps)
    bm, gm = P.beta0_minus * eb, P.gamma0_minus * eg           # loaded off-rates
    dbm, dgm = P.beta0_minus * deb, P.gamma0_minus * deg
    dp, bp = P.delta0_plus, P.beta0_plus
    Kf = P.alpha_minus * c_s + P.delta_minus * c_a - (dp * a + P.alpha_plus) * c_f
    Ka = dp * a * c_f - (P.delta_minus + P.gamma_plus) * c_a + gm * c_sa
    Ks = P.alpha_plus * c_f - (P.alpha_minus + bp * a) * c_s + bm * c_sa
    Ksa = P.gamma_plus * c_a + bp * a * c_s - (bm + gm) * c_sa
    z = np.zeros_like(c_f)
    dKf = {"c_f": -(dp * a + P.alpha_plus) + z, "c_a": P.delta_minus + z, "c_s": P.alpha_minus + z,
           "c_sa": z, "a": -dp * c_f, "F": z}
    dKa = {"c_f": dp * a, "c_a": -(P.delta_minus + P.gamma_plus) + z, "c_s": z, "c_sa": gm,
           "a": dp * c_f, "F": dgm * c_sa}
    dKs = {"c_f": P.alpha_plus + z, "c_a": z, "c_s": -(P.alpha_minus + bp * a), "c_sa": bm,
           "a": -bp * c_s, "F": dbm * c_sa}
    dKsa = {"c_f": z, "c_a": P.gamma_plus + z, "c_s": bp * a, "c_sa": -(bm + gm),
            "a": bp * c_s, "F": -(dbm + dgm) * c_sa}
    return (Kf, Ka, Ks, Ksa), (dKf, dKa, dKs, dKsa)


def integrin_equilibrium(a, P, c_f=None):
    """Homogeneous, unloaded (F_c = 0) equilibrium of the integrin kinetics with c_f = c_f0:
    solves K_a = K_s = K_sa = 0 for (c_a, c_s, c_sa) [1/um^2] (K_f = 0 then follows, since
    the four reaction terms sum to zero)."""
    c_f = P.c_f0 if c_f is None else c_f
    dp, bp = P.delta0_plus, P.beta0_plus
    M = np.array([[-(P.delta_minus + P.gamma_plus), 0.0, P.gamma0_minus],
                  [0.0, -(P.alpha_minus + bp * a), P.beta0_minus],
                  [P.gamma_plus, bp * a, -(P.beta0_minus + P.gamma0_minus)]])
    rhs = -np.array([dp * a * c_f, P.alpha_plus * c_f, 0.0])
    c_a, c_s, c_sa = np.linalg.solve(M, rhs)
    return c_f, c_a, c_s, c_sa


def assembly_equilibrium(P, lo=1e-9, hi=1.0 - 1e-9):
    """The zero theta* of R in (0, 1) with R' < 0 (bisection then Newton); raises ValueError
    if R has no sign change in (0, 1) (e.g. -cell_R_scale printed)."""
    f = lambda t: assembly(t, P)[0]
    if not (f(lo) > 0.0 > f(hi)):
        raise ValueError("R(theta) has no stable zero in (0,1) with these parameters/readings "
                         f"(R(0+) = {f(lo):.3g}/min, R(1-) = {f(hi):.3g}/min)")
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if f(mid) > 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo < 1e-15:
            break
    t = 0.5 * (lo + hi)
    for _ in range(3):
        R, dR = assembly(t, P)
        t -= R / dR
    return float(t)
