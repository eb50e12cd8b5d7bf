"""The full-model experiments of Sec. 4.2 (Figs. TauSym, PolStab, TauPol) in one command.

    .venv/bin/python runs/full_experiments.py [--only NAME ...] [--jobs 2]

Runs every options file below with the CLI (two at a time), writes runs/full/<name>.h5,
<name>.png (profiles like the paper's), pulses.png (v_b(t) of the pulse experiments) and
prints a markdown table of the measured numbers next to the paper's.  The numbers in
docs/reproduction.md come from this script.
"""
from __future__ import annotations

import argparse
import os
import platform
import subprocess
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import h5py
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)
CELL = os.path.join(ROOT, ".venv", "bin", "petsccell")
OUT = os.path.join(ROOT, "runs", "full")
EXPERIMENTS = ["symmetric", "pulse_sub", "pulse_super", "polarized", "stimulus", "actin_perturbation"]


def run(name, extra=()):
    h5 = os.path.join(OUT, name + ".h5")
    cmd = [CELL, "-options_file", f"options/{name}.opts", "-cell_output", h5, "-cell_progress", "0", *extra]
    t0 = time.time()
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True)
    with open(os.path.join(OUT, name + ".log"), "w") as fh:
        fh.write(" ".join(cmd) + "\n" + r.stdout + r.stderr)
    return name, r.returncode, time.time() - t0, r.stdout.strip().splitlines()[-3:]


def load(name, index=-1):
    with h5py.File(os.path.join(OUT, name + ".h5"), "r") as f:
        d = {"t": f["t"][:], "v_b": f["v_b"][:], "x": f["x"][:], "xf": f["x_faces"][:],
             "f": {k: f["fields"][k][index] for k in f["fields"]}, "F": f["force/F"][index],
             "tips": {k: f["tips"][k][:] for k in f["tips"]},
             "fb": f["diagnostics/force_balance"][:], "stats": dict(zip(eval(f["run/stats"].attrs["names"]),
                                                                       f["run/stats"][:]))}
    return d


def resting_numbers(d):
    th, csa, mb, v = d["f"]["theta"], d["f"]["c_sa"], d["f"]["m_b"], d["f"]["v"]
    N = len(th)
    c = slice(N // 2 - N // 20, N // 2 + N // 20)
    return {"v_b": d["v_b"][-1], "V_left": d["tips"]["V_left"][-1], "V_right": d["tips"]["V_right"][-1],
            "theta_centre/tip": th[c].mean() / th[0], "argmax_csa_um": d["x"][np.argmax(csa)],
            "centripetal": bool(np.all(v[1:N // 2] > 0) and np.all(v[N // 2 + 1:-1] < 0)),
            "mb_centre/max": mb[c].mean() / mb.max()}


def polarized_numbers(d):
    vb = d["v_b"][-1]
    s = np.sign(vb) or 1.0
    csa, F, x = d["f"]["c_sa"], d["F"], d["x"]
    if s < 0:          # orient so that the front is at the right
        csa, F = csa[::-1], -F[::-1]
    N = len(csa)
    return {"v_b": vb, "V_front": d["tips"]["V_right" if s > 0 else "V_left"][-1],
            "V_rear": d["tips"]["V_left" if s > 0 else "V_right"][-1],
            "csa_rear_cell/max": csa[0] / csa.max(), "csa_argmax_from_front_um": x[-1] - x[np.argmax(csa)],
            "F_front_mean": F[N // 2:].mean(), "F_rear_max": F[: N // 10].max(), "F_rear_min": F[: N // 10].min()}


def pulse_numbers(d, t_pulse=400.0):
    t, v = d["t"], d["v_b"]
    after = t >= t_pulse
    k = np.argmax(np.abs(v[after]))
    return {"v_b_end_of_pulse": v[np.searchsorted(t, t_pulse + 0.5)], "max_|v_b|_after": abs(v[after][k]),
            "t_of_max": t[after][k], "v_b_final": v[-1], "t_final": t[-1]}


def figure_pulses(names, png):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots(1, len(names), figsize=(5.5 * len(names), 3.6))
    for a, n in zip(np.atleast_1d(ax), names):
        d = load(n)
        a.plot(d["t"], d["v_b"], "k-")
        a.axvspan(400, 400.5, color="r", alpha=0.3)
        a.axhline(0, color="0.7", lw=0.8)
        a.set_xlabel("t [min]")
        a.set_ylabel("v_b [um/min]")
        a.set_title(n + " (pulse at 400 min, red)", fontsize=9)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--only", nargs="*", default=EXPERIMENTS)
    ap.add_argument("--jobs", type=int, default=2)
    ap.add_argument("--no-run", action="store_true", help="only re-make figures and tables")
    a = ap.parse_args()
    os.makedirs(OUT, exist_ok=True)
    print(f"# full-model experiments — {time.strftime('%Y-%m-%d')} on {platform.node()} "
          f"({platform.machine()}, {os.cpu_count()} cores), command: .venv/bin/python runs/full_experiments.py\n")
    if not a.no_run:
        with ThreadPoolExecutor(a.jobs) as ex:
            for name, rc, wall, tail in ex.map(run, a.only):
                print(f"- {name}: exit {rc}, wall {wall:.1f} s; {' | '.join(tail)}")
    from petsccell.plots import plot_run
    for n in a.only:
        plot_run(os.path.join(OUT, n + ".h5"), os.path.join(OUT, n + ".png"))
    if {"pulse_sub", "pulse_super"} <= set(a.only):
        figure_pulses(["pulse_sub", "pulse_super"], os.path.join(OUT, "pulses.png"))
    print("\n| experiment | quantity | petsccell |\n|---|---|---|")
    for n in a.only:
        d = load(n)
        nums = (resting_numbers(d) if n == "symmetric" else polarized_numbers(d) if n in ("polarized", "stimulus")
                else pulse_numbers(d))
        nums["max |force balance|"] = float(np.max(np.abs(d["fb"])))
        nums["steps / Newton / wall s"] = "%d / %d / %.1f" % (d["stats"]["steps"], d["stats"]["newton_its"],
                                                            d["stats"]["wall_time"])
        for k, v in nums.items():
            print(f"| {n} | {k} | {v:.4g} |" if isinstance(v, float) else f"| {n} | {k} | {v} |")


if __name__ == "__main__":
    main()
