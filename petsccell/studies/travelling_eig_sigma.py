"""The computations of ``runs/travelling/eig_sigma.py`` (its docstring: the command line and what it
prints); ``main`` is that command line."""
from __future__ import annotations

import sys

import h5py
from petsc4py import PETSc

from .. import params
from ..models import MODELS
from ..travelling import WaveDAE, spectrum


def main():
    if len(sys.argv) < 5 or "--" not in sys.argv:
        print("usage: runs/travelling/eig_sigma.py BRANCH.h5 I[,J,...] SIGMA -- OPTIONS...", file=sys.stderr)
        sys.exit(2)
    path, idx, sig = sys.argv[1], [int(x) for x in sys.argv[2].split(",")], float(sys.argv[3])
    opts = sys.argv[sys.argv.index("--") + 1:]
    for i in idx:
        with h5py.File(path, "r") as f:
            name = f.attrs["param"]
            lam = float(f[f"wave/{name}"][i])
            st = f[f"wave/states/{i}"]
            fn = {k: st["fields"][k][()] for k in st["fields"]}
            gn = dict(st.attrs)
        P = params.from_tokens(opts + [f"-cell_{name}", f"{lam:.15g}", "-cell_noise_amp", "0"])
        w = WaveDAE(MODELS[P.model](P), PETSc.COMM_SELF, rotation=True)
        tm = w.transient()
        X = tm.createGlobalVec()
        tm.scatter(fn, gn, X)
        spec = spectrum(tm, X, sigma=sig)
        print(f"{name} = {lam:.8g} sigma = {sig}: regular "
              + ", ".join(f"{z.real:+.4e}{z.imag:+.3e}i (n={n})" for z, n in zip(spec["regular"][:5], spec["modes"][:5])),
              flush=True)
