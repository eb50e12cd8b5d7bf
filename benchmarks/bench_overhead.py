"""Python overhead per Newton iteration at N = 100 (issue 16, item 2): where the time of a
petsccell Newton iteration goes, each item against its prototype fix, in one process,
interleaved (best of 11 rounds; --quick 5).

    .venv/bin/python benchmarks/bench_overhead.py [--quick] [--N 100]

Items (simplified model, options/simplified.opts, -cell_N N; a state after the consistent
initialization, perturbed; random Xdot):

1. one residual evaluation (``DAE.eval_residual``) and its parts: the two ``State``s (DM
   global-to-local, padding), the model's residual on plain arrays, the rest (admissibility,
   row copies, the global row sum);
2. one Jacobian (``DAE.eval_jacobian``): the Dual evaluation of the residual with
   petsccell/ad.py as committed at 83c00e0 ("old") and as now ("new"; swapped in place, the
   same DAE), the COO values and ``setValuesCOO`` + assembly;
3. one record in memory: a record at a step's end (``Simulation._write``) and, per record,
   the records interpolated within a step evaluated together (``Simulation._write_batch``,
   8 records; the gather of each included);
4. the TS set-up (``make_ts``: matrix pattern, solvers) and the consistent initial state;
5. whole runs, T = 50 min (--quick: 20 min) without records between 0 and T (bench_core's run
   C): CPU per Newton iteration of petsccell's default, of -snes_type ksponly -ts_bdf_order 4,
   and of that with the Jacobian reuse (-cell_jacobian_reuse 10); the floor (bench_core's
   bare petsc4py TS) for the ratio; and the share of the records every 2 min (run A - run C).
"""
from __future__ import annotations

import argparse
import os
import subprocess
import sys
import time
import types

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import numpy as np  # noqa: E402

from petsccell import study  # noqa: E402

PETSc = study.init()
import tscontrol as tc  # noqa: E402
from petsccell import ad as ad_new  # noqa: E402
from petsccell import params  # noqa: E402
from petsccell.dae import make  # noqa: E402
from petsccell.run import Simulation  # noqa: E402

OLD_AD_COMMIT = "83c00e0"


def old_ad():
    src = subprocess.run(["git", "show", f"{OLD_AD_COMMIT}:petsccell/ad.py"], capture_output=True, text=True,
                         cwd=study.ROOT).stdout
    if not src:
        return None
    m = types.ModuleType("petsccell.ad_old")
    exec(compile(src, "ad_old.py", "exec"), m.__dict__)
    return m


_CUR = [ad_new]


def use_ad(target):
    """Rebind petsccell.ad (module and imported names) in every petsccell module."""
    cur = _CUR[0]
    if target is None or cur is target:
        return
    for name, m in list(sys.modules.items()):
        if not name.startswith("petsccell") or m is None or m is ad_new or name == "petsccell.ad_old":
            continue
        for k, obj in list(vars(m).items()):
            if isinstance(obj, types.ModuleType) and obj is cur:
                setattr(m, k, target)
            elif k in vars(cur) and obj is vars(cur)[k] and callable(obj):
                setattr(m, k, vars(target)[k])
    _CUR[0] = target


def per_call(f, n):
    f()
    c0 = time.process_time()
    for _ in range(n):
        f()
    return 1e3 * (time.process_time() - c0) / n


