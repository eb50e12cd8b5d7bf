r"""The full model of Sec. 3 on the 2-D polar map: the 2-D cell with myosin kinetics, tip
polymerization and the integrin reservoir (``-cell_model cell2d_full``).

Sec. 4.1 simplifies the model of Sec. 3 in two ways that the paper itself names as the
reason it could not reproduce the long-time stability of circular fragments: the free
myosin is held at m_f0 with m_b at its pseudo-equilibrium, and there is no active
polymerization at the edge.  This model removes both, on the same map, edge unknown,
frame and drivers as ``cell2d`` (``petsccell.cell2d.Cell2D``, whose flow, integrin, frame
and output rows it shares):

  (A theta)' + fluxes(theta (v - V - x_t)) = A R~(theta)        inflow theta_e V at the edge
  (A m_f)' + fluxes(m_f (w - V - x_t)) = D_m sum grad m_f . n - A (alpha_m a m_f - delta_m(a) m_b)
  (A m_b)' + fluxes(m_b (v - V - x_t)) = A (alpha_m a m_f - delta_m(a) m_b)        zero inflow
  integrins as in cell2d (u = 0: v_c = kappa v), c_f = c_f0 at the edge
  Stokes  sum_faces (mu theta E(v) + (psi0 theta m_b - sigma(theta) - p) I) n = A Phi0 c_sa theta kappa v
  Laplace sum_faces (v - k grad p) . n = 0,  w = v - grad p/(varphi theta) (Darcy)
with zero total flux of m_f through the edge: int (m_f + m_b) dA is conserved exactly.

Edge (column j, outer face, polygon normal N_j), per point:
  total traction -P_Gamma N_j (Neumann_v: theta P_a + (1 - theta) P_s = tau_Gamma whatever
  P_poly, eqs. ExtPressure_a/_s; zero tangential traction), NormalFlow for S_j', and the
  complementarity min(V/V_s, G/G_s) = 0 with V = -k grad p . N/|N| (InwardVelocity,
  NormalGradient) and
    sticky points (T_n <= T_thr, reading disruption; every point for 'none'):
      G = r V - D, D = p^f + p^c + (1 - theta)(p_b - P_Gamma) + sigma - theta kappa_Gamma P_Gamma,
      r = mu_Gamma(m_b)(a^B - a^c) a_max: the 1-D tip law (eqs. Ratchet, Ratchet2,
      Polymerization, Dirichlet_p with ExtPressure_s = PolyNeumann_v), inflow theta_in V
      (reading tip_theta);
    non-sticky points (the network torn off the membrane, T_n > T_thr):
      G = -D_0 (D without p^f + p^c: no polymerization at a disrupted point), inflow theta = 0
      (ThetaZero).
  T_n = p_b + sigma - P_Gamma the normal network tension.
Reading tip2d = off: no active polymerization (p^f = p^c = 0, Sec. 4.1 item 2): the edge law
and the zero inflow of cell2d at every point.  The membrane sticks to the substrate (u = 0,
Sec. 4.1 item 1; the second choice of Sec. 3, eq. MembraneFlow, is not built: docs/cell2d.md).
"""
from __future__ import annotations

from types import SimpleNamespace

import numpy as np

from . import ad, laws
from .ad import lift, minimum, where
from .blocks import V_SCALE, actin, integrins, myosin, stress, tips
from .blocks.actin import THETA
from .cell2d import FLOW, Cell2D
from .fields import Conserved, Field, Observable
from .polar import EDGE_S

EDGE_FULL = SimpleNamespace(PARAMS=tips.PARAMS_2D + tips.PARAMS_POLY,
                            READINGS=tips.READINGS_2D + tips.READINGS_POLY + ("tip_theta",))


