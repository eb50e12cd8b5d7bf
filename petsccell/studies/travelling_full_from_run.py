"""The last record of a cell2d_full TS run file (a moving state) as the guess of a travelling
wave on the same grid: rotated so that V is along +x, then Newton with the speed held at the
record's and m_f0 free (WaveSolver.solve_at_speed), then (optionally) natural steps back to the
run's m_f0 at fixed parameters; each wave classified; --out writes the wave as a run file (a
-cell_restart for `petsccell continue`).  Steady states of the steady solver (MUMPS LU), 1 rank.

The computations of ``runs/travelling/full_from_run.py`` (its docstring: the command line and what it prints);
``main`` is that command line.
"""
from __future__ import annotations

import sys
import time

from petsc4py import PETSc

from .. import study
from ..cell2d_full import Cell2DFull
from ..output import read_state
from ..travelling import WaveDAE, WaveSolver, rotated, transfer


def show(tag, S, p, t0):
    S.classify(p)
    print(f"{tag}: m_f0 = {p.lam:.8g}, |V| = {p.value:.6g} ({p.newton_its} Newton iterations); "
          f"{'stable' if p.stable else 'UNSTABLE'}, rightmost regular {p.eigs[0]:.4e} (n = {p.parities[0]}), "
          f"next {p.eigs[1]:.3e} (n = {p.parities[1]}); "
          + ", ".join(f"{k} {p.indicators[k]:.4g}" for k in ("R_min", "R_max", "flattening", "min_cos_alpha", "omega"))
          + f"; {time.time() - t0:.0f} s", flush=True)


def main():
    a = sys.argv[1:]
    if len([x for x in a if not x.startswith("--")]) < 4:
        print("usage: runs/travelling/full_from_run.py RUN.h5 NR NPHI M_F0 [--speeds V1,V2,...] [--back] [--out W.h5]", file=sys.stderr)
        sys.exit(2)
    run, Nr, Nphi, mf = a[0], int(a[1]), int(a[2]), float(a[3])
    t0 = time.time()
    P = study.config("options/cell2d_full.opts", "-cell_m_f0", f"{mf:.15g}", "-cell_Nr", Nr, "-cell_Nphi", Nphi,
                     "-cell_noise_amp", 0).params()
    model = Cell2DFull(P)
    w = WaveDAE(model, PETSc.COMM_SELF, rotation=True)
    tm = w.transient()
    f, g = read_state(run, tm)
    X = tm.createGlobalVec()
    tm.scatter(f, g, X)
    Xr, ang = rotated(tm, X)
    V0 = float(tm.globals_of(Xr)["V_x"])
    X0 = w.createGlobalVec()                     # targets: the initial state's totals at m_f0
    w.initial_state(X0)
    w.set_targets(X0)
    Y = transfer(tm, Xr, w)
    print(f"guess: the last record of {run} (|V| = {V0:.6g}, rotated by {ang:+.3g} rad)", flush=True)
    S = WaveSolver(w, param="m_f0", max_it=40)
    speeds = [float(v) for v in a[a.index("--speeds") + 1].split(",")] if "--speeds" in a else [V0]
    for V in speeds:                   # each from the previous wave
        p = S.solve_at_speed(Y, V)
        show(f"wave at speed {V:g}", S, p, t0)
        Y = p.X.copy()
    if "--back" in a:
        import numpy as np
        pts = S.natural(p.X, list(np.linspace(p.lam, mf, 4)))
        show("wave at the run's m_f0", S, pts[-1], t0)
        p = pts[-1]
    if "--out" in a:
        from ..branches import _write_state
        _write_state(tm, transfer(w, p.X, tm), a[a.index("--out") + 1], S.m.P, ["full_from_run.py"] + a, "", {})
