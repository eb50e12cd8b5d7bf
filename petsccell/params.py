"""Every parameter of petsccell once: symbol, default, unit, meaning, bounds.

The paper's parameter table (tab:parameter) and the Sec. 4.2/4.3 text are the source of
the defaults.  Every place where the printed model is ambiguous or inconsistent is a
*reading*: an option with named choices (``-cell_<reading> <choice>``), so a run can
be made "as printed" or "as read".  Options are read here and nowhere else
(``from_options``); derived rates (alpha^+ = gamma^+ = Adh0*alpha, ...) are computed in
one place (``derive``).  No PETSc import at module level: ``Params`` can be built from a
plain dict for tests.

Units throughout: um (micrometre), min, uM (micromolar), Pa.
"""
from __future__ import annotations

import difflib
import math
import os
import re
from dataclasses import dataclass
from types import SimpleNamespace

import numpy as np

from .defaults import LATE_PREFIXES, SOLVER_NAMES
from .laws import assembly_equilibrium


class ParamError(ValueError):
    """Bad user input: the CLI prints the message as one line and exits non-zero."""


@dataclass(frozen=True)
class Param:
    name: str            # option name without the -cell_ prefix
    default: object      # number / str / bool, or dict {reading_choice: value}
    unit: str
    meaning: str
    kind: str = "real"   # real | int | str | bool
    bounds: str = "nonneg"  # nonneg | pos | unit_open (0,1) | unit_closed [0,1] | any | int>=K | int:lo:hi | range:lo:hi
    group: str = "model"
    depends: str = ""    # name of the reading that selects the default (if default is a dict)
    choices: tuple = ()  # for kind == "str"


@dataclass(frozen=True)
class Reading:
    name: str
    choices: dict        # choice -> one-line description
    default: str
    item: str            # where in the paper / note
    meaning: str
    printed: str = ""    # the choice that is "the model as printed"


# --------------------------------------------------------------------------------------
# Readings of the paper (see ../shared/notes/paper-readings.md and docs/model.md)
# --------------------------------------------------------------------------------------
READINGS = [
    Reading("R_scale",
            {"printed": "R = (k_on a_g - k_off) B - r theta as printed (no zero in (0,1))",
             "amax": "assembly term divided by a_max (still no zero in (0,1))",
             "amax2": "assembly term divided by a_max^2 (theta* ~ 0.074 at Arp0 = 10)"},
            "amax2", "eq. (Assembly); note item 1",
            "scale of the F-actin assembly term in R(theta)", printed="printed"),
    Reading("pi0",
            {"text": "pi0^f = pi0^c = 5 Pa/uM (Sec. 4.2 text)",
             "table": "pi0^f = pi0^c = 0.0125 Pa/uM (parameter table)"},
            "text", "Sec. 4.2 item 2 vs tab:parameter; note item 2",
            "tip polymerization pressure coefficients", printed="table"),
    Reading("kappa",
            {"text": "kappa = 1 (Sec. 4.2 item 3: v_c = v)",
             "table": "kappa = 0.5 (parameter table)"},
            "text", "Sec. 4.2 item 3 vs tab:parameter; note item 4",
            "cortical slip parameter in v_c = kappa v~ + v_b", printed="table"),
    Reading("psi_form",
            {"exp": "psi = psi~0 theta^2 exp(-2 theta/theta_opt) (Sec. 4.3 item 1)",
             "hill": "psi = psi^ theta^2/(1 + theta^2/theta_opt^2) (eq. ContractionTheta)"},
            "hill", "Sec. 4.3 item 1, eq. (ContractionTheta); note item 7",
            "contractile stress law of the simplified model", printed="exp"),
    Reading("psi_scale",
            {"table": "psi~0 = 0.625 Pa (parameter table)",
             "eq": "psi0 alpha_m m_f0/(a_max delta_m0) = 3.4e-5 Pa (eq. ContractionTheta as printed)",
             "consistent": "psi0 alpha_m m_f0 a_max/delta_m0 = 21.7 Pa (dimensionally consistent)"},
            "consistent", "tab:parameter vs eq. (ContractionTheta); note item 7",
            "coefficient of the simplified contractile stress", printed="table"),
    Reading("stress_scale",
            {"one": "stress parameters (psi0, sigma0, mu, varphi, Phi0) as in the table",
             "x400": "psi0, sigma0, mu, varphi, Phi0 in units of 400 Pa (the pi0 text/table ratio)",
             "x400_internal": "only mu, psi0, sigma0 x 400 (varphi, Phi0 as in the table)"},
            "x400_internal", "note item 9", "scale of the table's stress parameters (full model only)",
            printed="one"),
    Reading("force_sign",
            {"zeroforce": "Phi_u L v_b = -int Phi v_c (eqs. ZeroForce, Tension_u)",
             "printed": "Phi_u L v_b = +int Phi v_c (eq. SubstrateForce as printed)"},
            "zeroforce", "eq. (SubstrateForce) vs (ZeroForce); note structure section",
            "sign of the substrate force balance (full model)", printed="printed"),
    Reading("tip_resistance",
            {"literal": "mu_Gamma evaluated with m_b = 0 at the inflow face, numbers in uM",
             "cell": "mu_Gamma evaluated with the boundary cell's m_b"},
            "literal", "eq. (Polymerization); note item 3",
            "where m_b is taken in the tip resistance (full model)", printed="literal"),
    Reading("tip_resistance_units",
            {"literal": "a_max mu_Gamma(m_b)(a^B - a^c) V with a^B, a^c, a_max in uM (units do not close)",
             "no_amax": "mu_Gamma(m_b)(a^B - a^c) V without the factor a_max"},
            "literal", "eq. (Polymerization); note item 3", "units of the tip resistance term (full model)",
            printed="literal"),
    Reading("pulse_region",
            {"quarter": "the pulse acts on [0, L/4] (the left quarter)",
             "half": "the pulse acts on [0, L/2] (the left half)"},
            "quarter", "Fig. PolStab, Sec. 4.2 ('locally at the left cell side'); note item 6",
            "extent of the myosin pulse (-cell_pulse_width overrides)", printed="quarter"),
    Reading("bell_force",
            {"site": "Bell factors exp(rho |F_c|) on the load per FA site F_c = Phi0 theta v_c [Pa um]",
             "traction": "on the traction density |F_v| = c_sa |F_c| [Pa/um] (units of rho F_v do not close)"},
            "site", "eqs. (dtca)-(dtcsa), (CorticalFriction); note item 8",
            "load entering the Bell rupture factors", printed="site"),
    Reading("tip_theta",
            {"fixed": "inflow theta at a polymerizing tip is -cell_theta_in",
             "cell": "inflow theta is the boundary cell's theta"},
            "fixed", "note item 5", "F-actin volume fraction carried in at a polymerizing tip",
            printed="cell"),
    Reading("tip_law_theta",
            {"cell": "tip laws (a^B, a^f, sigma, 1-theta) at the boundary cell's theta",
             "inflow": "tip laws at the inflow value -cell_theta_in"},
            "cell", "note, second screening", "theta at which the tip laws are evaluated (full model)",
            printed="cell"),
    Reading("myosin",
            {"dynamic": "m_f, m_b by eqs. (dtmf), (dtmb) with the quadratic delta_m (Sec. 4.2)",
             "star": "m_f = m_f0, m_b = m_b*(a) pseudo-steady, eq. (MyosinStar)"},
            "dynamic", "Sec. 4.2 vs eq. (MyosinStar)", "myosin kinetics of the full model",
            printed="dynamic"),
]
READING_BY_NAME = {r.name: r for r in READINGS}

