"""The 2-D full model's cost (issue 14, "Performance"): 10 model minutes of
options/cell2d_full.opts on 64 x 128, on 1 and 2 ranks, per fieldsplit configuration.

    .venv/bin/python benchmarks/bench_cell2d_full.py [--grids 64x128] [--minutes 10]
        [--ranks 1,2] [--solvers fieldsplit_symmetric,fieldsplit_multiplicative] [--quick]

Every run is the options file on one grid for T model minutes in a worker process of its
own (``mpiexec -n k`` for k ranks): the same options, the same machine, one configuration
changed at a time.  Printed: a table of wall time (Simulation.run: TS set-up, consistent
initial state, time loop), steps, Newton iterations per step, FGMRES iterations per Newton
iteration, Jacobian evaluations and the unknowns, and the verdict against the targets (10
model minutes of 64 x 128 in <= 5 min wall on 2 cores, <= 4 Newton iterations per step).  A
CSV is written next to this file (bench_cell2d_full[_quick].csv).  The 'myosin' split holds
Sm_f, Sm_b and psi (the field declarations of petsccell/cell2d_full.py).
"""
from __future__ import annotations

import argparse
import csv
import json
import os
import subprocess
import sys
import time

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
PY = os.path.join(ROOT, ".venv", "bin", "python")
OPTS = os.path.join(ROOT, "options", "cell2d_full.opts")


def worker(opts, nr, nphi, minutes, solver):
    import petsc4py
    petsc4py.init([sys.argv[0]])
    from petsc4py import PETSc
    from petsccell import params
    from petsccell.run import Simulation
    P = params.from_options_file(opts, ["-cell_Nr", str(nr), "-cell_Nphi", str(nphi), "-cell_t_final", str(minutes),
                                        "-cell_progress", "0", "-cell_output_dt", str(minutes), "-cell_solver", solver])
    sim = Simulation(P, output=None)
    t0 = time.perf_counter()
    st = sim.run()
    wall = time.perf_counter() - t0
    if PETSc.COMM_WORLD.getRank() == 0:
        print(json.dumps({"wall": wall, "steps": st["steps"], "newton": st["newton_its"], "ksp": st["linear_its"],
                          "jacobians": st["jacobian_evals"], "unknowns": sim.dae.ntot, "t": st["final_t"],
                          "speed": st.get("final_speed", float("nan")), "ranks": PETSc.COMM_WORLD.getSize()}),
              flush=True)


def run(opts, nr, nphi, minutes, ranks, solver):
    from petsccell.study import clean_env, mpiexec
    cmd = ([*mpiexec(), "-n", str(ranks)] if ranks > 1 else []) + [
        PY, os.path.abspath(__file__), "--worker", opts, str(nr), str(nphi), str(minutes), solver]
    env = dict(clean_env(), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, env=env)
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
    if r.returncode != 0 or not lines:
        return {"failed": (r.stderr.strip().splitlines() or ["?"])[-1][:200]}
    return json.loads(lines[0])


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="16x32, 1 model minute, 1 rank")
    ap.add_argument("--grids", default="64x128")
    ap.add_argument("--minutes", type=float, default=None)
    ap.add_argument("--ranks", default="2,1")
    ap.add_argument("--solvers", default="fieldsplit_symmetric")
    ap.add_argument("--opts", default=OPTS)
    ap.add_argument("--worker", nargs=5, metavar=("OPTS", "NR", "NPHI", "T", "SOLVER"), help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.worker:
        o, nr, nphi, t, solver = a.worker
        return worker(o, int(nr), int(nphi), float(t), solver)
    grids = [(16, 32)] if a.quick else [tuple(int(v) for v in g.split("x")) for g in a.grids.split(",")]
    T = a.minutes if a.minutes is not None else (1.0 if a.quick else 10.0)
    ranks = [1] if a.quick else [int(k) for k in a.ranks.split(",")]
    solvers = a.solvers.split(",")
    print(f"petsccell 2-D full model cost ({os.path.relpath(a.opts, ROOT)}; {time.strftime('%Y-%m-%d %H:%M')}, "
          f"{os.cpu_count()} cores, load {os.getloadavg()[0]:.1f} at the start)")
    head = (f"{'grid':>8s} {'solver':>26s} {'ranks':>5s} {'T [min]':>7s} {'unknowns':>9s} {'wall [s]':>9s} "
            f"{'steps':>6s} {'Newton/step':>11s} {'KSP/Newton':>10s} {'Jacobians':>9s} {'load':>5s}")
    print(head)
    rows = []
    for nr, nphi in grids:
        for solver in solvers:
            for k in ranks:
                r = run(a.opts, nr, nphi, T, k, solver)
                r.update(grid=f"{nr}x{nphi}", ranks=k, T=T, solver=solver, load=round(os.getloadavg()[0], 1))
                rows.append(r)
                if "failed" in r:
                    print(f"{r['grid']:>8s} {solver:>26s} {k:5d} {T:7g}  FAILED: {r['failed']}", flush=True)
                    continue
                print(f"{r['grid']:>8s} {solver:>26s} {k:5d} {T:7g} {r['unknowns']:9d} {r['wall']:9.1f} {r['steps']:6d} "
                      f"{r['newton'] / max(r['steps'], 1):11.2f} {r['ksp'] / max(r['newton'], 1):10.1f} "
                      f"{r['jacobians']:9d} {r['load']:5.1f}", flush=True)
                if not a.quick and (nr, nphi) == (64, 128) and k == 2:
                    ok_w = r["wall"] <= 300.0 and abs(r["t"] - T) < 1e-9
                    ok_n = r["newton"] / max(r["steps"], 1) <= 4.0
                    print(f"  target (10 model min of 64 x 128 in <= 300 s on 2 cores, <= 4 Newton/step): "
                          f"wall {'met' if ok_w else 'NOT met'}, Newton {'met' if ok_n else 'NOT met'}", flush=True)
    with open(os.path.join(HERE, "bench_cell2d_full" + ("_quick" if a.quick else "") + ".csv"), "w", newline="") as fh:
        cols = ["grid", "solver", "ranks", "T", "unknowns", "wall", "steps", "newton", "ksp", "jacobians", "speed",
                "load", "failed"]
        w = csv.DictWriter(fh, fieldnames=cols, extrasaction="ignore")
        w.writeheader()
        for r in rows:
            w.writerow(r)
    return 0


if __name__ == "__main__":
    sys.exit(main())
