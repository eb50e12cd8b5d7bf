"""Strong scaling of the 2-D cell on 1 and 2 ranks from PETSc's -log_view, and a model of the
time per step on P ranks (issue 16, item 4).

    .venv/bin/python benchmarks/bench_scaling.py [--quick] [--steps K] [--grids 128x256,256x512] [--config today]

Every run is options/cell2d.opts on one grid for K time steps (-ts_max_steps K, default 3;
the first steps of the experiment: dt from 1e-3 min), ``mpiexec -n P`` for P = 1, 2, with
the 2-D preconditioner configuration ``--config`` of benchmarks/bench_pc2d.py (default
"today": -cell_solver fieldsplit_symmetric as it runs today) and -log_view into a file.
From each log: wall time, the time of TSStep and of its parts (the Jacobian, i.e. the Python
Dual evaluation and COO assembly; the residual; the linear solves: MatMult, PCApply, the
factorizations, the Krylov orthogonalization), flops, messages, message volume and global
reductions (max over ranks), per time step.  The scaling model (benchmarks/README.md,
"Scaling") is fitted to these numbers and printed for P = 1 ... 64 and the 256 x 1024 grid.
--quick: 64 x 128 only, 2 steps.  Writes benchmarks/bench_scaling.csv.
"""
from __future__ import annotations

import argparse
import json
import math
import os
import re
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
PY = os.path.join(ROOT, ".venv", "bin", "python")
sys.path.insert(0, HERE)

PARTS = {"jacobian (Python Dual + COO)": ("SNESJacobianEval",),
         "residual (Python)": ("SNESFunctionEval",),
         "factorizations (ILU/LU numeric + symbolic)": ("MatLUFactorNum", "MatLUFactorSym", "MatILUFactorSym"),
         "MatMult": ("MatMult",), "triangular solves (MatSolve)": ("MatSolve",),
         "Krylov orthogonalization (VecMDot, VecMAXPY)": ("VecMDot", "VecMAXPY"),
         "sub-matrix extraction": ("MatCreateSubMats", "MatCreateSubMat")}


def parse(path):
    """(summary dict, {event: dict(count, time, time_ratio, flop, mess, avglen, reduct)}) of a -log_view."""
    text = open(path).read()
    summ = {}
    for key, pat in (("time", r"^Time \(sec\):\s+(\S+)"), ("flop", r"^Flops?:\s+(\S+)"),
                     ("msg", r"^MPI Msg Count:\s+(\S+)"), ("msglen", r"^MPI Msg Len \(bytes\):\s+(\S+)"),
                     ("reduct", r"^MPI Reductions:\s+(\S+)")):
        m = re.search(pat, text, re.M)
        summ[key] = float(m.group(1)) if m else float("nan")
    m = re.search(r"^Flops?:\s+\S+\s+\S+\s+\S+\s+(\S+)", text, re.M)
    summ["flop_total"] = float(m.group(1)) if m else float("nan")
    ev = {}
    for line in text.splitlines():
        f = line.split()
        if len(f) >= 10 and re.match(r"^[A-Za-z]\w*$", f[0]) and f[1].isdigit():
            try:
                ev.setdefault(f[0], {"count": int(f[1]), "time": float(f[3]), "time_ratio": float(f[4]),
                                     "flop": float(f[5]), "mess": float(f[7]), "avglen": float(f[8]),
                                     "reduct": float(f[9])})
            except ValueError:
                pass
    return summ, ev


def run(nr, nphi, steps, config, ranks, logdir):
    from petsccell.study import clean_env, mpiexec
    lv = os.path.join(logdir, f"scaling_{config}_{nr}x{nphi}_np{ranks}.txt")
    minutes = 100.0
    cmd = ([*mpiexec(), "-n", str(ranks)] if ranks > 1 else []) + [
        PY, os.path.join(HERE, "bench_pc2d.py"), "--worker", str(nr), str(nphi), str(minutes), config, lv]
    env = dict(clean_env(), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1",
               PETSC_OPTIONS=f"-ts_max_steps {steps} -memory_view")
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env)
    wall = time.perf_counter() - t0
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
    if r.returncode != 0 or not lines:
        err = [ln for ln in (r.stderr + r.stdout).strip().splitlines() if ln.strip()]
        return {"failed": (err or ["?"])[-1][:200]}
    out = json.loads(lines[0])
    m = re.search(r"Maximum \(over computational time\) process memory:\s+total\s+(\S+)", r.stdout)
    out["mem_max_bytes"] = float(m.group(1)) if m else float("nan")
    out["process_wall"] = wall
    out["summary"], out["events"] = parse(lv)
    out["log"] = lv
    return out


def per_step(r):
    s, ev, n = r["summary"], r["events"], max(r["steps"], 1)
    ts = ev.get("TSStep", {})
    d = {"t_step": ts.get("time", float("nan")) / n, "flop_step": s["flop_total"] / n,
         "msg_step": s["msg"] / n, "bytes_step": s["msglen"] / n,          # the summary line is the total length
         "reduct_step": s["reduct"] / n}
    for k, names in PARTS.items():
        d[k] = sum(ev.get(e, {}).get("time", 0.0) for e in names) / n
    return d


