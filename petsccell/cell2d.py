r"""The 2-D free-boundary cell on the polar map (Sec. 4.1 of the paper), its Hele-Shaw
verification model, and array-level tools (residual, exact Jacobian, a small BDF
integrator, linear modes) over natural-order arrays for tests and analysis.

The geometry and the finite-volume operators are in ``petsccell.polar``; its header
states the map, the edge unknown S = R^2/2 and the discretization.  The physics rows
(F-actin, integrins, stresses, edge laws) are the shared modules of ``petsccell.blocks``.
"""
from __future__ import annotations

import copy
from types import SimpleNamespace

import numpy as np

from . import ad, laws
from .ad import where
from .blocks import V_SCALE, actin, integrins, stress, tips
from .blocks.actin import THETA
from .fields import Field, Observable
from .layout import ArrayState
from .model import Model
from .polar import (EDGE_S, FRAME, OUTER, PATH, PolarGrid, Stencil, edge_copy_rows, frame_rows, path_rows,
                    area_rows, edge_mask, smooth_modes, steady_phase)


# ======================================================================================
# Hele-Shaw flow with surface tension: the verification model of the geometric core
# ======================================================================================
class HeleShaw(Model):
    r"""Interior Hele-Shaw flow with surface tension on the polar map:

        Laplace p = 0 in Omega,  p = gamma kappa on the edge,  edge normal speed = -dp/dn,

    in the frame of the centroid (V_x, V_y keep the first moment at zero).  Unknowns: p
    (cells, algebraic), S (edge unknown with its copies), V_x, V_y.  The circle is steady;
    edge mode n decays at the exact rate gamma n (n^2 - 1)/R^3 (n = 1 is a translation:
    neutral).  Not a physics model: it verifies the geometry, the Laplace operator, the
    edge flux and the area invariant before the cell model uses them."""

    name = "hele_shaw"
    FIELDS = (Field("p", "Pa", "pressure", kind="algebraic", split="flow"), EDGE_S)
    GLOBALS = FRAME
    OBSERVABLES = (Observable("area", "um^2", "area of the discrete domain"),
                   Observable("centroid_x", "um", "first moment / area, x"),
                   Observable("centroid_y", "um", "first moment / area, y"))
    headline = "area"

    def __init__(self, Nr, Nphi, gamma=1.0, R0=1.0, mode=3, amp=0.0, frame_relax=0.0, shape=None, grade=1.0):
        super().__init__(None)
        self.pg = PolarGrid(Nr, Nphi, grade)
        self.gamma, self.R0, self.mode, self.amp = float(gamma), float(R0), int(mode), float(amp)
        self.frame_relax = float(frame_relax)
        self.shape = shape            # optional radius function R(phi) of the initial edge
        self.T = self.R0**3 / self.gamma

    def grid(self):
        return self.pg.grid()

    def field_scales(self):
        return {"p": self.gamma / self.R0, "S": 0.5 * self.R0**2, "V_x": self.R0 / self.T,
                "V_y": self.R0 / self.T}

    def initial_fields(self):
        pg = self.pg
        if self.shape is not None:
            S = pg.S_of_R(self.shape)
        else:
            S = pg.S_of_R(lambda ph: self.R0 * (1.0 + self.amp * np.cos(self.mode * ph)))
        f = {"p": np.full(pg.shape, self.gamma / self.R0), "S": np.broadcast_to(S, pg.shape).copy()}
        return f, {"V_x": 0.0, "V_y": 0.0}

    def residual(self, t, U, Ud):
        pg, sc = self.pg, self.field_scales()
        st = Stencil(pg, U, Ud)
        p = st.field("p")
        pb = lambda dj: self.gamma * st.curvature(dj)
        rows = {"p": st.diffusion(p, cb=pb) / sc["p"]}
        # edge: S' dphi = outward volume flux (-grad p . N) minus the frame's V . N
        qn = st.grad_normal(p, OUTER, pb)
        Nx, Ny = st.N(0)
        G = (-qn - (U.G("V_x") * Nx + U.G("V_y") * Ny)) / pg.dphi
        Ss = sc["S"]
        rows["S"] = where(st.edge, (st.Sdot(0) - G) * (self.T / Ss),
                          (U.C("S", (0, 0)) - U.C("S", (1, 0))) / Ss)
        grows = frame_rows(st, G, self.frame_relax, Ss * self.R0 / self.T)
        return rows, grows

    def observables(self, f, g):
        S = f["S"][-1]
        A = self.pg.area(S)
        mx, my = self.pg.moment(S)
        return {"area": A, "centroid_x": mx / A, "centroid_y": my / A}


