#!/usr/bin/env python
"""petsccell against what a modeller would write instead: scipy solve_ivp(BDF) method of lines.

    .venv/bin/python benchmarks/bench_peer.py [--quick]       (needs the `bench` extra: scipy)

The peer is the simplified model (Sec. 4.3, options/simplified.opts: default reading,
Adh0 = 3, Arp0 = 10, perturb_amp 0.05) with petsccell's discretization, written the way a
modeller would with numpy and scipy, using the laws of ``petsccell.laws`` and the
parameters of ``petsccell.params``:

* the same finite volumes: N cells, first-order upwind fluxes of theta, c_a (velocity
  kappa v~) and c_s, c_sa (velocity -v_b, zero inflow at the tips), centred diffusion of c_f
  with the Dirichlet value c_f0 at half-cell distance, Stokes rows on the interior faces
  with mu theta at cells and the face friction Phi0 (c_sa theta) averaged to the face, the
  force balance by the trapezoidal rule over faces, v~ = 0 at the tips;
* the DAE reduced to an ODE: for given (theta, c_sa) the Stokes rows and the force balance
  are linear in (v~, v_b): a tridiagonal system bordered by the v_b column and the force
  row, solved inside the right-hand side by two banded solves (scipy.linalg.solve_banded)
  and the scalar Schur complement;
* the Jacobian: the reduced ODE's exact Jacobian is dense (v_b is an integral over the
  fragment, and the Stokes solve couples every cell), so a sparse one needs a choice.  The
  one made here (the cheapest we found that converges well): v_b is carried as one extra
  unknown z = eps v_b relaxed to the force balance, eps dv_b/dt = v_b(theta, c_sa) - v_b
  with eps = 1e-7 min (its error, eps dv_b/dt, is ~1e-12 um/min here; the scaling z = eps
  v_b keeps that row from dominating SuperLU's pivoting); the Jacobian callable returns a
  sparse matrix: the cell block by coloured forward differences with v_b fixed, truncated
  to a band of b cells (the Stokes response decays over the friction length
  l = sqrt(mu/(Phi0 c_sa*)) = 0.075 um; b = max(2, ceil(2 l/h)) = 2, 4, 7 at N = 100, 200,
  400), the v_b column by one difference, and the dense v_b row dv_b/d(theta, c_sa)
  exactly by the adjoint of the bordered flow system.  Measured alternatives (N = 100,
  rtol 1e-4, 2026-12-16, loaded machine): `jac_sparsity` with the block-tridiagonal
  pattern of the reduced ODE (the differences then mix the v_b response of all perturbed
  columns into the pattern's entries) needed 8261 Jacobians and 310 s; scipy's dense
  difference Jacobian 13 s (dense LU of 5N unknowns); this choice 1.1 s.
* v_b is the final observable: records every 2 min (t_eval) with v_b(theta, c_sa) of each
  record computed by the flow solve, like petsccell's records (in memory: output=None).

For N = 100, 200, 400 (--quick: 100, 200) the script finds each code's and each petsccell
method's cheapest setting on the tolerance ladder 1e-3, 3e-4, 1e-4, ..., 1e-8 (rtol = atol
relative to each unknown's typical magnitude: scipy atol = rtol * scale vector; petsccell
-ts_rtol = -ts_atol = r, which petsccell scales by its field scales) at which v_b(1500 min) is
within 1e-4 relative of a tight-tolerance reference of the same code and N (scipy rtol 1e-9
(quick: 1e-8); petsccell -ts_rtol/-ts_atol 1e-9 (quick 1e-8) with TSBDF 5 + Newton), by
bisection on the ladder (the error falls with the tolerance) with the next tighter rung
checked as well; the two references must agree to 1e-5 (the same discretization).

The petsccell methods (``METHODS``) are PETSc options only (TSBDF orders 2-5, Jacobian lag,
the dsp adaptor, one Newton step per time step, TSROSW, TSARKIMEX fully implicit), the core's
variable-order TSBDF (-cell_bdf_adapt_order, run.BDFOrderController; orders up to 4, or 5 with
-ts_bdf_order 5) and the core's Jacobian reuse with the exact BDF shift
(-cell_jacobian_reuse N, run.JacobianReuse).  Then the same
ladder for the full model, options/polarized.opts (N = 400), against its own reference:
target 4 s.  Times: CPU seconds of this single-threaded process for the whole solve
including records (best of the runs at the chosen setting; wall clock in the CSV).  Target
(issue 16): petsccell >= 2x faster than the peer at every N.  Writes
benchmarks/bench_peer.csv (--quick: bench_peer_quick.csv).

    .venv/bin/python benchmarks/bench_peer.py [--quick] [--methods a,b] [--no-full-model | --full-model-only]
"""
from __future__ import annotations