# --------------------------------------------------------------------------------------
# Parameters.  Table values unless stated; 'depends' names the reading that picks the default.
# --------------------------------------------------------------------------------------
_M = "model"
PARAMS = [
    # F-actin assembly, eqs. (Assembly), (BarbedEnds)
    Param("a_g", 30.0, "uM", "G-actin concentration"),
    Param("a_max", 800.0, "uM", "maximal F-actin concentration (a = theta a_max)", bounds="pos"),
    Param("k_on", 696.0, "1/(min uM)", "polymerization rate at barbed ends"),
    Param("k_off", 258.0, "1/min", "depolymerization rate at barbed ends"),
    Param("omega", 1250.0, "1/min", "capping rate", bounds="pos"),
    Param("r", 0.2, "1/min", "lumped F-actin disassembly rate"),
    Param("epsilon", 0.75, "1/min", "basal nucleation rate"),
    Param("Arp0", 10.0, "uM", "activated Arp2/3 concentration"),
    Param("nu_a", 60.0, "1/(min uM)", "Arp2/3-induced nucleation rate (nu0 = nu_a Arp0)"),
    Param("K_a", 3.0, "uM", "half-saturation concentration for nucleation", bounds="pos"),
    # myosin, eqs. (dtmf), (dtmb), (delta-m)
    Param("m_f0", 10.0, "uM", "reservoir concentration of free myosin-II"),
    Param("D_m", 0.5, "um^2/min", "free myosin diffusivity"),
    Param("alpha_m", 0.5, "1/(min uM)", "F-actin binding rate of myosin-II"),
    Param("delta_m0", 3.0, "1/min", "dissociation rate of bound myosin-II", bounds="pos"),
    Param("a_opt", 40.0, "uM", "optimal F-actin concentration for myosin binding", bounds="pos"),
    # integrins, eqs. (dtcf)-(dtcsa)
    Param("c_f0", 50.0, "1/um^2", "free integrin reservoir at the tips (Dirichlet value)", bounds="pos"),
    Param("D_f", 0.5, "um^2/min", "free integrin diffusivity", bounds="pos"),
    Param("Adh0", 3.0, "1", "available substrate sites per integrin (alpha^+ = gamma^+ = Adh0 alpha)",
          bounds="pos"),
    Param("Talin", 0.0125, "1", "F-actin association factor (beta0^+ = delta0^+ = alpha Talin)", bounds="pos"),
    Param("Fifactor", 50.0, "1", "focal complex factor (beta0^- = alpha/Fifactor)", bounds="pos"),
    Param("Fefactor", 50.0, "1", "focal adhesion factor (gamma0^- = alpha/Fefactor)", bounds="pos"),
    Param("alpha", 5.0, "1/min", "integrin base rate (alpha^- = delta^- = alpha)", bounds="pos"),
    Param("rho_beta", 11.7, "1/(Pa um)", "Bell rupture coefficient, F-actin link"),
    Param("rho_gamma", 11.7, "1/(Pa um)", "Bell rupture coefficient, substrate link"),
    # mechanics, eqs. (Stokes), (Darcy), (Stress)-(Swelling)
    Param("psi0", 0.0163, "Pa/uM", "contractile stress per bound myosin (psi = psi0 theta m_b)"),
    Param("psi0_tilde", {"table": 0.625, "eq": None, "consistent": None}, "Pa",
          "simplified contractility coefficient (default from -cell_psi_scale)", depends="psi_scale"),
    Param("sigma0", 0.125, "Pa", "swelling pressure strength (sigma = sigma0 |ln(1-theta)|)"),
    Param("mu", 0.625, "Pa min", "viscosity of the F-actin phase (mu theta)", bounds="pos"),
    Param("kappa", {"text": 1.0, "table": 0.5}, "1", "cortical slip parameter (default from -cell_kappa_reading)",
          bounds="unit_closed", depends="kappa"),
    Param("varphi", 2.0, "Pa min/um^2", "network-solvent drag coefficient (full model)"),
    Param("Phi0", 0.02, "Pa min", "friction per actin-substrate bound integrin (Phi = Phi0 c_sa theta)",
          bounds="pos"),
    Param("Phi_u_coef", 6.0, "Pa min/um^2", "membrane friction per unit Adh0 (Phi_u = Adh0 Phi_u_coef; full model)"),
    Param("L", 10.0, "um", "fragment length", bounds="pos"),
    # tip (Sec. 3 boundary pressures; Sec. 4.2 text), full model
    Param("pi0_f", {"text": 5.0, "table": 0.0125}, "Pa/uM", "ratchet polymerization pressure coefficient",
          depends="pi0"),
    Param("pi0_c", {"text": 5.0, "table": 0.0125}, "Pa/uM", "clamp-motor polymerization pressure coefficient",
          depends="pi0"),
    Param("kappa_Gamma", 0.5, "1", "tip curvature weight of membrane tension", bounds="unit_closed"),
    Param("alpha0_f", 2.0, "1", "exposed barbed ends per Arp2/3 (a^f = alpha0_f Arp0 a^F/(K_a + a^F))"),
    Param("A", 50.0, "uM", "total F-actin binding sites at the tip (a^B pseudo-equilibrium)", bounds="pos"),
    Param("K", 158.1, "uM", "dissociation constant of tip binding (a^B)", bounds="pos"),
    Param("ac_ratio", 0.1, "1", "clamp-bound fraction a^c/a^B", bounds="unit_closed"),
    Param("mu_Gamma0", 0.1, "Pa min/um", "tip resistance mu_Gamma(m_b) = mu_Gamma0 (1 + mu_Gamma_mb m_b)"),
    Param("mu_Gamma_mb", 45.0, "1/uM", "myosin enhancement of the tip resistance"),
    Param("tau0", 25.0, "Pa", "minimal tip membrane tension"),
    Param("theta_in", 0.05, "1", "inflow theta at a polymerizing tip (-cell_tip_theta fixed)",
          bounds="unit_open"),
    # --- configuration and numerics -------------------------------------------------
    Param("model", "simplified", "", "configuration (the registry of petsccell.models)",
          kind="str", group="run"),
    Param("N", 100, "", "number of finite-volume cells on [0, L]", kind="int", bounds="int:8:1000000",
          group="numerics"),
    Param("upwind_eps", 0.0, "um/min", "smoothing of |w| in upwind fluxes (0: exact upwind)",
          group="numerics"),
    Param("bell_eps", 0.0, "Pa um", "smoothing of |F_c| in the Bell factors (0: exact |F_c|)",
          group="numerics"),
    Param("jac", "analytic", "", "Jacobian: analytic | fd (finite differences, colored)", kind="str",
          group="numerics", choices=("analytic", "fd")),
    # --- solvers (petsccell/solvers.py, docs/solvers.md; PETSc's -ksp_/-pc_ options win) ---
    Param("solver", "auto", "", "linear solver of every Newton step (auto: the model's choice, else "
          "direct where parallel, else bjacobi; docs/solvers.md)", kind="str",
          group="numerics", choices=SOLVER_NAMES),
    # --- end solvers ---
    # --- time integration and preconditioner set-up (issue 16; benchmarks/README.md) ---
    Param("bdf_adapt_order", False, "", "variable-order TSBDF: after each accepted step choose the order "
          "(1 to -ts_bdf_order, default 4) whose local-error estimate allows the largest next step, as "
          "scipy's BDF and DASSL do (run.BDFOrderController; default: the fixed order -ts_bdf_order, 2)",
          kind="bool", group="run"),
    Param("pc_reset", True, "", "reset the linear solver (KSPReset) when the Jacobian's pattern grows "
          "(the fieldsplit sub-solvers then read their options again: solvers.reset); 0: no reset, "
          "PCSetUp redoes the symbolic set-up (1 rank only: on n ranks ASM and block Jacobi cannot "
          "follow the growth; docs/solvers.md)", kind="bool", group="run"),
    # --- end time integration ---
    # --- Jacobian reuse (issue 16; run.JacobianReuse, benchmarks/README.md) ---
    Param("jacobian_reuse", 0, "", "lagged Jacobian: the IJacobian is A + shift M with the exact shift "
          "and A = dF/dU at most this many accepted steps old, made afresh after a rejected step or a "
          "Newton failure; needs a constant M = dF/dU' (refused otherwise); 0: a fresh Jacobian at every "
          "request", kind="int", bounds="int:0:1000000000", group="run"),
    # --- end Jacobian reuse ---
    Param("t_final", 200.0, "min", "final time (same as -ts_max_time; the latter wins)", group="run"),
    Param("perturb_amp", 0.05, "1", "signed relative amplitude of the odd initial theta perturbation "
          "(>0: more actin towards x = L; the high-actin side usually becomes the rear)",
          bounds="any", group="run"),
    Param("perturb_sym", 0.0, "1", "relative amplitude of the even (central bump) initial theta "
          "perturbation, the paper's unpolarized initial condition", bounds="any", group="run"),
    Param("perturb_time", 0.0, "min", "apply the theta perturbations at this time instead of t = 0 "
          "(e.g. to the resting state)", group="run"),
    # protocols (full model): myosin pulse (Fig. PolStab), one-sided polymerization stimulus
    Param("pulse_rate", 0.0, "1/min", "extra m_f -> m_b activation rate alpha_m^+ in the pulse region",
          group="protocol"),
    Param("pulse_start", 0.0, "min", "start of the myosin pulse", bounds="any", group="protocol"),
    Param("pulse_duration", 0.5, "min", "duration of the myosin pulse", group="protocol"),
    Param("pulse_width", {"quarter": 0.25, "half": 0.5}, "1",
          "pulse region [0, w L] at the left side (default from -cell_pulse_region)",
          bounds="unit_closed", group="protocol", depends="pulse_region"),
    Param("stim_poly", 0.0, "1", "continuous one-sided stimulus: p^f + p^c at the left tip x (1 + s)",
          bounds="any", group="protocol"),
    Param("restart", "", "", "continue the run of this HDF5 run file (same model and grid) from its last record",
          kind="str", group="run"),
    Param("restart_time", -1.0, "min", "restart from the record at this time instead of the last one (<0: the last)",
          bounds="any", group="run"),
    Param("output", "", "", "HDF5 output file (default runs/<options-file-stem or model>.h5)",
          kind="str", group="output"),
    Param("overwrite", False, "", "replace existing files that are not outputs of this same run "
          "(never the restart source)", kind="bool", group="output"),
    Param("output_dt", 1.0, "min", "output interval", bounds="pos", group="output"),
    Param("output_project", False, "", "project records between time steps onto the algebraic constraints "
          "(one Newton solve per record: exact constraints, at the cost of a Jacobian; default: the "
          "BDF interpolant of all unknowns, accurate to the integration tolerance)",
          kind="bool", group="output"),
    Param("output_max_gb", 2.0, "GB", "refuse a run whose output file would exceed this size (projected: "
          "records x (fields x points + globals + observables + diagnostics) x 8 B); sizes above 100 MB are "
          "printed", bounds="pos", group="output"),
    Param("progress", 2.0, "s", "wall-clock interval of progress lines (0: off)", group="output"),
    Param("steady_tol", 0.0, "1/min", "stop when max |dU/dt|/scale < tol on 2 consecutive steps (0: off)",
          group="run"),
    Param("dt_stop", 1e-7, "min", "stop with one line when 10 consecutive accepted time steps are shorter "
          "than this (a step-size collapse: a blow-up, or a switch Newton cannot cross; 0: off)",
          bounds="nonneg", group="run"),
    Param("plot", False, "", "write a PNG of v_b(t) and final profiles next to the output",
          kind="bool", group="output"),
    # --- `petsccell sweep` ---------------------------------------------------------
    Param("sweep", "", "", "parameter to sweep (a -cell_ parameter name, e.g. Adh0)", kind="str",
          group="sweep"),
    Param("sweep_values", "", "", "comma-separated values of the swept parameter", kind="str", group="sweep"),
    Param("sweep_range", "", "", "alternatively start:stop:n[:log] (n values, log-spaced with :log)",
          kind="str", group="sweep"),
    Param("sweep_out", "", "", "sweep directory (default runs/sweep_<param>); resumable", kind="str",
          group="sweep"),
    Param("sweep_groups", 0, "", "number of rank groups solving points in parallel (0: one per rank)",
          kind="int", bounds="int:0:100000", group="sweep"),
    Param("sweep_polish", True, "", "finish each point with a direct steady solve and its eigenvalues",
          kind="bool", group="sweep"),
    Param("sweep_save", False, "", "keep each point's run file (points/<i>.h5)", kind="bool", group="sweep"),
    # --- `petsccell continue` ------------------------------------------------------
    Param("cont_param", "", "", "continuation parameter (e.g. Adh0, Arp0, mu)", kind="str", group="continuation"),
    Param("cont_to", 0.0, "(param's)", "end value of the continuation parameter, in the unit of -cell_cont_param",
          bounds="any", group="continuation"),
    Param("cont_log", False, "", "continue in log10 of the parameter", kind="bool", group="continuation"),
    Param("cont_ds", 0.05, "1", "initial arclength step (scaled norm)", bounds="pos", group="continuation"),
    Param("cont_ds_max", 0.5, "1", "largest arclength step", bounds="pos", group="continuation"),
    Param("cont_points", 200, "", "largest number of points", kind="int", bounds="int:2:1000000",
          group="continuation"),
    Param("cont_stability", True, "", "leading eigenvalues at each point (shift-invert Arnoldi)", kind="bool",
          group="continuation"),
    Param("cont_out", "", "", "output stem (default runs/cont_<param>)", kind="str", group="continuation"),
    Param("eig_shifts", "0.05,6", "1/min", "2-D eigenvalues: comma-separated shifts of the shift-invert Arnoldi, "
          "one iteration per shift (each finds the eigenvalues nearest it), the union classified",
          kind="str", group="continuation"),
    Param("tw_guess", "run", "", "2-D solve: start from the run state (restart, else the model's initial state) "
          "or from the radial state plus a multiple of its rightmost n = 1 mode (eig)", kind="str",
          group="continuation", choices=("run", "eig")),
    Param("tw_speed", 0.0, "um/min", "2-D: speed of the first travelling wave of a branch switch, and of the "
          "-cell_tw_guess eig start (0: 2 % of the model's velocity scale; keller_segel: nondimensional)",
          group="continuation"),
    Param("tw_mode", 1, "", "2-D continue: the angular mode n of the branch switch from the radial branch: "
          "1 the travelling waves (the n = 1 crossing), n >= 2 the stationary states of n-fold symmetry "
          "(the crossing of the rightmost n rate; an elongated cell for n = 2)", kind="int", bounds="int:1:1000000",
          group="continuation"),
    Param("tw_amp", 0.0, "um", "2-D continue, -cell_tw_mode n >= 2: the amplitude a of the first stationary state "
          "of the switch, the cos(n phi) coefficient of the edge's S = R^2/2 over the cell radius (R's to first "
          "order; the second state at 2a; 0: 1 % of the cell radius; keller_segel: nondimensional)",
          group="continuation"),
    # --- `petsccell convergence` ---------------------------------------------------
    Param("refine", "", "", "cell numbers of the space refinement series, e.g. 100,200,400,800", kind="str",
          group="convergence"),
    Param("refine_time", "", "", "time refinement series at the options' N: by TS tolerance (tol) or fixed step (dt)",
          kind="str", group="convergence", choices=("", "tol", "dt")),
    Param("refine_time_values", "", "", "tolerances (tol; default 1e-3,...,1e-7) or steps in min (dt) of the "
          "time series", kind="str", group="convergence"),
    Param("refine_out", "", "", "output stem of the tables and figure (default runs/convergence_<stem>)",
          kind="str", group="convergence"),
]
# --- 2-D cell --- (issue 10: petsccell/cell2d.py, docs/cell2d.md); one contiguous block
READINGS += [
    Reading("edge_tension",
            {"constant": "tau_Gamma as a constant boundary pressure, no in-plane curvature (Sec. 3, 4.1)",
             "laplace": "boundary pressure tau_Gamma (1 + h_tip kappa) (a Laplace pressure of the tip)"},
            "laplace", "eqs. (ExtPressure_a/_s), Sec. 4.1 item 1",
            "membrane tension at the 2-D edge", printed="constant"),
    Reading("rate_sym",
            {"half": "E = (grad v + grad v^T)/2 (1-D limit: mu theta v_x, as in the 1-D models)",
             "full": "E = grad v + grad v^T"},
            "half", "eq. (Stokes): the symmetrized rate (see Kuusela & Alt 2009, not available)",
            "symmetrized rate in the 2-D Stokes equation", printed="half"),
    Reading("disruption",
            {"none": "no threshold: every edge point may detach (complementarity V >= 0 vs Dirichlet_p)",
             "constant": "the edge detaches where the normal network tension exceeds -cell_disrupt_T",
             "aB": "threshold -cell_disrupt_T a^B/A with a^B = A a/(K_B + a) (Sec. 4.1 item 3)"},
            "aB", "Sec. 4.1 item 3", "network disruption threshold at the 2-D edge", printed="aB"),
    Reading("kappa_Gamma",
            {"table": "kappa_Gamma = -cell_kappa_Gamma (table: 0.5) in eqs. (ExtPressure_a/_s)",
             "zero": "kappa_Gamma = 0: the tension acts on both phases alike (P_a = P_s = tau_Gamma)"},
            "table", "eqs. (ExtPressure_a/_s), tab:parameter", "share of the membrane tension on the cytosol",
            printed="table"),
    Reading("myosin2d",
            {"fixed": "psi = psi(theta) pointwise: m_f = m_f0, m_b = m_b*(theta) (Sec. 4.1 item 4; no short-wave "
                      "cutoff)",
             "smoothed": "(1 - l_m^2 Laplace) psi = psi(theta), zero flux at the edge (bound myosin relaxing to "
                         "m_b*(theta) over the length -cell_l_m: a short-wave cutoff of the contractility)"},
            "smoothed", "Sec. 4.1 item 4 and its closing remark (the fixed free myosin is what the 2-D "
            "simplification gets wrong)", "contractile stress of the 2-D cell", printed="fixed"),
    Reading("tip2d",
            {"polymerize": "sticky edge points polymerize (ratchet and clamp pressures, resistance, inflow theta_in V: "
                           "the 1-D full model's tip law), torn-off points do not (ThetaZero)",
             "off": "no active polymerization at the edge (p^f = p^c = 0, Sec. 4.1 item 2): cell2d's edge law"},
            "polymerize", "Sec. 3 boundary conditions vs Sec. 4.1 item 2",
            "edge polymerization of the 2-D full model (-cell_model cell2d_full)", printed="polymerize"),
    Reading("noise2d",
            {"modes": "seeded amplitudes of the smooth modes rho^n cos(m pi rho) (cos, sin)(n phi), n <= "
                      "-cell_noise_n, m <= -cell_noise_m: the same forcing on every grid (a seeded run converges)",
             "cells": "white noise per grid cell (the forcing changes with the grid: onset times do not converge)"},
            "modes", "Sec. 4.1 ('tiny stochastic perturbations imposed to the F-actin polymerization rate')",
            "spatial structure of the 2-D polymerization noise", printed="cells"),
    Reading("stress_scale2d",
            {"one": "mu, sigma0 and the contractility as in the table (friction length sqrt(mu/(Phi0 c_sa)) "
                    "= 0.075 um)",
             "x400": "mu, sigma0, psi0 (so psi~) in units of 400 Pa, varphi and Phi0 as in the table (the 1-D "
                     "full model's x400_internal): friction length 1.5 um"},
            "x400", "note item 9 (the pi0 text/table ratio)", "scale of the internal stresses of the 2-D cell",
            printed="one"),
]
READING_BY_NAME.update({r.name: r for r in READINGS})
PARAMS += [
    Param("R_cell", 6.0, "um", "initial radius of the 2-D cell (a circle)", bounds="pos"),
    Param("tau_Gamma", 25.0, "Pa", "membrane tension at the 2-D edge (a boundary pressure; the table's tau0, for "
          "the x400 stress scale)"),
    Param("h_tip", 0.2, "um", "lamellar tip height: Laplace pressure tau_Gamma h_tip kappa (-cell_edge_tension laplace)"),
    Param("disrupt_T", 132.0, "Pa", "network disruption threshold at the 2-D edge (-cell_disruption; at m_f0 = 30 "
          "uM the threshold T_d a^B/A is 1.6 psi at theta*: the circle starts attached)"),
    Param("K_B", 50.0, "uM", "half-saturation of tip-bound actin a^B = A a/(K_B + a) (2-D threshold)", bounds="pos"),
    Param("l_m", 1.0, "um", "smoothing length of the contractile stress (-cell_myosin2d smoothed)"),
    Param("Nr", 32, "", "2-D grid: radial cells (Nr Nphi at most 1000000)", kind="int", bounds="int:4:100000",
          group="numerics"),
    Param("Nphi", 64, "", "2-D grid: angular cells (Nr Nphi at most 1000000)", kind="int", bounds="int:8:100000",
          group="numerics"),
    Param("grade_r", 1.0, "1", "2-D grid: radial grading, the centre cell's radial width over the edge cell's (1: "
          "uniform; > 1: cells refined towards the edge by rho = tanh(beta xi)/tanh(beta), cosh^2 beta = grade_r)",
          bounds="range:1:10000", group="numerics"),
    Param("theta_floor", 1e-3, "1", "floor of theta in the Darcy coefficient (1 - theta)/(varphi theta) (2-D)",
          bounds="pos", group="numerics"),
    Param("frame_relax", 1.0, "1/min", "drift correction of the frame's centroid condition (2-D)",
          group="numerics"),
    Param("starshape_min", 0.2, "1", "stop when min cos(alpha) = R/sqrt(R^2 + R'^2) falls below (2-D)",
          bounds="unit_open", group="run"),
    Param("noise_amp", 1e-3, "1", "relative amplitude of the polymerization-rate noise (2-D)", group="run"),
    Param("noise_dt", 0.5, "min", "time between independent noise fields (linear in between; 2-D)",
          bounds="pos", group="run"),
    Param("noise_n", 4, "", "largest angular wavenumber of the smooth noise modes (-cell_noise2d modes; 2-D; at most Nphi/2)",
          kind="int", bounds="int:0:1000", group="run"),
    Param("noise_m", 2, "", "largest radial index of the smooth noise modes (-cell_noise2d modes; 2-D; at most Nr/2)",
          kind="int", bounds="int:0:1000", group="run"),
    Param("seed", 0, "", "seed of the polymerization noise (identical on any number of ranks; 2-D)",
          kind="int", bounds="int:0:4294967295", group="run"),
]
# --- end 2-D cell ---
# --- 2-D full model --- (issue 14: petsccell/cell2d_full.py, docs/model.md section 9); one contiguous block
READINGS += [
    Reading("psi_edge2d",
            {"zeroflux": "(1 - l_m^2 Laplace) psi = psi0 theta m_b with zero flux of psi through the edge",
             "source": "psi = psi0 theta m_b of the outer cell on the edge face (Dirichlet: the contractile stress "
                       "at the edge is not smoothed)"},
            "zeroflux", "eq. (Contraction) with -cell_myosin2d smoothed (no edge condition is printed: the "
            "smoothing is petsccell's)", "edge condition of the smoothed contractility (2-D full model)",
            printed="source"),
    Reading("integrin_init2d",
            {"equilibrium": "constant densities: the unloaded homogeneous equilibrium at theta* with c_f = c_f0",
             "local": "the unloaded equilibrium at each cell's initial theta (not constant: larger c_sa in the centre)"},
            "equilibrium", "Sec. 4.1 ('we start with constant integrin densities'; the values are not given)",
            "initial integrin densities of the 2-D full model", printed="equilibrium"),
]
READING_BY_NAME.update({r.name: r for r in READINGS})
PARAMS += [
    Param("edge_drag", 0.0, "Pa min/um", "tangential drag of the edge membrane (u = 0) on the network: edge "
          "traction -edge_drag (v . t) t (0: zero tangential traction; 2-D full model)"),
    Param("pulse_x0", -3.0, "um", "the 2-D pulse region: cells with x - X_c < pulse_x0 (frame-relative; -3 um = the "
          "left quarter of the diameter of a 6 um circle)", bounds="any", group="protocol"),
    Param("pulse_poly", 0.0, "1", "transient local polymerization stimulus of the 2-D full model: p^f + p^c x (1 + "
          "pulse_poly w(t)) at edge points of the pulse region, w = sin^2(pi (t - start)/duration) during the pulse",
          bounds="any", group="protocol"),
]
# --- end 2-D full model ---
# --- the Keller-Segel verification model (-cell_model keller_segel; petsccell/keller_segel.py,
# docs/keller_segel.md): nondimensional, lengths/time in the units of friction and diffusivity
READINGS += [
    Reading("ks_area",
            {"multiplier": "Pi a Lagrange multiplier: the area is held exactly",
             "elastic": "Pi = -k (|Omega| - A0)/A0 (the nonlocal elastic condition)"},
            "multiplier", "Keller-Segel model, docs/keller_segel.md", "area condition of the Keller-Segel cell",
            printed="elastic"),
    Reading("ks_diffusion",
            {"linear": "Phi(m) = m", "quadratic": "Phi(m) = m + a m^2/2 (-cell_ks_a)"},
            "linear", "Keller-Segel model, docs/keller_segel.md", "myosin diffusion law of the Keller-Segel cell",
            printed="linear"),
]
READING_BY_NAME.update({r.name: r for r in READINGS[-2:]})
PARAMS += [
    Param("ks_Z", 0.1, "1", "Keller-Segel: viscosity/friction length^2 (Z Laplace sigma = sigma - P m)", bounds="pos"),
    Param("ks_P", 1.0, "1", "Keller-Segel: contractility P (the bifurcation parameter)"),
    Param("ks_gamma", 0.05, "1", "Keller-Segel: edge tension (sigma = -gamma kappa + Pi)"),
    Param("ks_R0", 1.0, "1", "Keller-Segel: radius of the initial (radial) disc", bounds="pos"),
    Param("ks_M", 0.0, "1", "Keller-Segel: total myosin (0: pi R0^2, i.e. m0 = 1)"),
    Param("ks_k_area", 1.0, "1", "Keller-Segel: area stiffness k (-cell_ks_area elastic)", bounds="pos"),
    Param("ks_A0", 0.0, "1", "Keller-Segel: rest area A0 (0: pi R0^2; -cell_ks_area elastic)"),
    Param("ks_a", 0.0, "1", "Keller-Segel: quadratic diffusion coefficient a (-cell_ks_diffusion quadratic)",
          bounds="any"),
    Param("ks_mode", 2, "", "Keller-Segel: angular mode of the initial edge perturbation", kind="int",
          bounds="int:0:1000", group="run"),
    Param("ks_amp", 0.0, "1", "Keller-Segel: relative amplitude of the initial edge perturbation", bounds="any",
          group="run"),
    Param("ks_frame_relax", 0.0, "1", "Keller-Segel: drift correction of the frame's centroid condition",
          group="numerics"),
]
PARAM_BY_NAME = {p.name: p for p in PARAMS}

