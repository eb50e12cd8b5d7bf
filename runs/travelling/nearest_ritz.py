"""Per shift: the Ritz value nearest the shift (unconverged ones included: the dominant Ritz
value of the shift-invert operator), i.e. min |sigma - lambda| over the Ritz values of
`stability.rightmost_eigenvalues` (k = m = 80, no residual test), at waves of a branch file
(docs/travelling.md §7).  Steady states; 1 rank.

    OMP_NUM_THREADS=1 .venv/bin/python runs/travelling/nearest_ritz.py BRANCH.h5 I[,J,...] 1,6,30 -- OPTIONS...
"""
import sys
import numpy as np
from petsccell import study
study.init()
from petsccell.branches2d import read_wave, wave_on_grid
from petsccell.stability import rightmost_eigenvalues
from petsccell.travelling import use_mumps
path, idx, shifts, opts = sys.argv[1], [int(x) for x in sys.argv[2].split(",")], [float(s) for s in sys.argv[3].split(",")], sys.argv[sys.argv.index("--") + 1:]
for i in idx:
    name, lam0 = read_wave(path, i)[:2]
    _P, _w, tm, X = wave_on_grid(path, i, opts)
    out = []
    for s in shifts:
        with use_mumps("eig_"):
            lam = rightmost_eigenvalues(tm, X, k=80, m=80, sigma=s)
        d = np.abs(s - lam)
        j = int(np.argmin(d))
        out.append(f"sigma {s:g}: nearest Ritz {lam[j].real:+.3e}{lam[j].imag:+.2e}i at distance {d[j]:.4g} ({d[j] / s:.3f} sigma), max Re of all Ritz {lam.real.max():+.3e}")
    print(f"{name} = {lam0:.8g}: " + "; ".join(out), flush=True)
