"""Figures of a 2-D cell run (Fig. cellFragment): snapshots of theta and c_sa at 1, 5, 10 min
in a 22 um window, the animation of the whole run, the trajectory/diagnostics panel and the
ParaView sidecar, next to the run file.

    .venv/bin/petsccell -options_file options/cell2d.opts -cell_output runs/cell2d/cell2d.h5
    .venv/bin/python runs/cell2d_figures.py runs/cell2d/cell2d.h5 [--times 1 5 10]

The run file may end before t = 10 min (a failed or stopped run keeps its records): the
panels then show the nearest records, whose times are in the panel titles.
"""
from __future__ import annotations

import argparse
import os
import sys

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("h5")
    ap.add_argument("--times", type=float, nargs="+", default=[1.0, 5.0, 10.0])
    a = ap.parse_args()
    from petsccell import plots2d
    stem = os.path.splitext(a.h5)[0]
    print(plots2d.snapshots(a.h5, stem + "_snapshots.png", times=tuple(a.times)))
    print(plots2d.animation(a.h5, stem + ".gif"))
    print(plots2d.trajectory(a.h5, stem + "_trajectory.png"))
    print(plots2d.write_xdmf(a.h5))


if __name__ == "__main__":
    main()