class Cell2DFull(Cell2D):
    """Sec. 3 in 2-D: myosin kinetics, tip polymerization, integrins, on the polar map."""

    name = "cell2d_full"
    FIELDS = (THETA, *myosin.CONTENT_FIELDS, *integrins.FIELDS, *FLOW,
              Field("psi", "Pa", "contractile stress psi0 theta m_b (smoothed over l_m: -cell_myosin2d)",
                    kind="algebraic", split="myosin"),
              EDGE_S)
    OBSERVABLES = Cell2D.OBSERVABLES + (
        Observable("myosin_total", "uM um^2", "int (m_f + m_b) dA (conserved)"),
        Observable("sticky_fraction", "1", "share of the edge points where the network is attached"),
        Observable("V_in_max", "um/min", "largest inward relative F-actin speed at the edge"))
    BLOCKS = (actin, integrins, myosin, EDGE_FULL)
    PARAMS = (stress.PARAMS + ("varphi", "R_cell", "Nr", "Nphi", "grade_r", "theta_floor", "frame_relax", "starshape_min",
                               "noise_amp", "noise_dt", "noise_n", "noise_m", "seed", "perturb_sym", "upwind_eps",
                               "l_m", "edge_drag", "pulse_rate", "pulse_start", "pulse_duration", "pulse_x0",
                               "pulse_poly"))
    READINGS = ("rate_sym", "noise2d", "tip2d", "myosin2d", "psi_edge2d", "integrin_init2d")
    PANELS = ("theta", "c_sa", "myosin/m_b")
    CONSERVED = (Conserved("myosin", ("Sm_f", "Sm_b"), "Sm_f", "uM um^2"),)
    CONTENTS = myosin.CONTENTS

    def __init__(self, P):
        super().__init__(P)
        P, e = self.P, self.eq
        th = e["theta"]
        psi = P.psi0 * th * e["m_b"]
        sig = float(laws.swelling(th, P)[0])
        self.p_scale = max(P.tau_Gamma, psi + sig, 1e-6)
        self.sc["psi"] = max(psi, 1e-12)
        ms = myosin.scales(P, e)
        self.sc.update(ms, p=self.p_scale, pb=self.p_scale)
        self.sc.update({self.CONTENTS[k]: self.sc["S"] * v for k, v in ms.items()})

    def conserved_quantities(self):
        return self.CONSERVED

    def weights(self, U):
        """Weights of the conserved (content) unknowns S m: the total is sum 2 rho drho dphi
        (S m) (the cell area over S), so int (m_f + m_b) dA is the weighted sum."""
        st = self.stencil(U)
        return st.area_weight() * np.ones(st.rho0.shape)

    @staticmethod
    def homogeneous_equilibrium(P):
        th = actin.equilibrium(P)
        a = P.a_max * th
        return {"theta": th, **myosin.equilibrium(P, a), **integrins.equilibrium(P, a)}

    def bulk_matrix(self, k):
        """The linearization of the homogeneous state in the continuum for a plane wave
        exp(i k.x + lambda t) (k in 1/um; longitudinal flow; the integrins held):
        lambda (d theta, d m_f, d m_b) = M(k) (d theta, d m_f, d m_b) with
            v^ = i k dS/Gamma,  Gamma = c_E mu theta k^2 + Phi0 kappa c_sa theta + varphi theta/(1 - theta),
            dS = psi0 (m_b d theta + theta d m_b) - sigma' d theta,  w = -theta v/(1 - theta),
        reactions r = alpha_m a m_f - delta_m(a) m_b linearized (a = a_max theta).  Returns M,
        shape k.shape + (3, 3)."""
        P, e = self.P, self.eq
        th, mf, mb = e["theta"], e["m_f"], e["m_b"]
        a = P.a_max * th
        dR = laws.assembly(th, P)[1]
        dsig = laws.swelling(th, P)[1]
        dm, ddm = laws.myosin_unbinding_quadratic(a, P)
        cE = 1.0 if self.sym == "half" else 2.0
        k2 = np.asarray(k, dtype=float)[..., None] ** 2
        Gam = cE * P.mu * th * k2 + P.Phi0 * P.kappa * e["c_sa"] * th + P.varphi * th / (1.0 - th)
        # div(c v) for each transported quantity c: c i k v^ = -c k^2 dS/Gamma
        sm = 1.0 / (1.0 + self.l_m2 * k2[..., 0])          # the smoothed contractility
        dS = np.stack([sm * P.psi0 * mb - dsig, 0.0 * k2[..., 0], sm * P.psi0 * th], -1)
        adv = -k2 / Gam                                     # (i k)(i k)/Gamma
        r = np.array([P.alpha_m * P.a_max * mf - ddm * P.a_max * mb, P.alpha_m * a, -dm])   # d r/d(theta, m_f, m_b)
        M = np.zeros(np.shape(k2)[:-1] + (3, 3))
        M[..., 0, :] = -th * adv * dS
        M[..., 0, 0] += dR
        cyt = -th / (1.0 - th)                              # w = cyt v
        M[..., 1, :] = -mf * cyt * adv * dS - r
        M[..., 1, 1] -= P.D_m * k2[..., 0]
        M[..., 2, :] = -mb * adv * dS + r
        return M

    def bulk_rate(self, k):
        """The largest growth rate [1/min] of the plane waves exp(i k.x) of the homogeneous
        state (``bulk_matrix``): with D_m > 0 the free myosin is damped at large k, but the
        bound myosin is only carried by the network, so the limit k -> infinity is set by
        the unbinding rate against the contractile advection (docs/cell2d.md)."""
        return np.linalg.eigvals(self.bulk_matrix(k)).real.max(axis=-1)

    # ------------------------------------------------------------ residual ----
    def contractility_row(self, st, U, f):
        """(1 - l_m^2 Laplace) psi = psi0 theta m_b (eq. Contraction), zero flux at the edge;
        pointwise for -cell_myosin2d fixed."""
        P = self.P
        src = stress.contraction(st.value("theta"), st.value("m_b"), P)
        cb = None
        if P.readings["psi_edge2d"] == "source":      # the edge face carries psi0 theta m_b of the outer cell
            th, mb = st.field("theta"), st.field("m_b")
            cb = lambda dj: P.psi0 * th(0, dj) * mb(0, dj)
        return self.smoothing(st, f.psi, src, cb) / self.sc["psi"]

    def edge_traction(self, st, f):
        """cell2d's edge traction -P_Gamma N plus the tangential drag of the edge membrane
        (u = 0) on the network, -edge_drag (v_b . t) t |N| (v_b extrapolated to the edge, t
        the unit tangent of the edge face); edge_drag = 0 (default): zero tangential traction."""
        tx, ty = super().edge_traction(st, f)
        z = self.P.edge_drag
        if z == 0.0:
            return tx, ty
        Nx, Ny = st.N(0)
        ell = ad.sqrt(Nx * Nx + Ny * Ny)
        ux, uy = -Ny / ell, Nx / ell
        vt = st.extrapolated(f.vx)(0) * ux + st.extrapolated(f.vy)(0) * uy
        return tx - (z * vt * ell) * ux, ty - (z * vt * ell) * uy

    # ------------------------------------------------------------ protocols ----
    def pulsing(self, t):
        P = self.P
        return (P.pulse_rate > 0.0 or P.pulse_poly != 0.0) and P.pulse_start <= t < P.pulse_start + P.pulse_duration

    def breakpoints(self):
        P = self.P
        if P.pulse_rate > 0.0 or P.pulse_poly != 0.0:
            return [P.pulse_start, P.pulse_start + P.pulse_duration]
        return []

    def pulse_region(self, U):
        """The pulse region over the owned points: cells whose centre has x - X_c <
        pulse_x0 (frame-relative, from the current edge: piecewise constant in S)."""
        I, J = U.index
        R = np.sqrt(2.0 * ad.value(U.C("S")))
        x = self.pg.rho[I] * R * np.cos((J + 0.5) * self.pg.dphi)
        return x < self.P.pulse_x0

    def flow(self, st, U):
        """As cell2d (the stress psi a field: (1 - l_m^2 Laplace) psi = psi0 theta m_b, or
        pointwise), with the cytosol flux w = v - grad p/(varphi theta) relative to the frame
        and the mesh."""
        P = self.P
        f = super().flow(st, U)
        th, p = f.th, f.p
        kc = st.derived(lambda di, dj: 1.0 / (P.varphi * ad.maximum(th(di, dj), P.theta_floor)), "kc")
        f.w_cyt = lambda face: f.w_v(face) - st.face_value(kc, face) * st.grad_normal(p, face)
        return f

    def edge_laws(self, st, U, qn):
        """The edge law of every column (meaningful on the outer row): V_in, the drives D
        (sticky) and D_0 (torn off), T_n, T_thr, the sticky mask, the complementarity."""
        P = self.P
        if P.readings["tip2d"] == "off":        # Sec. 4.1 item 2: cell2d's edge law
            E = tips.edge_laws(st, qn, P, self.p_scale)
            T = E["T_thr"]
            E["sticky"] = (np.ones(np.shape(ad.value(E["T_n"])), dtype=bool) if T is None
                           else ad.value(E["T_n"]) <= ad.value(T))
            return E
        Nx, Ny = st.N(0)
        Vin = -qn / ad.sqrt(Nx * Nx + Ny * Ny)
        thb = U.C("theta")
        PG, _ = tips.edge_pressure(st, P)
        pb = U.C("pb")
        kG = tips.kappa_gamma(P)
        sig = lift(laws.swelling(ad.value(thb), P), thb)
        D0 = (1.0 - thb) * (pb - PG) + sig - (kG * thb) * PG
        Tn = pb + sig - PG
        stim = getattr(st, "stim", 0.0)       # the transient polymerization stimulus (residual)
        r, D, pf, pc = tips.tip_law(thb, Vin, pb, st.value("m_b"), PG, P, stim=stim, kG=kG)
        Thr = tips.disruption_threshold(thb, P)
        if Thr is None:
            sticky, Dthr = np.ones(np.shape(ad.value(Tn)), dtype=bool), None
        else:
            sticky = ad.value(Tn) <= ad.value(Thr)
            Dthr = (1.0 - thb) * Thr + thb * (sig - kG * PG)
        G = where(sticky, r * Vin - D, -D0)
        comp = minimum(Vin / V_SCALE, G / self.p_scale)
        return {"V_in": Vin, "D": D, "D_0": D0, "T_n": Tn, "T_thr": Thr, "D_thr": Dthr, "sticky": sticky,
                "comp": comp, "P_Gamma": PG, "p_poly": pf + pc, "r": r}

    def actin_row(self, t, st, U, Ud, f):
        """F-actin with the seeded noise; at the edge the inflow theta_in V at sticky points
        (reading tip_theta: theta_in or the edge cell's theta), 0 at torn-off points."""
        P = self.P
        th_in = P.theta_in if P.readings["tip_theta"] == "fixed" else U.C("theta")
        cout = 0.0 if P.readings["tip2d"] == "off" else where(f.E["sticky"], th_in, 0.0)
        eta_t = self.noise(t)
        eta = None if eta_t is None else eta_t[U.index]
        return actin.row(st, P, self.sc["theta"], f.w_v, cout, P.upwind_eps, eta)

    def species_rows(self, t, st, U, f):
        """Free and bound myosin (blocks.myosin) with the pulse protocol's myosin activation;
        the polymerization stimulus of the pulse is set on the stencil before the flow
        (``protocol``)."""
        P = self.P
        extra = P.pulse_rate * self.pulse_region(U) if self.pulsing(t) else 0.0
        return myosin.rows(st, P, self.sc, P.a_max * U.C("theta"), f.w_cyt, f.w_v, extra, P.upwind_eps)

    def protocol(self, t, st, U):
        """The pulse protocol's polymerization stimulus, switched on and off smoothly (sin^2
        over the window): a box switch of the edge drive makes the edge's algebraic state
        jump at every sticky point of the region at once, and the step after the switch-off
        collapses (measured, docs/cell2d.md)."""
        if self.pulsing(t):
            P = self.P
            w = np.sin(np.pi * (t - P.pulse_start) / P.pulse_duration) ** 2
            st.stim = (P.pulse_poly * w) * self.pulse_region(U)

    # ------------------------------------------------------------ state ----
    def initial_fields(self):
        """cell2d's initial state (circle, theta larger near the centre, equilibrium
        integrins) with m_f = m_f0 and m_b = m_b*(a) at the initial theta."""
        P, e = self.P, self.eq
        f, g = super().initial_fields()
        if P.readings["integrin_init2d"] == "local":      # the equilibrium at each row's initial theta
            for i in range(self.pg.Nr):
                c = laws.integrin_equilibrium(P.a_max * f["theta"][i, 0], P)
                for k, v in zip(integrins.NAMES, c):
                    f[k][i, :] = v
        f["Sm_f"] = f["S"] * P.m_f0
        mb = laws.myosin_bound_star(P.a_max * f["theta"], P.m_f0, P)[0]
        f["Sm_b"] = f["S"] * mb
        f["psi"] = P.psi0 * f["theta"] * mb
        th = e["theta"]
        p0 = float(P.psi0 * th * e["m_b"] - laws.swelling(th, P)[0]) + P.tau_Gamma
        f["p"] = np.full(self.pg.shape, p0)
        f["pb"] = np.where(np.arange(self.pg.Nr)[:, None] == self.pg.Nr - 1, p0, 0.0) * np.ones(self.pg.shape)
        return f, g

    def concentrations(self, f):
        """(m_f, m_b) [uM] of a state's natural-order arrays (the unknowns are S m)."""
        S = f["S"][-1][None, :]
        return f["Sm_f"] / S, f["Sm_b"] / S

    def edge_drag_force(self, f):
        """The edge drag tractions (per column, x and y: -edge_drag (v_b . t) t |N|) of a
        state's natural-order arrays, as in the residual."""
        N = self.pg.edge_normals(f["S"][-1])
        ell = np.hypot(N[:, 0], N[:, 1])
        tx, ty = -N[:, 1] / ell, N[:, 0] / ell
        vb = lambda c: (15.0 * c[-1] - 10.0 * c[-2] + 3.0 * c[-3]) / 8.0
        vt = vb(f["v_x"]) * tx + vb(f["v_y"]) * ty
        z = self.P.edge_drag
        return -z * vt * ell * tx, -z * vt * ell * ty

    def steady_phase(self):
        """As cell2d's (petsccell.travelling), plus the smooth upwind flux of width 1e-9 um/min
        when the model's is exact (-cell_upwind_eps 0): at the rest state the substrate-carried
        integrins have zero face fluxes, where the exact upwind flux is not differentiable
        (docs/cell2d.md, "smooth upwind"); the steady solver, its Arnoldi and rest2d.angular_rates
        then see one linearization, (c_left + c_right)/2 at w = 0 (the residual changes by O(eps))."""
        ph = super().steady_phase()
        ph.quiet["upwind_eps"] = self.P.upwind_eps or 1e-9
        return ph

    def observables(self, f, g):
        o = super().observables(f, g)
        P = self.P
        if P.edge_drag > 0.0:      # ZeroForce: the substrate friction balances the edge drag
            F = P.Phi0 * P.kappa * f["c_sa"] * f["theta"] * self.pg.cell_areas(f["S"][-1])
            dx, dy = self.edge_drag_force(f)
            fb = float(np.hypot(np.sum(F * f["v_x"]) - dx.sum(), np.sum(F * f["v_y"]) - dy.sum()))
            Fabs = float(np.sum(F * np.hypot(f["v_x"], f["v_y"])) + np.sum(np.hypot(dx, dy)))
            o["force_balance"], o["force_balance_rel"] = fb, (fb / Fabs if Fabs > 0 else 0.0)
        Aw = self.pg.cell_areas(f["S"][-1])
        mf, mb = self.concentrations(f)
        o["myosin_total"] = float(np.sum(Aw * (mf + mb)))
        E = self.edge_diagnostics(f, g)
        o["sticky_fraction"] = float(np.mean(E["sticky"]))
        o["V_in_max"] = float(np.max(E["V_in"]))
        return o

    def diagnostic_layout(self):
        d = super().diagnostic_layout()
        d.update({"myosin/m_f": (self.pg.shape, "uM"), "myosin/m_b": (self.pg.shape, "uM"),
                  "diagnostics/myosin_total": ((), "uM um^2"), "diagnostics/sticky_fraction": ((), "1"),
                  "diagnostics/mb_offset": ((), "um")})
        return d

    def diagnostics(self, f, g):
        """cell2d's datasets plus the total myosin, the sticky share of the edge and the bound
        myosin centre relative to the centroid along V (negative: at the rear)."""
        d = super().diagnostics(f, g)
        pg = self.pg
        S = f["S"][-1]
        Aw = pg.cell_areas(S)
        xs, ys = pg.centres(S)
        mx, my = pg.moment(S)
        area = float(Aw.sum())
        mf, mb = self.concentrations(f)
        w = Aw * mb
        c = np.array([np.sum(w * xs), np.sum(w * ys)]) / np.sum(w) - np.array([mx, my]) / area
        V = np.array([g["V_x"], g["V_y"]])
        sp = float(np.hypot(*V))
        e = V / sp if sp > 0 else np.zeros(2)
        E = self.edge_diagnostics(f, g)
        d.update({"myosin/m_f": mf, "myosin/m_b": mb,
                  "diagnostics/myosin_total": float(np.sum(Aw * (mf + mb))),
                  "diagnostics/sticky_fraction": float(np.mean(E["sticky"])),
                  "diagnostics/mb_offset": float(c @ e)})
        return d

    def summary(self):
        P = self.P
        rd = P.readings
        return (f"grid {P.Nr} x {P.Nphi}, R = {P.R_cell:g} um, m_f0 = {P.m_f0:g} uM, D_m = {P.D_m:g} um^2/min, "
                f"stresses x{P.stress_factor:g}, pi0 {rd['pi0']} ({P.pi0_f:g} Pa/uM), tau_Gamma = "
                f"{P.tau_Gamma:g} Pa, disruption {rd['disruption']} (T_d = {P.disrupt_T:g} Pa), Adh0 = "
                f"{P.Adh0:g}, noise {P.noise_amp:g} (seed {P.seed})")