import os as _os

# one BLAS thread before numpy loads (petsccell's own default, which comes too late once
# numpy is imported first): the times are CPU seconds of one process, and OpenBLAS's
# spinning threads made the CPU time of N = 1600 five times its wall time
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    _os.environ.setdefault(_v, "1")

import argparse
import math
import os
import sys
import time

# one thread per process for BLAS (2 cores shared by several people: CPU times are single-core costs)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

from petsccell import study  # noqa: E402

study.init()
HERE = os.path.dirname(os.path.abspath(__file__))

import numpy as np  # noqa: E402

try:
    import scipy.sparse as sp
    from scipy.integrate import solve_ivp
    from scipy.linalg import solve_banded
except ImportError:   # one clear line, exit 2
    print("bench_peer: scipy is missing; install the benchmark extra: "
          ".venv/bin/python -m pip install -e '.[bench]' (or `make bench`)", file=sys.stderr)
    raise SystemExit(2)

from petsccell import laws, params  # noqa: E402

sys.path.insert(0, HERE)            # tscontrol.py (the runner)

NF = 5                # theta, c_f, c_a, c_s, c_sa per cell (interleaved)
V_SCALE = 0.1         # um/min, typical velocity (petsccell's V_SCALE)
EPS = 1e-7            # min, relaxation time of v_b
LADDER = (1e-3, 3e-4, 1e-4, 3e-5, 1e-5, 3e-6, 1e-6, 3e-7, 1e-7, 3e-8, 1e-8)
ACC = 1e-4            # required relative accuracy of v_b(1500 min)
T_FINAL, DT_OUT = 1500.0, 2.0
TARGET = 2.0


