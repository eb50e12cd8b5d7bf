#!/usr/bin/env python
"""petsccell's core against the floor of a bare petsc4py TS (issue 9, item 8 "Speed").

    .venv/bin/python benchmarks/bench_core.py [--quick]

In one process, on one rank (COMM_SELF), one run after the other:

1. The floor: a bare petsc4py TS on a 1-D DMDA of N+1 points with 7 dof (the size of the
   simplified model: theta, 4 integrins, v, and a 7th slot standing for the global v_b,
   here a local algebraic field), a vectorized numpy residual of comparable structure
   (upwind transport of 3 fields by an algebraic velocity, 2 diffusing fields, local
   reaction terms with an exponential Bell-like factor, a Stokes-like algebraic row with
   variable coefficients, an algebraic traction field), a hand-written COO Jacobian
   (``setPreallocationCOO`` once, ``setValuesCOO`` per evaluation, checked against finite
   differences at start), BDF2 with the basic adaptor, Newton (backtracking) + LU with the
   SNES tolerances petsccell uses.  A time-periodic source keeps it stepping.
2. petsccell: ``Simulation`` on options/simplified.opts with -cell_N N and a fixed model
   time (-cell_t_final T), three runs per N with identical time steps:
     A  records at the options file's interval (2 min) written to an HDF5 file (temp dir),
     B  records at 2 min kept in memory only (output=None),
     C  no records between t = 0 and t = T (-cell_output_dt T, output=None): the solver alone.
   Per Newton iteration = TS wall time / Newton iterations of run C; the output share is
   (wall A - wall C)/wall A (interpolation + projection of the records, B - C, plus HDF5
   writing, A - B); residual and Jacobian evaluations per Newton iteration from the stats
   (run A: what a user's run costs, records included; run C: the time integration alone).
3. The headline runs: `make run`'s job (options/simplified.opts, N = 200, 1500 min, HDF5
   records every 2 min) and options/polarized.opts (full model, N = 400, 1500 min): solver
   time = Simulation's TS wall time (stats 'wall_time', as the CLI's summary prints it).

Targets (issue 9 item 8) are printed next to the measured values.  Writes
benchmarks/bench_core.csv (one row per measurement).  --quick: N = 100, 400, 1600 only,
T = 50 min instead of 300 min, one repetition instead of the best of 3 (under 2 minutes on
2 shared cores; the headline runs are the same).
Times are CPU seconds of this single-threaded process (the wall clock is reported too): on
a shared machine the CPU time is the better estimate of the idle-machine wall time.
Uses the public API only (params.from_options_file, run.Simulation, its stats).
"""
from __future__ import annotations

import os as _os

# one BLAS thread before numpy loads (petsccell's own default, which comes too late once
# numpy is imported first): the times are CPU seconds of one process, and OpenBLAS's
# spinning threads made the CPU time of N = 1600 five times its wall time
for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    _os.environ.setdefault(_v, "1")

import argparse
import os
import tempfile
import time

# one thread per process for BLAS (2 cores shared by several people: CPU times are single-core costs)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np  # noqa: E402

from petsccell import study  # noqa: E402

PETSc = study.init()
HERE = os.path.dirname(os.path.abspath(__file__))

NS = (100, 200, 400, 800, 1600)
TARGET_RATIO, TARGET_RES, TARGET_OUT, TARGET_RUN, TARGET_POL = 3.0, 2.0, 0.10, 1.0, 4.0

# ------------------------------------------------------------------------------ the floor
DOF = 7
TH, C1, C2, C3, C4, W, Q = range(DOF)
FLOOR = dict(L=10.0, kr=0.2, D1=0.5, D4=0.5, a=5.0, b=5.0, g=5.0, e=5.0, e3=0.1, rho=1.0, kap=1.0,
             u0=0.05, mu=1.0, phi=1.0, s0=0.02, T=50.0)


