"""Grid convergence of the full model: resting V at the tips and the migrating v_b.

The computations of ``runs/full_grid.py`` (its docstring: the command line, what each
part computes and where it writes); ``main`` is that command line.
"""
from __future__ import annotations

import os

import numpy as np

from .. import study

OUT = os.path.join(study.ROOT, "runs", "full_grid")


def job(a):
    case, N, fresh = a
    cfg = study.config(f"options/{case}.opts", "-cell_N", N, "-cell_progress", "0", "-cell_output_dt", "10")
    path, r = study.run_file(cfg, os.path.join(OUT, f"{case}_N{N}.h5"), refresh=fresh, check=False)
    out = {"case": case, "N": N, "rc": 3 if r is not None and r.error else 0}
    if out["rc"] == 0:
        d = study.read_run(path)
        out.update(v_b=float(d["v_b"][-1]), V_left=float(d["V_left"][-1]), V_right=float(d["V_right"][-1]),
                   t=float(d.t[-1]), steps=int(d.stats["steps"]), wall=d.stats["wall_time"])
    return out


def main(Ns=(50, 100, 200, 400, 800), jobs=2, fresh=False):
    """The grid study: symmetric.opts and polarized.opts at each N of ``Ns`` (``jobs`` workers;
    ``fresh``: re-run existing run files); markdown on stdout, runs/full_grid.csv."""
    res = study.pmap(job, [(c, N, fresh) for c in ("symmetric", "polarized") for N in Ns], jobs=jobs)
    print(study.title("full-model grid study",
                      f".venv/bin/python runs/full_grid.py --Ns {' '.join(map(str, Ns))}") + "\n")
    for case, keys in (("symmetric", ("V_left",)), ("polarized", ("v_b", "V_left", "V_right"))):
        rows = [r for r in res if r["case"] == case]
        ok = [r for r in rows if r["rc"] == 0]
        p = [np.nan] + list(study.observed_orders([r[keys[0]] for r in ok])[1])
        table = [[r["N"], *(f"{r[k]:.6g}" for k in keys), f"{pp:.2f}", r["steps"], f"{r['wall']:.1f}"]
                 for r, pp in zip(ok, p)]
        table += [[r["N"], f"failed (exit {r['rc']})"] for r in rows if r["rc"] != 0]
        print(f"\n{case}:\n")
        print(study.md_table(["N", *keys, f"order ({keys[0]})", "steps", "wall [s]"], table))
    study.write_rows(os.path.join(study.ROOT, "runs", "full_grid.csv"), res)

