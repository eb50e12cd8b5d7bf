"""The computations of ``runs/travelling/eig_sigma.py`` (its docstring: the command line and what it
prints); ``main`` is that command line."""
from __future__ import annotations

import sys
import time

from ..branches2d import read_wave, wave_on_grid
from ..travelling import spectrum


def main():
    if len(sys.argv) < 5 or "--" not in sys.argv:
        print("usage: runs/travelling/eig_sigma.py BRANCH.h5 I[,J,...] SIGMA[,SIGMA2,...] -- OPTIONS...",
              file=sys.stderr)
        sys.exit(2)
    path, idx = sys.argv[1], [int(x) for x in sys.argv[2].split(",")]
    sig = tuple(float(x) for x in sys.argv[3].split(","))
    opts = sys.argv[sys.argv.index("--") + 1:]
    for i in idx:
        name, lam = read_wave(path, i)[:2]
        _P, _w, tm, X = wave_on_grid(path, i, opts)
        t0 = time.time()
        spec = spectrum(tm, X, shifts=sig)
        print(f"{name} = {lam:.8g} sigma = {','.join(f'{s:g}' for s in sig)}: regular "
              + ", ".join(f"{z.real:+.4e}{z.imag:+.3e}i (n={n})" for z, n in zip(spec["regular"][:5], spec["modes"][:5]))
              + "; converged Ritz values per shift " + ", ".join(f"{s:g}: {c}" for s, c in spec["shifts"])
              + f"; merged {spec['merged']}; {time.time() - t0:.1f} s", flush=True)
        for v in spec["vectors"]:
            v.destroy()