class Floor:
    """A bare petsc4py TS of a 7-field 1-D DAE on a DMDA: vectorized residual, COO Jacobian.

      th_t + (th w)_y = kr (src(t, y) - th)                   upwind, zero flux at the ends
      c1_t = D1 c1_yy + a c2 - b th c1                          Neumann
      c2_t + (kap w c2)_y = b th c1 - (a + g) c2 + e c4         upwind
      c3_t + (-u0 c3)_y = g c2 - e3 exp(rho q^2) c3             upwind, constant velocity
      c4_t = D4 c4_yy + e3 exp(rho q^2) c3 - e c4               Neumann
      0 = mu w_yy + s0 (th^2)_y - phi c4 w,  w = 0 at the ends  (algebraic)
      0 = q - th w                                              (algebraic)
    """

    def __init__(self, N, comm=PETSc.COMM_SELF):
        p = self.p = dict(FLOOR)
        self.n = n = N + 1
        self.h = p["L"] / n
        self.x = (np.arange(n) + 0.5) * self.h
        self.da = PETSc.DMDA().create(dim=1, sizes=(n,), dof=DOF, stencil_width=1, comm=comm)
        self.loc = self.da.createLocalVec()
        j = np.arange(n)
        self.j, self.jm, self.jp = j, np.maximum(j - 1, 0), np.minimum(j + 1, n - 1)
        self.hasl, self.hasr = (j > 0).astype(float), (j < n - 1).astype(float)
        self.inner = ((j > 0) & (j < n - 1)).astype(float)
        self.uc = np.full(n, -p["u0"])
        self.counters = {"residual": 0, "jacobian": 0}
        pat = self.pattern()
        self.I = np.concatenate([j * DOF + rf for rf, _, _ in pat]).astype(PETSc.IntType)
        self.Jc = np.concatenate([c * DOF + cf for _, cf, c in pat]).astype(PETSc.IntType)
        self.V = np.empty((len(pat), n))
        self.R = np.empty((n, DOF))

    def pattern(self):
        """(row field, column field, column point) of every COO entry per point; a clipped
        neighbour at an end repeats a column (COO sums duplicates)."""
        j, jm, jp = self.j, self.jm, self.jp
        return [(TH, TH, j), (TH, TH, jp), (TH, TH, jm), (TH, W, j), (TH, W, jp), (TH, W, jm),
                (C1, C1, j), (C1, C1, jp), (C1, C1, jm), (C1, C2, j), (C1, TH, j),
                (C2, C2, j), (C2, C2, jp), (C2, C2, jm), (C2, W, j), (C2, W, jp), (C2, W, jm),
                (C2, C1, j), (C2, TH, j), (C2, C4, j),
                (C3, C3, j), (C3, C3, jp), (C3, C3, jm), (C3, C2, j), (C3, Q, j),
                (C4, C4, j), (C4, C4, jp), (C4, C4, jm), (C4, C3, j), (C4, Q, j),
                (W, W, j), (W, W, jp), (W, W, jm), (W, TH, jp), (W, TH, jm), (W, C4, j),
                (Q, Q, j), (Q, TH, j), (Q, W, j)]

    def _div(self, c, ur, ul):
        """Upwind (flux at the right face - flux at the left face)/h, zero flux at the ends."""
        jm, jp = self.jm, self.jp
        Fr = (np.maximum(ur, 0) * c + np.minimum(ur, 0) * c[jp]) * self.hasr
        Fl = (np.maximum(ul, 0) * c[jm] + np.minimum(ul, 0) * c) * self.hasl
        return (Fr - Fl) / self.h

    def _ddiv(self, c, ur, ul):
        """Partials of _div: d/dc_j, d/dc_j+1, d/dc_j-1, d/d(right velocity), d/d(left velocity)."""
        jm, jp, h = self.jm, self.jp, self.h
        hr, hl = self.hasr / h, self.hasl / h
        return (np.maximum(ur, 0) * hr - np.minimum(ul, 0) * hl, np.minimum(ur, 0) * hr,
                -np.maximum(ul, 0) * hl, np.where(ur > 0, c, c[jp]) * hr, -np.where(ul > 0, c[jm], c) * hl)

    def _lap(self, c):
        return (c[self.jp] - 2 * c + c[self.jm]) / self.h**2

    def src(self, t):
        p = self.p
        return 1.0 + 0.5 * np.sin(2 * np.pi * t / p["T"]) * np.cos(np.pi * self.x / p["L"])

    def residual(self, t, u, ud):
        p, jm, jp, h = self.p, self.jm, self.jp, self.h
        th, c1, c2, c3, c4, w, q = u.T
        wr, wl = 0.5 * (w + w[jp]), 0.5 * (w[jm] + w)
        E = np.exp(p["rho"] * q * q)
        r = self.R
        r[:, TH] = ud[:, TH] + self._div(th, wr, wl) - p["kr"] * (self.src(t) - th)
        r[:, C1] = ud[:, C1] - p["D1"] * self._lap(c1) - (p["a"] * c2 - p["b"] * th * c1)
        r[:, C2] = (ud[:, C2] + self._div(c2, p["kap"] * wr, p["kap"] * wl)
                    - (p["b"] * th * c1 - (p["a"] + p["g"]) * c2 + p["e"] * c4))
        r[:, C3] = ud[:, C3] + self._div(c3, self.uc, self.uc) - (p["g"] * c2 - p["e3"] * E * c3)
        r[:, C4] = ud[:, C4] - p["D4"] * self._lap(c4) - (p["e3"] * E * c3 - p["e"] * c4)
        stokes = p["mu"] * self._lap(w) + p["s0"] * (th[jp]**2 - th[jm]**2) / (2 * h) - p["phi"] * c4 * w
        r[:, W] = np.where(self.inner > 0, stokes, w)
        r[:, Q] = q - th * w
        return r

    def jacobian_values(self, t, u, shift):
        """dF/dU + shift dF/dUdot in the order of ``pattern``."""
        p, jm, jp, h = self.p, self.jm, self.jp, self.h
        th, c1, c2, c3, c4, w, q = u.T
        wr, wl = 0.5 * (w + w[jp]), 0.5 * (w[jm] + w)
        E = np.exp(p["rho"] * q * q)
        dE = 2 * p["rho"] * q * E
        V = self.V
        a0, ap, am, dur, dul = self._ddiv(th, wr, wl)
        V[0] = shift + a0 + p["kr"]; V[1] = ap; V[2] = am                          # noqa: E702
        V[3] = 0.5 * (dur + dul); V[4] = 0.5 * dur; V[5] = 0.5 * dul                # noqa: E702
        d1 = p["D1"] / h**2
        V[6] = shift + 2 * d1 + p["b"] * th; V[7] = -d1; V[8] = -d1                  # noqa: E702
        V[9] = -p["a"]; V[10] = p["b"] * c1                                         # noqa: E702
        k = p["kap"]
        a0, ap, am, dur, dul = self._ddiv(c2, k * wr, k * wl)
        V[11] = shift + a0 + p["a"] + p["g"]; V[12] = ap; V[13] = am                 # noqa: E702
        V[14] = 0.5 * k * (dur + dul); V[15] = 0.5 * k * dur; V[16] = 0.5 * k * dul  # noqa: E702
        V[17] = -p["b"] * th; V[18] = -p["b"] * c1; V[19] = -p["e"]                 # noqa: E702
        a0, ap, am, _, _ = self._ddiv(c3, self.uc, self.uc)
        V[20] = shift + a0 + p["e3"] * E; V[21] = ap; V[22] = am                     # noqa: E702
        V[23] = -p["g"]; V[24] = p["e3"] * dE * c3                                  # noqa: E702
        d4 = p["D4"] / h**2
        V[25] = shift + 2 * d4 + p["e"]; V[26] = -d4; V[27] = -d4                    # noqa: E702
        V[28] = -p["e3"] * E; V[29] = -p["e3"] * dE * c3                            # noqa: E702
        inn, m2 = self.inner, p["mu"] / h**2
        V[30] = inn * (-2 * m2 - p["phi"] * c4) + (1 - inn); V[31] = inn * m2; V[32] = inn * m2  # noqa: E702
        V[33] = inn * p["s0"] * th[jp] / h; V[34] = -inn * p["s0"] * th[jm] / h      # noqa: E702
        V[35] = -inn * p["phi"] * w
        V[36] = 1.0; V[37] = -w; V[38] = -th                                        # noqa: E702
        return V.ravel()

    def state(self, X):
        self.da.globalToLocal(X, self.loc)
        return self.loc.getArray(readonly=True).reshape(self.n, DOF)

    def initial(self, X):
        u = np.ones((self.n, DOF))
        u[:, TH] = self.src(0.0)
        u[:, W] = u[:, Q] = 0.0
        X.setArray(u.ravel())

    def make_ts(self, t_final):
        comm = self.da.getComm()
        ts = PETSc.TS().create(comm=comm)
        ts.setOptionsPrefix("floor_")
        ts.setDM(self.da)
        ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)
        ts.setType(PETSc.TS.Type.BDF)
        ts.setEquationType(PETSc.TS.EquationType.DAE_IMPLICIT_INDEX1)
        F = self.da.createGlobalVec()
        J = PETSc.Mat().create(comm=comm)
        J.setSizes(self.n * DOF)
        J.setType(PETSc.Mat.Type.AIJ)
        J.setPreallocationCOO(self.I, self.Jc)

        def ifunction(ts, t, X, Xd, F):
            self.counters["residual"] += 1
            ud = Xd.getArray(readonly=True).reshape(self.n, DOF)
            F.setArray(self.residual(t, self.state(X), ud).ravel())

        def ijacobian(ts, t, X, Xd, shift, A, B):
            self.counters["jacobian"] += 1
            B.setValuesCOO(self.jacobian_values(t, self.state(X), shift), addv=PETSc.InsertMode.INSERT_VALUES)
            B.assemble()

        ts.setIFunction(ifunction, F)
        ts.setIJacobian(ijacobian, J, J)
        ts.setMaxTime(t_final)
        ts.setMaxSteps(10**9)
        ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
        ts.setTimeStep(1e-3)
        ts.setMaxSNESFailures(200)
        ts.setMaxStepRejections(-1)
        ts.setTolerances(rtol=1e-4, atol=1e-4)
        snes = ts.getSNES()
        snes.setType(PETSc.SNES.Type.NEWTONLS)
        snes.setTolerances(rtol=1e-10, atol=1e-10, stol=1e-14, max_it=30)
        ksp = snes.getKSP()
        ksp.setType(PETSc.KSP.Type.PREONLY)
        ksp.getPC().setType(PETSc.PC.Type.LU)
        ts.setFromOptions()
        return ts

    def run(self, t_final):
        ts = self.make_ts(t_final)
        X = self.da.createGlobalVec()
        self.initial(X)
        self.counters = {"residual": 0, "jacobian": 0}
        t0, c0 = time.perf_counter(), time.process_time()
        ts.solve(X)
        wall, cpu = time.perf_counter() - t0, time.process_time() - c0
        if ts.getConvergedReason() < 0:
            raise RuntimeError(f"the floor TS failed at N = {self.n - 1}: reason {ts.getConvergedReason()}")
        return {"wall_time": wall, "cpu_time": cpu, "steps": ts.getStepNumber(), "newton_its": ts.getSNESIterations(),
                "residual_evals": self.counters["residual"], "jacobian_evals": self.counters["jacobian"]}