def model(t1, frac_py, frac_serial, red_step, msg_step, P, grid_factor=1.0, t_red=20e-6, t_msg=10e-6):
    """Time per step on P ranks: the 1-rank time t1 split into the Python (Jacobian, residual;
    perfectly parallel), the serial remainder (frac_serial: rank-0 work, the globals' rows),
    and the rest (PETSc's flops, parallel); plus log2(P) * t_red per global reduction and
    t_msg per message round; a grid factor scales the work (unknowns ratio)."""
    work = t1 * grid_factor
    par = work * (1.0 - frac_serial)
    comm = 0.0 if P == 1 else red_step * t_red * math.log2(P) + msg_step * t_msg
    return par / P + work * frac_serial + comm


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--steps", type=int, default=None)
    ap.add_argument("--grids", default="")
    ap.add_argument("--ranks", default="1,2")
    ap.add_argument("--config", default="today")
    ap.add_argument("--log-dir", default="/tmp/bench_scaling")
    a = ap.parse_args(argv)
    steps = a.steps or (2 if a.quick else 3)
    grids = ([tuple(map(int, g.split("x"))) for g in a.grids.split(",")] if a.grids else
             ([(64, 128)] if a.quick else [(128, 256), (256, 512)]))
    ranks = [int(x) for x in a.ranks.split(",")]
    os.makedirs(a.log_dir, exist_ok=True)
    cmd = "benchmarks/bench_scaling.py " + " ".join(argv if argv is not None else sys.argv[1:])
    print(f"# 2-D strong scaling: `.venv/bin/python {cmd.strip()}`\n\n{time.strftime('%Y-%m-%d %H:%M')} UTC, "
          f"{os.cpu_count()} cores, load average at start {' '.join(open('/proc/loadavg').read().split()[:3])}; "
          f"options/cell2d.opts, {steps} time steps, configuration {a.config}; logs in {a.log_dir}\n", flush=True)
    res = []
    for nr, nphi in grids:
        for P in ranks:
            r = run(nr, nphi, steps, a.config, P, a.log_dir)
            r.update(grid=f"{nr}x{nphi}", P=P)
            res.append(r)
            if "failed" in r:
                print(f"  {r['grid']} np {P}: FAILED {r['failed']}", flush=True)
                continue
            d = r["per_step"] = per_step(r)
            print(f"  {r['grid']:>8s} np {P}: {r['steps']} steps, Newton {r['newton']}, FGMRES {r['ksp']}, "
                  f"wall {r['wall']:.1f} s, CPU rank 0 {r['cpu']:.1f} s, TSStep {d['t_step']:.2f} s/step, "
                  f"{d['flop_step']:.2e} flop/step, {d['msg_step']:.0f} messages/step, {d['reduct_step']:.0f} "
                  f"reductions/step, memory max {r['mem_max_bytes'] / 1e9:.2f} GB/rank; load "
                  f"{' '.join(open('/proc/loadavg').read().split()[:3])}", flush=True)
    ok = [r for r in res if "failed" not in r]
    print()
    hdr = ["grid", "ranks", "unknowns", "steps / Newton / FGMRES", "wall [s]", "TSStep s/step",
           "speed-up (TSStep)"] + [k + " s/step" for k in PARTS] + ["Gflop/step", "messages/step",
                                                                    "MB sent/step", "reductions/step",
                                                                    "memory/rank [GB]"]
    print("| " + " | ".join(hdr) + " |\n|" + "---|" * len(hdr))
    for r in ok:
        d = r["per_step"]
        base = [x for x in ok if x["grid"] == r["grid"] and x["P"] == 1]
        sp = base[0]["per_step"]["t_step"] / d["t_step"] if base else float("nan")
        print("| " + " | ".join(str(c) for c in [
            r["grid"], r["P"], r["unknowns"], f"{r['steps']} / {r['newton']} / {r['ksp']}", f"{r['wall']:.1f}",
            f"{d['t_step']:.2f}", f"{sp:.2f}"] + [f"{d[k]:.2f}" for k in PARTS] + [
            f"{d['flop_step'] / 1e9:.2f}", f"{d['msg_step']:.0f}", f"{d['bytes_step'] / 1e6:.1f}",
            f"{d['reduct_step']:.0f}", f"{r['mem_max_bytes'] / 1e9:.2f}"]) + " |")
    import csv
    with open(os.path.join(HERE, "bench_scaling" + ("_quick" if a.quick else "") + ".csv"), "w", newline="") as fh:
        keys = ["grid", "P", "unknowns", "steps", "newton", "ksp", "wall", "cpu", "mem_max_bytes"]
        dkeys = sorted({k for r in ok for k in r["per_step"]})
        w = csv.writer(fh)                  # quoted: some part names hold commas
        w.writerow(keys + dkeys)
        for r in ok:
            w.writerow([r.get(k, "") for k in keys] + [r["per_step"].get(k, "") for k in dkeys])
    print(f"\nLoad average at the end {' '.join(open('/proc/loadavg').read().split()[:3])}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
