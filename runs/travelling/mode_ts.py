"""Consistency of a stationary state of a `petsccell continue -cell_tw_mode N` branch with time
stepping: state I of the branch file (group mode<N>) written as a run file and integrated by
`petsccell -cell_restart` (BDF, rtol = atol = TOL, default 1e-7; the noise off) for T minutes,
unperturbed (EPS unset) or kicked by EPS um (max of the edge radius change) along its rightmost
regular mode (shifts 0.005, 6); prints the log-slope of max |R(t) - R*| over the last 70 % and
50 % of the run (docs/cell2d.md, "The n = 2 branch").  Values at times of a TS run.

    EPS=1e-3 DT=50 OMP_NUM_THREADS=1 .venv/bin/python runs/travelling/mode_ts.py BRANCH.h5 I T -- PETSCCELL_OPTIONS...
"""
import sys, os, subprocess, time
from petsccell import study
study.init()
import h5py, numpy as np
from petsccell.branches import _write_state
from petsccell.branches2d import read_wave, wave_on_grid
path, i, T = sys.argv[1], int(sys.argv[2]), sys.argv[3]
opts = sys.argv[sys.argv.index("--") + 1:]
with h5py.File(path, "r") as f_:
    TAG = next(g for g in f_ if g.startswith("mode"))
name, lam, fn, gn = read_wave(path, i, TAG)
P, w, tm, X = wave_on_grid(path, i, opts, tag=TAG)
import tempfile
tmp = tempfile.mkdtemp(prefix="mode_ts_")
start = os.path.join(tmp, "start.h5"); run = os.path.join(tmp, "run.h5")
for f in (start, run):
    if os.path.exists(f): os.remove(f)
eps = float(os.environ.get("EPS", "0"))
if eps:
    from petsccell.travelling import spectrum, natural
    sp_ = spectrum(tm, X, k=8, shifts=(0.005, 6.0))
    z, v = sp_["regular"][0], sp_["vectors"][0]
    fv, _ = natural(tm, v)
    R0_ = np.sqrt(2 * np.asarray(fn["S"])[-1])
    dR = np.abs(np.asarray(fv["S"])[-1] / R0_).max()
    X.axpy(eps / dR, v)
    print(f"kick: {eps:g} um along the rightmost regular mode {z.real:+.4e}{z.imag:+.2e}i (n = {sp_['modes'][0]})")
_write_state(tm, X, start, P, ["mode_ts.py"])
cmd = [os.path.join(os.path.dirname(sys.executable), "petsccell"), *opts, f"-cell_{name}", repr(lam), "-cell_noise_amp", "0", "-cell_restart", start,
       "-cell_t_final", T, "-cell_output_dt", os.environ.get("DT", "10"), "-cell_output", run, "-ts_rtol", os.environ.get("TOL", "1e-7"), "-ts_atol", os.environ.get("TOL", "1e-7"),
       "-cell_dt_stop", "0", "-cell_progress", "0"]
t0 = time.time(); r = subprocess.run(cmd, capture_output=True, text=True); wall = time.time() - t0
print(r.stdout[-600:], r.stderr[-600:])
with h5py.File(run, "r") as f:
    t = f["t"][()]; S = f["fields/S"][()][:, -1, :]; sp = f["observables/speed"][()]
R = np.sqrt(2 * S); R0 = np.sqrt(2 * np.asarray(fn["S"])[-1])
d = np.abs(R - R0).max(axis=1)
for a_, b_ in ((0.3, 1.0), (0.5, 1.0)):
    sel = (t >= a_ * t[-1]) & (t <= b_ * t[-1])
    print(f"  rate of max|R - R*| over t in [{a_ * t[-1]:g}, {b_ * t[-1]:g}]: {np.polyfit(t[sel], np.log(d[sel]), 1)[0]:+.4e}/min")
print("  max|R - R*| at", ", ".join(f"{tt:g}: {dd:.2e}" for tt, dd in list(zip(t, d))[::max(1, len(t)//8)]))
print(f"{name} = {lam:.6g}: t = {t[-1]:g} min, {wall:.0f} s; max |R(t) - R*| = {np.abs(R - R0).max():.2e} um "
      f"(R* {R0.min():.4f}-{R0.max():.4f}); max speed {sp.max():.2e} um/min; at the end {np.abs(R[-1]-R0).max():.2e}")
