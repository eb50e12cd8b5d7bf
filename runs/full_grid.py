"""Grid convergence of the full model: resting V at the tips and the migrating v_b.

    .venv/bin/python runs/full_grid.py [--Ns 50 100 200 400 800] [--jobs 2]

Runs options/symmetric.opts and options/polarized.opts at each N (uniform grid) and prints
a markdown table with the observed convergence order p = log2(|e_{N/2}|/|e_N|) from
successive differences.  Writes runs/full_grid.csv.
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import time
from concurrent.futures import ThreadPoolExecutor

import h5py
import numpy as np

from petsccell.provenance import write_rows

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "runs", "full_grid")


def run(args):
    name, N = args
    h5 = os.path.join(OUT, f"{name}_N{N}.h5")
    cmd = [os.path.join(ROOT, ".venv", "bin", "petsccell"), "-options_file", f"options/{name}.opts",
           "-cell_N", str(N), "-cell_output", h5, "-cell_progress", "0", "-cell_output_dt", "10"]
    t0 = time.time()
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    out = {"case": name, "N": N, "rc": r.returncode, "wall": time.time() - t0}
    if r.returncode == 0:
        with h5py.File(h5, "r") as f:
            out.update(v_b=float(f["v_b"][-1]), V_left=float(f["tips/V_left"][-1]),
                       V_right=float(f["tips/V_right"][-1]), t=float(f["t"][-1]),
                       steps=int(dict(zip(eval(f["run/stats"].attrs["names"]), f["run/stats"][:]))["steps"]))
    return out


def order(vals):
    d = np.abs(np.diff(vals))
    return [float("nan")] * 2 + [float(np.log2(d[i - 1] / d[i])) if d[i] > 0 else float("nan")
                                  for i in range(1, len(d))]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--Ns", type=int, nargs="*", default=[50, 100, 200, 400, 800])
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    os.makedirs(OUT, exist_ok=True)
    jobs = [(c, N) for c in ("symmetric", "polarized") for N in a.Ns]
    with ThreadPoolExecutor(a.jobs) as ex:
        res = list(ex.map(run, jobs))
    print(f"# full-model grid study — {time.strftime('%Y-%m-%d')} on {platform.node()} ({os.cpu_count()} cores); "
          f"command: .venv/bin/python runs/full_grid.py --Ns {' '.join(map(str, a.Ns))}\n")
    for case, keys in (("symmetric", ("V_left",)), ("polarized", ("v_b", "V_left", "V_right"))):
        rows = [r for r in res if r["case"] == case]
        print(f"\n{case}:\n\n| N | " + " | ".join(keys) + " | order (" + keys[0] + ") | steps | wall [s] |")
        print("|---" * (len(keys) + 4) + "|")
        ok = [r for r in rows if r["rc"] == 0]
        p = order([r[keys[0]] for r in ok])
        for r, pp in zip(ok, p):
            print(f"| {r['N']} | " + " | ".join(f"{r[k]:.6g}" for k in keys) + f" | {pp:.2f} | {r['steps']} | {r['wall']:.1f} |")
        for r in rows:
            if r["rc"] != 0:
                print(f"| {r['N']} | failed (exit {r['rc']}) |")
    write_rows(os.path.join(ROOT, "runs", "full_grid.csv"), res)


if __name__ == "__main__":
    main()
