"""Dense eigenvalues of the linearized transient DAE at waves of a branch file (the assembled
Jacobian pair, numpy, `arraycore.mode_rates` at sigma = 0.05): the check of the Arnoldi's
rightmost eigenvalues (docs/travelling.md §7).  Steady states; 1 rank; 8 x 16: 1668 unknowns,
~7 s per wave; 16 x 32: 6600 unknowns, ~10-20 min.

    OMP_NUM_THREADS=1 .venv/bin/python runs/travelling/dense_wave.py BRANCH.h5 I[,J,...] [--tag mode2] -- OPTIONS...

(--tag: the branch of the file, default wave; mode<N> for the stationary states of -cell_tw_mode N)
"""
import sys, time
import numpy as np
from petsccell import study
study.init()
from petsccell.branches2d import read_wave, wave_on_grid
from petsccell.arraycore import mode_rates
path, idx, opts = sys.argv[1], [int(x) for x in sys.argv[2].split(",")], sys.argv[sys.argv.index("--") + 1:]
head = sys.argv[:sys.argv.index("--")]
tag = head[head.index("--tag") + 1] if "--tag" in head else "wave"
for i in idx:
    t0 = time.time()
    name, lam = read_wave(path, i, tag)[:2]
    _P, _w, tm, X = wave_on_grid(path, i, opts, tag=tag)
    Xd = X.duplicate(); Xd.set(0.0)
    J0, J1 = tm.jacobian_duplicate(), tm.jacobian_duplicate()
    tm.eval_jacobian(0.0, X, Xd, 0.0, J0)
    tm.eval_jacobian(0.0, X, Xd, 1.0, J1)
    A = J0.convert("dense").getDenseArray().copy()
    B = J1.convert("dense").getDenseArray().copy() - A
    z, _ = mode_rates(A, B, sigma=0.05)
    big = z[np.abs(z) > 1e-6]
    print(f"{name} = {lam:.8g} N = {A.shape[0]}: dense rightmost " + ", ".join(f"{x.real:+.4e}{x.imag:+.3e}i" for x in z[:6])
          + f"; max Re over |lambda| > 1e-6: {big.real.max():+.4e}; number with Re > 0: {int(np.sum(z.real > 1e-9))}; {time.time()-t0:.1f} s", flush=True)