class Peer:
    """Method of lines of the simplified model: y = (u (N x 5, interleaved), z = EPS v_b)."""

    def __init__(self, P, band=None):
        self.P = P
        N = self.N = P.N
        self.h = h = P.L / N
        th = laws.assembly_equilibrium(P)
        cf, ca, cs, csa = laws.integrin_equilibrium(P.a_max * th, P)
        self.eq = np.array([th, cf, ca, cs, csa])
        c = max(P.c_f0, 1e-12)
        self.scale_u = np.array([th, c, max(ca, c), max(cs, c), max(csa, c)])   # petsccell's field scales
        ell = math.sqrt(P.mu / (P.Phi0 * max(csa, 1e-300)))                   # friction length
        self.band = band if band is not None else max(2, math.ceil(2.0 * ell / h))
        self.w_trap = np.full(N + 1, h)
        self.w_trap[[0, -1]] = 0.5 * h
        self.n = NF * N
        self._groups()

    def y0(self):
        P = self.P
        s = np.pi * ((np.arange(self.N) + 0.5) * self.h / P.L - 0.5)
        u = np.tile(self.eq, (self.N, 1))
        u[:, 0] *= 1.0 + P.perturb_amp * np.sin(s) + P.perturb_sym * np.cos(s)
        return np.append(u.ravel(), EPS * self.vb_of(u.ravel()))

    def atol(self, r):
        return np.append(np.tile(self.scale_u, self.N), EPS * V_SCALE) * r

    # ---- flow: Stokes rows on the interior faces, force balance -------------------------
    def _stokes(self, th, csa):
        P, h, N = self.P, self.h, self.N
        ph = P.Phi0 * csa * th
        phf = np.empty(N + 1)
        phf[0], phf[-1] = ph[0], ph[-1]
        phf[1:-1] = 0.5 * (ph[1:] + ph[:-1])
        S = laws.stress_simplified(th, P)[0]
        mu = P.mu * th / h**2
        ab = np.zeros((3, N - 1))              # T: banded (symmetric) Stokes operator on faces 1..N-1
        ab[0, 1:] = mu[1:N - 1]
        ab[1] = -(mu[1:] + mu[:-1]) - P.kappa * phf[1:-1]
        ab[2, :-1] = mu[1:N - 1]
        return ab, -(S[1:] - S[:-1]) / h, phf

    def flow(self, th, csa, vb=None):
        """v~ on the N+1 faces and v_b (from the force balance, or the given v_b)."""
        ab, r0, phf = self._stokes(th, csa)
        v = np.zeros(self.N + 1)
        if vb is None:
            z = solve_banded((1, 1), ab, np.column_stack([r0, phf[1:-1]]))
            c = self.h * self.P.kappa * phf[1:-1]
            vb = -(c @ z[:, 0]) / (np.sum(self.w_trap * phf) + c @ z[:, 1])
            v[1:-1] = z[:, 0] + vb * z[:, 1]
        else:
            v[1:-1] = solve_banded((1, 1), ab, r0 + vb * phf[1:-1])
        return v, vb

    def vb_of(self, y):
        u = y[:self.n].reshape(self.N, NF)
        return self.flow(u[:, 0], u[:, 4])[1]

    def dvb_du(self, u):
        """Exact gradient of v_b(theta, c_sa) (flattened like u): the adjoint of the bordered
        system [T, -phf; c^T, s] [v; v_b] = [r0; 0] (T symmetric)."""
        P, h, N, k = self.P, self.h, self.N, self.P.kappa
        th, csa = u[:, 0], u[:, 4]
        ab, _, phf = self._stokes(th, csa)
        v, vb = self.flow(th, csa)
        c = h * k * phf[1:-1]
        y = solve_banded((1, 1), ab, c)
        lf = 1.0 / (np.sum(self.w_trap * phf) + phf[1:-1] @ y)
        l1 = -lf * y
        vcf = k * v + vb
        mu = P.mu / h**2
        dS = laws.stress_simplified(th, P)[1]
        half = 0.5 * P.Phi0 * vcf[1:-1]
        gth, gcs = np.zeros(N), np.zeros(N)
        gth[1:] += l1 * (mu * (v[2:] - v[1:-1]) + dS[1:] / h - half * csa[1:])
        gth[:-1] += l1 * (-mu * (v[1:-1] - v[:-2]) - dS[:-1] / h - half * csa[:-1])
        gcs[1:] -= l1 * half * th[1:]
        gcs[:-1] -= l1 * half * th[:-1]
        j = np.arange(N)
        dph = lf * (np.where(j == 0, 1.0, 0.5) * self.w_trap[:-1] * vcf[:-1]
                    + np.where(j == N - 1, 1.0, 0.5) * self.w_trap[1:] * vcf[1:])
        gth += dph * P.Phi0 * csa
        gcs += dph * P.Phi0 * th
        g = np.zeros((N, NF))
        g[:, 0], g[:, 4] = -gth, -gcs
        return g.ravel()

    # ---- right-hand side ----------------------------------------------------------------
    def rates(self, u, v, vb):
        P, h, N = self.P, self.h, self.N
        th, cf, ca, cs, csa = u.T
        k = P.kappa
        out = np.empty_like(u)
        vi = v[1:-1]
        pv, nv = np.maximum(vi, 0.0), np.minimum(vi, 0.0)
        F = np.zeros(N + 1)                              # zero flux at the tips (v~ = 0)
        F[1:-1] = pv * th[:-1] + nv * th[1:]
        out[:, 0] = -(F[1:] - F[:-1]) / h + laws.assembly(th, P)[0]
        Fc = P.Phi0 * th * (k * 0.5 * (v[1:] + v[:-1]) + vb)
        if P.readings["bell_force"] == "traction":
            Fc = Fc * csa
        (Kf, Ka, Ks, Ksa), _ = laws.integrin_kinetics(cf, ca, cs, csa, P.a_max * th, Fc, P)
        D, c0 = P.D_f, P.c_f0
        q = np.empty(N + 1)
        q[0], q[-1] = D * (cf[0] - c0) / (0.5 * h), D * (c0 - cf[-1]) / (0.5 * h)
        q[1:-1] = D * (cf[1:] - cf[:-1]) / h
        out[:, 1] = (q[1:] - q[:-1]) / h + Kf
        F[1:-1] = k * (pv * ca[:-1] + nv * ca[1:])
        out[:, 2] = -(F[1:] - F[:-1]) / h + Ka
        wp, wn = max(-vb, 0.0), min(-vb, 0.0)
        G = np.empty(N + 1)
        for col, c, K in ((3, cs, Ks), (4, csa, Ksa)):   # velocity -v_b, zero inflow at the tips
            G[1:-1] = wp * c[:-1] + wn * c[1:]
            G[0], G[-1] = wn * c[0], wp * c[-1]
            out[:, col] = -(G[1:] - G[:-1]) / h + K
        return out

    def f_u(self, u, vb):
        v, _ = self.flow(u[:, 0], u[:, 4], vb=vb)
        return self.rates(u, v, vb)

    def rhs(self, t, y):
        u = y[:self.n].reshape(self.N, NF)
        vb = y[-1] / EPS
        out = np.empty_like(y)
        out[:-1] = self.f_u(u, vb).ravel()
        out[-1] = self.vb_of(y) - vb                      # d(EPS v_b)/dt
        return out

    # ---- sparse Jacobian ----------------------------------------------------------------
    def _groups(self):
        """Colour groups of the banded cell block: cells r, r + 2b + 1, ... and one field."""
        N, b = self.N, self.band
        w = 2 * b + 1
        self.groups = []
        for r in range(w):
            cells = np.arange(r, N, w)
            for f in range(NF):
                i = (cells[None, :] + np.arange(-b, b + 1)[:, None]).ravel()
                kk = np.broadcast_to(cells, (w, len(cells))).ravel()
                ok = (i >= 0) & (i < N)
                rows = (i[ok][:, None] * NF + np.arange(NF)[None, :]).ravel()
                cols = np.repeat(kk[ok] * NF + f, NF)
                self.groups.append((cells * NF + f, rows, cols))

    def jac(self, t, y):
        N, n = self.N, self.n
        u0 = y[:n]
        vb = y[-1] / EPS
        f0 = self.f_u(u0.reshape(N, NF), vb).ravel()
        d = 1.5e-8 * np.maximum(np.abs(u0), np.tile(self.scale_u, N))
        R, C, V = [], [], []
        for pcols, rows, cols in self.groups:             # a loop over colours (<= 5 (2b + 1))
            up = u0.copy()
            up[pcols] += d[pcols]
            df = self.f_u(up.reshape(N, NF), vb).ravel() - f0
            R.append(rows), C.append(cols), V.append(df[rows] / d[cols])
        dv = 1.5e-8 * max(abs(vb), V_SCALE)
        col = (self.f_u(u0.reshape(N, NF), vb + dv).ravel() - f0) / (dv * EPS)
        R += [np.arange(n), np.full(n, n), [n]]
        C += [np.full(n, n), np.arange(n), [n]]
        V += [col, self.dvb_du(u0.reshape(N, NF)), [-1.0 / EPS]]
        return sp.csc_matrix((np.concatenate(V), (np.concatenate(R), np.concatenate(C))), shape=(n + 1, n + 1))


