"""The myosin-pulse threshold explained by the unstable polarized branch (Fig. PolStab).

The computations of ``runs/full_threshold.py`` (its docstring: the command line, what each
part computes and where it writes); ``main`` is that command line.
"""
from __future__ import annotations

import os
import time

import numpy as np

from .. import params, study
from .full_branches import solver_from, transient
from ..dae import make
from ..stability import rightmost_eigenvalues

OUT = os.path.join(study.ROOT, "runs", "full_threshold")


def start(name, N, param="mu"):
    """(SteadySolver, steady point) from the transient of options/<name>.opts at N (the start
    files of runs/full_branches.py, runs/full_branches/starts/default_<name>.h5)."""
    return solver_from(transient("default", f"options/{name}.opts", [], N), [], N, param=param)


def main(mu=5.44, N=400, t_final=300000.0, eps=0.05, rates=(5.0, 20.0, 50.0, 200.0, 1000.0)):
    """The three steady states at mu, the separatrix through the saddle and the pulses (N cells,
    transients of t_final minutes; saddle displaced by eps; pulse rates ``rates``)."""
    os.makedirs(OUT, exist_ok=True)
    PETSc = study.init()
    t0 = time.time()
    print(study.title(f"the pulse threshold at mu = {mu}",
                      f".venv/bin/python runs/full_threshold.py --mu {mu} --N {N}") + "\n")
    # migrating and saddle states at mu: follow the branch up to the fold and back
    S, p = start("polarized", N)
    pts = S.arclength(p.X, 12.0, ds=0.05, ds_max=0.3, max_points=400, stability=True, lam_min=0.3, lam_max=12.0)
    fold_i = next(i for i, q in enumerate(pts) if q.fold and q.value > 0)
    upper = [q for q in pts[:fold_i] if q.value > 0]
    lower = [q for q in pts[fold_i:] if q.value > 0]
    mig = study.polish(S, min(upper, key=lambda q: abs(q.lam - mu)), mu)       # exactly at mu
    sad = study.polish(S, min(lower, key=lambda q: abs(q.lam - mu)), mu)
    Sr, pr = start("symmetric", N)
    pr = study.polish(Sr, pr, mu)
    print("| state at mu = %g | v_b [um/min] | leading eigenvalues [1/min] |\n|---|---|---|" % mu)
    for lab, q in (("rest", pr), ("saddle (unstable polarized branch)", sad), ("migrating", mig)):
        print(f"| {lab} | {q.value:+.6f} | " + ", ".join(f"{z.real:+.2e}{z.imag:+.2e}i" for z in q.eigs[:3]) + " |")

    P = params.with_values(study.config("options/full.opts", "-cell_N", N).params(), mu=mu, progress=0.0,
                           output="", perturb_amp=0.0, perturb_sym=0.0, t_final=t_final, output_dt=t_final / 400)
    runs = {}
    # 2. the separatrix: the saddle +- eps of its unstable eigenvector (max-norm relative to the field scales)
    tm = make(P, PETSc.COMM_SELF)
    Xs = tm.createGlobalVec()
    tm.copy_state_from(S.m, sad.X, Xs)
    _, vecs = rightmost_eigenvalues(tm, Xs, k=1, vectors=True)
    for sgn in (+1, -1):
        X0 = study.seed_mode(tm, Xs, vecs[0][0], sgn * eps)
        runs[f"saddle {'+' if sgn > 0 else '-'} {100 * eps:g} % eigenvector"] = study.run(P, X=X0).records
    # 3. pulses on the resting state
    Xr_t = tm.createGlobalVec()
    tm.copy_state_from(Sr.m, pr.X, Xr_t)
    for w in (0.25, 0.5):                 # the two readings of the pulse region
        for r in rates:
            Q = params.with_values(P, pulse_rate=r, pulse_start=10.0, pulse_duration=0.5, pulse_width=w)
            runs[f"pulse {r:g}/min on [0, {w:g} L]"] = study.run(Q, X=Xr_t.copy()).records
    print(f"\n| run (mu = {mu}, {t_final:g} min) | v_b at the end [um/min] | outcome |\n|---|---|---|")
    for lab, rec in runs.items():
        vb = rec[-1][1]
        outcome = ("migrates" if abs(vb) > 0.5 * abs(mig.value) else "returns to rest" if abs(vb) < 0.1 * abs(sad.value)
                   else "in between (slow)")
        print(f"| {lab} | {vb:+.6f} | {outcome} |")
    plt = study.pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(12, 4.2))
    for lab, rec in runs.items():
        t = np.array([x for x, _ in rec])
        v = np.array([y for _, y in rec])
        ax[0 if lab.startswith("saddle") else 1].plot(t, v, label=lab)
    for x in ax:
        x.axhline(mig.value, color="k", ls=":", lw=0.8)
        x.axhline(sad.value, color="r", ls="--", lw=0.8)
        x.axhline(0, color="b", ls=":", lw=0.8)
        x.set_xlabel("t [min]")
        x.set_ylabel("v_b [um/min]")
        x.legend(fontsize=7)
    ax[0].set_title(f"mu = {mu}: leaving the saddle (red dashed) to rest (0) or migration (dotted)", fontsize=9)
    ax[1].set_title("myosin pulses on the resting state", fontsize=9)
    fig.tight_layout()
    fig.savefig(os.path.join(OUT, "threshold.png"), dpi=110)
    print(f"\n({time.time() - t0:.0f} s)")

