#!/usr/bin/env python
"""Memory bandwidth of this machine with 1 and with 2 processes at once (issue 16, item 4):
the bound on the 2-rank speed-up of the bandwidth-bound kernels (MatMult, MatSolve, vector
operations) of the 2-D solver.

    .venv/bin/python benchmarks/bench_bandwidth.py [--mb 400] [--reps 20]

Each process runs the STREAM triad a = b + s c on float64 arrays of --mb MB each (three arrays,
larger than any cache) as numpy's two passes (a = s c; a += b) --reps times, after one warm-up
pass, and reports its best in GB/s (40 bytes moved per element: c, a and b read, a written
twice; the write-allocate reads are not counted, as in STREAM).  Then two such processes start together (a barrier file) and each
reports its own.  The ratio aggregate(2) / single(1) is the speed-up that two ranks can get on
work that is limited by memory bandwidth; prints a markdown table.
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
import time

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_v, "1")


def triad(mb, reps, barrier=None):
    import numpy as np
    n = int(mb * 1e6 / 8)
    b = np.random.default_rng(1).random(n)
    c = np.random.default_rng(2).random(n)
    a = np.empty(n)
    np.multiply(c, 3.0, out=a)
    np.add(a, b, out=a)                          # warm-up: pages touched
    if barrier:
        open(barrier + f".{os.getpid()}", "w").close()
        while len([f for f in os.listdir(os.path.dirname(barrier)) if f.startswith(os.path.basename(barrier))]) < 3:
            time.sleep(0.001)
    best = float("inf")
    for _ in range(reps):
        t = time.perf_counter()
        np.multiply(c, 3.0, out=a)
        np.add(a, b, out=a)
        best = min(best, time.perf_counter() - t)
    # two passes over a: multiply writes a (reads c), add reads a and b and writes a
    return 8 * n * 5 / best / 1e9


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--mb", type=float, default=400.0, help="MB per array (default 400)")
    ap.add_argument("--reps", type=int, default=20, help="timed passes (default 20)")
    ap.add_argument("--child", default="", help=argparse.SUPPRESS)
    a = ap.parse_args(argv)
    if a.child:
        print(f"{triad(a.mb, a.reps, a.child):.4f}", flush=True)
        return
    if a.mb <= 0 or a.reps < 1:
        print("bench_bandwidth: --mb must be > 0 and --reps >= 1", file=sys.stderr)
        sys.exit(2)
    from petsccell import study
    cmd = ".venv/bin/python benchmarks/bench_bandwidth.py" + (f" --mb {a.mb:g}" if a.mb != 400 else "") + (
        f" --reps {a.reps}" if a.reps != 20 else "")
    print(study.header("Memory bandwidth with 1 and 2 processes", cmd))
    one = triad(a.mb, a.reps)
    with tempfile.TemporaryDirectory() as d:
        bar = os.path.join(d, "go")
        open(bar + ".parent", "w").close()
        ps = [subprocess.Popen([sys.executable, __file__, "--mb", str(a.mb), "--reps", str(a.reps), "--child", bar],
                               stdout=subprocess.PIPE, text=True) for _ in range(2)]
        two = [float(p.communicate()[0]) for p in ps]
    rows = [["1 process", f"{one:.2f}", f"{one:.2f}", "1"],
            ["2 processes at once", f"{two[0]:.2f} / {two[1]:.2f}", f"{sum(two):.2f}", f"{sum(two) / one:.2f}"]]
    print(study.md_table(["run", "GB/s per process", "aggregate GB/s", "aggregate / 1 process"], rows))
    print(f"\nSTREAM triad (numpy, two passes: a = 3c; a += b), {a.mb:g} MB per array, best of {a.reps}; "
          f"load average at the end {study.load()}.")


if __name__ == "__main__":
    main()