# reading options are spelled -cell_<name>; a reading that shares its name with a parameter
# (kappa) is spelled -cell_<name>_reading.
def reading_option(r: Reading) -> str:
    return r.name + "_reading" if r.name in PARAM_BY_NAME else r.name


READING_OPTION = {reading_option(r): r for r in READINGS}
KNOWN_OPTIONS = set(PARAM_BY_NAME) | set(READING_OPTION)

# parameters that must lie in (0,1) / [0,1] are tagged by bounds; rate-like parameters are >= 0.


def _choices(p: Param, model_names=()):
    """The choices of a string parameter; those of -cell_model are the registry's
    (``petsccell.models``, which validates -cell_model), given by the caller."""
    return tuple(model_names) if p.name == "model" else p.choices


def _check_bounds(p: Param, v):
    b = p.bounds
    if p.kind == "str":
        ch = _choices(p)
        if ch and v not in ch:
            raise ParamError(f"-cell_{p.name}: '{v}' is not one of {', '.join(ch)}")
        return
    if p.kind == "bool":
        return
    if not (isinstance(v, (int, float)) and math.isfinite(v)):
        raise ParamError(f"-cell_{p.name}: value {v!r} is not a finite number")
    if b == "nonneg" and v < 0:
        raise ParamError(f"-cell_{p.name} = {v:g} [{p.unit}] must be >= 0 ({p.meaning})")
    if b == "pos" and v <= 0:
        raise ParamError(f"-cell_{p.name} = {v:g} [{p.unit}] must be > 0 ({p.meaning})")
    if b == "unit_open" and not (0.0 < v < 1.0):
        raise ParamError(f"-cell_{p.name} = {v:g} must lie in (0, 1) ({p.meaning})")
    if b == "unit_closed" and not (0.0 <= v <= 1.0):
        raise ParamError(f"-cell_{p.name} = {v:g} must lie in [0, 1] ({p.meaning})")
    if b.startswith("range:"):             # range:lo:hi (a real number in [lo, hi])
        lo, hi = (float(x) for x in b[6:].split(":"))
        if not (lo <= v <= hi):
            raise ParamError(f"-cell_{p.name} = {v:g} must lie in [{lo:g}, {hi:g}] ({p.meaning})")
    if b.startswith("int>="):
        k = int(b[5:])
        if v < k:
            raise ParamError(f"-cell_{p.name} = {v} must be at least {k} ({p.meaning})")
    if b.startswith("int:"):               # int:lo:hi (the numbers of cells: memory and index range)
        lo, hi = (int(x) for x in b[4:].split(":"))
        cells = p.name in _GRID
        if v < lo:
            raise ParamError(f"-cell_{p.name} = {v} is too small: at least {lo} cells are needed" if cells else
                             f"-cell_{p.name} = {v} must be at least {lo} ({p.meaning})")
        if v > hi:
            raise ParamError(f"-cell_{p.name} = {v:g} is too large: at most {hi}"
                             + (" cells (memory and index range)" if cells else f" ({p.meaning})"))