def run_peer(P, r):
    """solve_ivp(BDF) to 1500 min with records every 2 min; v_b of each record."""
    t0, c0 = time.perf_counter(), time.process_time()
    m = Peer(P)
    sol = solve_ivp(m.rhs, (0.0, T_FINAL), m.y0(), method="BDF", rtol=r, atol=m.atol(r), jac=m.jac,
                    t_eval=np.arange(0.0, T_FINAL + 1e-9, DT_OUT))
    if sol.status != 0:
        raise RuntimeError(f"solve_ivp failed at N = {P.N}, rtol {r:g}: {sol.message}")
    vbs = [m.vb_of(sol.y[:, i]) for i in range(sol.y.shape[1])]
    return {"cpu_time": time.process_time() - c0, "wall_time": time.perf_counter() - t0, "final_vb": vbs[-1],
            "final_t": float(sol.t[-1]), "nfev": sol.nfev, "njev": sol.njev, "nlu": sol.nlu,
            "z_vb": sol.y[-1, -1] / EPS, "n_records": len(vbs), "band": m.band}


# ------------------------------------------------------------------------ the methods ----
# (name, what it is, PETSc options, variable-order controller (tscontrol.OrderController
# arguments) or None, -cell_jacobian_reuse N (run.JacobianReuse) or None, records
# between steps (False: the method has no interpolation formula; records at the end only))
METHODS = [
    ("bdf2", "TSBDF 2 + Newton (petsccell's default)", {}, None, None, True),
    ("bdf3", "TSBDF 3 + Newton", {"ts_bdf_order": "3"}, None, None, True),
    ("bdf4", "TSBDF 4 + Newton", {"ts_bdf_order": "4"}, None, None, True),
    ("bdf5", "TSBDF 5 + Newton", {"ts_bdf_order": "5"}, None, None, True),
    ("bdf4-lag2", "TSBDF 4 + Newton, -snes_lag_jacobian 2 (persists)",
     {"ts_bdf_order": "4", "snes_lag_jacobian": "2", "snes_lag_jacobian_persists": "1",
      "snes_lag_preconditioner": "2", "snes_lag_preconditioner_persists": "1"}, None, None, True),
    ("bdf4-dsp", "TSBDF 4 + Newton, -ts_adapt_type dsp", {"ts_bdf_order": "4", "ts_adapt_type": "dsp"},
     None, None, True),
    ("bdf3-1step", "TSBDF 3, one Newton step per time step (-snes_type ksponly)",
     {"ts_bdf_order": "3", "snes_type": "ksponly"}, None, None, True),
    ("bdf4-1step", "TSBDF 4, one Newton step per time step (-snes_type ksponly)",
     {"ts_bdf_order": "4", "snes_type": "ksponly"}, None, None, True),
    ("bdfvar-1step", "TSBDF orders 1-5 by -cell_bdf_adapt_order 1 -ts_bdf_order 5, -snes_type ksponly",
     {"snes_type": "ksponly"}, {"kmax": 5}, None, True),
    ("bdfvar4", "TSBDF orders 1-4 by -cell_bdf_adapt_order 1 (run.BDFOrderController) + Newton",
     {}, {"kmax": 4}, None, True),
    ("bdfvar4-1step", "TSBDF orders 1-4 by -cell_bdf_adapt_order 1, -snes_type ksponly",
     {"snes_type": "ksponly"}, {"kmax": 4}, None, True),
    ("bdfvar4-1step-reuse", "bdfvar4-1step + Jacobian reuse, -cell_jacobian_reuse 10 (run.JacobianReuse)",
     {"snes_type": "ksponly"}, {"kmax": 4}, 10, True),
    ("bdfvar4-reuse", "bdfvar4 (Newton) + Jacobian reuse, -cell_jacobian_reuse 10 (a modified Newton)",
     {}, {"kmax": 4}, 10, True),
    ("bdf4-1step-reuse", "bdf4-1step + Jacobian reuse, -cell_jacobian_reuse 10 (run.JacobianReuse)",
     {"ts_bdf_order": "4", "snes_type": "ksponly"}, None, 10, True),
    ("bdfvar-1step-reuse", "bdfvar-1step + Jacobian reuse, -cell_jacobian_reuse 10 (run.JacobianReuse)",
     {"snes_type": "ksponly"}, {"kmax": 5}, 10, True),
    ("bdf4-2newton-reuse", "TSBDF 4, two Newton steps per time step (-snes_max_it 2 -snes_convergence_test skip "
     "-snes_linesearch_type basic -snes_linesearch_norms 0) + -cell_jacobian_reuse 10",
     {"ts_bdf_order": "4", "snes_max_it": "2", "snes_convergence_test": "skip", "snes_linesearch_type": "basic",
      "snes_linesearch_norms": "0"}, None, 10, True),
    ("rosw-ra34pw2", "TSROSW ra34pw2 (-snes_type ksponly)",
     {"ts_type": "rosw", "ts_rosw_type": "ra34pw2", "snes_type": "ksponly"}, None, None, True),
    ("rosw-sandu3", "TSROSW sandu3 (-snes_type ksponly)",
     {"ts_type": "rosw", "ts_rosw_type": "sandu3", "snes_type": "ksponly"}, None, None, True),
    ("rosw-rodaspr2", "TSROSW rodaspr2 (-snes_type ksponly; no interpolation: records at the end only)",
     {"ts_type": "rosw", "ts_rosw_type": "rodaspr2", "snes_type": "ksponly"}, None, None, False),
    ("arkimex-l2", "TSARKIMEX l2 -ts_arkimex_fully_implicit + Newton",
     {"ts_type": "arkimex", "ts_arkimex_type": "l2", "ts_arkimex_fully_implicit": "1"}, None, None, True),
]
QUICK = ("bdf2", "bdf4", "bdf4-1step", "bdfvar-1step", "bdfvar4", "bdfvar4-1step", "bdf4-1step-reuse",
         "bdfvar-1step-reuse", "bdfvar4-1step-reuse",
         "rosw-ra34pw2", "rosw-rodaspr2")
