#!/usr/bin/env python
"""Cost of a second shift (docs/travelling.md §2, "Several shifts"): WaveSolver.classify of one
point (spectrum, and the n = 1 restricted iteration at a radial state) with the shifts 0.05
against 0.05,6 and 0.05,1,6 (3 interleaved repeats, medians), and the Newton solve of the
point.  Steady states; 1 rank.

    OMP_NUM_THREADS=1 .venv/bin/python runs/travelling/shift_cost.py c2d M_F0        (cell2d circle, 16 x 32)
    OMP_NUM_THREADS=1 .venv/bin/python runs/travelling/shift_cost.py full BRANCH.h5 I -- OPTIONS...
"""
import sys, time
import numpy as np
from petsc4py import PETSc
from petsccell import study
study.init()
from petsccell import params
from petsccell.travelling import WaveDAE, WaveSolver, transfer
from petsccell.branches2d import read_wave, wave_on_grid
SH = [(0.05,), (0.05, 6.0), (0.05, 1.0, 6.0)]

def run(label, S, p, reps=3):
    t = {sh: [] for sh in SH}
    res = {}
    for r in range(reps):
        for sh in SH:
            S.eig_shifts = sh
            t0 = time.perf_counter()
            S.classify(p)
            t[sh].append(time.perf_counter() - t0)
            res[sh] = (p.eigs[0], p.parity)
    base = np.median(t[SH[0]])
    for sh in SH:
        print(f"{label}: shifts {sh}: classify {np.median(t[sh]):.2f} s (x{np.median(t[sh]) / base:.2f}), rightmost {res[sh][0].real:+.5e}{res[sh][0].imag:+.2e}i n={res[sh][1]}", flush=True)

which = sys.argv[1]
if which == "c2d":
    from petsccell.cell2d import Cell2D
    P = params.build({"model": "cell2d", "Nr": 16, "Nphi": 32, "perturb_sym": 0.1, "m_f0": float(sys.argv[2])})
    w = WaveDAE(Cell2D(P), PETSc.COMM_SELF)
    X = w.createGlobalVec(); w.initial_state(X); w.set_targets(X)
    S = WaveSolver(w, param="m_f0")
    t0 = time.perf_counter(); p = S.solve(X); tn = time.perf_counter() - t0
    print(f"cell2d 16x32 circle m_f0={sys.argv[2]}: Newton {p.newton_its} its {tn:.2f} s ({tn / max(p.newton_its, 1):.2f} s/it)", flush=True)
    run(f"cell2d 16x32 circle m_f0={sys.argv[2]}", S, p)
else:
    path, i, opts = sys.argv[2], int(sys.argv[3]), sys.argv[sys.argv.index("--") + 1:]
    _P, w, tm, X = wave_on_grid(path, i, opts)
    name, lam = read_wave(path, i)[:2]
    Y = w.createGlobalVec()
    transfer(tm, X, w).copy(Y)
    w.set_targets(Y)
    S = WaveSolver(w, param=name)
    S.set_param(lam)
    Y.axpy(1e-4, Y)                      # a guess off by 1e-4 relative: Newton from it
    t0 = time.perf_counter(); p = S.solve(Y); tn = time.perf_counter() - t0
    print(f"wave {path} {i}: Newton {p.newton_its} its {tn:.2f} s ({tn / max(p.newton_its, 1):.2f} s/it)", flush=True)
    run(f"wave {i}", S, p)