# --------------------------------------------------------------------------------------
# Layers: what a model may read (physics, grid, numerics) and what only drivers read
# --------------------------------------------------------------------------------------
LAYERS = ("physics", "grid", "numerics", "driver")
_GRID = {"N", "Nr", "Nphi", "grade_r"}
# the experiment's initial data and seeded noise are part of the model's physics
_EXPERIMENT = {"ks_mode", "ks_amp", "perturb_amp", "perturb_sym", "perturb_time", "noise_amp", "noise_dt", "noise_n", "noise_m", "seed"}
_LAYER_OF_GROUP = {"model": "physics", "protocol": "physics", "numerics": "numerics"}


def layer_of(p: Param) -> str:
    """The layer of a parameter: physics (the model's parameters, protocols and initial
    data), grid (resolution), numerics (discretization and solver choices) or driver (run
    length, output, restart, sweeps, continuation, convergence studies)."""
    if p.name in _GRID:
        return "grid"
    if p.name in _EXPERIMENT:
        return "physics"
    if p.name == "starshape_min":
        return "numerics"
    return _LAYER_OF_GROUP.get(p.group, "driver")


class Params(SimpleNamespace):
    """Resolved parameter set: attributes are the parameter names (table values, possibly
    overridden), the chosen readings (``P.readings[name]``) and the derived quantities
    (``derive``).  Plain Python floats/strings; no PETSc.

    The parameters come in layers (``layer_of``); ``layer(name)`` gives one layer as a
    dict and ``for_model()`` the view a model is built with: everything but the driver
    layer, so a model cannot depend on how long it is run or where it is written."""

    def as_attrs(self) -> dict:
        d = {k: v for k, v in vars(self).items() if k not in ("readings", "explicit", "_physical", "_inputs")}
        d.update({f"reading:{k}": v for k, v in self.readings.items()})
        return d

    def layer(self, name) -> dict:
        if name not in LAYERS:
            raise KeyError(f"no parameter layer '{name}' (one of {', '.join(LAYERS)})")
        return {p.name: getattr(self, p.name) for p in PARAMS if layer_of(p) == name}

    def for_model(self):
        drv = {p.name for p in PARAMS if layer_of(p) == "driver"} - {"model"}
        return ModelParams(**{k: v for k, v in vars(self).items() if k not in drv})


