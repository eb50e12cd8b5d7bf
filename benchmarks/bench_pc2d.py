"""The 2-D cell's linear solver (issue 16, item 3): FGMRES iterations per Newton iteration and
cost per model minute of preconditioner configurations on growing grids, and which block
is the cost.

    .venv/bin/python benchmarks/bench_pc2d.py [--quick] [--minutes T] [--configs a,b] [--grids 32x64,64x128]
                                              [--ranks 1] [--log-view DIR]

Every run is options/cell2d.opts (its -cell_solver fieldsplit_symmetric: FGMRES + symmetric
block Gauss-Seidel over the five field groups actin | integrin | flow | myosin | edge) for T
model minutes (-cell_t_final T) on one grid, in a worker process of its own (``mpiexec -n k``
for k ranks), with the configuration's PETSc options on top; the configurations that need
code (a nested Schur complement of the flow block, GAMG with the rigid-body near-null space
of (v_x, v_y)) install it through a KSP pre-solve hook on the TS's KSP (``FlowSchur``): the
flow block's sub-PC becomes PCFIELDSPLIT (Schur, full factorization, selfp) over
u = (v_x, v_y) and p = (p, pb, V_x, V_y), with the near-null space composed on u's index set
(PCFIELDSPLIT attaches it to the extracted block).  The hook re-installs itself after every
KSP reset (the Jacobian pattern grows by blocks a few times per run); the first Newton solve
after a reset uses the configuration's LU of the flow block once.

Printed per run: CPU seconds of the worker (``time.process_time``; the wall clock is noisy on
the shared machine), steps, Newton iterations per step, FGMRES iterations per Newton
iteration, and from PETSc's -log_view (written per run) the share of the TS time in the
Jacobian (Python), the residual, LU/ILU factorizations, and each split's sub-solve
(KSPSolve_FS_i).  Writes benchmarks/bench_pc2d.csv (--quick: bench_pc2d_quick.csv).
"""
from __future__ import annotations

import argparse
import json
import os
import re
import subprocess
import sys
import tempfile
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
PY = os.path.join(ROOT, ".venv", "bin", "python")
SPLITS = ("actin", "integrin", "flow", "myosin", "edge")

# name -> (what it is, PETSc options, -cell_ tokens, flow-block hook (FlowSchur kwargs) or None).
# "today" is the core's default -cell_pc_reset 1 (a KSPReset after a growth of the Jacobian's
# pattern: PCFIELDSPLIT's recreated sub-KSPs keep PETSc's defaults, ILU, and the configured
# sub-solvers are lost); every other configuration runs with -cell_pc_reset 0 (no reset: the
# configured sub-solvers stay).
LU = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_ordering_type": "qmd",
      "pc_factor_nonzeros_along_diagonal": "1e-10"}
LU_MUMPS = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}
GAMG = {"ksp_type": "preonly", "pc_type": "gamg"}
ILU = {"ksp_type": "preonly", "pc_type": "ilu"}
# GAMG for the anisotropic polar cells (rho dphi << drho near the centre): with the default
# threshold 0 the block iterations grow with the grid (bench_blocks2d.py), with 0.05 and SOR
# smoothing they do not
GAMG_T_SUB = {"pc_type": "gamg", "pc_gamg_threshold": "0.05", "mg_levels_pc_type": "sor"}
GAMG_T = {"ksp_type": "preonly", **GAMG_T_SUB}


def _on(split, d):
    return {f"fieldsplit_{split}_{k}": v for k, v in d.items()}


