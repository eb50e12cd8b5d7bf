"""Regenerate every figure and table under runs/ (one command: `make figures`).

    .venv/bin/python runs/make_figures.py [--only STEM ...]

Runs, in order: the simplified-model study and branches, the full-model experiments (they
make the run files the readings table and the calibration start from), readings, grid,
branch and threshold studies, and the calibration, each with the arguments the docs quote.
Each script prints its markdown tables; they are collected in the .md file next to its
figures.  About 40 min on 2 idle cores.  ``--only``: the steps whose script stem (e.g.
full_grid) is listed; ``--keep-going``: run the later steps after a failed one (exit 1 at
the end).
"""
import argparse
import os
import subprocess
import sys
import time

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
STEPS = [("runs/simplified_study.py", [], "runs/simplified_study.md"),
         ("runs/simplified_branches.py", [], "runs/simplified_branches.md"),
         ("runs/full_experiments.py", [], "runs/full/experiments.md"),
         ("runs/full_readings.py", ["--N", "400"], "runs/full_readings.md"),
         ("runs/full_grid.py", [], "runs/full_grid.md"),
         ("runs/full_branches.py", ["mu", "adh", "arp", "fig11"], "runs/full_branches/report_main.md"),
         ("runs/full_branches.py", ["readings"], "runs/full_branches/readings.md"),
         ("runs/full_threshold.py", [], "runs/full_threshold.md"),
         # writes runs/quoted_states.md itself; its stdout is the same table
         ("runs/quoted_states.py", [], "runs/quoted_states/stdout.log"),
         # writes runs/calibration/report.md itself; its stdout is the same report
         ("runs/calibrate.py", [], "runs/calibration/stdout.log")]


def main():
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--only", nargs="*", help="script stems to run (default: all)")
    ap.add_argument("--keep-going", action="store_true", help="go on after a failed step")
    a = ap.parse_args()
    failed = []
    for script, args, md in STEPS:
        if a.only and os.path.basename(script)[:-3] not in a.only:
            continue
        print(f"== {script} {' '.join(args)} -> {md}", flush=True)
        os.makedirs(os.path.dirname(os.path.join(ROOT, md)), exist_ok=True)
        t0 = time.time()
        with open(os.path.join(ROOT, md), "w") as fh:
            r = subprocess.run([sys.executable, script, *args], cwd=ROOT, stdout=fh, stderr=subprocess.STDOUT)
        print(f"   exit {r.returncode}, {time.time() - t0:.0f} s", flush=True)
        if r.returncode:
            failed.append(script)
            if not a.keep_going:
                sys.exit(f"{script} failed (exit {r.returncode}); see {md}")
    if failed:
        sys.exit(f"failed: {', '.join(failed)}")


if __name__ == "__main__":
    main()
