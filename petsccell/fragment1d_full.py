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

from types import SimpleNamespace

import numpy as np

from .ad import where
from .blocks import actin, integrins, myosin, stress, tips
from .fields import Field
from .fragment1d import INTEGRINS, THETA, V_SCALE, VELOCITY, Fragment1D

TIPS = SimpleNamespace(PARAMS=tips.PARAMS_1D, READINGS=tips.READINGS_1D)


class FullFragment(Fragment1D):
    """Sec. 4.2: the full model with myosin, two-phase flow and tip polymerization."""

    name = "full"
    BLOCKS = (actin, integrins, myosin, TIPS)
    PARAMS = Fragment1D.PARAMS + stress.PARAMS + ("varphi", "pulse_rate", "pulse_start", "pulse_duration",
                                                  "pulse_width", "stim_poly")
    READINGS = ("tip_theta", "pulse_region")
    STRESS_READING = "stress_scale"

    def __init__(self, P):
        super().__init__(P)
        P = self.P
        self.FIELDS = (THETA, *myosin.fields(P), *INTEGRINS, VELOCITY,
                       Field("p", "Pa", "effective hydrostatic pressure", kind="algebraic", split="flow"))
        self.eq = self.homogeneous_equilibrium(P)
        self.s_force = tips.force_sign(P)

    def conserved_quantities(self):
        """Total myosin int (m_f + m_b): zero flux of m_f, zero inflow of m_b (dynamic myosin)."""
        if self.P.readings["myosin"] == "dynamic":
            return (myosin.TOTAL,)
        return ()

    # ---------------------------------------------------------- equilibrium ----
    @staticmethod
    def homogeneous_equilibrium(P):
        th = actin.equilibrium(P)
        a = P.a_max * th
        return {"theta": th, **myosin.equilibrium(P, a), **integrins.equilibrium(P, a), "v": 0.0, "p": 0.0,
                "v_b": 0.0}

    def field_scales(self):
        e, P = self.eq, self.P
        return {"theta": e["theta"], **myosin.scales(P, e), **integrins.scales(P, e),
                "v": V_SCALE, "p": max(P.tau0, 1.0), "v_b": V_SCALE}

    def breakpoints(self):
        P = self.P
        b = super().breakpoints()
        if P.pulse_rate > 0:
            b += [P.pulse_start, P.pulse_start + P.pulse_duration]
        return b

    def pulse(self, t, U):
        """alpha_m^+ chi(y) chi(t) on the owned cells [1/min]."""
        P = self.P
        if P.pulse_rate <= 0 or not (P.pulse_start <= t < P.pulse_start + P.pulse_duration):
            return 0.0
        xc = (U.index[0] + 0.5) * P.h
        return P.pulse_rate * (xc < P.pulse_width * P.L)

    # ------------------------------------------------------------- residual ----
    def residual(self, t, U, Ud):
        P, sc = self.P, self.field_scales()
        ops = self.stencil(U, Ud)
        h, kap = P.h, P.kappa
        C = U.C
        th, thm, thp = C("theta"), C("theta", -1), C("theta", 1)
        v0, v1, vm = C("v"), C("v", 1), C("v", -1)
        p0, pm = C("p"), C("p", -1)
        mb = C("m_b")
        vb = U.G("v_b")
        a = P.a_max * th
        g0 = th / (1.0 - th)                      # theta/(1 - theta) on the cell
        gm = thm / (1.0 - thm)
        vf = ops.face_field("v")
        eps = P.upwind_eps

        # --- F-actin: inflow theta_in V at a polymerizing tip (reading tip_theta)
        out_th = P.theta_in if P.readings["tip_theta"] == "fixed" else th
        rows = {"theta": actin.row(ops, P, sc["theta"], vf, out_th, eps)}

        # --- myosin: m_f carried by the cytosol w~ = -theta v~/(1 - theta) (face means)
        gp = thp / (1.0 - thp)
        w_cyt = lambda f: -0.5 * (g0 + gm) * v0 if f[1] == 0 else -0.5 * (g0 + gp) * v1
        rows.update(myosin.rows(ops, P, sc, a, w_cyt, vf, self.pulse(t, U), eps))

        # --- integrins
        vc_cell = kap * 0.5 * (v0 + v1) + vb
        rows.update(self.integrin_rows(ops, U, Ud, sc, vc_cell, lambda f: kap * vf(f), lambda f: -vb))

        # --- stresses at cell centres j and j-1: Sigma = mu theta v~_y + S - p
        def stress_at(thx, mbx, vl, vr, px):
            return P.mu * thx * (vr - vl) / h + stress.contraction(thx, mbx, P) - stress.swelling(thx, P) - px
        Sig0 = stress_at(th, mb, v0, v1, p0)
        Sigm = stress_at(thm, C("m_b", -1), vm, v0, pm)
        Phi = self.face_friction(ops, U)
        vc_face = kap * v0 + vb
        tauL, tauR = tips.tensions(vb, P)

        dscale = P.mu * sc["theta"] / h * sc["v"]          # a stress [Pa]
        stokes = (Sig0 - Sigm - h * Phi * vc_face) / dscale
        left_half = (Sig0 + tauL - 0.5 * h * Phi * vc_face) / dscale
        # right tip: complementarity with V_R = -v~_N (uses cell N-1 = offset -1)
        pR = pm + 0.5 * h * P.varphi * gm * v0
        compR, _ = tips.tip_balance(thm, -v0, pR, C("m_b", -1), tauR, P)
        pL = p0 - 0.5 * h * P.varphi * g0 * v0
        compL, _ = tips.tip_balance(th, v0, pL, mb, tauL, P, stim=P.stim_poly)
        # slots chosen so that the diagonal never vanishes (PETSc's LU does not pivot): the
        # complementarity rows sit in the v~ slots of the tip faces (active: v~ = 0), the
        # left half cell (which holds -p_0) in the p slot of cell 0
        rows["v"] = where(ops.left, compL, where(ops.right, compR, stokes))

        # --- pressure rows: left half cell, Darcy on the interior faces (point N: unused slot)
        pscale = sc["p"]
        darcy = ((p0 - pm) - h * P.varphi * 0.5 * (g0 + gm) * v0) / pscale
        rows["p"] = where(ops.left, left_half, darcy)

        # --- v_b: integral force balance (= sum of all Stokes rows)
        gscale = P.L * (P.Phi0 * sc["c_sa"] * sc["theta"] + P.Phi_u) * sc["v"]
        fb = ops.trapezoid() * Phi * vc_face + np.where(ops.right, self.s_force * P.Phi_u * P.L, 0.0) * vb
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
        tauL, tauR = tips.tensions(np.asarray(g["v_b"], dtype=float), P)
        th0, th1 = th[..., 0], th[..., -1]
        gL, gR = th0 / (1 - th0), th1 / (1 - th1)
        # both tips in one evaluation of the (elementwise) tip law: left, right on the last axis
        thc = np.stack([th0, th1], axis=-1)
        V = np.stack([v[..., 0], -v[..., -1]], axis=-1)
        ptip = np.stack([p[..., 0] - 0.5 * P.h * P.varphi * gL * v[..., 0],
                         p[..., -1] + 0.5 * P.h * P.varphi * gR * v[..., -1]], axis=-1)
        stim = np.array([P.stim_poly, 0.0])
        tau = np.stack(np.broadcast_arrays(tauL, tauR), axis=-1) * 1.0
        _, (pf, pc, r, D) = tips.tip_balance(thc, V, ptip, np.stack([mb[..., 0], mb[..., -1]], axis=-1), tau, P,
                                             stim=stim)
        pp = (1 + stim) * (pf + pc)
        one = float if thc.ndim == 1 else (lambda a: a)       # a record: floats; records: arrays
        for i, side in enumerate(("left", "right")):
            d[f"tips/V_{side}"] = one(V[..., i])
            d[f"tips/tau_{side}"] = one(tau[..., i])
            d[f"tips/p_poly_{side}"] = one(pp[..., i])
            d[f"tips/drive_{side}"] = one(D[..., i])
            d[f"tips/resistance_{side}"] = one(r[..., i])
            d[f"tips/theta_{side}"] = one(thc[..., i])
        d["diagnostics/myosin_total"] = np.sum(P.h * (f["m_f"] + f["m_b"]), axis=-1)
        return d
