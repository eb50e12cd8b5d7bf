r"""The 1-D cell fragment of fixed length L in its own frame (Sec. 4 of the paper).

Coordinates: y in [0, L] in the frame of the fragment (the paper's tilde variables);
x = L is the front for v_b > 0.  Grid: N finite-volume cells of width h = L/N; cell
fields (theta, integrins, ...) are cell averages, the network velocity relative to the
cell, v~, lives on the N+1 faces y_j = j h (staggered).  DMDA point j holds cell j and
face j (see petsccell.dae).

Simplified model (Sec. 4.3), as one index-1 DAE for U = (theta, c_f, c_a, c_s, c_sa, v~; v_b):

  theta_t + (theta v~)_y = R(theta)                                   (MassBalance)
  c_f,t  = D_f c_f,yy + K_f                c_f = c_f0 at y = 0, L      (dtcf), u~ = 0
  c_a,t  + (kappa v~ c_a)_y   = K_a        (zero inflow)               (dtca)
  c_s,t  + (-v_b c_s)_y       = K_s        zero inflow at the front    (dtcs)
  c_sa,t + (-v_b c_sa)_y      = K_sa       zero inflow at the front    (dtcsa)
  0 = (mu theta v~_y)_y + S(theta)_y - Phi0 c_sa theta (kappa v~ + v_b)  (Stokes, varphi = 0)
  v~ = 0 at y = 0, L                       (V == 0: no tip polymerization)
  0 = int_0^L Phi0 c_sa theta (kappa v~ + v_b) dy                     (SubstrateForce, Phi_u = 0)

with S = psi(theta) - sigma(theta) (Sec. 4.3 item 1; reading -cell_psi_form), the Bell
factors evaluated on F_c = Phi0 theta v_c, v_c = kappa v~ + v_b, and a = a_max theta.

Discretization: conservative finite volumes; first-order upwind fluxes (optionally
smoothed, -cell_upwind_eps) for theta, c_a, c_s, c_sa; centred diffusion with the
Dirichlet value c_f0 imposed at the tip faces (half-cell distance); Stokes on the dual
cells around interior faces with mu theta at cell centres and the friction
Phi0 (c_sa theta) averaged to the face; the force balance by the trapezoidal rule over
faces with the same face friction (so that it is the discrete sum of the Stokes rows'
right-hand sides).  Rows are scaled: transported fields by their typical magnitude,
Stokes and Dirichlet rows by mu theta*/h^2 times a velocity scale, the v_b row by
L Phi* times the velocity scale.
"""
from __future__ import annotations

import numpy as np

from . import ad, laws
from .ad import where
from .blocks import V_SCALE, actin, integrins, stress
from .fields import Field, Global, Observable
from .layout import Grid1D
from .line import Stencil
from .model import Model

# the fields, the global unknown and the observables shared by the 1-D models (declared once)
THETA = actin.THETA
INTEGRINS = integrins.FIELDS
VELOCITY = Field("v", "um/min", "network velocity relative to the cell, on faces", loc="face",
                 kind="algebraic", split="flow")
V_B = Global("v_b", "um/min", "migration speed of the fragment", split="flow", alias="v_b")
OBSERVABLES_1D = (
    Observable("v_b", "um/min", "migration speed of the fragment (> 0: towards y = L)"),
    Observable("actin_mass", "um", "F-actin mass int theta dy"),
)