class ModelParams(Params):
    """The parameters a model sees (``Params.for_model``): no driver layer."""

    def for_model(self):
        return self


def default_value(p: Param, readings: dict):
    if p.depends:
        return p.default[readings[p.depends]]
    return p.default


def build(values: dict | None = None, readings: dict | None = None) -> Params:
    """Build a validated, derived parameter set from plain dicts (used by tests and by
    ``from_options``).  ``values`` maps parameter names to values, ``readings`` reading
    names to choices."""
    values = dict(values or {})
    readings = dict(readings or {})
    inputs = (dict(values), dict(readings))
    rd = {}
    for r in READINGS:
        ch = readings.pop(r.name, r.default)
        if ch not in r.choices:
            raise ParamError(f"-cell_{reading_option(r)}: '{ch}' is not one of {', '.join(r.choices)}")
        rd[r.name] = ch
    if readings:
        raise ParamError(f"unknown reading(s): {', '.join(readings)}")
    P = Params(readings=rd, explicit=sorted(values), _inputs=inputs)
    for p in PARAMS:
        v = values.pop(p.name) if p.name in values else default_value(p, rd)
        if v is not None:
            if p.kind == "real":
                v = float(v)
            elif p.kind == "int":
                v = int(v)
            _check_bounds(p, v)
        setattr(P, p.name, v)
    if values:
        raise ParamError(f"unknown parameter(s): {', '.join('-cell_' + k for k in values)}")
    derive(P)
    check_grid_size(P)
    check_perturbation(P)
    eig_shifts(P)
    return P