CONFIGS = {
    "today": ("fieldsplit_symmetric as it runs today: after the first KSPReset (pattern growth) every block is "
              "ILU", {}, [], None),
    "sym-LU": ("fieldsplit_symmetric as documented: LU on flow and myosin, ILU on actin, integrin, edge "
               "(no reset)", {}, [], None),
    "sym-allLU": ("fieldsplit_symmetric, LU on every block (exact block solves; no reset)",
                  {**_on("actin", LU), **_on("integrin", LU), **_on("edge", LU)}, [], None),
    "sym-LU-gamgM": ("LU on flow, GAMG on myosin, ILU on actin, integrin, edge",
                     _on("myosin", GAMG), [], None),
    "sym-gamgF-gamgM": ("GAMG on the whole flow block and on myosin, ILU elsewhere",
                        {**_on("flow", GAMG), **_on("myosin", GAMG)}, [], None),
    "sym-schurF-gamgM": ("flow by a Schur complement u | p (selfp): GAMG + rigid-body modes on u, LU on S_p; "
                         "GAMG on myosin; ILU elsewhere (GAMG with its default threshold 0)",
                         _on("myosin", GAMG), [], {"u_pc": "gamg", "nns": True}),
    "rec": ("recommended: flow by a Schur complement u | p (full, selfp) with GAMG (-pc_gamg_threshold 0.05, "
            "SOR smoothing) + rigid-body modes on u and LU (MUMPS on several ranks) on S_p; GAMG (threshold "
            "0.05, SOR) on myosin; ILU(0) on actin, integrin, edge",
            _on("myosin", GAMG_T), [], {"u_pc": "gamg", "nns": True, "u_opts": GAMG_T_SUB}),
    "rec-noNNS": ("rec without the rigid-body near-null space", _on("myosin", GAMG_T), [],
                  {"u_pc": "gamg", "nns": False, "u_opts": GAMG_T_SUB}),
    "rec-Sgamg": ("rec with GAMG (threshold 0.1, SOR) on S_p instead of LU (no direct solve anywhere)",
                  _on("myosin", GAMG_T), [], {"u_pc": "gamg", "nns": True, "u_opts": GAMG_T_SUB,
                                              "p_opts": {"pc_type": "gamg", "pc_gamg_threshold": "0.1",
                                                         "mg_levels_pc_type": "sor"}}),
    "sym-MUMPS": ("fieldsplit_symmetric with exact (MUMPS LU) solves of the flow and myosin blocks, ILU on actin, "
                  "integrin, edge (no reset): does the outer block Gauss-Seidel grow with the grid?",
                  {**_on("flow", LU_MUMPS), **_on("myosin", LU_MUMPS)}, [], None),
    "sym-allMUMPS": ("fieldsplit_symmetric with MUMPS LU on every block (exact block solves; no reset)",
                     {**_on("actin", LU_MUMPS), **_on("integrin", LU_MUMPS), **_on("flow", LU_MUMPS),
                      **_on("myosin", LU_MUMPS), **_on("edge", LU_MUMPS)}, [], None),
    "schur": ("-cell_solver fieldsplit_schur: transport (ILU) | constraint (flow + myosin; Schur selfp, LU)",
              {}, ["-cell_solver", "fieldsplit_schur"], None),
    "direct": ("-cell_solver fieldsplit_symmetric_direct: the core's exact blocks (MUMPS on every block), any ranks",
               {}, ["-cell_solver", "fieldsplit_symmetric_direct"], None),
}
QUICK_CONFIGS = ("today", "sym-LU", "rec")
# with the core's default reset: "today", and the core's own exact-block solver (its sub-solver
# options live in the options database, so the reset keeps them; any number of ranks)
RESET_CONFIGS = ("today", "direct")


