"""The neutral modes (label, rate) and the rightmost regular eigenvalue of `travelling.spectrum`
at waves of a branch file, shifts from the environment SH (default 0.05,6) (docs/travelling.md
§7).  Steady states; 1 rank.

    OMP_NUM_THREADS=1 .venv/bin/python runs/travelling/neutral_modes.py BRANCH.h5 I[,J,...] -- OPTIONS...
"""
import sys
import numpy as np
from petsccell import study
study.init()
from petsccell.branches2d import read_wave, wave_on_grid
from petsccell.travelling import spectrum, rotation_vector
path, idx, opts = sys.argv[1], [int(x) for x in sys.argv[2].split(",")], sys.argv[sys.argv.index("--") + 1:]
for i in idx:
    name, lam0 = read_wave(path, i)[:2]
    _P, _w, tm, X = wave_on_grid(path, i, opts)
    sp = spectrum(tm, X, shifts=tuple(float(s) for s in __import__("os").environ.get("SH", "0.05,6").split(",")))
    for v in sp["vectors"]: v.destroy()
    print(f"{name} = {lam0:.8g}: regular[0] {sp['regular'][0]:.4e}; neutral " + ", ".join(f"{a} {b.real:+.3e}" for a, b in sp["neutral"]), flush=True)