MAX_CELLS_2D = 1_000_000


def eig_shifts(P):
    """The shifts of -cell_eig_shifts [1/min] as a tuple of finite, distinct numbers."""
    raw = str(P.eig_shifts)
    out = []
    for t in raw.split(","):
        try:
            v = float(t)
        except ValueError:
            raise ParamError(f"-cell_eig_shifts: '{raw}' is not a comma-separated list of numbers [1/min], "
                             "e.g. 0.05,6") from None
        if not math.isfinite(v):
            raise ParamError(f"-cell_eig_shifts: '{t.strip()}' is not a finite number [1/min]")
        if v == 0.0:
            raise ParamError("-cell_eig_shifts: 0 is not a shift (the neutral modes are eigenvalues 0: "
                             "the LU of the Jacobian would be singular)")
        if v in out:
            raise ParamError(f"-cell_eig_shifts: the shift {v:g} is given twice")
        out.append(v)
    return tuple(out)


def check_grid_size(P):
    """The 2-D grid -cell_Nr x -cell_Nphi has at most MAX_CELLS_2D cells (memory and index
    range, as -cell_N in 1-D).  Raises ParamError naming the options."""
    n = P.Nr * P.Nphi
    if n > MAX_CELLS_2D:
        raise ParamError(f"-cell_Nr {P.Nr} x -cell_Nphi {P.Nphi} = {n} cells: at most {MAX_CELLS_2D} "
                         f"(memory and index range)")


def check_perturbation(P):
    """theta stays in (0, 1) under the initial perturbation theta* (1 + A sin s + B cos s),
    s = pi (y/L - 1/2) at the cell centres: the factor is positive, and (perturbation at
    t = 0) theta* times its maximum is below 1.  Raises ParamError naming the options."""
    A, B = P.perturb_amp, P.perturb_sym
    if A == 0.0 and B == 0.0:
        return
    s = np.pi * ((np.arange(P.N) + 0.5) / P.N - 0.5)
    fac = 1.0 + A * np.sin(s) + B * np.cos(s)
    opts = f"-cell_perturb_amp {A:g}, -cell_perturb_sym {B:g}"
    if fac.min() <= 0.0:
        raise ParamError(f"{opts}: the perturbation factor 1 + A sin + B cos reaches {fac.min():.3g} <= 0, "
                         f"theta would leave (0, 1)")
    if P.perturb_time > 0.0:
        return
    try:
        th = assembly_equilibrium(P)
    except ValueError:
        return                         # the model reports R without a zero itself
    if th * fac.max() >= 1.0:
        raise ParamError(f"{opts}: theta* = {th:.3g} times the perturbation factor {fac.max():.3g} is "
                         f"{th * fac.max():.3g} >= 1, theta would leave (0, 1)")


def with_values(P: Params, **values) -> Params:
    """A new parameter set: P's inputs with some values changed (re-validated, re-derived).
    Used by sweeps and continuation, where one parameter (e.g. Adh0) varies."""
    vals, rd = P._inputs
    return build(dict(vals, **values), dict(rd))


def input_value(P: Params, name: str):
    """The value of parameter ``name`` as given (before a reading such as the stress scale
    rescaled it): what ``with_values`` takes."""
    vals, _ = P._inputs
    if name in vals:
        return float(vals[name])
    return float(default_value(PARAM_BY_NAME[name], P.readings))


def derive(P: Params) -> Params:
    """Derived rates and coefficients: computed here and only here."""
    P.theta_opt = P.a_opt / P.a_max                      # optimal volume fraction
    P.nu0 = P.nu_a * P.Arp0                              # Arp2/3-induced branching rate [1/min]
    P.alpha_plus = P.gamma_plus = P.Adh0 * P.alpha       # [1/min]
    P.alpha_minus = P.delta_minus = P.alpha              # [1/min]
    P.beta0_plus = P.delta0_plus = P.alpha * P.Talin     # [1/(min uM)]
    P.beta0_minus = P.alpha / P.Fifactor                 # [1/min]
    P.gamma0_minus = P.alpha / P.Fefactor                # [1/min]
    P.Phi_u = P.Adh0 * P.Phi_u_coef                      # [Pa min/um^2]
    P.R_factor = {"printed": 1.0, "amax": 1.0 / P.a_max, "amax2": 1.0 / P.a_max**2}[P.readings["R_scale"]]
    # (the stress-scale readings are applied by the models that declare one, in one place:
    # petsccell.blocks.stress.physical; the values here and in run files are as given)
    if P.psi0_tilde is None:   # simplified contractility coefficient from eq. (ContractionTheta)
        base = P.psi0 * P.alpha_m * P.m_f0 / P.delta_m0
        P.psi0_tilde = base / P.a_max if P.readings["psi_scale"] == "eq" else base * P.a_max
    P.h = P.L / P.N                                      # cell width [um]
    return P


# --------------------------------------------------------------------------------------
# PETSc options: the one place where options are read
# --------------------------------------------------------------------------------------
PREFIX = "cell_"


def _petsc():
    # petsc4py starts PETSc at its first import: the CLI checks its command line first and then starts PETSc with it
    from petsc4py import PETSc
    return PETSc


def from_options(opts=None) -> Params:
    """Read every -cell_ option from the PETSc options database, reject unknown ones."""
    if opts is None:
        opts = _petsc().Options()
    given = {k[len(PREFIX):]: v for k, v in opts.getAll().items() if k.startswith(PREFIX)}
    for k in given:               # mark as used, so that PETSc's -options_left does not list them
        opts.getString(PREFIX + k, "")
    unknown = sorted(set(given) - KNOWN_OPTIONS)
    if unknown:
        hint = ""
        close = difflib.get_close_matches(unknown[0], sorted(KNOWN_OPTIONS), n=1)
        if close:
            hint = f" (did you mean -cell_{close[0]}?)"
        raise ParamError(f"unknown option -cell_{unknown[0]}{hint}; 'petsccell -help' lists them")
    readings = {}
    for opt, r in READING_OPTION.items():
        if opt in given:
            readings[r.name] = str(given[opt]).strip()
    values = {}
    for p in PARAMS:
        if p.name not in given:
            continue
        raw = "" if given[p.name] is None else str(given[p.name]).strip()
        values[p.name] = _parse(p, raw)
    return build(values, readings)


