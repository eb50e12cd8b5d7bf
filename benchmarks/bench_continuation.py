"""Continuation against transient sweeps: the time to a 40-point v_b(Adh0) curve.

    .venv/bin/python benchmarks/bench_continuation.py [--N 200] [--points 40]

Three ways to the same curve of the simplified model (default reading, Arp0 = 10,
Adh0 in [0.01, 20], log-spaced):
  1. `petsccell continue` (pseudo-arclength from the default steady state; every point
     with its leading eigenvalues), both directions from Adh0 = 3;
  2. `petsccell continue ... -cell_cont_stability 0` (the same without eigenvalues);
  3. `mpiexec -n 2 petsccell sweep` with 40 values: each point a transient to the steady
     criterion (1e-8/min) plus a direct solve (the way the paper did it, on both cores).
Prints a table of wall times (whole commands, start-up included) and the agreement of the
v_b values where the curves share points.
"""
from __future__ import annotations

import argparse
import csv
import os
import tempfile

import numpy as np

from petsccell import study


def timed(args, ranks=1):
    """Wall time and stdout of `petsccell args` on ``ranks`` ranks (exit 1 if it fails)."""
    r = study.cli(args, ranks=ranks)
    if r.rc:
        raise SystemExit(f"failed: {r.command}\n{r.stderr}")
    return r.wall, r.stdout


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--N", type=int, default=200)
    ap.add_argument("--points", type=int, default=40)
    a = ap.parse_args()
    tmp = tempfile.mkdtemp()
    base = ["-cell_N", str(a.N), "-cell_t_final", "20000", "-cell_steady_tol", "1e-8", "-cell_output_dt", "500"]
    rows = []
    curves = {}
    for label, extra in (("continue (with eigenvalues)", []), ("continue (no eigenvalues)", ["-cell_cont_stability", "0"])):
        wall = 0.0
        pts = []
        for end in ("0.01", "20"):
            stem = os.path.join(tmp, f"c{len(rows)}_{end}")
            w, out = timed(["continue", *base, "-cell_cont_param", "Adh0", "-cell_cont_to", end, "-cell_cont_log",
                            "-cell_cont_ds", "0.15", "-cell_cont_ds_max", "0.3", "-cell_cont_out", stem, *extra])
            wall += w
            with open(stem + ".csv") as fh:
                pts += [(float(r["Adh0"]), float(r["v_b"])) for r in csv.DictReader(fh)]
        rows.append((label, len(pts), wall))
        curves[label] = sorted(pts)
    vals = ",".join(f"{v:.6g}" for v in np.logspace(-2, np.log10(20), a.points))
    out = os.path.join(tmp, "sweep")
    w, _ = timed(["sweep", *base, "-cell_sweep", "Adh0", "-cell_sweep_values", vals, "-cell_sweep_out", out], ranks=2)
    rows.append(("sweep: transients to steady + direct solve, 2 ranks", a.points, w))
    with open(os.path.join(out, "sweep.csv")) as fh:
        sw = [(float(r["Adh0"]), float(r["v_b_direct"] or "nan"), float(r["v_b"])) for r in csv.DictReader(fh)]
    print(study.title("continuation vs transient sweep",
                      f".venv/bin/python benchmarks/bench_continuation.py --N {a.N} --points {a.points}") + "\n")
    print("| method | points | wall [s] | s / point |\n|---|---|---|---|")
    for lab, n, wall in rows:
        print(f"| {lab} | {n} | {wall:.1f} | {wall / n:.2f} |")
    c = np.array(curves["continue (no eigenvalues)"])
    o = np.argsort(c[:, 0])
    diffs, rest, dtr = [], [], []
    for x, vd, vt in sw:
        if not np.isfinite(vd):
            continue
        if abs(vd) < 1e-6:           # the transient stayed at (or returned to) rest
            rest.append(x)
            continue
        vi = np.interp(np.log(x), np.log(c[o, 0]), c[o, 1])
        diffs.append(abs(vi - vd) / abs(vd))
        dtr.append(abs(vt - vd) / abs(vd))
    diffs, dtr = np.array(diffs), np.array(dtr)
    mx = [x for x, vd, vt in sw if np.isfinite(vd) and abs(vd) >= 1e-6]
    other = [x for x, d in zip(mx, diffs) if d > 1e-2]
    on = diffs <= 1e-2
    print(f"\nsweep points that migrate: {len(diffs)}; {int(on.sum())} of them lie on the continued curve (median "
          f"relative difference {np.median(diffs[on]):.1e}, max {np.max(diffs[on]):.1e}, linear interpolation between "
          f"curve points), their transient end values differ from the direct solves by up to {np.max(dtr[on]):.1e}"
          + (f"; {len(other)} ended on another steady state (Adh0 = {', '.join(f'{x:.3g}' for x in other)}: the "
             f"transient had not settled and the direct solve converged to a slow, nearly resting state)."
             if other else "."))
    if rest:
        print(f"sweep points that stayed at rest ({len(rest)}, Adh0 = {', '.join(f'{x:.3g}' for x in rest)}): the "
              "transient from the initial condition did not polarize there, while the continued branch exists "
              "(the onset is grid-dependent, docs/results-simplified.md) -- one more reason to continue branches.")


if __name__ == "__main__":
    main()