def rd_noise_modes(P):
    """True if the 2-D noise is the smooth-mode forcing (reading noise2d) and switched on."""
    return P.readings["noise2d"] == "modes" and P.noise_amp != 0.0


# ======================================================================================
# The 2-D cell of Sec. 4.1
# ======================================================================================
EDGE_2D = SimpleNamespace(PARAMS=tips.PARAMS_2D, READINGS=tips.READINGS_2D)


# the flow unknowns of the 2-D cell models (the network velocity, a vector; the pressures)
FLOW = (Field("v_x", "um/min", "network velocity, x (lab frame)", kind="algebraic", split="flow", vector="v"),
        Field("v_y", "um/min", "network velocity, y (lab frame)", kind="algebraic", split="flow", vector="v"),
        Field("p", "Pa", "effective pressure", kind="algebraic", split="flow"),
        Field("pb", "Pa", "edge pressure (outer row; inert elsewhere)", kind="algebraic", split="flow"))


class Cell2D(Model):
    r"""The flat cell (fragment) of Sec. 4.1 on the polar map, in the frame of its centroid.

    Unknowns on the (Nr, Nphi) grid: theta, c_f, c_a, c_s, c_sa (differential), the network
    velocity v = (v_x, v_y) (Cartesian, lab frame), the pressure p, the edge pressure p_b
    (outer row; inert elsewhere), S = R^2/2 (edge unknown, copied on every row); globals:
    the frame velocity V = (V_x, V_y).  Assumptions of Sec. 4.1: u = 0, constant tension
    tau_Gamma, p^f = p^c = 0 (and no tip resistance), m_f = m_f0 and m_b pseudo-steady, so
    S(theta) = psi(theta) - sigma(theta) with psi of eq. (ContractionTheta) (the 1-D
    readings psi_form, psi_scale, R_scale).

      (A theta)' + fluxes(theta (v - V - x_t)) = A R~(theta)              (MassBalance)
      (A c_f)' + fluxes(c_f (-V - x_t)) = D_f sum grad c_f . n + A K_f   c_f = c_f0 on the edge
      (A c_a)' + fluxes(c_a (kappa v - V - x_t)) = A K_a                 zero inflow
      (A c_s)', (A c_sa)' with (-V - x_t), zero inflow (fixed to the substrate)
      sum_faces (mu theta E(v) + (S(theta) - p) I) n = A Phi0 c_sa theta kappa v   (Stokes)
      sum_faces (v - k grad p) . n = 0,  k = (1 - theta)/(varphi max(theta, floor))  (Laplace)
    Edge (outer face of column j, polygon normal N_j):
      total traction = -P_Gamma N_j (Neumann_v, zero tangential traction); P_Gamma =
        tau_Gamma (constant) or tau_Gamma (1 + h_tip kappa) (laplace), the curvature term
        as the tangent difference (t_{j+1} - t_{j-1})/2 so the edge forces sum to zero;
      S_j' dphi = (v_b - V) . N_j - k_b grad p . N_j   (NormalFlow: W relative to the edge = 0)
      V_in = -k_b grad p . N_j/|N_j| >= 0               (InwardVelocity, NormalGradient)
      min(V_in/V_s, G/G_s) = 0  with G = -D (reading disruption none) or
        G = max(-D, T_thr - T_n): sticky points (T_n <= T_thr) keep V_in = 0;
        D = (1 - theta_b)(p_b - P_Gamma) + sigma(theta_b) - theta_b kappa_Gamma P_Gamma
        (Dirichlet_p with ExtPressure_s and P_poly = 0), T_n = p_b + sigma - P_Gamma the
        normal network tension (Neumann_v), theta_b the outer cell's theta;
      theta: zero inflow (ThetaZero: the inflowing network has theta = 0).
    Frame: sum_j R_j S_j' c e_r(phi_j) + frame_relax (moment) = 0 (centroid at the origin).
    R~ = R(theta) + eta(t, x) (R(theta) + r theta): the assembly term with the seeded noise.
    """

    name = "cell2d"
    FIELDS = (THETA, *integrins.FIELDS, *FLOW,
              Field("psi", "Pa", "contractile stress (bound myosin; smoothed over l_m: -cell_myosin2d)",
                    kind="algebraic", split="myosin"),
              EDGE_S)
    GLOBALS = FRAME + PATH
    OBSERVABLES = (Observable("V_x", "um/min", "frame velocity x"),
                   Observable("V_y", "um/min", "frame velocity y"),
                   Observable("speed", "um/min", "|V|, the speed of the centroid"),
                   Observable("centroid_x", "um", "centroid relative to the frame origin, x (stays ~0)"),
                   Observable("centroid_y", "um", "centroid relative to the frame origin, y (stays ~0)"),
                   Observable("area", "um^2", "area of the discrete domain"),
                   Observable("actin_total", "um^2", "int theta dA"),
                   Observable("integrin_total", "1", "int (c_f + c_a + c_s + c_sa) dA"),
                   Observable("force_balance", "Pa um", "|int F_v dA| (ZeroForce)"),
                   Observable("force_balance_rel", "1", "|int F_v dA| / int |F_v| dA"),
                   Observable("min_cos_alpha", "1", "star-shape monitor min R/sqrt(R^2 + R'^2)"))
    headline = "speed"
    # the snapshot panels of the run file (petsccell.plots2d): /fields/<name>, or a path
    PANELS = ("theta", "c_sa")
    BLOCKS = (actin, integrins, EDGE_2D)
    PARAMS = (stress.PARAMS + stress.PARAMS_SIMPLIFIED
              + ("varphi", "R_cell", "l_m", "Nr", "Nphi", "grade_r", "theta_floor", "frame_relax", "starshape_min",
                 "noise_amp", "noise_dt", "noise_n", "noise_m", "seed", "perturb_sym", "upwind_eps"))
    READINGS = stress.READINGS_SIMPLIFIED + ("rate_sym", "myosin2d", "noise2d")
    STRESS_READING = "stress_scale2d"
    # the whole-system LU is far too costly in 2-D (docs/solvers.md): symmetric block
    # Gauss-Seidel over the field groups, LU of the flow block (MUMPS on several ranks),
    # ILU elsewhere
    solver_hint = "fieldsplit_symmetric"
    # Newton in the time steps to 1e-6 of the step's initial residual (docs/solvers.md: as
    # accurate in V as 1e-10, with fewer iterations); the 1-D models keep 1e-10
    snes_rtol = 1e-6

    def __init__(self, P):
        super().__init__(P)
        P = self.P
        self.pg = PolarGrid(P.Nr, P.Nphi, P.grade_r)
        if rd_noise_modes(P) and (2 * P.noise_n > P.Nphi or 2 * P.noise_m > P.Nr):
            raise ValueError(f"-cell_noise_n {P.noise_n} / -cell_noise_m {P.noise_m}: the grid {P.Nr} x {P.Nphi} "
                             f"cannot represent the smooth noise modes (needs Nphi >= 2 noise_n, Nr >= 2 noise_m)")
        self.Pb = copy.copy(P)
        self.Pb.bell_eps = 0.0       # |F_c| is smoothed once, here (see integrin_rows)
        self.eq = self.homogeneous_equilibrium(P)
        rd = P.readings
        self.sym = rd["rate_sym"]
        e = self.eq
        th = e["theta"]
        psi = float(laws.contraction_simplified(th, P)[0])
        sig = laws.swelling(th, P)[0]
        self.p_scale = max(P.tau_Gamma, psi + sig, 1e-6)
        self.sc = {"theta": th, **integrins.scales(P, e), "v_x": V_SCALE, "v_y": V_SCALE, "p": self.p_scale,
                   "pb": self.p_scale, "S": 0.5 * P.R_cell**2, "V_x": V_SCALE, "V_y": V_SCALE}
        self.row_stokes = P.mu * th * V_SCALE
        self.row_cont = V_SCALE * P.R_cell / P.Nr
        self.row_frame = P.R_cell * self.sc["S"]
        self.sc["psi"] = max(psi, 1e-12)
        self.sc["X_c_x"] = self.sc["X_c_y"] = P.R_cell
        self.l_m2 = P.l_m**2 if rd["myosin2d"] == "smoothed" else 0.0
        self._noise, self._modes = {}, None

    def bulk_rate(self, k):
        """Growth rate [1/min] of a plane wave exp(i k.x) (k in 1/um) of the homogeneous
        state in the continuum (longitudinal flow; the integrins held):
            lambda(k) = R' + theta k^2 (psi'/(1 + l_m^2 k^2) - sigma')
                             / (c_E mu theta k^2 + Phi0 kappa c_sa theta + varphi theta/(1 - theta)),
        c_E = 1 (-cell_rate_sym half) or 2 (full).  For l_m = 0 it rises monotonically to
        (psi' - sigma')/(c_E mu) + R' as k -> infinity (no short-wave cutoff)."""
        P, e = self.P, self.eq
        th = e["theta"]
        dR = laws.assembly(th, P)[1]
        dpsi = laws.contraction_simplified(th, P)[1]
        dsig = laws.swelling(th, P)[1]
        cE = 1.0 if self.sym == "half" else 2.0
        k2 = np.asarray(k, dtype=float) ** 2
        drag = P.Phi0 * P.kappa * e["c_sa"] * th + P.varphi * th / (1.0 - th)
        return dR + th * k2 * (dpsi / (1.0 + self.l_m2 * k2) - dsig) / (cE * P.mu * th * k2 + drag)

    @staticmethod
    def homogeneous_equilibrium(P):
        th = actin.equilibrium(P)
        return {"theta": th, **integrins.equilibrium(P, P.a_max * th)}

    def grid(self):
        return self.pg.grid()

    # concentrations whose unknown is their content per unit map area (polar.Stencil)
    CONTENTS: dict = {}

    def stencil(self, U, Ud=None):
        """The polar operators over the owned points of U (with the model's contents)."""
        return Stencil(self.pg, U, Ud, contents=self.CONTENTS)

    def field_scales(self):
        return dict(self.sc)

    # ------------------------------------------------------------ noise ----
    def noise_field(self, k):
        """The k-th independent noise field (Nr, Nphi) of unit RMS, from (seed, k), identical
        on any number of ranks.  Reading noise2d: 'modes' = seeded standard-normal amplitudes
        of the smooth modes ``polar.smooth_modes`` (n <= -cell_noise_n, m <= -cell_noise_m)
        divided by sqrt(number of modes): the same field on every grid, so a seeded run
        converges on refinement; 'cells' = white noise per cell (its correlation length is
        the cell: a different forcing on every grid)."""
        a = self._noise.get(k)
        if a is None:
            rng = np.random.default_rng([int(self.P.seed), int(k)])
            if self.P.readings["noise2d"] == "cells":
                a = rng.standard_normal(self.pg.shape)
            else:
                if self._modes is None:
                    self._modes = smooth_modes(self.pg, self.P.noise_n, self.P.noise_m)
                K = len(self._modes)
                a = np.tensordot(rng.standard_normal(K), self._modes, axes=1) / np.sqrt(K)
            if len(self._noise) > 8:
                self._noise.clear()
            self._noise[k] = a
        return a

    def noise(self, t):
        """eta(t, x) = noise_amp x (linear interpolation in time between the independent
        fields at t = k noise_dt), natural order."""
        P = self.P
        if P.noise_amp == 0.0:
            return None
        s = max(t, 0.0) / P.noise_dt
        k = int(np.floor(s))
        w = s - k
        return P.noise_amp * ((1.0 - w) * self.noise_field(k) + w * self.noise_field(k + 1))

    # ------------------------------------------------------------ laws ----
    def darcy(self, th):
        """k = (1 - theta)/(varphi max(theta, theta_floor))."""
        P = self.P
        return (1.0 - th) / (P.varphi * ad.maximum(th, P.theta_floor))

    def contractility(self, th):
        """psi*(theta) of eq. (ContractionTheta) (m_b = m_b*(theta), m_f = m_f0)."""
        return stress.contraction_simplified(th, self.P)

    def smoothing(self, st, psi, src, cb=None):
        """psi - l_m^2 (finite-volume Laplacian of psi, zero flux through the edge) - src
        over the owned cells: the row of (1 - l_m^2 Laplace) psi = src (-cell_myosin2d
        smoothed); psi - src for the printed pointwise law (l_m = 0).  Summed with the cell
        areas it gives int psi - int src exactly (the fluxes cancel).  cb: edge values of
        psi (a callable of the column offset) for a Dirichlet edge instead of zero flux."""
        if self.l_m2 == 0.0:
            return st.U.C("psi") - src
        lap = st.diffusion(psi, edge=0.0) if cb is None else st.diffusion(psi, cb=cb)
        return st.U.C("psi") - (self.l_m2 / st.area()) * lap - src

    def edge_laws(self, st, U, qn):
        """Edge quantities of the owned columns (``blocks.tips.edge_laws``)."""
        return tips.edge_laws(st, qn, self.P, self.p_scale)

    # ------------------------------------------------------------ residual ----
    def flow(self, st, U):
        """The per-evaluation quantities the row groups share: the cell callables of theta,
        v, p, the Darcy coefficient k, the viscosity, the scalar stress q = psi - sigma - p,
        and the face volume fluxes (outward, relative to the moving mesh) of the network
        w_v = v - V, the cortex w_a = kappa v - V and the substrate w_s = -V (u = 0)."""
        P, C = self.P, U.C
        f = SimpleNamespace()
        f.th = th = st.field("theta")
        f.vx, f.vy = st.field("v_x"), st.field("v_y")
        f.p = p = st.field("p")
        f.pbf = lambda dj: C("pb", (0, dj))
        f.Vx, f.Vy = U.G("V_x"), U.G("V_y")
        f.k = st.derived(lambda di, dj: self.darcy(th(di, dj)), "k")
        f.kb = lambda dj: f.k(0, dj)
        f.eta = st.derived(lambda di, dj: P.mu * th(di, dj), "eta")
        f.psi = psi = st.field("psi")
        f.q = st.derived(lambda di, dj: psi(di, dj) - stress.swelling(th(di, dj), P) - p(di, dj), "q")
        cache = {}

        def parts(face):
            if face not in cache:
                nx, ny = st.normal(face)
                vn = st.face_value(f.vx, face) * nx + st.face_value(f.vy, face) * ny
                cache[face] = (vn, f.Vx * nx + f.Vy * ny, st.mesh_flux(face))
            return cache[face]
        f.parts = parts
        kap = P.kappa
        f.w_v = lambda face: parts(face)[0] - parts(face)[1] - parts(face)[2]
        f.w_a = lambda face: kap * parts(face)[0] - parts(face)[1] - parts(face)[2]
        f.w_s = lambda face: -parts(face)[1] - parts(face)[2]
        # k grad p . N at the edge, with the edge pressure p_b, and the edge laws
        f.qn = st.face_value(f.k, OUTER, f.kb) * st.grad_normal(p, OUTER, f.pbf)
        f.E = self.edge_laws(st, U, f.qn)
        return f

    def actin_row(self, t, st, U, Ud, f):
        """F-actin (MassBalance) with the seeded noise; zero inflow at the edge (ThetaZero)."""
        eta_t = self.noise(t)
        eta = None if eta_t is None else eta_t[U.index]
        return actin.row(st, self.P, self.sc["theta"], f.w_v, 0.0, self.P.upwind_eps, eta)

    def integrin_rows(self, st, U, Ud, f):
        """(dtcf)-(dtcsa): c_f carried with the substrate (u = 0) and fed by the reservoir
        c_f0 at the edge; Bell factors on |F_c| = Phi0 theta kappa |v| (smoothed by bell_eps)."""
        P, C = self.P, U.C
        th, kap = C("theta"), P.kappa
        Fx, Fy = (P.Phi0 * kap) * th * C("v_x"), (P.Phi0 * kap) * th * C("v_y")
        be = max(P.bell_eps, 1e-12)
        F = integrins.load(P, ad.sqrt(Fx * Fx + Fy * Fy + be * be) - be, C("c_sa"))
        K = integrins.reactions(st, P.a_max * th, F, self.Pb)
        return integrins.rows(st, P, self.sc, K, f.w_s, f.w_a, f.w_s, P.upwind_eps)

    def flow_rows(self, st, U, f):
        """Stokes with the symmetrized rate and the edge traction -P_Gamma N (Neumann_v);
        Laplace div(v - k grad p) = 0 with the edge pressure p_b on the edge face."""
        P, C = self.P, U.C
        A = st.area()
        trac = self.edge_traction(st, f)
        Sx, Sy = st.stress_divergence(f.vx, f.vy, f.eta, f.q, self.sym, edge=trac)
        fr = A * (P.Phi0 * P.kappa) * C("c_sa") * C("theta")
        rows = {"v_x": (Sx - fr * C("v_x")) / self.row_stokes, "v_y": (Sy - fr * C("v_y")) / self.row_stokes}
        cont = st.divergence(f.vx, f.vy) - st.diffusion(f.p, k=f.k, cb=f.pbf, kb=f.kb, edge=f.qn)
        rows["p"] = cont / self.row_cont
        return rows

    def edge_traction(self, st, f):
        """The total traction on the edge face of the owned columns: -P_Gamma N (Neumann_v,
        zero tangential traction; with the curvature force for the Laplace pressure)."""
        return tips.edge_pressure(st, self.P)[1]

    def contractility_row(self, st, U, f):
        """(1 - l_m^2 Laplace) psi = psi*(theta), zero flux at the edge (l_m = 0 for
        -cell_myosin2d fixed: psi = psi*(theta) pointwise)."""
        return self.smoothing(st, f.psi, self.contractility(U.C("theta"))) / self.sc["psi"]

    def edge_rows(self, st, U, Ud, f):
        """NormalFlow (S' dphi = (v - V) . N - k grad p . N), the detachment
        complementarity in the p_b slot, the copies of S; the frame and path rows."""
        P = self.P
        vnb, Vnb, _ = f.parts(OUTER)
        G = (vnb - f.qn - Vnb) / self.pg.dphi                            # S_j'
        rows = {"S": edge_copy_rows(st, st.Sdot(0) - G, self.sc["S"]),
                "pb": where(st.edge, f.E["comp"], U.C("pb") / self.p_scale)}
        grows = frame_rows(st, G, P.frame_relax, self.row_frame)
        grows.update(path_rows(U, Ud, V_SCALE))
        return rows, grows

    def residual(self, t, U, Ud):
        st = self.stencil(U, Ud)
        self.protocol(t, st, U)
        f = self.flow(st, U)
        rows = {"theta": self.actin_row(t, st, U, Ud, f)}
        rows.update(self.species_rows(t, st, U, f))
        rows.update(self.integrin_rows(st, U, Ud, f))
        rows.update(self.flow_rows(st, U, f))
        rows["psi"] = self.contractility_row(st, U, f)
        edge, grows = self.edge_rows(st, U, Ud, f)
        rows.update(edge)
        return rows, grows

    def protocol(self, t, st, U):
        """Time-dependent stimuli set on the stencil before the flow (none here)."""

    def species_rows(self, t, st, U, f):
        """Rows of further transported species (none here: myosin is slaved to theta; the
        full model adds its kinetics)."""
        return {}

    # ------------------------------------------------------------ state ----
    def initial_fields(self):
        """Circle of radius R_cell, homogeneous integrins, theta = theta* (1 + B cos(pi rho/2))
        with B = -cell_perturb_sym (radially symmetric, larger in the centre), v = 0, p and
        p_b uniform (to be made consistent), V = 0."""
        P, pg, e = self.P, self.pg, self.eq
        f = {}
        f["theta"] = np.broadcast_to(e["theta"] * (1.0 + P.perturb_sym * np.cos(0.5 * np.pi * pg.rho))[:, None],
                                     pg.shape).copy()
        for k in ("c_f", "c_a", "c_s", "c_sa"):
            f[k] = np.full(pg.shape, float(e[k]))
        f["v_x"] = np.zeros(pg.shape)
        f["v_y"] = np.zeros(pg.shape)
        p0 = float(laws.stress_simplified(e["theta"], P)[0]) + P.tau_Gamma
        f["p"] = np.full(pg.shape, p0)
        f["pb"] = np.where(np.arange(pg.Nr)[:, None] == pg.Nr - 1, p0, 0.0) * np.ones(pg.shape)
        f["psi"] = laws.contraction_simplified(f["theta"], P)[0]
        f["S"] = np.full(pg.shape, 0.5 * P.R_cell**2)
        return f, {"V_x": 0.0, "V_y": 0.0, "X_c_x": 0.0, "X_c_y": 0.0}

    def admissible(self, U):
        th, S = U.C("theta"), U.C("S")
        return bool(np.all(np.isfinite(th)) and np.all(th < 1.0) and np.all(S > 0.0))

    def weights(self, U):
        return self.stencil(U).area()

    def steady_phase(self):
        """Steady states in the centroid frame (petsccell.travelling): V unknown, the moment
        held at 0, v rotates as a vector, the path X_c held, the noise off."""
        R = self.P.R_cell
        return steady_phase(self.pg, R, vectors=(("v_x", "v_y"),), path={"X_c_x": "V_x", "X_c_y": "V_y"},
                            quiet={"noise_amp": 0.0}, show=("theta", "c_sa"), relax=self.P.frame_relax, param="m_f0",
                            multipliers={"area": (area_rows(self.pg, np.pi * R * R), "S", edge_mask(self.pg))})

    # ------------------------------------------------------------ output ----
    def observables(self, f, g):
        pg, P = self.pg, self.P
        S = f["S"][-1]
        Aw = pg.cell_areas(S)
        area = float(Aw.sum())
        mx, my = pg.moment(S)
        F = P.Phi0 * P.kappa * f["c_sa"] * f["theta"] * Aw
        Fx, Fy = np.sum(F * f["v_x"]), np.sum(F * f["v_y"])
        Fabs = np.sum(F * np.hypot(f["v_x"], f["v_y"]))
        fb = float(np.hypot(Fx, Fy))
        return {"V_x": g["V_x"], "V_y": g["V_y"], "speed": float(np.hypot(g["V_x"], g["V_y"])),
                "centroid_x": mx / area, "centroid_y": my / area, "area": area,
                "actin_total": float(np.sum(Aw * f["theta"])),
                "integrin_total": float(np.sum(Aw * (f["c_f"] + f["c_a"] + f["c_s"] + f["c_sa"]))),
                "force_balance": fb, "force_balance_rel": fb / Fabs if Fabs > 0 else 0.0,
                "min_cos_alpha": float(pg.cos_alpha(S).min())}

    def diagnostic_layout(self):
        """Per-record output for the 2-D run-file contract (petsccell.plots2d): /area, /edge
        (edge points in the frame), /grid/x, /grid/y (cell corners in the lab frame, ring 0 =
        the frame origin X_c, column Nphi = column 0), /centroid (lab frame), the adhesion
        and F-actin centres (int c x dA/int c dA, lab frame) and scalar diagnostics."""
        Nr, Nphi = self.pg.shape
        return {"area": ((), "um^2"), "centroid": ((2,), "um"), "edge": ((Nphi, 2), "um"),
                "grid/x": ((Nr + 1, Nphi + 1), "um"), "grid/y": ((Nr + 1, Nphi + 1), "um"),
                "adhesion_centre": ((2,), "um"), "actin_centre": ((2,), "um"),
                "diagnostics/force_balance_rel": ((), "1"), "diagnostics/min_cos_alpha": ((), "1"),
                "diagnostics/detached_fraction": ((), "1"), "diagnostics/V_in_max": ((), "um/min"),
                "diagnostics/adhesion_offset": ((), "um"), "diagnostics/actin_offset": ((), "um")}

    def diagnostics(self, f, g):
        """The datasets of ``diagnostic_layout`` from natural-order arrays (rank 0).
        adhesion_offset / actin_offset: the adhesion (c_sa) / F-actin centre relative to the
        centroid, projected on the direction of motion V/|V| (negative: shifted rearwards;
        0 while |V| = 0)."""
        pg = self.pg
        S = f["S"][-1]
        Xc = np.array([g.get("X_c_x", 0.0), g.get("X_c_y", 0.0)])
        Aw = pg.cell_areas(S)
        area = float(Aw.sum())
        mx, my = pg.moment(S)
        cen = Xc + np.array([mx, my]) / area
        cx, cy = pg.corners(S)
        xs, ys = pg.centres(S)

        def centre(c):
            w = Aw * c
            return Xc + np.array([np.sum(w * xs), np.sum(w * ys)]) / np.sum(w)
        ad_c, ac_c = centre(f["c_sa"]), centre(f["theta"])
        V = np.array([g["V_x"], g["V_y"]])
        sp = float(np.hypot(*V))
        e = V / sp if sp > 0 else np.zeros(2)
        o = self.observables(f, g)
        E = self.edge_diagnostics(f, g)
        return {"area": area, "centroid": cen, "edge": pg.edge_points(S), "grid/x": Xc[0] + cx,
                "grid/y": Xc[1] + cy, "adhesion_centre": ad_c, "actin_centre": ac_c,
                "diagnostics/force_balance_rel": o["force_balance_rel"],
                "diagnostics/min_cos_alpha": o["min_cos_alpha"],
                "diagnostics/detached_fraction": float(np.mean(E["V_in"] > 1e-3 * V_SCALE)),
                "diagnostics/V_in_max": float(E["V_in"].max()),
                "diagnostics/adhesion_offset": float((ad_c - cen) @ e),
                "diagnostics/actin_offset": float((ac_c - cen) @ e)}

    def coordinates(self):
        return {"grid/rho": (self.pg.rho, "1", "cell-centred rho_i of the polar map: the midpoints of the radial faces ((i + 1/2)/Nr on a uniform grid, -cell_grade_r 1)"),
                "grid/phi": (self.pg.phi, "rad", "cell-centred phi_j = (j + 1/2) 2 pi/Nphi")}

    def edge_diagnostics(self, f, g, t=0.0):
        """Per-column edge state (natural order): V_in, D, T_n, T_thr, P_Gamma, sticky."""
        pg = self.pg
        U = ArrayState(self.grid(), [x.name for x in self.FIELDS], f, g)
        st = self.stencil(U)
        p = st.field("p")
        th = st.field("theta")
        kfun = st.derived(lambda di, dj: self.darcy(th(di, dj)), "k")
        qn = st.face_value(kfun, OUTER, lambda dj: kfun(0, dj)) * st.grad_normal(p, OUTER, lambda dj: U.C("pb", (0, dj)))
        E = self.edge_laws(st, U, qn)
        out = {}
        for k, v in E.items():
            if v is None:
                continue
            out[k] = np.broadcast_to(v, pg.shape)[-1].copy()
        if E["T_thr"] is not None:
            out["yield"] = (out["V_in"] > 0.0) & (out["D_thr"] > 0.0)   # detaching at the threshold
        return out

    def summary(self):
        P = self.P
        rd = P.readings
        lm = f", l_m = {P.l_m:g} um" if rd["myosin2d"] == "smoothed" else ""
        return (f"grid {P.Nr} x {P.Nphi}, R = {P.R_cell:g} um, m_f0 = {P.m_f0:g} uM, stresses x{P.stress_factor:g}"
                f"{lm}, tau_Gamma = {P.tau_Gamma:g} Pa, h_tip = {P.h_tip:g} um, disrupt_T = {P.disrupt_T:g} Pa, "
                f"Adh0 = {P.Adh0:g}, noise {P.noise_amp:g} (seed {P.seed})")

    stop_check = "step"      # the edge can fold within one record interval

    def stop_reason(self, t, f, g):
        """One line if the map is about to fail (star shape lost), else None."""
        ca = self.pg.cos_alpha(f["S"][-1])
        j = int(np.argmin(ca))
        if ca[j] < self.P.starshape_min:
            return (f"star shape lost at t = {t:.4g} min: cos(alpha) = {ca[j]:.3f} < {self.P.starshape_min:g} "
                    f"at phi = {np.degrees(self.pg.phi[j]):.1f} deg")
        return None