FULL_MODEL = ("bdf2", "bdf4", "bdf3-1step", "bdf4-1step", "bdfvar-1step", "bdfvar4", "bdfvar4-1step", "bdf4-1step-reuse", "bdfvar-1step-reuse",
              "bdf4-2newton-reuse", "rosw-ra34pw2", "rosw-rodaspr2")
FULL_MODEL_QUICK = ("bdf2", "bdf4-1step", "bdfvar4-1step", "bdfvar-1step-reuse")
TARGET_FULL = 4.0          # s, options/polarized.opts


def run_cell(opts_file, extra, r, method=None, records=True):
    """petsccell with the method's options at -ts_rtol = -ts_atol = r (records every 2 min in
    memory, or at the end only)."""
    from tscontrol import run_case
    name, _, petsc, order, reuse, interp = method or ("ref", "", {"ts_bdf_order": "5"}, None, None, False)
    pe = dict(petsc, ts_rtol=f"{r:g}", ts_atol=f"{r:g}")
    ex = list(extra) + ([] if (interp and records) else ["-cell_output_dt", f"{T_FINAL:g}"])
    st = run_case(opts_file, ex, petsc=pe, order=order, reuse=reuse)
    if abs(st["final_t"] - T_FINAL) > 1e-9:
        raise RuntimeError(f"petsccell stopped at t = {st['final_t']:g} min, not {T_FINAL:g}")
    st["assemblies"] = st["jacobian_evals"] + st.get("jac_reused", 0)
    return st


