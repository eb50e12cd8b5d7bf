"""The computations of ``runs/travelling/eig_sigma.py`` (its docstring: the command line and what it
prints); ``main`` is that command line."""
from __future__ import annotations

import sys

from ..branches2d import read_wave, wave_on_grid
from ..travelling import spectrum


def main():
    if len(sys.argv) < 5 or "--" not in sys.argv:
        print("usage: runs/travelling/eig_sigma.py BRANCH.h5 I[,J,...] SIGMA -- OPTIONS...", file=sys.stderr)
        sys.exit(2)
    path, idx, sig = sys.argv[1], [int(x) for x in sys.argv[2].split(",")], float(sys.argv[3])
    opts = sys.argv[sys.argv.index("--") + 1:]
    for i in idx:
        name, lam = read_wave(path, i)[:2]
        _P, _w, tm, X = wave_on_grid(path, i, opts)
        spec = spectrum(tm, X, sigma=sig)
        print(f"{name} = {lam:.8g} sigma = {sig}: regular "
              + ", ".join(f"{z.real:+.4e}{z.imag:+.3e}i (n={n})" for z, n in zip(spec["regular"][:5], spec["modes"][:5])),
              flush=True)