# ------------------------------------------------------------------ the flow hook ----
class FlowSchur:
    """KSP pre-solve hook: the flow split's sub-PC becomes a Schur fieldsplit u | p."""

    def __init__(self, dae, u_pc="gamg", nns=False, u_opts=None, p_opts=None):
        self.dae, self.u_pc, self.nns = dae, u_pc, nns
        self.u_opts, self.p_opts = dict(u_opts or {}), dict(p_opts or {})
        self.installs = 0

    def index_sets(self, X=None):
        """u and p index sets in the flow block's (global) numbering; the rigid-body modes."""
        from petsc4py import PETSc
        import numpy as np
        from petsccell import solvers
        dae = self.dae
        ises = dict(solvers.split_ises(dae))
        flow = ises["flow"].getIndices()
        fi = dae.fidx
        dof = dae.dof
        is_vel = np.zeros(len(flow), dtype=bool)
        grid_entry = flow < dae.nda
        f_of = np.where(grid_entry, flow % dof, -1)
        is_vel[grid_entry] = (f_of[grid_entry] == fi["v_x"]) | (f_of[grid_entry] == fi["v_y"])
        comm = dae.comm
        off = comm.tompi4py().exscan(len(flow)) if comm.getSize() > 1 else 0
        off = off or 0
        pos = np.arange(len(flow)) + off
        iu = PETSc.IS().createGeneral(pos[is_vel].astype(PETSc.IntType), comm=comm)
        ip = PETSc.IS().createGeneral(pos[~is_vel].astype(PETSc.IntType), comm=comm)
        iu.setBlockSize(2)
        if self.nns:
            # rigid-body modes of (v_x, v_y) at the points' positions x = rho R cos(phi), y = rho R sin(phi)
            L = dae.layout
            U = dae.state(X)
            S = np.asarray(U.C("S"))
            rho = (L.index[0] + 0.5) / L.shape[0]
            phi = (L.index[1] + 0.5) * 2 * np.pi / L.shape[1]
            R = np.sqrt(2.0 * np.maximum(S, 0.0))
            x, y = rho * R * np.cos(phi), rho * R * np.sin(phi)
            # the owned points in the order of their velocity entries (sorted global index)
            g = L.point_gidx(0).ravel()
            order = np.argsort(g)
            x, y = x.ravel()[order], y.ravel()[order]
            n = 2 * len(g)
            vecs = []
            for mode in ("tx", "ty", "rot"):
                v = PETSc.Vec().createMPI((n, PETSc.DECIDE), bsize=2, comm=comm)
                a = np.zeros((len(g), 2))
                if mode == "tx":
                    a[:, 0] = 1.0
                elif mode == "ty":
                    a[:, 1] = 1.0
                else:
                    a[:, 0], a[:, 1] = -y, x
                v.setArray(a.ravel())
                vecs.append(v)
            # orthonormalize (GAMG wants an orthonormal basis for its prolongator)
            for i in range(len(vecs)):
                for j in range(i):
                    vecs[i].axpy(-vecs[i].dot(vecs[j]), vecs[j])
                vecs[i].normalize()
            ns = PETSc.NullSpace().create(constant=False, vectors=vecs, comm=comm)
            iu.compose("nearnullspace", ns)
        return iu, ip

    def __call__(self, ksp, b, x):
        from petsc4py import PETSc
        pc = ksp.getPC()
        if os.environ.get("BENCH_PC2D_DEBUG"):
            print("[hook]", pc.getType(), [s.getOptionsPrefix() + s.getPC().getType()
                                          for s in (pc.getFieldSplitSubKSP() if pc.getType() == "fieldsplit" else [])],
                  flush=True)
        if pc.getType() != "fieldsplit":
            return
        subs = pc.getFieldSplitSubKSP()
        names = [s.getOptionsPrefix() for s in subs]
        k = [i for i, n in enumerate(names) if n.endswith("fieldsplit_flow_")]
        if not k:
            return
        sub = subs[k[0]]
        if sub.getPC().getType() == "fieldsplit":      # installed (a KSP reset makes new sub-KSPs)
            return
        X = self._X if getattr(self, "_X", None) is not None else None
        iu, ip = self.index_sets(X)
        prefix = sub.getOptionsPrefix()
        opts = PETSc.Options(prefix)
        # the inner blocks' defaults (new prefixes: the user's options win); the flow
        # sub-PC itself is configured through the API: -fieldsplit_flow_pc_type holds the
        # LU default of petsccell.solvers and must not revert it
        p_default = ({"fieldsplit_p_pc_type": "lu", "fieldsplit_p_pc_factor_mat_ordering_type": "qmd",
                      "fieldsplit_p_pc_factor_nonzeros_along_diagonal": "1e-10"} if ksp.getComm().getSize() == 1 else
                     {"fieldsplit_p_pc_type": "lu", "fieldsplit_p_pc_factor_mat_solver_type": "mumps"})
        for key, val in {"fieldsplit_u_ksp_type": "preonly", "fieldsplit_u_pc_type": self.u_pc,
                         "fieldsplit_p_ksp_type": "preonly", **p_default,
                         **{"fieldsplit_u_" + k: v for k, v in self.u_opts.items()},
                         **{"fieldsplit_p_" + k: v for k, v in self.p_opts.items()}}.items():
            if not opts.hasName(key):
                opts.setValue(key, val)
        sp = sub.getPC()
        sp.setType("fieldsplit")
        sp.setFieldSplitType(PETSc.PC.CompositeType.SCHUR)
        sp.setFieldSplitSchurFactType(PETSc.PC.FieldSplitSchurFactType.FULL)
        sp.setFieldSplitSchurPreType(PETSc.PC.FieldSplitSchurPreType.SELFP)
        sp.setFieldSplitIS(("u", iu), ("p", ip))
        self.installs += 1