def check_floor_jacobian(N=12):
    """Max relative difference of the COO Jacobian against forward differences (random state)."""
    f = Floor(N)
    rng = np.random.default_rng(1)
    u = rng.uniform(0.5, 1.5, (f.n, DOF))
    u[:, W] = rng.uniform(-0.3, 0.3, f.n)
    u[:, Q] *= 0.3
    ud = rng.normal(size=(f.n, DOF))
    t, shift, eps, n = 1.3, 7.0, 1e-7, f.n * DOF
    J = np.zeros((n, n))
    np.add.at(J, (f.I, f.Jc), f.jacobian_values(t, u, shift))
    r0 = f.residual(t, u, ud).ravel().copy()
    Jfd = np.empty((n, n))
    for k in range(n):       # a check at N = 12, not a residual: a loop over columns is fine here
        du = np.zeros(n)
        du[k] = eps
        du = du.reshape(u.shape)
        Jfd[:, k] = (f.residual(t, u + du, ud + shift * du).ravel() - r0) / eps
    return float(np.max(np.abs(J - Jfd)) / np.max(np.abs(Jfd)))


# ------------------------------------------------------------------------------- petsccell
def petsccell_runs(N, T, tmp, repeat):
    extra = ["-cell_N", str(N), "-cell_t_final", f"{T:g}"]
    out = {}
    out["A"] = study.best_of(repeat, lambda: study.measure("simplified.opts", extra,
                                                           output=os.path.join(tmp, f"core_N{N}.h5")))
    out["B"] = study.best_of(repeat, lambda: study.measure("simplified.opts", extra))
    out["C"] = study.best_of(repeat, lambda: study.measure("simplified.opts", extra + ["-cell_output_dt", f"{T:g}"]))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="N = 100, 400, 1600, T = 50 min, one repetition (< 2 min)")
    a = ap.parse_args(argv)
    T, repeat, Ns = (50.0, 1, (100, 400, 1600)) if a.quick else (300.0, 3, NS)
    cmd = ".venv/bin/python benchmarks/bench_core.py" + (" --quick" if a.quick else "")
    t_start = time.perf_counter()
    print(study.header("petsccell core vs a bare petsc4py TS floor", cmd))
    err = check_floor_jacobian()
    print(f"Floor Jacobian check (COO vs forward differences, N = 12, random state): max relative "
          f"difference {err:.1e}.")
    if err > 1e-5:
        raise SystemExit(f"bench_core: the floor's COO Jacobian is wrong (relative difference {err:.1e})")
    print(f"\nModel time T = {T:g} min for every N (floor and petsccell); best of {repeat} "
          f"run{'s' if repeat > 1 else ''} each; 1 rank.\n")
    csv_rows, rows = [], []
    tmp = tempfile.mkdtemp(prefix="bench_core_")
    for N in Ns:
        fl = study.best_of(repeat, lambda: Floor(N).run(T))
        pc = petsccell_runs(N, T, tmp, repeat)
        A, B, C = pc["A"], pc["B"], pc["C"]
        same = A["steps"] == B["steps"] == C["steps"] and A["newton_its"] == B["newton_its"] == C["newton_its"]
        per = lambda r, k="cpu_time": r[k] / r["newton_its"]   # noqa: E731
        ratio, ratio_wall = per(C) / per(fl), per(C, "wall_time") / per(fl, "wall_time")
        share = (A["cpu_time"] - C["cpu_time"]) / A["cpu_time"]
        proj = (B["cpu_time"] - C["cpu_time"]) / A["cpu_time"]
        share_wall = (A["wall_time"] - C["wall_time"]) / A["wall_time"]
        res_a = A["residual_evals"] / A["newton_its"]
        rows.append([N, f"{1e3 * per(fl):.3f}", f"{fl['residual_evals'] / fl['newton_its']:.2f}",
                     f"{1e3 * per(C):.3f}", f"{1e3 * per(A):.3f}",
                     f"**{ratio:.1f}** ({study.verdict(ratio, TARGET_RATIO)})", f"{ratio_wall:.1f}",
                     f"**{res_a:.2f}** ({study.verdict(res_a, TARGET_RES)})",
                     f"{C['residual_evals'] / C['newton_its']:.2f}",
                     f"{A['jacobian_evals'] / A['newton_its']:.2f} / {C['jacobian_evals'] / C['newton_its']:.2f}",
                     f"**{100 * share:.0f} %** = {100 * proj:.0f} + {100 * (share - proj):.0f} "
                     f"({study.verdict(share, TARGET_OUT)})", f"{100 * share_wall:.0f} %",
                     f"{C['steps']}/{C['newton_its']}" + ("" if same else " (A, B, C differ!)")])
        csv_rows.append({"N": N, "T_min": T, **{f"floor_{k}": v for k, v in fl.items()},
                         **{f"{k}_{s}": r[s] for k, r in pc.items() for s in
                            ("wall_time", "cpu_time", "steps", "newton_its", "residual_evals", "jacobian_evals",
                             "n_outputs", "final_vb")},
                         "floor_ms_per_newton_cpu": 1e3 * per(fl), "petsccell_ms_per_newton_cpu_C": 1e3 * per(C),
                         "petsccell_ms_per_newton_cpu_A": 1e3 * per(A), "ratio_per_newton_cpu": ratio,
                         "ratio_per_newton_wall": ratio_wall, "output_share_cpu": share,
                         "output_share_projection_cpu": proj, "output_share_wall": share_wall, "same_steps": same})
        print(f"  N = {N}: floor {1e3 * per(fl):.3f} ms/it, petsccell {1e3 * per(C):.3f} ms/it "
              f"(ratio {ratio:.1f}), output {100 * share:.0f} %  [{time.perf_counter() - t_start:.0f} s]",
              flush=True)
    print()
    print("## 1. Per Newton iteration: petsccell (simplified model) against the floor\n")
    print(study.md_table(
        ["N", "floor ms/Newton it", "floor residuals/it", "petsccell ms/it (C: solver only)",
         "petsccell ms/it (A: HDF5 records)", "ratio C/floor (target <= 3)", "same ratio, wall clock",
         "residuals/it A (target <= 2)", "residuals/it C", "Jacobians/it A / C",
         "output share of A = projection + HDF5 (target <= 10 %)", "output share, wall clock",
         "steps/Newton its"], rows))
    print(f"\nTimes are CPU seconds of this (single-threaded) process, best of {repeat}: on a machine shared by "
          f"several people they estimate the idle-machine wall time far better than the wall clock, which is "
          f"given for the ratio and the output share as well.  A: records every 2 min (options/simplified.opts) "
          f"written to HDF5; B: the same records in memory (output=None); C: -cell_output_dt {T:g} (records at "
          f"t = 0 and T only), output=None.  ms per Newton iteration: CPU time of `Simulation.run()` (TS set-up, "
          f"consistent initial state, time loop) / Newton iterations; floor: TS set-up + solve / Newton "
          f"iterations.  Counts are Simulation's stats (its residual count includes the Newton solves that "
          f"project the records onto the constraints).  Output share = (A - C)/A = interpolation + projection "
          f"of the records (B - C) + HDF5 writing (A - B), in % of A.\n")

    # ---- headline runs
    print("## 2. Headline runs (1 rank, COMM_SELF, records written to HDF5 in a temp dir)\n")
    hl = []
    for label, opts, target in (("`make run` job: options/simplified.opts (N = 200, 1500 min)", "simplified.opts",
                                 TARGET_RUN),
                                ("options/polarized.opts (full model, N = 400, 1500 min)", "polarized.opts",
                                 TARGET_POL)):
        out = os.path.join(tmp, opts.replace(".opts", ".h5"))
        st = study.best_of(1 if a.quick else 2, lambda: study.measure(opts, output=out))
        hl.append([label, f"{st['wall_time']:.2f}", f"{st['cpu_time']:.2f}", f"<= {target:g}",
                   study.verdict(st["cpu_time"], target),
                   st["steps"], st["newton_its"], st["residual_evals"], st["jacobian_evals"],
                   f"{st['final_t']:g}", f"{st['final_vb']:+.9e}"])
        csv_rows.append({"headline": opts, **{k: st[k] for k in ("wall_time", "steps", "newton_its",
                                                                  "residual_evals", "jacobian_evals",
                                                                  "final_t", "final_vb", "process_wall",
                                                                  "cpu_time")}})
        print(f"  {opts}: {st['wall_time']:.2f} s wall, {st['cpu_time']:.2f} s CPU  "
              f"[{time.perf_counter() - t_start:.0f} s]", flush=True)
    print()
    print(study.md_table(["run", "solver time, wall [s]", "CPU [s]", "target [s]", "met (CPU)", "steps", "Newton its", "residuals",
                       "Jacobians", "final t [min]", "v_b at final t [um/min]"], hl))
    print("\nSolver time: Simulation's stats 'wall_time' (the time loop with its records, as the CLI summary "
          "prints it; set-up, imports and the -cell_plot figure excluded) and the CPU time of `Simulation.run()`.  polarized.opts stops at its steady "
          "criterion (-cell_steady_tol 1e-7) if reached before 1500 min: the final t says which.\n")
    csv = os.path.join(HERE, "bench_core.csv")
    study.write_rows(csv, csv_rows)
    print(f"CSV: {os.path.relpath(csv, study.ROOT)}.  Total benchmark wall time {time.perf_counter() - t_start:.0f} s; "
          f"load average at the end {study.load()}.")


if __name__ == "__main__":
    main()
