"""The states the README and docs/reproduction.md quote, measured as what they are (issue 8,
item 15): a transient value at its time, and the steady state it tends to from the direct
steady solver with its leading eigenvalues.

    .venv/bin/python runs/quoted_states.py [--Ns 200 400]

For each case: the transient run of the options file (petsccell run), then `petsccell solve`
from its last record (Newton on the travelling-wave equations, shift-invert Arnoldi for the
rightmost eigenvalues).  Writes runs/quoted_states/*.h5 and runs/quoted_states.md.
"""
from __future__ import annotations

import argparse
import os
import re
import subprocess
import time

import h5py
import numpy as np

from petsccell.provenance import code_state, machine

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
OUT = os.path.join(ROOT, "runs", "quoted_states")
CELL = os.path.join(ROOT, ".venv", "bin", "petsccell")

CASES = [  # name, options file, quantities
    ("simplified (make run)", "simplified", ("v_b",)),
    ("resting state (Fig. TauSym)", "symmetric", ("v_b", "tips/V_left", "tips/V_right")),
    ("migrating state (Fig. TauPol)", "polarized", ("v_b", "tips/V_left", "tips/V_right")),
]


def sh(args):
    t0 = time.time()
    r = subprocess.run([CELL, *args, "-cell_progress", "0", "-cell_overwrite"], cwd=ROOT, capture_output=True,
                       text=True)
    if r.returncode != 0:
        raise SystemExit(f"{' '.join(args)}: {r.stderr.strip()}")
    return r.stdout, time.time() - t0


def last(path, names):
    with h5py.File(path, "r") as f:
        out = {"t": float(f["t"][-1])}
        for k in names:
            key = "globals/v_b" if k == "v_b" else k
            out[k] = float(f[key][-1])
        if "run/stats" in f and len(f["run/stats"]):
            st = dict(zip(eval(f["run/stats"].attrs["names"]), f["run/stats"][:]))
            out.update(steps=int(st["steps"]), newton=int(st["newton_its"]))
    return out


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--Ns", type=int, nargs="+", default=[200, 400])
    a = ap.parse_args()
    os.makedirs(OUT, exist_ok=True)
    lines = [f"# Quoted states as measured — {time.strftime('%Y-%m-%d')}, {machine()[0].split()[1]} "
             f"({machine()[1]} cores), PETSc 3.26.1; {code_state()}", "",
             "Command: `.venv/bin/python runs/quoted_states.py --Ns " + " ".join(map(str, a.Ns)) + "`; "
             "per case `petsccell -options_file options/<case>.opts -cell_N N` (transient, value at its "
             "final time) then `petsccell solve ... -cell_restart <that run>` (steady state by Newton, "
             "rightmost eigenvalues by shift-invert Arnoldi).", ""]
    for title, opts, names in CASES:
        lines += [f"## {title}: options/{opts}.opts", "",
                  "| N | kind | t [min] | " + " | ".join(names) + " | stability, leading eigenvalues [1/min] |",
                  "|---|---|---|" + "---|" * len(names) + "---|"]
        for N in a.Ns:
            run = os.path.join(OUT, f"{opts}_N{N}.h5")
            out, wall = sh(["-options_file", f"options/{opts}.opts", "-cell_N", str(N), "-cell_output", run])
            tr = last(run, names)
            steady = os.path.join(OUT, f"{opts}_N{N}_steady.h5")
            sout, swall = sh(["solve", "-options_file", f"options/{opts}.opts", "-cell_N", str(N), "-cell_restart",
                              run, "-cell_output", steady])
            st = last(steady, names)
            eig = re.search(r"^\s+(stable|UNSTABLE|stability not computed)(.*)$", sout, re.M)
            eig = (eig.group(1) + eig.group(2)).strip() if eig else "?"
            lines.append(f"| {N} | transient | {tr['t']:g} | " + " | ".join(f"{tr[k]:+.6g}" for k in names)
                         + f" | ({tr.get('steps', '?')} steps, {tr.get('newton', '?')} Newton its, {wall:.0f} s) |")
            lines.append(f"| {N} | steady (solve) | — | " + " | ".join(f"{st[k]:+.6g}" for k in names)
                         + f" | {eig} |")
            print(lines[-2], "\n", lines[-1], flush=True)
        lines.append("")
    with open(os.path.join(ROOT, "runs", "quoted_states.md"), "w") as fh:
        fh.write("\n".join(lines) + "\n")


if __name__ == "__main__":
    main()