def cheapest(run, ref, log):
    """Loosest rung of LADDER with |v_b - ref| <= ACC |ref| at it and at the next tighter rung,
    by bisection on the ladder (assumes the error falls with the tolerance, then checks); None
    if even the tightest rung misses.  A run that fails counts as a miss."""
    res = {}

    def ok(i):
        if i not in res:
            try:
                res[i] = run(LADDER[i])
                res[i]["err"] = abs(res[i]["final_vb"] - ref) / abs(ref)
                log(f"    rtol {LADDER[i]:g}: v_b {res[i]['final_vb']:+.9e}, error {res[i]['err']:.2e}, "
                    f"CPU {res[i]['cpu_time']:.2f} s, "
                    + (f"{res[i]['steps']} steps" if "steps" in res[i] else f"{res[i]['nfev']} nfev"))
            except Exception as e:          # a failed run (e.g. a step-size collapse) misses
                res[i] = {"err": float("inf"), "failed": (str(e).splitlines() or ["?"])[-1][:120]}
                log(f"    rtol {LADDER[i]:g}: FAILED {res[i]['failed']}")
        return res[i]["err"] <= ACC

    lo, hi = -1, len(LADDER) - 1         # LADDER[lo] fails (virtually); LADDER[hi] is checked last
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if ok(mid):
            hi = mid
        else:
            lo = mid
    i = hi                               # the next tighter rung must pass too
    while i + 1 < len(LADDER) and not (ok(i) and ok(i + 1)):
        i += 1
    return (i if ok(i) else None), res


def ladder(run, ref, repeat, log):
    """(rung index or None, best run at it, every run)."""
    i, res = cheapest(run, ref, log)
    if i is None:
        return None, None, res
    best = min([res[i]] + [run(LADDER[i]) for _ in range(repeat - 1)], key=lambda r: r["cpu_time"])
    best["err"] = res[i]["err"]
    return i, best, res


def method_row(N, m, i, b, t_ref, label="t_scipy"):
    name = m[0]
    if i is None:
        return [N, name, f"misses {ACC:g} at {LADDER[-1]:g}"] + [""] * 8
    ratio = t_ref / b["cpu_time"]
    return [N, name, f"{LADDER[i]:g}", f"{b['err']:.1e}", b["steps"], b["newton_its"], b["residual_evals"],
            b["jacobian_evals"], b["assemblies"], f"{b['cpu_time']:.2f}",
            f"**{ratio:.2f}**" + (f" ({study.verdict(ratio, TARGET, le=False)})" if label == "t_scipy" else "")]


