"""The stationary branch of -cell_tw_mode N between two parameter values, in natural steps,
each state classified (the rightmost regular eigenvalues with their angular modes): where a
stable stretch of a `petsccell continue -cell_tw_mode N` branch ends (docs/cell2d.md, "The
n = 2 branch").  From state I of the branch file (group mode<N>).

    OMP_NUM_THREADS=1 .venv/bin/python runs/travelling/mode_refine.py BRANCH.h5 I LAM1,LAM2,... [--shifts S1,S2] -- PETSCCELL_OPTIONS...

(the options that built the branch).  Prints one line per value: parameter, amplitude,
R_min, R_max, the rightmost regular eigenvalues (n) and the neutral labels."""
import sys
import time

from petsccell import study

study.init()
import h5py  # noqa: E402
import numpy as np  # noqa: E402

from petsccell.branches2d import wave_on_grid  # noqa: E402
from petsccell.travelling import WaveSolver, transfer  # noqa: E402


def main():
    args = sys.argv[1:]
    k = args.index("--")
    path, i, lams = args[0], int(args[1]), [float(x) for x in args[2].split(",")]
    shifts = tuple(float(x) for x in args[args.index("--shifts") + 1].split(",")) if "--shifts" in args[:k] \
        else (0.005, 6.0)
    with h5py.File(path, "r") as f:
        tag = next(g for g in f if g.startswith("mode"))
        name = f.attrs["param"]
        name = name.decode() if isinstance(name, bytes) else str(name)
    P, w, tm, Xt = wave_on_grid(path, i, args[k + 1:], tag=tag)
    X = transfer(tm, Xt, w)
    w.set_targets(X)
    S = WaveSolver(w, param=name)
    S.eig_shifts = shifts
    S.track_modes = (1, w.pin_mode)
    t0 = time.perf_counter()

    def show(q):
        ind = q.indicators
        eig = ", ".join(f"{z.real:+.4e}{z.imag:+.2e}i (n={n})" for z, n in zip(q.eigs[:4], q.parities[:4]))
        neu = ", ".join(f"{lab} {z.real:+.1e}" for lab, z in q.neutral)
        print(f"{name} = {q.lam:.6f}  a = {ind['amp']:.5f}  R_min = {ind['R_min']:.4f}  R_max = {ind['R_max']:.4f}  "
              f"{'stable' if q.stable else 'UNSTABLE'}: {eig}; neutral: {neu}  [{time.perf_counter() - t0:.0f} s]",
              flush=True)
    S.natural(X, lams, stability=True, monitor=show)


if __name__ == "__main__":
    main()