def best(fns, rounds=5):
    """{name: best ms per call} of interleaved rounds; fns: name -> (setup, fn, n)."""
    out = {}
    for _ in range(rounds):
        for name, (setup, fn, n) in fns.items():
            if setup:
                setup()
            out[name] = min(out.get(name, 1e9), per_call(fn, n))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="T = 20 min, 3 rounds")
    ap.add_argument("--N", type=int, default=100)
    a = ap.parse_args(argv)
    N, T, rounds = a.N, (20.0 if a.quick else 50.0), (5 if a.quick else 11)
    cmd = f".venv/bin/python benchmarks/bench_overhead.py{' --quick' if a.quick else ''}" + (
        f" --N {N}" if N != 100 else "")
    print(study.header(f"Python overhead per Newton iteration (simplified model, N = {N})", cmd))
    P = params.from_options_file(os.path.join(study.ROOT, "options", "simplified.opts"),
                                 ["-cell_N", str(N), "-cell_progress", "0"])
    dae = make(P, PETSc.COMM_SELF)
    X = dae.createGlobalVec()
    dae.initial_state(X)
    dae.solve_algebraic(0.0, X)
    dae._perturb(X)
    Xd = X.duplicate()
    Xd.setRandom()
    F = X.duplicate()
    J = dae.matrix()
    U, Ud = dae.state(X), dae.state(Xd)
    rows = dae._dual_rows(1.0, X, Xd, 10.0)
    vals = dae.assembly.values(*rows)
    ad_old = old_ad()

    def setv():
        J.setValuesCOO(vals[dae.pattern.keep_idx], addv=PETSc.InsertMode.INSERT_VALUES)
        J.assemble()

    n = 200 if N <= 400 else 40
    r = best({
        "residual": (None, lambda: dae.eval_residual(1.0, X, Xd, F), n),
        "  two States (globalToLocal, padding)": (None, lambda: (dae.state(X), dae.state(Xd)), n),
        "  model residual on plain arrays": (None, lambda: dae.model.residual(1.0, dae.state(X), dae.state(Xd)), n),
        "jacobian, ad.py old": (lambda: use_ad(ad_old), lambda: dae.eval_jacobian(1.0, X, Xd, 10.0, J), n),
        "jacobian, ad.py new": (lambda: use_ad(ad_new), lambda: dae.eval_jacobian(1.0, X, Xd, 10.0, J), n),
        "  Dual residual, ad.py old": (lambda: use_ad(ad_old), lambda: dae._dual_rows(1.0, X, Xd, 10.0), n),
        "  Dual residual, ad.py new": (lambda: use_ad(ad_new), lambda: dae._dual_rows(1.0, X, Xd, 10.0), n),
        "  COO values": (None, lambda: dae.assembly.values(*rows), n),
        "  setValuesCOO + assemble": (None, setv, n),
    }, rounds)
    use_ad(ad_new)
    r["  residual: the rest"] = r["residual"] - r["  model residual on plain arrays"]
    # records
    sim = Simulation(P, comm=PETSc.COMM_SELF, output=None, log=lambda *a_, **k: None)
    sim.make_ts()
    Xs = sim.initial()
    sim.writer = None

    def clear():
        sim.records.clear()
        sim.diag.clear()
    Ys = [Xs.copy() for _ in range(8)]

    def batch8():
        sim._write_batch([(1.0 + 0.1 * i, Y.getArray(readonly=True).copy()) for i, Y in enumerate(Ys)])
    rr = best({"record at a step's end (Simulation._write)": (clear, lambda: sim._write(1.0, Xs), n),
               "record within a step, per record of a batch of 8 (Simulation._write_batch, its gather included)":
                   (clear, batch8, max(1, n // 8))}, rounds)
    rr["record within a step, per record of a batch of 8 (Simulation._write_batch, its gather included)"] /= 8
    r.update(rr)

    # set-up
    def setup_once():
        s = Simulation(P, comm=PETSc.COMM_SELF, output=None, log=lambda *a_, **k: None)
        c0 = time.process_time()
        s.make_ts()
        c1 = time.process_time()
        s.initial()
        return 1e3 * (c1 - c0), 1e3 * (time.process_time() - c1)
    su = [setup_once() for _ in range(3)]
    r["TS set-up (make_ts: pattern, matrix, solvers)"] = min(x[0] for x in su)
    r["consistent initial state (solve_algebraic)"] = min(x[1] for x in su)
    print("\n## Per evaluation\n")
    print(study.md_table(["item", "ms per call"], [[k, f"{v:.3f}"] for k, v in r.items()]))

    # whole runs
    import bench_core as bc
    fl = min((bc.Floor(N).run(T) for _ in range(5)), key=lambda s: s["cpu_time"])
    extra = ["-cell_N", str(N), "-cell_t_final", f"{T:g}"]
    variants = [("petsccell default (bdf2 + Newton)", {}, None),
                ("-snes_type ksponly -ts_bdf_order 4", {"snes_type": "ksponly", "ts_bdf_order": "4"}, None),
                ("  + -cell_jacobian_reuse 10", {"snes_type": "ksponly", "ts_bdf_order": "4"}, 10)]
    out = []
    reps = 3 if a.quick else 5
    res = {}
    for _ in range(reps):                 # interleaved: C, A of each variant
        for name, pe, reuse in variants:
            for kind in ("C", "A"):
                ex = extra + (["-cell_output_dt", f"{T:g}"] if kind == "C" else [])
                st = tc.run_case("simplified.opts", ex, petsc=pe, reuse=reuse)
                k = (name, kind)
                if k not in res or st["cpu_time"] < res[k]["cpu_time"]:
                    res[k] = st
    for name, pe, reuse in variants:
        C, A = res[(name, "C")], res[(name, "A")]
        share = (A["cpu_time"] - C["cpu_time"]) / A["cpu_time"]
        per = C["cpu_time"] / C["newton_its"]
        out.append([name, f"{1e3 * per:.3f}", f"**{per / (fl['cpu_time'] / fl['newton_its']):.2f}**",
                    f"{C['residual_evals'] / C['newton_its']:.2f}", f"{C['jacobian_evals'] / C['newton_its']:.2f}",
                    f"{C['steps']}/{C['newton_its']}", f"{100 * share:.0f} %"])
    out.append(["floor (bench_core: bare petsc4py TS, bdf2 + Newton, COO Jacobian)",
                f"{1e3 * fl['cpu_time'] / fl['newton_its']:.3f}", "1", f"{fl['residual_evals'] / fl['newton_its']:.2f}",
                f"{fl['jacobian_evals'] / fl['newton_its']:.2f}", f"{fl['steps']}/{fl['newton_its']}", ""])
    print(f"\n## Runs of T = {T:g} min (CPU of Simulation.run, best of {reps}, interleaved)\n")
    print(study.md_table(["run", "ms per Newton it (no records)", "ratio to the floor (target <= 2)",
                          "residuals/it", "Jacobians/it (Dual)", "steps/Newton its",
                          "records every 2 min: share of the run"], out))
    print(f"\nLoad average at the end {study.load()}.")


if __name__ == "__main__":
    main()