class Fragment1D(Model):
    """Shared pieces of the 1-D fragment models: geometry, transport and the integrin block."""

    GLOBALS = (V_B,)
    OBSERVABLES = OBSERVABLES_1D
    headline = "v_b"
    BLOCKS = (actin, integrins)
    PARAMS = ("L", "N", "perturb_amp", "perturb_sym", "perturb_time", "upwind_eps")

    def __init__(self, P):
        super().__init__(P)
        self.N = self.P.N
        self._face_weights = None     # the trapezoidal weights of the faces (diagnostics)

    def grid(self):
        return Grid1D(self.P.N, stencil_width=1)

    def summary(self):
        P = self.P
        return (f"N = {P.N}, L = {P.L:g} um, Adh0 = {P.Adh0:g}, Arp0 = {P.Arp0:g}, "
                f"perturb_amp = {P.perturb_amp:+g}")

    # ----------------------------------------------------------- geometry ----
    def x_cells(self):
        return (np.arange(self.N) + 0.5) * self.P.h

    def x_faces(self):
        return np.arange(self.N + 1) * self.P.h

    def coordinates(self):
        return {"x": (self.x_cells(), "um", "cell centres in the cell frame"),
                "x_faces": (self.x_faces(), "um", "faces in the cell frame")}

    def stencil(self, U, Ud=None):
        """The 1-D operators (``petsccell.line.Stencil``) over the owned points of U."""
        return Stencil(self.N, self.P.h, U, Ud)

    def weights(self, U):
        """h on the points that carry a cell, 0 on the point N (faces only)."""
        return self.stencil(U).weights()

    def admissible(self, U):
        th = ad.value(U.C("theta"))
        return bool(np.all((th > 0.0) & (th < 1.0)))

    # ------------------------------------------------------- initial data ----
    def initial_fields(self):
        """Homogeneous equilibrium ``self.eq`` plus the initial perturbations of theta:
        theta(y) = theta* (1 + A sin(pi (y/L - 1/2)) + B cos(pi (y/L - 1/2))), A =
        -cell_perturb_amp (A > 0: more actin towards the front y = L), B =
        -cell_perturb_sym (a central bump: the paper's unpolarized initial condition);
        all other fields at their homogeneous values, velocities and pressure 0."""
        P, e = self.P, self.eq
        f = {}
        for fl in self.FIELDS:
            n = self.N + 1 if fl.loc == "face" else self.N
            f[fl.name] = np.full(n, float(e.get(fl.name, 0.0)))
        if P.perturb_time <= 0.0:
            f["theta"] = f["theta"] * self.perturbation_factor()
        return f, {g.name: 0.0 for g in self.GLOBALS}

    def perturbation_factor(self):
        """1 + A sin(pi (y/L - 1/2)) + B cos(pi (y/L - 1/2)) on the N cells."""
        P = self.P
        s = np.pi * (self.x_cells() / P.L - 0.5)
        return 1.0 + P.perturb_amp * np.sin(s) + P.perturb_sym * np.cos(s)

    def breakpoints(self):
        """Times at which the right-hand side or the state switches (steps land on them)."""
        return [self.P.perturb_time] if self.P.perturb_time > 0 else []

    def at_breakpoint(self, t, f, g):
        """The theta perturbation protocol at -cell_perturb_time."""
        P = self.P
        if P.perturb_time > 0 and abs(t - P.perturb_time) < 1e-12:
            f = dict(f)
            f["theta"] = f["theta"] * self.perturbation_factor()
            return f, g, f"perturbation of theta applied at t = {t:g} min"
        return None

    # ----------------------------------------------------------- operators ----
    def face_friction(self, ops, U):
        """Phi = Phi0 c_sa theta at faces: mean of the two cells, one-sided at the tips."""
        P = self.P
        ph0 = U.C("c_sa") * U.C("theta")
        phm = U.C("c_sa", -1) * U.C("theta", -1)
        return P.Phi0 * where(ops.left, ph0, where(ops.right, phm, 0.5 * (ph0 + phm)))

    def integrin_rows(self, ops, U, Ud, sc, vc_cell, w_a, w_s):
        """The rows of the four integrin states (``blocks.integrins``) on the cells:
        vc_cell the cortical velocity v_c at the cell centres (lab frame, the Bell load
        F_c = Phi0 theta v_c), w_a(face) the face velocities of c_a in the cell frame, w_s
        that of the substrate-bound states (-v_b); c_f is not transported (u~ = 0)."""
        P = self.P
        th = U.C("theta")
        F_c = integrins.load(P, P.Phi0 * th * vc_cell, U.C("c_sa"))     # load per FA site [Pa um]
        K = integrins.reactions(ops, P.a_max * th, F_c, P)
        return integrins.rows(ops, P, sc, K, None, w_a, w_s, P.upwind_eps)

    # ------------------------------------------------------------ diagnostics ----
    def diagnostic_layout(self):
        """name -> (shape per record, unit) of the derived output (petsccell.output)."""
        N = self.N
        return {"force/F": ((N + 1,), "Pa/um"), "force/F_c": ((N,), "Pa um"),
                "diagnostics/force_balance": ((), "Pa"), "diagnostics/force_balance_rel": ((), "1"),
                "diagnostics/actin_mass": ((), "um"),
                "diagnostics/actin_assembly": ((), "um/min")}

    def membrane_force(self, g):
        """int F_u = s Phi_u L v_b entering the force balance (0 in the simplified model)."""
        return 0.0

    # diagnostics and observables broadcast over a leading axis of records (Model.records_batch)
    batch_records = True

    def diagnostics(self, f, g):
        """Derived output from the full arrays (rank 0): traction F = Phi0 c_sa theta v_c on
        the faces (with the face friction of the residual), F_c = Phi0 theta v_c on the cells,
        the residual of the integral force balance int (F_v + F_u) (trapezoidal rule, as in
        the v_b row; it is a row of the system, so it vanishes to the Newton tolerance) and
        relative to int |F_v| + |int F_u|, the F-actin mass int theta and its net assembly
        int R(theta).  The arrays may carry a leading axis of records (then g's values are
        arrays over it)."""
        P = self.P
        th, csa, v = f["theta"], f["c_sa"], f["v"]
        vb = np.asarray(g["v_b"])[..., None]
        ph = P.Phi0 * csa * th
        phf = np.concatenate([ph[..., :1], 0.5 * (ph[..., 1:] + ph[..., :-1]), ph[..., -1:]], axis=-1)
        F = phf * (P.kappa * v + vb)                                 # Pa/um on faces
        vc = P.kappa * 0.5 * (v[..., 1:] + v[..., :-1]) + vb
        w = self._face_weights
        if w is None or w.shape[0] != self.N + 1 or w[1] != P.h:
            w = np.full(self.N + 1, P.h)
            w[0] = w[-1] = 0.5 * P.h
            self._face_weights = w
        mf = self.membrane_force(g)
        fb = np.sum(w * F, axis=-1) + mf
        scale = np.sum(w * np.abs(F), axis=-1) + np.abs(mf)
        with np.errstate(invalid="ignore", divide="ignore"):
            rel = np.where(scale > 0, fb / scale, 0.0)
        return {"force/F": F, "force/F_c": P.Phi0 * th * vc,
                "diagnostics/force_balance": fb,
                "diagnostics/force_balance_rel": rel if np.ndim(rel) else float(rel),
                "diagnostics/actin_mass": np.sum(P.h * th, axis=-1),
                "diagnostics/actin_assembly": np.sum(P.h * laws.assembly(th, P)[0], axis=-1)}

    def observables(self, f, g):
        return {"v_b": float(g["v_b"]), "actin_mass": float(np.sum(self.P.h * f["theta"]))}

    def observables_batch(self, F, G):
        return {"v_b": np.asarray(G["v_b"], dtype=float), "actin_mass": np.sum(self.P.h * F["theta"], axis=-1)}

    def indicators(self, f, g):
        """Fig. CurvesFcsa's indicators from full arrays: the load |F_c| = |Phi0 theta v_c|
        per FA site and c_sa in the cell at the rear and at the (leading) tip.  The front
        is y = L for v_b >= 0 (at rest, v_b = 0, the rear is y = 0 by convention)."""
        P = self.P
        th, csa, v = f["theta"], f["c_sa"], f["v"]
        vb = g["v_b"]
        Fc = np.abs(P.Phi0 * th * (P.kappa * 0.5 * (v[1:] + v[:-1]) + vb))
        rear, tip = (0, -1) if vb >= 0 else (-1, 0)
        return {"Fc_rear": float(Fc[rear]), "Fc_tip": float(Fc[tip]),
                "csa_rear": float(csa[rear]), "csa_tip": float(csa[tip])}

    def mode_parity(self, f, field="theta"):
        """'odd' or 'even' under the mirror y -> L - y of a (real) mode, from its ``field``
        component on the cells, with the ratio of the smaller to the larger of
        ||f -+ f(L - y)||.  Odd modes move the fragment (they carry v_b)."""
        a = np.asarray(f[field])
        r = a[::-1]
        e, o = np.linalg.norm(a - r), np.linalg.norm(a + r)   # e small: even, o small: odd
        return ("even", e / max(o, 1e-300)) if e < o else ("odd", o / max(e, 1e-300))


