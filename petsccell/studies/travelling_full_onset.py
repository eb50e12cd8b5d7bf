"""The n = 1 branch point of cell2d_full's radial state in m_f0 and the first travelling
waves at several small speeds (options/cell2d_full.opts, noise off): the fits
m_f0 - m_f0_c = c1 |V| + c2 V^2 and = c2 V^2 + c4 V^4 (least squares over the speeds).
Steady states of the steady solver (MUMPS LU), 1 rank.

The computations of ``runs/travelling/full_onset.py`` (its docstring: the command line and what it prints);
``main`` is that command line.
"""
from __future__ import annotations

import sys
import time

import numpy as np
from petsc4py import PETSc

from .. import study
from ..cell2d_full import Cell2DFull
from ..travelling import WaveDAE, WaveSolver, locate_crossing, wave_start


def main():
    a = sys.argv[1:]
    if len([x for x in a if not x.startswith("--")]) < 4:
        print("usage: runs/travelling/full_onset.py NR NPHI LAM_A LAM_B [V1 V2 ...]", file=sys.stderr)
        sys.exit(2)
    Nr, Nphi, la, lb = int(a[0]), int(a[1]), float(a[2]), float(a[3])
    speeds = [float(v) for v in a[4:]] or [1e-4, 2e-4, 4e-4, 8e-4]
    t0 = time.time()
    P = study.config("options/cell2d_full.opts", "-cell_m_f0", la, "-cell_Nr", Nr, "-cell_Nphi", Nphi,
                     "-cell_noise_amp", 0).params()
    rad = WaveDAE(Cell2DFull(P), PETSc.COMM_SELF)
    X = rad.createGlobalVec()
    rad.initial_state(X)
    rad.set_targets(X)
    S = WaveSolver(rad, param="m_f0")
    pts = []
    for lam in (la, lb):
        S.set_param(lam)
        S.newton(X)
        pts.append(S.classify(S.point(X.copy(), 0)))
    lam_c, pc, vec, slope = locate_crossing(S, *pts)
    print(f"{Nr}x{Nphi}: m_f0_c = {lam_c:.8f}, n = 1 rates at the bracket {pts[0].indicators['eig_n1']:+.4e}, "
          f"{pts[1].indicators['eig_n1']:+.4e}, d rate/dm_f0 = {slope:+.4e}", flush=True)
    tm = S._transient_model()
    SW, first = wave_start(S.m.model, pc.X, S.m, tm, vec, lam_c, "m_f0", speeds)
    V = np.array([q.value for q in first])
    L = np.array([q.lam for q in first]) - lam_c
    for v, l, q in zip(V, L, first):
        SW.classify(q)
        print(f"  V = {v:.3e}: m_f0 - m_f0_c = {l:+.6e}, (m_f0 - m_f0_c)/V^2 = {l / v**2:+.5e}, "
              f"rightmost regular {q.eigs[0].real:+.4e} (n = {q.parities[0]}), omega {q.indicators['omega']:.1e}",
              flush=True)
    c1, c2 = np.linalg.lstsq(np.column_stack([V, V**2]), L, rcond=None)[0]
    d2, d4 = np.linalg.lstsq(np.column_stack([V**2, V**4]), L, rcond=None)[0]
    r1 = np.abs(np.column_stack([V, V**2]) @ [c1, c2] - L).max()
    r2 = np.abs(np.column_stack([V**2, V**4]) @ [d2, d4] - L).max()
    print(f"  fit c1|V| + c2 V^2: c1 = {c1:+.4e}, c2 = {c2:+.4e} (max residual {r1:.1e}); "
          f"c2 V^2 + c4 V^4: c2 = {d2:+.4e}, c4 = {d4:+.4e} (max residual {r2:.1e}); {time.time() - t0:.0f} s")
