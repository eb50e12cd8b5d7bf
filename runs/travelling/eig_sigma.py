"""The rightmost regular eigenvalues of waves of a `petsccell continue` branch file at another
shift: `travelling.spectrum` (shift-invert Arnoldi, Ritz residual test 1e-6) with sigma given,
to find eigenvalues far right of the default sigma = 0.05 (which returns those nearest it).
Steady states of the branch file, their linearization; 1 rank.

    OMP_NUM_THREADS=1 .venv/bin/python runs/travelling/eig_sigma.py BRANCH.h5 I[,J,...] SIGMA -- OPTIONS...

(OPTIONS: those of the branch, e.g. -options_file options/cell2d.opts -cell_Nr 16 -cell_Nphi 32)."""
import sys
from petsccell import study
study.init()
import h5py, numpy as np
from petsc4py import PETSc
from petsccell import params
from petsccell.models import MODELS
from petsccell.travelling import WaveDAE, spectrum
if len(sys.argv) < 5 or "--" not in sys.argv:
    print("usage: runs/travelling/eig_sigma.py BRANCH.h5 I[,J,...] SIGMA -- OPTIONS...", file=sys.stderr)
    sys.exit(2)
path, idx, sig = sys.argv[1], [int(x) for x in sys.argv[2].split(",")], float(sys.argv[3])
opts = sys.argv[sys.argv.index("--") + 1:]
for i in idx:
    with h5py.File(path, "r") as f:
        name = f.attrs["param"]; lam = float(f[f"wave/{name}"][i]); st = f[f"wave/states/{i}"]
        fn = {k: st["fields"][k][()] for k in st["fields"]}; gn = dict(st.attrs)
    P = params.from_tokens(opts + [f"-cell_{name}", f"{lam:.15g}", "-cell_noise_amp", "0"])
    w = WaveDAE(MODELS[P.model](P), PETSc.COMM_SELF, rotation=True)
    tm = w.transient(); X = tm.createGlobalVec(); tm.scatter(fn, gn, X)
    spec = spectrum(tm, X, sigma=sig)
    print(f"{name} = {lam:.8g} sigma = {sig}: regular " + ", ".join(f"{z.real:+.4e}{z.imag:+.3e}i (n={n})" for z, n in zip(spec['regular'][:5], spec['modes'][:5])), flush=True)