def _is_key(t):
    """A command-line token that names an option (PETSc's rule: '-' and a letter, not a
    number such as -inf or -1e400, which are values)."""
    if not t.startswith("-") or len(t) < 2 or not t[1].isalpha():
        return False
    try:
        float(t)
        return False
    except ValueError:
        return True


def check_command_line_values(argv):
    """Each -cell_ option given on the command line (the words of argv, options files not
    opened) is a known option with a value that parses and lies in its bounds: ParamError
    with the first problem.  For the CLI before PETSc (and MPI) start; the whole parameter
    set, options files included, is built and checked once PETSc is up."""
    for i, t in enumerate(argv):
        if not (_is_key(t) and t.startswith("-" + PREFIX)):
            continue
        name = t[1 + len(PREFIX):]
        raw = argv[i + 1] if i + 1 < len(argv) and not _is_key(argv[i + 1]) else ""
        if name in READING_OPTION:
            r = READING_OPTION[name]
            if raw.strip() not in r.choices:
                raise ParamError(f"-cell_{name}: '{raw}' is not one of {', '.join(r.choices)}")
        elif name in PARAM_BY_NAME:
            p = PARAM_BY_NAME[name]
            v = _parse(p, raw.strip())
            if not p.depends and p.name != "model":
                _check_bounds(p, v)
        else:
            from_options(_Given({t[1:]: raw}))       # the unknown-option message, with its hint


class _Given:
    """One option as a mapping for ``from_options`` (its unknown-option message)."""

    def __init__(self, d):
        self.d = d

    def getAll(self):
        return dict(self.d)

    def getString(self, k, default=None):
        return self.d.get(k, default)


# ------------------------------------------------------------------ options files ----
# Options files are parsed by PETSc's own code (PetscOptionsInsertFile, through a private
# options database).  What PETSc does not check is checked first, without PETSc: that each
# file (and every file it names with -options_file) is a readable text file and that no
# file includes itself (PETSc would recurse until the stack overflows).  Every problem is
# one line (ParamError).
def _quoted(t):
    """A token for PETSc's options tokenizer (double quotes around a blank)."""
    t = str(t)
    return f'"{t}"' if any(c.isspace() for c in t) else t


def _included(line):
    """The file named by an options-file line '-options_file NAME' (PETSc's keyword, any
    case; the name may be double-quoted), else None."""
    parts = line.split("#", 1)[0].replace("\t", " ").strip().split(" ", 1)
    if parts[0].lower() != "-options_file":
        return None
    rest = parts[1].strip() if len(parts) > 1 else ""
    if rest.startswith('"'):
        return rest[1:].split('"', 1)[0]
    return rest.split(" ", 1)[0]


def _check_file(path, stack=(), at=""):
    """``path`` and the files it includes are readable text files and none includes
    itself; returns {realpath: (including file, line)} of the files included."""
    where = os.path.realpath(path)
    ctx = f" (included from {at})" if at else ""
    if where in stack:
        raise ParamError(f"options file '{path}' includes itself (via -options_file){ctx}")
    if os.path.isdir(path):
        raise ParamError(f"options file '{path}' is a directory{ctx}")
    try:
        with open(path, "rb") as fh:
            raw = fh.read()
    except OSError as e:
        raise ParamError(f"cannot read options file '{path}' ({e.strerror}){ctx}") from None
    if b"\0" in raw:
        raise ParamError(f"options file '{path}' is not a text file{ctx}")
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        raise ParamError(f"options file '{path}' is not UTF-8 text{ctx}") from None
    inc = {}
    for ln, line in enumerate(text.splitlines(), 1):
        name = _included(line)
        if name is None:
            continue
        here = f"options file '{path}' line {ln}"
        if not name:
            raise ParamError(f"{here}: -options_file needs a file name{ctx}")
        inc.setdefault(os.path.realpath(name), (path, ln))
        inc.update({k: v for k, v in _check_file(name, stack + (where,), here).items() if k not in inc})
    return inc


# PETSc's messages for a bad line of an options file -> petsccell's
_PETSC_LINE_ERRORS = (
    (r"Unknown first token in options file (?P<f>.+) line (?P<l>\d+): (?P<t>.*)",
     "'{t}' is not an option (options start with '-' and a letter)"),
    (r"Error in options file (?P<f>.+) line (?P<l>\d+): invalid option (?P<t>.*)",
     "'{t}' is not an option (options start with '-' and a letter)"),
    (r"Error in options file (?P<f>.+) line (?P<l>\d+): cannot specify two options per line \((?P<t>.*)\)",
     "two options on one line ({t})"),
    (r"Error in options file (?P<f>.+) line (?P<l>\d+): extra token (?P<t>.*)",
     "extra text '{t}' after {before}"),
    (r"Error in options file (?P<f>.+) line (?P<l>\d+): (invalid aliased option|alias missing for|"
     r"invalid aliasee option) (?P<t>.*)", "an alias line is 'alias -name -other'"),
)


def _line_before(path, line, token):
    """The text of line ``line`` of ``path`` before ``token`` (for a message)."""
    try:
        with open(path, encoding="utf-8") as fh:
            text = fh.read().splitlines()[line - 1].split("#", 1)[0]
    except (OSError, IndexError, UnicodeDecodeError):
        return "the option and its value"
    return " ".join(text[:text.rfind(token)].split()) or "the option and its value"


def _petsc_file_error(e, top, inc):
    """One line from PETSc's error while parsing options file ``top`` (``inc``: the files it
    includes, from ``_check_file``)."""
    msgs = [l.split("] ", 1)[-1].strip() for l in str(e).splitlines()]
    msg = next((m for m in reversed(msgs) if m and "() at " not in m), "unknown error")
    for pattern, text in _PETSC_LINE_ERRORS:
        m = re.fullmatch(pattern, msg)
        if m:
            full = m.group("f")
            rel = os.path.relpath(full)
            name = top if os.path.realpath(top) == os.path.realpath(full) else (full if rel.startswith("..") else rel)
            src = inc.get(os.path.realpath(full))
            ctx = f" (included from options file '{src[0]}' line {src[1]})" if src else ""
            before = _line_before(full, int(m.group("l")), m.group("t"))
            return ParamError(f"options file '{name}' line {m.group('l')}: "
                              f"{text.format(t=m.group('t')[:40], before=before)}{ctx}")
    return ParamError(f"options file '{top}': {msg}")


def _options_files(tokens):
    """(the tokens without their ``-options_file FILE`` pairs, the files in order)."""
    rest, files = [], []
    i = 0
    while i < len(tokens):
        a = str(tokens[i])
        if a.lower() == "-options_file":
            if i + 1 >= len(tokens) or str(tokens[i + 1]).startswith("-"):
                raise ParamError("-options_file needs a file name")
            files.append(str(tokens[i + 1]))
            i += 2
            continue
        rest.append(a)
        i += 1
    return rest, files


def _probe(path):
    """Parse options file ``path`` with PETSc's parser into a database of its own (after
    ``_check_file``): a bad line is one ParamError line."""
    inc = _check_file(path)
    PETSc = _petsc()
    db = PETSc.Options()
    db.create()
    try:
        db.insertString(f"-options_file {_quoted(path)}")
        return db.getAll()
    except PETSc.Error as e:
        raise _petsc_file_error(e, path, inc) from None
    finally:
        db.destroy()


def _insert(db, tokens):
    """Option tokens (``-options_file FILE`` included, each file checked and parsed by PETSc
    first) into the PETSc options database ``db``, in order: later options win."""
    for f in _options_files(tokens)[1]:
        _probe(f)
    db.insertString(" ".join(_quoted(t) for t in tokens))


def read_options_file(path):
    """{option name: value} of an options file (nested ``-options_file`` lines included),
    as PETSc's own parser reads it (PetscOptionsInsertFile: one option and at most one
    value per line, or ``alias -a -b``; '#' comments; double quotes); a bad file raises
    ParamError with one line.  Relative nested paths are taken from the working directory,
    as PETSc does."""
    return _probe(path)