# ------------------------------------------------------------------------ worker ----
def worker(nr, nphi, minutes, config, log_view):
    import petsc4py
    argv = [sys.argv[0]] + (["-log_view", f":{log_view}"] if log_view else [])
    petsc4py.init(argv)
    from petsc4py import PETSc
    from petsccell import params
    from petsccell.run import Simulation
    what, petsc, cell, hook = CONFIGS[config]
    cell = list(cell) + ["-cell_pc_reset", "1" if config in RESET_CONFIGS else "0"]
    db = PETSc.Options()
    for k, v in petsc.items():
        db.setValue(k, v)
    P = params.from_options_file(os.path.join(ROOT, "options", "cell2d.opts"),
                                 ["-cell_Nr", str(nr), "-cell_Nphi", str(nphi), "-cell_t_final", str(minutes),
                                  "-cell_progress", "0", "-cell_output_dt", str(minutes)] + cell)
    sim = Simulation(P, output=None, log=lambda *a, **k: None)
    fs = {}
    if hook is not None:
        def before(sim_, ts):
            f = fs["h"] = FlowSchur(sim_.dae, **hook)
            ksp = ts.getSNES().getKSP()

            def pre(ksp_, b, x):
                f._X = ts.getSolution() if ts.getSolution().handle else None
                if f._X is None or not f._X.handle:
                    f._X = x
                f(ksp_, b, x)
            ksp.setPreSolve(pre)
        sim.before_run = before
    c0, t0 = time.process_time(), time.perf_counter()
    st = sim.run()
    cpu, wall = time.process_time() - c0, time.perf_counter() - t0
    if PETSc.COMM_WORLD.getRank() == 0:
        print(json.dumps({"cpu": cpu, "wall": wall, "steps": st["steps"], "newton": st["newton_its"],
                          "ksp": st["linear_its"], "jacobians": st["jacobian_evals"],
                          "unknowns": sim.dae.ntot, "t": st["final_t"], "ranks": PETSc.COMM_WORLD.getSize(),
                          "pattern_growth": sim.dae.counters.get("pattern_growth", 0),
                          "hook_installs": fs["h"].installs if fs else 0}), flush=True)


EVENTS = ("TSStep", "SNESJacobianEval", "SNESFunctionEval", "KSPSolve", "PCSetUp", "PCApply", "MatLUFactorNum",
          "MatMult", "MatSolve", "KSPGMRESOrthog", "MatCreateSubMats", "PCGAMGSetUp", "PCSetUpOnBlocks") + tuple(
          f"KSPSolve_FS_{i}" for i in range(5)) + ("KSPSolve_FS_Schu", "KSPSolve_FS_Low", "KSPSolve_FS_Upp")


