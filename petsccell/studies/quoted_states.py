"""The states docs/results.md and docs/reproduction.md quote, measured as what they are (issue 8,
item 15): a transient value at its time, and the steady state it tends to from the direct
steady solver with its leading eigenvalues.

The computations of ``runs/quoted_states.py`` (its docstring: the command line, what each
part computes and where it writes); ``main`` is that command line.
"""
from __future__ import annotations

import os
import re

from .. import study

OUT = os.path.join(study.ROOT, "runs", "quoted_states")
CASES = [  # name, options file, quantities
    ("simplified (make run)", "simplified", ("v_b",)),
    ("resting state (Fig. TauSym)", "symmetric", ("v_b", "tips/V_left", "tips/V_right")),
    ("migrating state (Fig. TauPol)", "polarized", ("v_b", "tips/V_left", "tips/V_right")),
]
EIG = re.compile(r"^\s+(stable|UNSTABLE|stability not computed)(.*)$", re.M)


def sh(args):
    r = study.cli([*args, "-cell_progress", "0", "-cell_overwrite"])
    if r.rc != 0:
        raise SystemExit(f"{' '.join(args)}: {r.stderr.strip()}")
    return r.stdout, r.wall


def last(path, names):
    d = study.read_run(path)
    out = {"t": float(d.t[-1]), **{k: float(d["globals/v_b" if k == "v_b" else k][-1]) for k in names}}
    if d.stats:
        out.update(steps=int(d.stats["steps"]), newton=int(d.stats["newton_its"]))
    return out


def main(Ns=(200, 400)):
    """Every quoted state at each N of ``Ns``: the transient and the steady solve from its end;
    markdown on stdout and in runs/quoted_states.md."""
    os.makedirs(OUT, exist_ok=True)
    rep = study.Report()
    rep(study.title("Quoted states as measured", ".venv/bin/python runs/quoted_states.py --Ns "
                    + " ".join(map(str, Ns))))
    rep()
    rep("Per case `petsccell -options_file options/<case>.opts -cell_N N` (transient, value at its final time) "
        "then `petsccell solve ... -cell_restart <that run>` (steady state by Newton, rightmost eigenvalues by "
        "shift-invert Arnoldi).")
    rep()
    for title, opts, names in CASES:
        rows = []
        for N in Ns:
            run = os.path.join(OUT, f"{opts}_N{N}.h5")
            _, wall = sh(["-options_file", f"options/{opts}.opts", "-cell_N", str(N), "-cell_output", run])
            tr = last(run, names)
            steady = os.path.join(OUT, f"{opts}_N{N}_steady.h5")
            sout, _ = sh(["solve", "-options_file", f"options/{opts}.opts", "-cell_N", str(N), "-cell_restart", run,
                          "-cell_output", steady])
            st = last(steady, names)
            eig = EIG.search(sout)
            rows.append([N, "transient", f"{tr['t']:g}", *(f"{tr[k]:+.6g}" for k in names),
                         f"({tr.get('steps', '?')} steps, {tr.get('newton', '?')} Newton its, {wall:.0f} s)"])
            rows.append([N, "steady (solve)", "—", *(f"{st[k]:+.6g}" for k in names),
                         (eig.group(1) + eig.group(2)).strip() if eig else "?"])
        rep(f"## {title}: options/{opts}.opts")
        rep()
        rep.table(["N", "kind", "t [min]", *names, "stability, leading eigenvalues [1/min]"], rows)
        rep()
    rep.save(os.path.join(study.ROOT, "runs", "quoted_states.md"))

