"""Consistency of a computed travelling wave with time stepping (issue 15, item 4): the wave (``runs/travelling_ts.py``).

The computations of runs/travelling_ts.py; the command line is ``main``.
"""
from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import time

import h5py
import numpy as np

from ..branches import _write_state
from ..branches2d import read_wave, wave_on_grid
from ..provenance import ROOT
from ..travelling import spectrum

CELL = os.path.join(ROOT, ".venv", "bin", "petsccell")


def main():
    args = sys.argv[1:]
    k = args.index("--")
    path, i = args[0], int(args[1])
    eps = float(args[args.index("--eps") + 1]) if "--eps" in args[:k] else 1e-3
    t_final = float(args[args.index("--t") + 1]) if "--t" in args[:k] else 30.0
    opts = args[k + 1:]
    name, lam, _fn, gn = read_wave(path, i)
    P, w, tm, X = wave_on_grid(path, i, opts)
    if "--save" in args[:k]:               # only write the state as a run file (a restart)
        _write_state(tm, X, args[args.index("--save") + 1], P, ["travelling_ts.py"] + args)
        return
    spec = spectrum(tm, X)
    z = spec["regular"][0]
    V0 = float(np.hypot(gn["V_x"], gn["V_y"]))
    if z.real > 0:
        v = spec["vectors"][0]
        gv = tm.globals_of(v)["V_x"]
        X.axpy(eps * V0 / gv, v)
    for v in spec["vectors"]:
        v.destroy()
    tmp = tempfile.mkdtemp(prefix="tw_ts_")
    start = os.path.join(tmp, "start.h5")
    _write_state(tm, X, start, P, ["travelling_ts.py"])
    run = os.path.join(tmp, "run.h5")
    cmd = [CELL, *opts, f"-cell_{name}", repr(lam), "-cell_noise_amp", "0", "-cell_restart", start,
           "-cell_t_final", f"{t_final:g}", "-cell_output_dt", "0.5", "-cell_output", run,
           "-ts_rtol", "1e-7", "-ts_atol", "1e-7", "-cell_dt_stop", "0"]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    if not os.path.exists(run):
        sys.exit("the TS run failed: " + r.stdout[-1500:] + r.stderr[-1500:])
    with h5py.File(run, "r") as f:
        t, sp = f["t"][()], f["observables/speed"][()]
        S = f["fields/S"][()][:, -1, :]
    R = np.sqrt(2 * S)
    tag = f"{name} = {lam:.6g}, V* = {V0:.5g}"
    if z.real <= 0:
        drift = np.max(np.abs(sp - V0)) / V0
        dR = max(np.max(np.abs(R.max(axis=1) - R[0].max())), np.max(np.abs(R.min(axis=1) - R[0].min())))
        print(f"| stable wave, {tag} | {z.real:+.4e} | t = {t[-1]:g}: max \\|V - V*\\|/V* = {drift:.2e}, "
              f"max change of R_min/R_max = {dR:.2e} | {wall:.0f} s (exit {r.returncode}) |")
    else:
        dv = np.abs(sp - V0)
        sel = (t >= 2.0) & (dv > 0) & (dv < 0.1 * V0)
        g = np.polyfit(t[sel], np.log(dv[sel]), 1)[0] if np.sum(sel) > 3 else float("nan")
        print(f"| unstable wave, {tag}, perturbed by {eps:g} V* along the mode | {z.real:+.4e} | growth of "
              f"\\|V - V*\\| fitted on t >= 2 (while < 0.1 V*): {g:+.4e} ({g / z.real - 1:+.1e} relative); "
              f"\\|V - V*\\| {dv[0]:.1e} -> {dv[-1]:.1e} at t = {t[-1]:g} | {wall:.0f} s (exit {r.returncode}) |")