HEAD = ["N", "method", "-ts_rtol needed", "error", "steps", "Newton its", "residuals", "Jacobians (Dual)",
        "matrix assemblies (LU)", "CPU [s]"]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true",
                    help=f"N = 100, 200, methods {', '.join(QUICK)}; references at 1e-8; one run each")
    ap.add_argument("--methods", default="", help="comma-separated method names (default: all; --quick: a subset)")
    ap.add_argument("--no-full-model", action="store_true", help="skip the options/polarized.opts ladder")
    ap.add_argument("--full-model-only", action="store_true", help="only the options/polarized.opts ladder")
    ap.add_argument("--full-model-ref", type=float, default=None,
                    help="v_b(1500 min) of the full model's reference from an earlier run (skips that run)")
    ap.add_argument("--csv", default="", help="CSV file (default benchmarks/bench_peer[_quick].csv)")
    a = ap.parse_args(argv)
    Ns, ref_tol, repeat = ((100, 200), 1e-8, 1) if a.quick else ((100, 200, 400), 1e-9, 3)
    names = a.methods.split(",") if a.methods else (QUICK if a.quick else [m[0] for m in METHODS])
    byname = {m[0]: m for m in METHODS}
    bad = [n for n in names if n not in byname]
    if bad:
        raise SystemExit(f"bench_peer: unknown method {bad[0]} (one of {', '.join(byname)})")
    methods = [byname[n] for n in names]
    cmd = ".venv/bin/python benchmarks/bench_peer.py" + (" " + " ".join(argv if argv is not None else sys.argv[1:])
                                                          if (argv or sys.argv[1:]) else "")
    t_start = time.perf_counter()
    log = lambda s: print(s, flush=True)   # noqa: E731
    print(study.header("petsccell's time integrators vs a scipy solve_ivp(BDF) method of lines", cmd))
    import scipy
    print(f"scipy {scipy.__version__}, numpy {np.__version__}.  Case: options/simplified.opts with -cell_N N, "
          f"v_b at {T_FINAL:g} min, records every {DT_OUT:g} min (in memory for both).  Accuracy: "
          f"|v_b - v_b,ref| <= {ACC:g} |v_b,ref|, each code against its own reference.\n")
    rows, csv_rows, summary = [], [], []
    if a.full_model_only:
        Ns = ()
    for N in Ns:
        P = params.from_options_file(os.path.join(study.ROOT, "options", "simplified.opts"), ["-cell_N", str(N)])
        extra = ["-cell_N", str(N)]
        log(f"  N = {N}: references")
        ref_s = run_peer(P, ref_tol)
        ref_c = run_cell("simplified.opts", extra, ref_tol)
        agree = abs(ref_s["final_vb"] - ref_c["final_vb"]) / abs(ref_c["final_vb"])
        log(f"    scipy rtol {ref_tol:g}: {ref_s['final_vb']:+.10e}; petsccell {ref_tol:g}, BDF5: "
            f"{ref_c['final_vb']:+.10e}; agree to {agree:.1e}")
        if agree > 0.1 * ACC:
            raise SystemExit(f"bench_peer: the references differ by {agree:.1e} relative at N = {N}: "
                             "the peer does not discretize like petsccell")
        log(f"  N = {N}: scipy ladder")
        i_s, bs, res_s = ladder(lambda r: run_peer(P, r), ref_s["final_vb"], repeat, log)
        if i_s is None:
            raise SystemExit(f"bench_peer: scipy misses {ACC:g} even at rtol {LADDER[-1]:g} (N = {N})")
        for j, r in sorted(res_s.items()):
            csv_rows.append({"N": N, "code": "scipy", "rtol": LADDER[j], "chosen": j == i_s,
                             **{k: v for k, v in r.items() if np.isscalar(v)}})
        rows.append([N, "scipy solve_ivp(BDF) (the peer)", f"{LADDER[i_s]:g}", f"{bs['err']:.1e}", "", "",
                     bs["nfev"], bs["njev"], bs["nlu"], f"{bs['cpu_time']:.2f}", "1"])
        best = None
        for m in methods:
            log(f"  N = {N}: petsccell {m[0]} ladder")
            i, b, res = ladder(lambda r, m=m: run_cell("simplified.opts", extra, r, m), ref_c["final_vb"], repeat, log)
            rows.append(method_row(N, m, i, b, bs["cpu_time"]))
            for j, r in sorted(res.items()):
                csv_rows.append({"N": N, "code": "petsccell", "method": m[0], "rtol": LADDER[j], "chosen": j == i,
                                 **{k: v for k, v in r.items() if np.isscalar(v)}})
            if b is not None and m[5] and (best is None or b["cpu_time"] < best[1]["cpu_time"]):
                best = (m[0], b)          # (methods without records between steps do less: not compared)
        csv_rows.append({"N": N, "code": "reference", "rtol": ref_tol, "scipy_ref_vb": ref_s["final_vb"],
                         "petsccell_ref_vb": ref_c["final_vb"], "agree": agree})
        if best:
            summary.append(f"N = {N}: scipy {bs['cpu_time']:.2f} s (rtol {LADDER[i_s]:g}); fastest petsccell method with records "
                           f"{best[0]} {best[1]['cpu_time']:.2f} s: t_scipy/t_petsccell = "
                           f"{bs['cpu_time'] / best[1]['cpu_time']:.2f}")
            log("  " + summary[-1] + f"  [{time.perf_counter() - t_start:.0f} s]")
    if rows:
        print()
        print(study.md_table(HEAD + ["t_scipy / t_method (target >= 2)"], rows))
        print(f"\nEach code at its cheapest ladder setting ({', '.join(f'{x:g}' for x in LADDER)}) reaching {ACC:g} "
              f"relative in v_b(1500 min) against its own tight reference (scipy rtol {ref_tol:g}; petsccell "
              f"-ts_rtol/-ts_atol {ref_tol:g} with TSBDF 5 + Newton), the next tighter rung passing too; CPU seconds of "
              f"this process for the whole solve with records every {DT_OUT:g} min (scipy: t_eval and the v_b of "
              f"each record), best of {repeat}.  scipy's columns residuals / Jacobians / LU are nfev / njev / nlu.  "
              f"'Jacobians (Dual)': Dual evaluations; 'matrix assemblies (LU)': Jacobian matrices assembled and "
              f"factored (with reuse: A + shift M from a lagged A).  v_b at 1500 min is a value at a time (not a "
              f"steady state).\n")
        print("\n".join(summary) + "\n")

    # ---- the full model: options/polarized.opts against its own reference
    if not a.no_full_model:
        fm = [byname[n] for n in names] if a.methods else [byname[n] for n in (FULL_MODEL_QUICK if a.quick
                                                                               else FULL_MODEL)]
        log(f"  options/polarized.opts: reference (TSBDF 5, -ts_rtol {ref_tol:g})")
        if a.full_model_ref is not None:
            ref = {"final_vb": a.full_model_ref, "cpu_time": float("nan"), "steps": "(given)"}
        else:
            ref = run_cell("polarized.opts", [], ref_tol)
        log(f"    v_b(1500 min) = {ref['final_vb']:+.10e} ({ref['cpu_time']:.1f} s, {ref['steps']} steps)")
        frows = []
        for m in fm:
            log(f"  polarized.opts: {m[0]} ladder")
            i, b, res = ladder(lambda r, m=m: run_cell("polarized.opts", [], r, m), ref["final_vb"],
                               max(1, repeat - 1), log)
            row = method_row(400, m, i, b, TARGET_FULL, label="4 s")
            if b is not None:
                row[-1] = f"**{b['cpu_time']:.2f} s** ({study.verdict(b['cpu_time'], TARGET_FULL)})"
            frows.append(row[1:])
            for j, r in sorted(res.items()):
                csv_rows.append({"N": 400, "code": "polarized", "method": m[0], "rtol": LADDER[j], "chosen": j == i,
                                 **{k: v for k, v in r.items() if np.isscalar(v)}})
        print()
        print(study.md_table(HEAD[1:] + [f"CPU (target <= {TARGET_FULL:g} s)"], frows))
        print(f"\noptions/polarized.opts (full model, N = 400, 1500 min, records every 2 min in memory), each method at "
              f"its cheapest ladder setting reaching {ACC:g} relative in v_b(1500 min) against the reference TSBDF 5 "
              f"at -ts_rtol/-ts_atol {ref_tol:g} (v_b = {ref['final_vb']:+.10e} um/min, a value at a time); CPU "
              f"seconds, best of {max(1, repeat - 1)}.\n")
    csv = a.csv or os.path.join(HERE, "bench_peer" + ("_quick" if a.quick else "") + ".csv")
    study.write_rows(csv, csv_rows)
    print(f"CSV: {os.path.relpath(csv, study.ROOT)} (every ladder run).  Total benchmark wall time "
          f"{time.perf_counter() - t_start:.0f} s; load average at the end {study.load()}.")


if __name__ == "__main__":
    main()
