"""A travelling wave of a cell2d_full branch file (wave/states/I, grid Nr x Nphi) as the guess of
the wave on another grid (NR x NPHI, the same options): every field interpolated linearly in rho
and periodically in phi on the cell centres, then Newton on the wave (rotation on) at the same
speed with m_f0 free, with the myosin total and the area of the model's initial state there; the wave found is
classified.  Steady states of the steady solver (MUMPS LU), 1 rank.

The computations of ``runs/travelling/full_refine.py`` (its docstring: the command line and what it prints);
``main`` is that command line.
"""
from __future__ import annotations

import sys
import time

import h5py
import numpy as np
from petsc4py import PETSc

from .. import study
from ..cell2d_full import Cell2DFull
from ..travelling import WaveDAE, WaveSolver


def interp(a, Nr, Nphi):
    a = np.asarray(a, dtype=float)
    n0, m0 = a.shape
    r0, r1 = (np.arange(n0) + 0.5) / n0, (np.arange(Nr) + 0.5) / Nr
    b = np.array([np.interp(r1, r0, a[:, j]) for j in range(m0)]).T
    p0 = (np.arange(m0) + 0.5) / m0
    p1 = (np.arange(Nphi) + 0.5) / Nphi
    return np.array([np.interp(p1, p0, row, period=1.0) for row in b])


def main():
    a = sys.argv[1:]
    if len([x for x in a if not x.startswith("--")]) < 4:
        print("usage: runs/travelling/full_refine.py BRANCH.h5 I NR NPHI [--out F.h5 | --guess-only F.h5]", file=sys.stderr)
        sys.exit(2)
    path, i, Nr, Nphi = a[0], int(a[1]), int(a[2]), int(a[3])
    with h5py.File(path, "r") as f:
        lam = float(f["wave/m_f0"][i])
        st = f[f"wave/states/{i}"]
        fn = {k: st["fields"][k][()] for k in st["fields"]}
        gn = dict(st.attrs)
    t0 = time.time()
    P = study.config("options/cell2d_full.opts", "-cell_m_f0", repr(lam), "-cell_Nr", Nr, "-cell_Nphi", Nphi,
                     "-cell_noise_amp", 0).params()
    w = WaveDAE(Cell2DFull(P), PETSc.COMM_SELF, rotation=True)
    X0 = w.createGlobalVec()
    w.initial_state(X0)
    w.set_targets(X0)
    Y = w.createGlobalVec()
    fine = {k: interp(v, Nr, Nphi) for k, v in fn.items()}
    # outer-row fields (the edge pressure pb: 0 on the inner rows): the edge row in phi only
    for k, v in fn.items():
        if np.all(np.asarray(v)[:-1] == 0.0):
            fine[k] = np.zeros((Nr, Nphi))
            fine[k][-1] = interp(np.asarray(v)[-1:], 1, Nphi)[0]
    w.scatter(fine,
              {k: float(gn.get(k, 0.0)) for k in w.globals_of(X0)}, Y)
    print(f"guess: {path} wave {i} (m_f0 = {lam:.8g}, |V| = {np.hypot(gn['V_x'], gn['V_y']):.5g}) on {Nr}x{Nphi}",
          flush=True)
    if "--guess-only" in a:             # write the interpolated guess as a run file (a TS restart)
        from ..travelling import transfer
        from ..branches import _write_state
        tm = w.transient()
        _write_state(tm, transfer(w, Y, tm), a[a.index("--guess-only") + 1], P, ["full_refine.py"] + a, "", {})
        return
    # Newton at fixed parameters falls back to the radial state (a solution too): the speed
    # held at the guess's and m_f0 free (WaveSolver.solve_at_speed), as `petsccell solve` does
    V0 = float(np.hypot(gn["V_x"], gn["V_y"]))
    S = WaveSolver(w, param="m_f0", max_it=40)
    fnorm = S.fnorm
    hist = []

    def logged(F):                      # the residual history (every accepted or trial point)
        r = fnorm(F)
        hist.append((S.param_value(), r))
        return r
    S.fnorm = logged
    try:
        p = S.solve_at_speed(Y, V0)
    except Exception as e:          # a measured negative result: say where and how
        print(f"no convergence: {e}; {time.time() - t0:.0f} s")
        print("  (m_f0, |F|) history: " + ", ".join(f"({m:.4g}, {r:.2e})" for m, r in hist))
        return
    S.classify(p)
    print(f"wave on {Nr}x{Nphi} at m_f0 = {p.lam:.8g}: |V| = {p.value:.6g} after {p.newton_its} Newton iterations; "
          f"{'stable' if p.stable else 'UNSTABLE'}, rightmost regular {p.eigs[0]:.4e} (n = {p.parities[0]}); "
          + ", ".join(f"{k} {p.indicators[k]:.4g}" for k in ("R_min", "R_max", "flattening", "min_cos_alpha", "omega"))
          + f"; {time.time() - t0:.0f} s")
    if "--out" in a:
        from ..travelling import transfer
        from ..branches import _write_state
        tm = w.transient()
        _write_state(tm, transfer(w, p.X, tm), a[a.index("--out") + 1], P, ["full_refine.py"] + a, "", {})