def split_command_line(argv):
    """(the command line without its ``-options_file FILE`` pairs, the files in order),
    each file and the files it includes checked (readable text, no file including itself):
    ParamError with the first problem.  No PETSc: the CLI starts PETSc with the rest of the
    command line, then ``insert_command_line`` adds the files."""
    rest, files = _options_files(argv)
    for f in files:
        _check_file(f)
    return rest, files


def insert_command_line(argv):
    """The options files of the command line ``argv`` into PETSc's global options database
    where they stand, parsed by PETSc (a bad line is one ParamError line), and the command
    line again after them: PETSc's precedence at PetscInitialize (later options win).  For
    a CLI that started PETSc with ``split_command_line(argv)[0]``; -log_view given in an
    options file starts PETSc's log here (PetscInitialize did not see it)."""
    if not _options_files(argv)[1]:
        return
    PETSc = _petsc()
    db = PETSc.Options()
    _insert(db, argv)
    if any(k == "log_view" or k.startswith("log_view_") for k in db.getAll()):
        PETSc.Log.begin()


def unused_options(opts=None, deferred=()):
    """PETSc options that nothing has read (sorted), except those of objects made later
    (``defaults.LATE_PREFIXES`` + ``deferred``) and viewers (read at the end of a solve)."""
    if opts is None:
        opts = _petsc().Options()
    late = LATE_PREFIXES + tuple(deferred)
    return sorted(k for k in opts.getAll() if not opts.used(k) and not k.startswith(late)
                  and not k.endswith("view") and "_view_" not in k)


def check_options_used(opts=None, deferred=()):
    """Stop (ParamError, one line) on a PETSc option that nothing has read once the solvers
    are set up: a misspelling such as -ts_max_tme stops the run before it starts.  Options
    of objects made later are left to PETSc's own report at exit."""
    left = unused_options(opts, deferred)
    if left:
        more = f" (and {len(left) - 1} more: " + ", ".join("-" + k for k in left[1:4]) + ")" if len(left) > 1 else ""
        raise ParamError(f"PETSc option -{left[0]} is not used by anything petsccell sets up{more}: "
                         "misspelled? ('petsccell -help' lists the options)")


def from_tokens(tokens=(), files=()):
    """The parameter set of options files and option tokens (later ones win), without
    touching the global options database: parsed by PETSc's own options code into a
    database of its own (PetscOptionsCreate + PetscOptionsInsertString; nested
    -options_file included; each file checked first: one clear line for a bad file).
    Starts PETSc if it is not running (a script that gives PETSc a command line starts it
    first: ``study.init``)."""
    db = _petsc().Options()
    db.create()
    try:
        _insert(db, [t for f in files for t in ("-options_file", f)] + [str(t) for t in tokens])
        return from_options(db)
    finally:
        db.destroy()


def from_options_file(path, extra=()):
    """The parameter set of an options file plus extra tokens (e.g. ["-cell_N", "400"])."""
    return from_tokens(extra, files=[path])


def _parse(p: Param, raw: str):
    if p.kind == "str":
        return raw
    if p.kind == "bool":
        s = raw.lower()
        if s in ("", "1", "true", "yes", "on"):
            return True
        if s in ("0", "false", "no", "off"):
            return False
        raise ParamError(f"-cell_{p.name}: '{raw}' is not a boolean")
    if raw == "":
        raise ParamError(f"-cell_{p.name} needs a value [{p.unit}]")
    try:
        v = float(raw)
    except (ValueError, OverflowError):
        raise ParamError(f"-cell_{p.name}: '{raw}' is not a number") from None
    if p.kind == "int":
        try:                           # exactly, not through a float (2**53 + 1 stays itself)
            return int(raw, 10)
        except ValueError:
            pass
        if not math.isfinite(v):       # 1e400, inf, nan
            raise ParamError(f"-cell_{p.name}: '{raw}' is not a finite integer{_int_range(p)}")
        if v != int(v):
            raise ParamError(f"-cell_{p.name}: '{raw}' is not an integer")
        return int(v)
    return v


def _int_range(p: Param) -> str:
    """' (lo .. hi)' of an integer parameter's bounds, for messages."""
    lo, hi = int_bounds(p)
    return f" ({lo} .. {hi})" if hi is not None else f" (at least {lo})"


def int_bounds(p: Param):
    """(lo, hi) of an integer parameter (hi None: no upper bound)."""
    b = p.bounds
    if b.startswith("int:"):
        lo, hi = (int(x) for x in b[4:].split(":"))
        return lo, hi
    if b.startswith("int>="):
        return int(b[5:]), None
    return (0 if b == "nonneg" else 1 if b == "pos" else None), None


def help_text(models=None, model=None) -> str:
    """The -help table: every -cell_ option with unit, default and meaning.

    ``models``: the model registry (name -> model class with ``declared_params()`` and
    ``declared_readings()``): each reading and model parameter then names the
    configurations that use it; with ``model`` (a name in it) only the readings and model
    parameters of that configuration are listed (the driver options all)."""
    rd = {r.name: r.default for r in READINGS}
    models = dict(models or {})
    uses_r = {n: [m for m, c in models.items() if n in c.declared_readings()] for n in READING_BY_NAME}
    uses_p = {n: [m for m, c in models.items() if n in c.declared_params()] for n in PARAM_BY_NAME}
    only = models.get(model) if model else None
    head = "petsccell options (prefix -cell_; units um, min, uM, Pa)"
    out = [head + (f": the readings and model parameters of -cell_model {model}" if only else ""), ""]
    out.append("Readings of the paper (named choices; * = default, 'printed' = the model as printed):")
    for r in READINGS:
        if only is not None and r.name not in only.declared_readings():
            continue
        used = f" (models: {', '.join(uses_r[r.name])})" if models and only is None else ""
        out.append(f"  -cell_{reading_option(r):<16s} {r.meaning}  [{r.item}]{used}")
        for ch, desc in r.choices.items():
            mark = "*" if ch == r.default else " "
            pr = " (as printed)" if ch == r.printed else ""
            out.append(f"      {mark} {ch:<11s} {desc}{pr}")
    groups = {}
    for p in PARAMS:
        if only is not None and layer_of(p) == "physics" and p.name not in only.declared_params():
            continue
        groups.setdefault(p.group, []).append(p)
    titles = {"model": "Model parameters (tab:parameter and Sec. 4.2 text)", "run": "Run",
              "protocol": "Protocols (full model)", "numerics": "Numerics", "output": "Output",
              "sweep": "petsccell sweep", "continuation": "petsccell continue (and solve)",
              "convergence": "petsccell convergence"}
    for g in ("model", "run", "protocol", "numerics", "output", "sweep", "continuation", "convergence"):
        if not groups.get(g):
            continue
        out.append("")
        out.append(titles[g] + ":")
        for p in groups[g]:
            if p.depends:
                dv = default_value(p, rd)
                alts = ", ".join(f"{k}: {'derived' if v is None else f'{v:g}'}" for k, v in p.default.items())
                d = f"{'derived' if dv is None else f'{dv:g}'} ({alts})"
            elif p.kind == "bool":
                d = "false" if not p.default else "true"
            elif p.kind == "str":
                ch = _choices(p, tuple(models))
                d = repr(p.default) + (f" {{{'|'.join(ch)}}}" if ch else "")
            else:
                d = f"{p.default:g}"
            unit = f"[{p.unit}]" if p.unit else ""
            used = ""
            if models and only is None and layer_of(p) == "physics" and uses_p[p.name] != list(models):
                used = f" (models: {', '.join(uses_p[p.name]) or 'none'})"
            out.append(f"  -cell_{p.name:<14s} {d:<22s} {unit:<14s} {p.meaning}{used}")
    return "\n".join(out)


def readings_for(P, names) -> dict:
    """The choices of the readings ``names`` (a model's ``declared_readings()``) in P."""
    return {n: P.readings[n] for n in names}