def parse_log_view(path):
    """{event: (count, max time [s])} from a -log_view file (the main stage's table)."""
    out = {}
    try:
        text = open(path).read()
    except OSError:
        return out
    m = re.search(r"^Time \(sec\):\s+(\S+)", text, re.M)
    if m:
        out["total"] = (1, float(m.group(1)))
    for line in text.splitlines():
        m = re.match(r"^(\S+)\s+(\d+)\s+\S+\s+([0-9.eE+-]+)\s", line)
        if m and m.group(1) in EVENTS and m.group(1) not in out:
            out[m.group(1)] = (int(m.group(2)), float(m.group(3)))
    return out


def run(nr, nphi, minutes, config, ranks, log_dir):
    from petsccell.study import clean_env, mpiexec
    lv = os.path.join(log_dir, f"log_{config}_{nr}x{nphi}_np{ranks}.txt")
    cmd = ([*mpiexec(), "-n", str(ranks)] if ranks > 1 else []) + [
        PY, os.path.abspath(__file__), "--worker", str(nr), str(nphi), str(minutes), config, lv]
    env = dict(clean_env(), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env)
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
    if r.returncode != 0 or not lines:
        err = [ln for ln in (r.stderr + r.stdout).strip().splitlines() if ln.strip()]
        return {"failed": (err or ["?"])[-1][:200], "log": lv}
    out = json.loads(lines[0])
    out["log"] = lv
    out["events"] = parse_log_view(lv)
    return out


