"""What each reading of the full model gives (Sec. 4.2): resting state and migration.

    .venv/bin/python runs/full_readings.py [--N 200] [--jobs 2]

For every reading variant (one change from the experiments' set, options/full.opts) two
runs: (1) rest: the unpolarized initial condition for 400 min, then a small one-sided
F-actin perturbation (amplitude 0.02) and 600 min more: does it return to rest (the
growth rate of |v_b| after the perturbation says whether the resting state is stable);
(2) migration: from the migrating state of runs/full/polarized.h5 (run
runs/full_experiments.py first) for 600 min: does a migrating state persist, and at what
speed.  Prints a markdown table; writes runs/full_readings.csv.
"""
from __future__ import annotations

import argparse
import os
import platform
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

from petsccell.provenance import write_rows

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "runs", "full_readings")

# (label, extra options) -- each a change from options/full.opts
VARIANTS = [
    ("experiments' set (x400_internal, mu 2.5)", []),
    ("mu as in the table (0.625 -> 250 Pa min)", ["-cell_mu", "0.625"]),
    ("mu 4 (1600 Pa min)", ["-cell_mu", "4"]),
    ("mu 5 (2000 Pa min)", ["-cell_mu", "5"]),
    ("mu 10 (4000 Pa min)", ["-cell_mu", "10"]),
    ("stress_scale one (all as printed), mu 0.625", ["-cell_stress_scale", "one", "-cell_mu", "0.625"]),
    ("stress_scale x400 (Phi0, varphi too)", ["-cell_stress_scale", "x400"]),
    ("pi0 table", ["-cell_pi0", "table"]),
    ("kappa table (0.5)", ["-cell_kappa_reading", "table"]),
    ("tip_resistance cell", ["-cell_tip_resistance", "cell"]),
    ("tip_law_theta inflow", ["-cell_tip_law_theta", "inflow"]),
    ("force_sign printed", ["-cell_force_sign", "printed"]),
    ("myosin star", ["-cell_myosin", "star"]),
    ("Bell active: rho x 100", ["-cell_rho_beta", "1170", "-cell_rho_gamma", "1170"]),
]


def _run(args):
    import subprocess
    label, extra, kind, N = args
    tag = "".join(c if c.isalnum() else "_" for c in label)[:60] + "_" + kind
    h5 = os.path.join(OUT, tag + ".h5")
    base = [os.path.join(ROOT, ".venv", "bin", "petsccell"), "-options_file", "options/full.opts",
            "-cell_N", str(N), "-cell_output", h5, "-cell_progress", "0", "-cell_output_dt", "2"]
    if kind == "rest":
        base += ["-cell_perturb_amp", "0.02", "-cell_perturb_sym", "0", "-cell_perturb_time", "400",
                 "-cell_t_final", "1000"]
    else:
        base += ["-cell_restart", os.path.join(ROOT, "runs", "full", "polarized.h5"), "-cell_t_final", "600"]
    t0 = time.time()
    r = subprocess.run(base + extra, cwd=ROOT, capture_output=True, text=True)
    res = {"label": label, "kind": kind, "rc": r.returncode, "wall": time.time() - t0,
           "msg": (r.stderr.strip().splitlines() or [""])[-1][:90] if r.returncode else ""}
    if r.returncode == 0:
        import h5py
        with h5py.File(h5, "r") as f:
            t, v = f["t"][:], f["v_b"][:]
            res["v_b_final"] = float(v[-1])
            res["V_left"], res["V_right"] = float(f["tips/V_left"][-1]), float(f["tips/V_right"][-1])
            th = f["fields/theta"][-1]
            res["theta_max"] = float(th.max())
            if kind == "rest":
                a, b = np.searchsorted(t, 600.0), len(t) - 1
                va, vb = abs(v[a]), abs(v[b])
                res["growth_per_min"] = float(np.log(max(vb, 1e-300) / max(va, 1e-300)) / (t[b] - t[a]))
                csa = f["fields/c_sa"][np.searchsorted(t, 400.0) - 1]
                res["rest_csa_central_max"] = bool(abs(np.argmax(csa) - len(csa) / 2) < len(csa) / 10)
            else:
                tail = v[t >= t[-1] - 100]
                res["v_b_drift_last100"] = float(tail[-1] - tail[0])
    return res


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--N", type=int, default=200)
    ap.add_argument("--jobs", type=int, default=2)
    a = ap.parse_args()
    os.makedirs(OUT, exist_ok=True)
    if not os.path.exists(os.path.join(ROOT, "runs", "full", "polarized.h5")):
        raise SystemExit("run runs/full_experiments.py first (it makes runs/full/polarized.h5)")
    jobs = [(lab, ex, kind, a.N) for lab, ex in VARIANTS for kind in ("rest", "migration")]
    with ProcessPoolExecutor(a.jobs) as ex:
        res = list(ex.map(_run, jobs))
    print(f"# full-model readings — {time.strftime('%Y-%m-%d')} on {platform.node()} ({os.cpu_count()} cores); "
          f"command: .venv/bin/python runs/full_readings.py --N {a.N}\n")
    print("| variant | rest: growth of \\|v_b\\| after a 2 % perturbation [1/min] | rest: V tips [um/min] | "
          "rest: c_sa max central | migration: v_b after 600 min [um/min] | migration: drift of v_b in the last 100 min |")
    print("|---|---|---|---|---|---|")
    by = {}
    for r in res:
        by.setdefault(r["label"], {})[r["kind"]] = r
    for lab, _ in VARIANTS:
        rr, mm = by[lab]["rest"], by[lab]["migration"]
        rest = (f"{rr['growth_per_min']:+.4f}", f"{rr['V_left']:.3f}", str(rr["rest_csa_central_max"])) \
            if rr["rc"] == 0 else (rr["msg"], "", "")
        mig = (f"{mm['v_b_final']:+.4f}", f"{mm['v_b_drift_last100']:+.2e}") if mm["rc"] == 0 else (mm["msg"], "")
        print(f"| {lab} | {rest[0]} | {rest[1]} | {rest[2]} | {mig[0]} | {mig[1]} |")
    write_rows(os.path.join(ROOT, "runs", "full_readings.csv"), res)


if __name__ == "__main__":
    main()
