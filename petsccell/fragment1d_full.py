r"""The full 1-D fragment of fixed length L in its own frame (Sec. 4.2 of the paper).

Unknowns: cells theta, m_f, m_b, c_f, c_a, c_s, c_sa, p; faces v~ (network velocity
relative to the cell); global v_b.  Cell frame y in [0, L]; the left tip is y = 0.

Bulk (W~ = theta v~ + (1 - theta) w~ = 0 from volume conservation and the two tip
kinematic conditions, so w~ = -theta v~/(1 - theta)):
  theta_t + (theta v~)_y = R(theta)                                    (MassBalance)
  m_f,t = (D_m m_f,y - m_f w~)_y - alpha_m a m_f + delta_m(a) m_b - P(y,t)   (dtmf)
  m_b,t + (m_b v~)_y = alpha_m a m_f - delta_m(a) m_b + P(y,t)          (dtmb)
  integrins as in the simplified model, v_c = kappa v~ + v_b          (dtcf)-(dtcsa)
  0 = (mu theta v~_y)_y + (S - p)_y - Phi0 c_sa theta v_c,  S = psi0 theta m_b - sigma(theta)  (Stokes)
  p_y = varphi theta v~/(1 - theta)                                     (Darcy)
with the pulse P = alpha_m^+ chi(y in [0, w L]) chi(t in pulse) m_f.

Tips (V = inward relative F-actin velocity: V_0 = v~(0), V_L = -v~(L)):
  network stress - p = -tau at both tips         (Neumann_v with ExtPressure_a/s)
  min(V, r V - D) = 0  (complementarity, exact)  (Dirichlet_p where V > 0, V = 0 else)
    r = mu_Gamma(m_b)(a^B - a^c) a_max,  D = p^f + p^c + (1 - theta) p + sigma - (1 - theta + theta kappa_Gamma) tau
  tau_R - tau_L = s Phi_u L v_b, min(tau_L, tau_R) = tau0   (s = +1: ZeroForce; -1: as printed)
  zero flux of m_f; zero inflow of m_b, c_a; inflow theta_in V of F-actin; c_f = c_f0.

Discrete system (square): Stokes on the dual cells of the interior faces and on the two
half cells at the tips (their outer stress is -tau); Darcy on the interior faces; the
complementarity rows at the tips.  The right half-cell row is replaced by the integral
force balance  sum_faces w_j Phi_j v_c,j + s Phi_u L v_b = 0  (the v_b row), which is
the exact discrete sum of all Stokes rows -- an invertible row operation, so the system
is equivalent and the force balance holds to round-off.  Slots (chosen so that no
diagonal entry vanishes, PETSc's LU does not pivot): v at points 0 and N = the tip
complementarity rows, p at point 0 = left half cell, p at points 1..N-1 = Darcy on face j,
p at point N = inert.
"""
from __future__ import annotations

import numpy as np

from . import ad, laws
from .ad import lift, where
from .ad import minimum
from .fields import Conserved, Field
from .fragment1d import INTEGRINS, THETA, V_SCALE, VELOCITY, Fragment1D