def shares(ev):
    """Shares of the run's time (-log_view's total: TS set-up, the consistent initial state and
    the steps): Jacobian, residual, linear solve, and its parts."""
    tot = ev.get("total", ev.get("TSStep", (0, 0.0)))[1]
    if tot <= 0:
        return {}
    g = lambda k: ev.get(k, (0, 0.0))[1] / tot   # noqa: E731
    s = {"jac": g("SNESJacobianEval"), "res": g("SNESFunctionEval"), "ksp": g("KSPSolve"),
         "factor": g("MatLUFactorNum"), "matmult": g("MatMult"), "gamg_setup": g("PCGAMGSetUp")}
    for i, n in enumerate(SPLITS):
        s[n] = g(f"KSPSolve_FS_{i}")
    return s


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="grids 32x64, 64x128, 0.5 model minutes, 4 configurations")
    ap.add_argument("--minutes", type=float, default=None, help="model minutes per run (default 1; quick 0.5)")
    ap.add_argument("--configs", default="", help=f"comma-separated, of {', '.join(CONFIGS)}")
    ap.add_argument("--grids", default="", help="comma-separated NRxNPHI (default 32x64,64x128,128x256)")
    ap.add_argument("--ranks", type=int, default=1)
    ap.add_argument("--log-view", default="", help="directory for the -log_view files (default: a temp dir)")
    ap.add_argument("--worker", nargs=5, help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        nr, nphi, t, cfg, lv = a.worker
        return worker(int(nr), int(nphi), float(t), cfg, lv)
    T = a.minutes if a.minutes is not None else (0.5 if a.quick else 1.0)
    grids = ([tuple(map(int, g.split("x"))) for g in a.grids.split(",")] if a.grids else
             ([(32, 64), (64, 128)] if a.quick else [(32, 64), (64, 128), (128, 256)]))
    configs = a.configs.split(",") if a.configs else (list(QUICK_CONFIGS) if a.quick else list(CONFIGS))
    bad = [c for c in configs if c not in CONFIGS]
    if bad:
        print(f"bench_pc2d: unknown configuration {bad[0]} (one of {', '.join(CONFIGS)})", file=sys.stderr)
        return 2
    log_dir = a.log_view or tempfile.mkdtemp(prefix="bench_pc2d_")
    os.makedirs(log_dir, exist_ok=True)
    cmd = "benchmarks/bench_pc2d.py " + " ".join(argv if argv is not None else sys.argv[1:])
    print(f"# 2-D preconditioners: `.venv/bin/python {cmd.strip()}`\n\n{time.strftime('%Y-%m-%d %H:%M')} UTC, "
          f"{os.cpu_count()} cores, load average at start {' '.join(open('/proc/loadavg').read().split()[:3])}; "
          f"options/cell2d.opts, {T:g} model minutes per run, {a.ranks} rank(s); -log_view files in {log_dir}\n",
          flush=True)
    rows, csv_rows = [], []
    for cfg in configs:
        for nr, nphi in grids:
            r = run(nr, nphi, T, cfg, a.ranks, log_dir)
            r.update(config=cfg, grid=f"{nr}x{nphi}", T=T)
            csv_rows.append(r)
            if "failed" in r:
                print(f"  {cfg:22s} {r['grid']:>8s}  FAILED: {r['failed']}", flush=True)
                rows.append([cfg, r["grid"], "failed: " + r["failed"][:80]] + [""] * 6)
                continue
            s = shares(r["events"])
            kn = r["ksp"] / max(r["newton"], 1)
            r["ksp_per_newton"] = kn
            r.update({f"share_{k}": v for k, v in s.items()})
            split = " ".join(f"{n[:4]} {100 * s.get(n, 0):.0f}" for n in SPLITS)
            print(f"  {cfg:22s} {r['grid']:>8s}  CPU {r['cpu']:8.1f} s  ({r['cpu'] / T:7.1f} s/model min)  steps "
                  f"{r['steps']:4d}  Newton/step {r['newton'] / max(r['steps'], 1):4.2f}  FGMRES/Newton {kn:6.1f}  "
                  f"[% of the run: J {100 * s.get('jac', 0):.0f}, F {100 * s.get('res', 0):.0f}, KSP "
                  f"{100 * s.get('ksp', 0):.0f}: factor {100 * s.get('factor', 0):.0f}, MatMult "
                  f"{100 * s.get('matmult', 0):.0f}; splits {split}]", flush=True)
            rows.append([cfg, r["grid"], f"{r['cpu']:.1f}", f"{r['cpu'] / T:.1f}", r["steps"],
                         f"{r['newton'] / max(r['steps'], 1):.2f}", f"**{kn:.1f}**",
                         f"{100 * s.get('jac', 0):.0f} / {100 * s.get('ksp', 0):.0f} / {100 * s.get('factor', 0):.0f}",
                         " / ".join(f"{100 * s.get(n, 0):.0f}" for n in SPLITS)])
    growth = []
    for cfg in configs:
        ok = [r for r in csv_rows if r["config"] == cfg and "failed" not in r]
        if len(ok) >= 2:
            g = ok[-1]["ksp_per_newton"] / ok[0]["ksp_per_newton"]
            growth.append(f"{cfg}: FGMRES/Newton {ok[0]['grid']} -> {ok[-1]['grid']} grows {g:.2f}x "
                          f"(target <= 1.5: {'yes' if g <= 1.5 else 'no'})")
    print()
    hdr = ["configuration", "grid", "CPU [s]", "CPU s / model min", "steps", "Newton/step", "FGMRES/Newton",
           "% of the run: Jacobian / KSP / factorizations", "% of the run in each split's solve: " + " / ".join(SPLITS)]
    print("| " + " | ".join(hdr) + " |\n|" + "---|" * len(hdr))
    for row in rows:
        print("| " + " | ".join(str(c) for c in row) + " |")
    print()
    print("\n".join(growth))
    print("\nConfigurations:")
    for c in configs:
        print(f"- {c}: {CONFIGS[c][0]}")
    import csv as _csv
    path = os.path.join(HERE, "bench_pc2d" + ("_quick" if a.quick else "") + ".csv")
    cols = ["config", "grid", "ranks", "T", "unknowns", "cpu", "wall", "steps", "newton", "ksp", "ksp_per_newton",
            "jacobians", "pattern_growth", "hook_installs"] + [f"share_{k}" for k in
                                                                ("jac", "res", "ksp", "factor", "matmult",
                                                                 "gamg_setup") + SPLITS] + ["failed"]
    with open(path, "w", newline="") as fh:
        w = _csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in csv_rows:
            w.writerow(r)
    print(f"\nCSV: {os.path.relpath(path, ROOT)}; load average at the end "
          f"{' '.join(open('/proc/loadavg').read().split()[:3])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
