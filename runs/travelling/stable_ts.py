"""A stable travelling wave of a `petsccell continue` branch file as the initial state of a long
TS run (issue 15 item 4; issue 14's bistability question): the wave i, unperturbed or perturbed
along its rightmost (stable) regular mode by --eps (the mode's Ritz vector with entries O(1) in
units of the field scales, times eps times the scales), run with `petsccell -cell_restart` for
--t minutes (BDF, rtol = atol = 1e-7, the noise off); prints |V| and R_min/R_max at a few times
against the wave's, the TS steps and the wall time.  Values at times of a TS run.

    OMP_NUM_THREADS=1 .venv/bin/python runs/travelling/stable_ts.py BRANCH.h5 I [--t 300] [--eps 0] \
        -- PETSCCELL_OPTIONS...

(the options that built the branch, e.g. -options_file options/cell2d_full.opts -cell_Nr 16
-cell_Nphi 32 -cell_upwind_eps 1e-9)."""
import json
import os
import subprocess
import sys
import tempfile
import time

import h5py
import numpy as np

from petsccell import study

study.init()
from petsccell.branches import _write_state  # noqa: E402
from petsccell.branches2d import read_wave, wave_on_grid  # noqa: E402
from petsccell.provenance import ROOT  # noqa: E402
from petsccell.travelling import spectrum  # noqa: E402

CELL = os.path.join(ROOT, ".venv", "bin", "petsccell")


def main():
    args = sys.argv[1:]
    k = args.index("--")
    path, i = args[0], int(args[1])
    t_final = float(args[args.index("--t") + 1]) if "--t" in args[:k] else 300.0
    eps = float(args[args.index("--eps") + 1]) if "--eps" in args[:k] else 0.0
    opts = args[k + 1:]
    name, lam, _fn, gn = read_wave(path, i)
    P, w, tm, X = wave_on_grid(path, i, opts)
    V0 = float(np.hypot(gn["V_x"], gn["V_y"]))
    f0, _g0 = tm.gather(X)
    R0 = np.sqrt(2 * np.asarray(f0["S"])[-1])
    spec = spectrum(tm, X, shifts=(0.05, 6.0))
    z = spec["regular"][0]
    if eps:
        sc = tm.scale_vector(tm.createGlobalVec())
        d = spec["vectors"][0].copy()
        d.pointwiseMult(d, sc)
        X.axpy(eps, d)
    for v in spec["vectors"]:
        v.destroy()
    tmp = tempfile.mkdtemp(prefix="stable_ts_")
    start = os.path.join(tmp, "start.h5")
    _write_state(tm, X, start, P, ["stable_ts.py"])
    run = os.path.join(tmp, "run.h5")
    cmd = [CELL, *opts, f"-cell_{name}", repr(lam), "-cell_noise_amp", "0", "-cell_restart", start,
           "-cell_t_final", f"{t_final:g}", "-cell_output_dt", "1", "-cell_output", run,
           "-ts_rtol", "1e-7", "-ts_atol", "1e-7", "-cell_dt_stop", "0"]
    t0 = time.perf_counter()
    r = subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT)
    wall = time.perf_counter() - t0
    if not os.path.exists(run):
        sys.exit("the TS run failed: " + r.stdout[-1500:] + r.stderr[-1500:])
    with h5py.File(run, "r") as f:
        if f["run/status"][()] == b"failed":
            sys.exit(f"the TS run failed (exit {r.returncode}): {f['run/reason'][()].decode()}")
        t, sp = f["t"][()], f["observables/speed"][()]
        S = f["fields/S"][()][:, -1, :]
        names = json.loads(f["run/stats"].attrs["names"])
        st = dict(zip(names, f["run/stats"][()]))
    R = np.sqrt(2 * S)
    print(f"wave {name} = {lam:.8g} ({path} {i}): |V*| = {V0:.8g} um/min, R* {R0.min():.6f}-{R0.max():.6f} um, "
          f"rightmost regular {z.real:+.4e}{z.imag:+.3e}i (shifts 0.05,6); eps = {eps:g}; "
          f"{int(st.get('steps', -1))} TS steps, {wall:.0f} s wall (exit {r.returncode})")
    print("| t [min] | \\|V\\| [um/min] | (\\|V\\| - \\|V*\\|)/\\|V*\\| | R_min [um] | R_max [um] | max\\|R - R*\\| [um] |")
    print("|---|---|---|---|---|---|")
    for tt in sorted({0.0, 1.0, 10.0, 30.0, 100.0, 300.0, 1000.0, 3000.0, float(t[-1])}):
        if tt > t[-1]:
            continue
        j = int(np.argmin(np.abs(t - tt)))
        print(f"| {t[j]:g} | {sp[j]:.8g} | {(sp[j] - V0) / V0:+.3e} | {R[j].min():.6f} | {R[j].max():.6f} | "
              f"{np.max(np.abs(R[j] - R0)):.3e} |")
    drift = np.max(np.abs(sp - V0)) / V0
    dR = np.max(np.abs(R - R0[None, :]))
    print(f"max over the run: |(|V| - |V*|)/|V*|| = {drift:.3e}, max |R - R*| = {dR:.3e} um")
    if eps:
        # the departure's rate: least squares of log max|R - R*| over the records from 10 min on
        # while the departure is below 10 % of R* (the linear regime), against the computed rate
        d = np.max(np.abs(R - R0[None, :]), axis=1)
        use = (t >= 10.0) & (d < 0.1 * R0.min()) & (d > 0)
        if use.sum() >= 3:
            rate = np.polyfit(t[use], np.log(d[use]), 1)[0]
            print(f"rate of max|R - R*| over t = {t[use][0]:g}..{t[use][-1]:g} min: {rate:+.4e}/min "
                  f"(computed rightmost regular {z.real:+.4e}/min; ratio {rate / z.real:.4f})")


if __name__ == "__main__":
    main()