class SimplifiedFragment(Fragment1D):
    """Sec. 4.3: myosin slaved to theta, varphi = Phi_u = 0, no tip polymerization (V = 0)."""

    name = "simplified"
    FIELDS = (THETA, *INTEGRINS, VELOCITY)
    # S = psi(theta) - sigma(theta): psi~0 derived from psi0 alpha_m m_f0/delta_m0 (psi_scale)
    PARAMS = Fragment1D.PARAMS + ("mu", "sigma0", "psi0") + stress.PARAMS_SIMPLIFIED
    READINGS = stress.READINGS_SIMPLIFIED

    def __init__(self, P):
        super().__init__(P)
        self.eq = self.homogeneous_equilibrium(self.P)

    # ---------------------------------------------------------- equilibrium ----
    @staticmethod
    def homogeneous_equilibrium(P):
        th = actin.equilibrium(P)
        return {"theta": th, **integrins.equilibrium(P, P.a_max * th), "v": 0.0, "v_b": 0.0}

    def field_scales(self):
        e = self.eq
        return {"theta": e["theta"], **integrins.scales(self.P, e), "v": V_SCALE, "v_b": V_SCALE}

    # ------------------------------------------------------------- residual ----
    def residual(self, t, U, Ud):
        P, sc = self.P, self.field_scales()
        ops = self.stencil(U, Ud)
        h = P.h
        th, thm = U.C("theta"), U.C("theta", -1)
        v0, v1, vm = U.C("v"), U.C("v", 1), U.C("v", -1)
        vb = U.G("v_b")
        kap = P.kappa
        vf = ops.face_field("v")

        # F-actin mass balance (MassBalance): zero flux at the tips (v~ = 0 there)
        rows = {"theta": actin.row(ops, P, sc["theta"], vf, None, P.upwind_eps)}

        # integrins (dtcf)-(dtcsa); v_c = kappa v~ + v_b at cell centres
        vc_cell = kap * 0.5 * (v0 + v1) + vb
        rows.update(self.integrin_rows(ops, U, Ud, sc, vc_cell, lambda f: kap * vf(f), lambda f: -vb))

        # Stokes (varphi = 0 so p is constant and drops out) on the dual cell of face j
        S0 = stress.stress_simplified(th, P)
        Sm = stress.stress_simplified(thm, P)
        Phi = self.face_friction(ops, U)
        vc_face = kap * v0 + vb
        stokes = (P.mu * th * (v1 - v0) - P.mu * thm * (v0 - vm)) / h**2 + (S0 - Sm) / h - Phi * vc_face
        dscale = P.mu * sc["theta"] / h**2 * sc["v"]
        rows["v"] = where(ops.inner, stokes / dscale, -2.0 * v0 / sc["v"])   # v~ = 0 at the tips

        # force balance (SubstrateForce with Phi_u = 0): int Phi0 c_sa theta v_c = 0
        gscale = P.L * P.Phi0 * sc["c_sa"] * sc["theta"] * sc["v"]
        grows = {"v_b": ops.trapezoid() * Phi * vc_face / gscale}
        return rows, grows


def dispersion_simplified(P, theta, c_sa, k):
    """Continuum growth rate of a Fourier mode exp(i k y) of the homogeneous state of the
    simplified model (theta branch; v_b = 0, valid for the even modes on [0, L]):

        lambda(k) = theta S' k^2/(mu theta k^2 + kappa Phi) + R',

    S = psi - sigma at theta, Phi = Phi0 c_sa theta, R' = dR/dtheta.  Returns lambda(k) and
    the k -> infinity limit S'/mu + R'."""
    _, dS = laws.stress_simplified(np.asarray(theta, dtype=float), P)
    _, dR = laws.assembly(np.asarray(theta, dtype=float), P)
    Phi = P.Phi0 * c_sa * theta
    k2 = np.asarray(k, dtype=float) ** 2
    lam = theta * dS * k2 / (P.mu * theta * k2 + P.kappa * Phi) + dR
    return lam, float(dS / P.mu + dR)
