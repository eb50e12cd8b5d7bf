"""Regenerate every figure and table under runs/ (one command: `make figures`).

Runs, in order: the simplified-model study, the full-model experiments, the full-model
readings table, the full-model grid study, the branch and threshold studies and the
calibration.  Each script prints its markdown tables;
they are collected in runs/*.md next to the figures.  About 1-1.5 h on 2 cores.
"""
import os
import subprocess
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PY = sys.executable
STEPS = [("runs/simplified_study.py", "runs/simplified_study.md"),
         ("runs/simplified_branches.py", "runs/simplified_branches.md"),
         ("runs/full_experiments.py", "runs/full/experiments.md"),
         ("runs/full_readings.py", "runs/full_readings.md"),
         ("runs/full_grid.py", "runs/full_grid.md"),
         ("runs/full_branches.py", "runs/full_branches/report.md"),
         ("runs/full_threshold.py", "runs/full_threshold.md"),
         # writes runs/calibration/report.md itself; its stdout is the same report
         ("runs/calibrate.py", "runs/calibration/stdout.log")]

for script, md in STEPS:
    print(f"== {script} -> {md}", flush=True)
    os.makedirs(os.path.dirname(os.path.join(ROOT, md)), exist_ok=True)
    with open(os.path.join(ROOT, md), "w") as fh:
        r = subprocess.run([PY, script], cwd=ROOT, stdout=fh, stderr=subprocess.STDOUT)
    if r.returncode:
        sys.exit(f"{script} failed (exit {r.returncode}); see {md}")