class FullFragment(Fragment1D):
    """Sec. 4.2: the full model with myosin, two-phase flow and tip polymerization."""

    name = "full"

    def __init__(self, P):
        super().__init__(P)
        star = P.readings["myosin"] == "star"
        kind_m = "algebraic" if star else "differential"
        self.FIELDS = (
            THETA,
            Field("m_f", "uM", "free myosin-II", kind=kind_m, split="myosin"),
            Field("m_b", "uM", "F-actin bound myosin-II", kind=kind_m, split="myosin"),
            *INTEGRINS, VELOCITY,
            Field("p", "Pa", "effective hydrostatic pressure", kind="algebraic", split="flow"),
        )
        self.eq = self.homogeneous_equilibrium(P)
        self.s_force = 1.0 if P.readings["force_sign"] == "zeroforce" else -1.0

    def conserved_quantities(self):
        """Total myosin int (m_f + m_b): zero flux of m_f, zero inflow of m_b (dynamic myosin)."""
        if self.P.readings["myosin"] == "dynamic":
            return (Conserved("myosin", ("m_f", "m_b"), "m_f", "uM um"),)
        return ()

    # ---------------------------------------------------------- equilibrium ----
    @staticmethod
    def homogeneous_equilibrium(P):
        th = laws.assembly_equilibrium(P)
        a = P.a_max * th
        cf, ca, cs, csa = laws.integrin_equilibrium(a, P)
        mb, _ = laws.myosin_bound_star(a, P.m_f0, P)
        return {"theta": th, "m_f": P.m_f0, "m_b": float(mb), "c_f": cf, "c_a": ca, "c_s": cs,
                "c_sa": csa, "v": 0.0, "p": 0.0, "v_b": 0.0}

    def field_scales(self):
        e, P = self.eq, self.P
        c = max(P.c_f0, 1e-12)
        return {"theta": e["theta"], "m_f": max(P.m_f0, 1e-12), "m_b": max(e["m_b"], 1e-12),
                "c_f": c, "c_a": max(e["c_a"], c), "c_s": max(e["c_s"], c), "c_sa": max(e["c_sa"], c),
                "v": V_SCALE, "p": max(P.tau0, 1.0), "v_b": V_SCALE}

    def breakpoints(self):
        P = self.P
        b = super().breakpoints()
        if P.pulse_rate > 0:
            b += [P.pulse_start, P.pulse_start + P.pulse_duration]
        return b

    # ---------------------------------------------------------- tip laws ----
    def tip_balance(self, th_cell, V, p_tip, mb_cell, tau, stim=0.0):
        """Complementarity of one tip: min(V/V_s, (r V - D)/G_s) and the pieces (values)."""
        P = self.P
        th_t = th_cell if P.readings["tip_law_theta"] == "cell" else P.theta_in
        a_t = P.a_max * th_t
        pf = lift(laws.ratchet_pressure(ad.value(a_t), P), a_t)
        pc = lift(laws.clamp_pressure(ad.value(a_t), P), a_t)
        aB = lift(laws.tip_bound_actin(ad.value(a_t), P), a_t)
        mb_t = mb_cell if P.readings["tip_resistance"] == "cell" else 0.0 * mb_cell
        muG = lift(laws.tip_resistance(ad.value(mb_t), P), mb_t)
        amax = P.a_max if P.readings["tip_resistance_units"] == "literal" else 1.0
        r = muG * (1.0 - P.ac_ratio) * aB * amax
        sig = lift(laws.swelling(ad.value(th_t), P), th_t)
        D = (1.0 + stim) * (pf + pc) + (1.0 - th_t) * p_tip + sig - (1.0 - th_t + th_t * P.kappa_Gamma) * tau
        G = r * V - D
        Gs = max(P.tau0, 1.0)
        return minimum(V / V_SCALE, G / Gs), (ad.value(pf), ad.value(pc), ad.value(r), ad.value(D))

    def tensions(self, vb):
        """tau_L, tau_R with tau_R - tau_L = s Phi_u L v_b and min = tau0 (Sec. 4.2 item 3)."""
        P = self.P
        dv = P.Phi_u * P.L * vb
        return P.tau0 + ad.pos(-self.s_force * dv), P.tau0 + ad.pos(self.s_force * dv)

    def pulse(self, t, U):
        """alpha_m^+ chi(y) chi(t) on the owned cells [1/min]."""
        P = self.P
        if P.pulse_rate <= 0 or not (P.pulse_start <= t < P.pulse_start + P.pulse_duration):
            return 0.0
        xc = (U.index[0] + 0.5) * P.h
        return P.pulse_rate * (xc < P.pulse_width * P.L)

    # ------------------------------------------------------------- residual ----
    def residual(self, t, U, Ud):
        P, sc, m = self.P, self.field_scales(), self.masks(U)
        h, kap = P.h, P.kappa
        C = U.C
        th, thm, thp = C("theta"), C("theta", -1), C("theta", 1)
        v0, v1, vm = C("v"), C("v", 1), C("v", -1)
        p0, pm = C("p"), C("p", -1)
        mf, mb = C("m_f"), C("m_b")
        vb = U.G("v_b")
        a = P.a_max * th
        g0 = th / (1.0 - th)                      # theta/(1 - theta) on the cell
        gm = thm / (1.0 - thm)
        rows = {}

        # --- F-actin: inflow theta_in V at a polymerizing tip (reading tip_theta)
        R = lift(laws.assembly(ad.value(th), P), th)
        out_th = P.theta_in if P.readings["tip_theta"] == "fixed" else th
        div = self.divergence(th, thm, thp, v0, v1, m, outside=out_th)
        rows["theta"] = (Ud.C("theta") + div - R) / sc["theta"]

        # --- myosin
        if P.readings["myosin"] == "star":
            mbs = lift(laws.myosin_bound_star(ad.value(a), P.m_f0, P), a)
            rows["m_f"] = (mf - P.m_f0) / sc["m_f"]
            rows["m_b"] = (mb - mbs) / sc["m_b"]
        else:
            dm = lift(laws.myosin_unbinding_quadratic(ad.value(a), P), a)
            react = P.alpha_m * a * mf - dm * mb + self.pulse(t, U) * mf
            # free myosin: zero total flux at the tips; cytosol velocity w~ = -theta v~/(1-theta)
            w0 = -0.5 * (g0 + gm) * v0
            w1 = -0.5 * (g0 + thp / (1.0 - thp)) * v1
            jl = -P.D_m * (mf - C("m_f", -1)) / h + ad.upwind_flux(w0, C("m_f", -1), mf, P.upwind_eps)
            jr = -P.D_m * (C("m_f", 1) - mf) / h + ad.upwind_flux(w1, mf, C("m_f", 1), P.upwind_eps)
            jl = where(m["left"], 0.0, jl)
            jr = where(m["last_cell"], 0.0, jr)
            rows["m_f"] = (Ud.C("m_f") + (jr - jl) / h + react) / sc["m_f"]
            divb = self.divergence(mb, C("m_b", -1), C("m_b", 1), v0, v1, m, outside=0.0)
            rows["m_b"] = (Ud.C("m_b") + divb - react) / sc["m_b"]

        # --- integrins
        vc_cell = kap * 0.5 * (v0 + v1) + vb
        rows.update(self.integrin_rows(U, Ud, m, vc_cell, sc, (kap * v0, kap * v1), -vb))

        # --- stresses at cell centres j and j-1: Sigma = mu theta v~_y + S - p
        def stress(thx, mbx, vl, vr, px):
            psi = P.psi0 * thx * mbx
            sig = lift(laws.swelling(ad.value(thx), P), thx)
            return P.mu * thx * (vr - vl) / h + psi - sig - px
        Sig0 = stress(th, mb, v0, v1, p0)
        Sigm = stress(thm, C("m_b", -1), vm, v0, pm)
        Phi = self.face_friction(U, m)
        vc_face = kap * v0 + vb
        tauL, tauR = self.tensions(vb)

        dscale = P.mu * sc["theta"] / h * sc["v"]          # a stress [Pa]
        stokes = (Sig0 - Sigm - h * Phi * vc_face) / dscale
        left_half = (Sig0 + tauL - 0.5 * h * Phi * vc_face) / dscale
        # right tip: complementarity with V_R = -v~_N (uses cell N-1 = offset -1)
        pR = pm + 0.5 * h * P.varphi * gm * v0
        compR, _ = self.tip_balance(thm, -v0, pR, C("m_b", -1), tauR)
        pL = p0 - 0.5 * h * P.varphi * g0 * v0
        compL, _ = self.tip_balance(th, v0, pL, mb, tauL, stim=P.stim_poly)
        # slots chosen so that the diagonal never vanishes (PETSc's LU does not pivot): the
        # complementarity rows sit in the v~ slots of the tip faces (active: v~ = 0), the
        # left half cell (which holds -p_0) in the p slot of cell 0
        rows["v"] = where(m["left"], compL, where(m["right"], compR, stokes))

        # --- pressure rows: left half cell, Darcy on the interior faces (point N: unused slot)
        pscale = sc["p"]
        darcy = ((p0 - pm) - h * P.varphi * 0.5 * (g0 + gm) * v0) / pscale
        rows["p"] = where(m["left"], left_half, darcy)

        # --- v_b: integral force balance (= sum of all Stokes rows)
        wts = self.trapezoid_weights(m)
        gscale = P.L * (P.Phi0 * sc["c_sa"] * sc["theta"] + P.Phi_u) * sc["v"]
        fb = wts * Phi * vc_face + np.where(m["right"], self.s_force * P.Phi_u * P.L, 0.0) * vb
        return rows, {"v_b": fb / gscale}

    # ------------------------------------------------------------ diagnostics ----
    def membrane_force(self, g):
        return self.s_force * self.P.Phi_u * self.P.L * g["v_b"]

    def diagnostic_layout(self):
        d = super().diagnostic_layout()
        for side in ("left", "right"):
            for k, u in (("V", "um/min"), ("tau", "Pa"), ("p_poly", "Pa"), ("drive", "Pa"),
                         ("resistance", "Pa min/um"), ("theta", "1")):
                d[f"tips/{k}_{side}"] = ((), u)
        d["diagnostics/myosin_total"] = ((), "uM um")
        return d

    def diagnostics(self, f, g):
        """Base diagnostics plus the tip state (V, tension, p^f + p^c, drive D, resistance r)
        and the total myosin int (m_f + m_b)."""
        d = super().diagnostics(f, g)
        P = self.P
        th, mb, p, v = f["theta"], f["m_b"], f["p"], f["v"]
        tauL, tauR = self.tensions(g["v_b"])
        gL, gR = th[0] / (1 - th[0]), th[-1] / (1 - th[-1])
        for side, thc, V, ptip, mbc, tau in (
                ("left", th[0], v[0], p[0] - 0.5 * P.h * P.varphi * gL * v[0], mb[0], tauL),
                ("right", th[-1], -v[-1], p[-1] + 0.5 * P.h * P.varphi * gR * v[-1], mb[-1], tauR)):
            stim = P.stim_poly if side == "left" else 0.0
            _, (pf, pc, r, D) = self.tip_balance(np.array([thc]), np.array([V]), np.array([ptip]),
                                                 np.array([mbc]), tau, stim=stim)
            d[f"tips/V_{side}"] = V
            d[f"tips/tau_{side}"] = tau
            one = lambda x: float(np.ravel(x)[0])
            d[f"tips/p_poly_{side}"] = (1 + stim) * one(pf + pc)
            d[f"tips/drive_{side}"] = one(D)
            d[f"tips/resistance_{side}"] = one(r)
            d[f"tips/theta_{side}"] = thc
        d["diagnostics/myosin_total"] = np.sum(P.h * (f["m_f"] + f["m_b"]))
        return d
