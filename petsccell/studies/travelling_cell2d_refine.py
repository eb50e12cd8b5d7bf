"""The computations of ``runs/travelling/cell2d_refine.py`` (its docstring: the command line and what it
prints); ``main`` is that command line."""
from __future__ import annotations

import sys

import numpy as np
from petsc4py import PETSc

from .. import params
from ..branches import _write_state
from ..branches2d import read_wave
from ..models import MODELS
from ..travelling import WaveDAE
from .travelling_full_refine import interp


def main():
    a = sys.argv[1:]
    if "--" not in a or a.index("--") < 5:
        print("usage: runs/travelling/cell2d_refine.py BRANCH.h5 I NR NPHI OUT.h5 -- OPTIONS...", file=sys.stderr)
        sys.exit(2)
    k = a.index("--")
    path, i, Nr, Nphi, out = a[0], int(a[1]), int(a[2]), int(a[3]), a[4]
    name, lam, fn, gn = read_wave(path, i)
    P = params.from_tokens(a[k + 1:] + [f"-cell_{name}", repr(lam), "-cell_Nr", str(Nr),
                                        "-cell_Nphi", str(Nphi), "-cell_noise_amp", "0"])
    w = WaveDAE(MODELS[P.model](P), PETSc.COMM_SELF, rotation=True)
    tm = w.transient()
    X0 = tm.createGlobalVec()
    tm.initial_state(X0)
    A0 = tm.model.observables(*tm.gather(X0))["area"]
    fine = {key: interp(v, Nr, Nphi) for key, v in fn.items()}
    for key, v in fn.items():           # outer-row fields (0 on the inner rows): the edge row in phi only
        if np.all(np.asarray(v)[:-1] == 0.0):
            fine[key] = np.zeros((Nr, Nphi))
            fine[key][-1] = interp(np.asarray(v)[-1:], 1, Nphi)[0]
    g = {key: float(gn.get(key, 0.0)) for key in tm.globals_of(X0)}

    def area(s):
        return tm.model.observables({**fine, "S": fine["S"] * s}, g)["area"]
    s, s1 = 1.0, 1.0 + 1e-3                   # secant on the scale of S for the area
    for _ in range(20):
        f0, f1 = area(s) - A0, area(s1) - A0
        if abs(f1) < 1e-12 * A0 or f1 == f0:
            break
        s, s1 = s1, s1 - f1 * (s1 - s) / (f1 - f0)
    fine["S"] = fine["S"] * s1
    X = tm.createGlobalVec()
    tm.scatter(fine, g, X)
    _write_state(tm, X, out, P, ["cell2d_refine.py"] + a)
    print(f"guess: {path} wave {i} ({name} = {lam:.15g}, |V| = {np.hypot(g.get('V_x', 0), g.get('V_y', 0)):.6g}) "
          f"on {Nr}x{Nphi}, S scaled by {s1:.8f} (area {area(1.0):.8g} -> {A0:.8g} um^2); written {out}")

