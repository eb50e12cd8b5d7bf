"""Which block's inexact solve makes the outer FGMRES iterations of the 2-D cell grow: one
Newton system of a run, solved with the block Gauss-Seidel preconditioner of bench_pc2d's
configuration "rec", and again with one block at a time solved exactly (LU) (issue 16, item 3).

    .venv/bin/python benchmarks/bench_outer2d.py [--grids 32x64,64x128] [--minutes 0.5] [--base rec]

For each grid: options/cell2d.opts run for T model minutes with the base configuration (its
PETSc options, the flow hook, the no-reset core patch); a KSP pre-solve hook keeps a copy of
the last Newton system (J, b) of the run.  That system is then solved by FGMRES (rtol 1e-5,
the TS's) with the base preconditioner and with variants: block X by LU (X = actin,
integrin, flow, myosin, edge) and every block by LU.  The outer iterations of each variant
show which block's approximation the outer iteration pays for.
"""
from __future__ import annotations

import argparse
import os
import sys
import time

for _v in ("OPENBLAS_NUM_THREADS", "OMP_NUM_THREADS"):
    os.environ.setdefault(_v, "1")
HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

from petsccell import study  # noqa: E402

PETSc = study.init()
import bench_pc2d as bp  # noqa: E402
from petsccell import params, solvers  # noqa: E402
from petsccell.run import Simulation  # noqa: E402

LU = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_ordering_type": "qmd",
      "pc_factor_nonzeros_along_diagonal": "1e-10"}
_PREFIXES = []


def capture(nr, nphi, minutes, base):
    """Run the base configuration; return (dae, J copy, b copy, t of the system, stats)."""
    what, petsc, cell, hook = bp.CONFIGS[base]
    db = PETSc.Options()
    set_here = []
    for k, v in petsc.items():
        if not db.hasName(k):
            db.setValue(k, v)
            set_here.append(k)
    P = params.from_options_file(os.path.join(study.ROOT, "options", "cell2d.opts"),
                                 ["-cell_Nr", str(nr), "-cell_Nphi", str(nphi), "-cell_t_final", str(minutes),
                                  "-cell_progress", "0", "-cell_output_dt", str(minutes)] + cell)
    sim = Simulation(P, comm=PETSc.COMM_WORLD, output=None, log=lambda *a, **k: None)
    keep = {}

    def before(sim_, ts):
        fs = bp.FlowSchur(sim_.dae, **hook) if hook else None
        ksp = ts.getSNES().getKSP()

        def pre(k, b, x):
            if fs is not None:
                fs._X = ts.getSolution()
                fs(k, b, x)
            if ts.getTime() >= 0.8 * minutes:
                A = k.getOperators()[0]
                keep["J"], keep["b"], keep["t"] = A.copy(), b.copy(), ts.getTime()
        ksp.setPreSolve(pre)
    sim.before_run = before
    st = sim.run()
    for k in set_here:
        db.delValue(k)
    return sim.dae, keep, st, petsc, hook


ILU1 = {"ksp_type": "preonly", "pc_type": "ilu", "pc_factor_levels": "1"}
ILU2 = {"ksp_type": "preonly", "pc_type": "ilu", "pc_factor_levels": "2"}
GAMGT = {"ksp_type": "preonly", "pc_type": "gamg", "pc_gamg_threshold": "0.05", "mg_levels_pc_type": "sor"}
GMRES_ILU = {"ksp_type": "gmres", "ksp_max_it": "5", "ksp_rtol": "1e-2", "pc_type": "ilu"}
VARIANTS = [("{base} as is", {}), ("actin by LU", {"actin": LU}), ("integrin by LU", {"integrin": LU}),
            ("flow by LU", {"flow": LU}), ("myosin by LU", {"myosin": LU}), ("edge by LU", {"edge": LU}),
            ("all blocks LU", {s: LU for s in ("actin", "integrin", "flow", "myosin", "edge")}),
            ("integrin ILU(1)", {"integrin": ILU1}), ("integrin ILU(2)", {"integrin": ILU2}),
            ("integrin GAMG (threshold 0.05, SOR)", {"integrin": GAMGT}),
            ("integrin GMRES(5 its, 1e-2) + ILU(0)", {"integrin": GMRES_ILU})]


def solve(dae, J, b, petsc, hook, exact=()):
    """Outer FGMRES iterations with the base preconditioner, the blocks in ``exact``
    (split -> options) replaced."""
    if isinstance(exact, (tuple, list)):
        exact = {s: LU for s in exact}
    ksp = PETSc.KSP().create(comm=J.getComm())
    pre = f"outer{len(_PREFIXES)}_"
    _PREFIXES.append(pre)
    ksp.setOptionsPrefix(pre)
    ksp.setOperators(J)
    opts, splits = solvers.expand("fieldsplit_symmetric", solvers.group_kinds(*solvers.declarations(dae)),
                                  J.getComm().getSize(), rtol=solvers.RTOL_SYMMETRIC_TS, ordering="qmd")
    db = PETSc.Options(pre)
    for k, v in opts.items():
        db.setValue(k, v)
    for k, v in petsc.items():
        db.setValue(k, v)
    for s, o in exact.items():
        for k, v in o.items():
            db.setValue(f"fieldsplit_{s}_{k}", v)
    ksp.setType("fgmres")
    ksp.getPC().setType("fieldsplit")
    ises = dict(solvers.split_ises(dae))
    ksp.getPC().setFieldSplitIS(*[(n, ises[n]) for n, _ in splits])
    ksp.setFromOptions()
    x = b.duplicate()
    ksp.setUp()
    if hook and "flow" not in exact:       # (a flow block by LU keeps its LU)
        fs = bp.FlowSchur(dae, **hook)
        fs._X = None
        X = dae.createGlobalVec()
        dae.initial_state(X)
        fs._X = X
        fs(ksp, b, x)
    c0 = time.process_time()
    ksp.solve(b, x)
    its, reason = ksp.getIterationNumber(), ksp.getConvergedReason()
    ksp.destroy()
    return its, reason, time.process_time() - c0


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--grids", default="32x64,64x128")
    ap.add_argument("--minutes", type=float, default=0.5)
    ap.add_argument("--base", default="rec")
    ap.add_argument("--variants", default="", help="comma-separated indices into VARIANTS (default: all)")
    a = ap.parse_args(argv)
    grids = [tuple(map(int, g.split("x"))) for g in a.grids.split(",")]
    cmd = "benchmarks/bench_outer2d.py " + " ".join(argv if argv is not None else sys.argv[1:])
    print(study.header("2-D: which block's solve the outer iterations pay for", ".venv/bin/python " + cmd.strip()))
    rows = []
    for nr, nphi in grids:
        dae, keep, st, petsc, hook = capture(nr, nphi, a.minutes, a.base)
        print(f"  {nr}x{nphi}: run of {a.minutes:g} min, {st['steps']} steps, FGMRES/Newton "
              f"{st['linear_its'] / max(st['newton_its'], 1):.1f}; the system at t = {keep['t']:.3f} min", flush=True)
        chosen = [VARIANTS[int(i)] for i in a.variants.split(",")] if a.variants else VARIANTS
        for label, exact in chosen:
            label = label.format(base=a.base)
            its, reason, cpu = solve(dae, keep["J"], keep["b"], petsc, hook, exact)
            rows.append([f"{nr}x{nphi}", label, its if reason > 0 else f"{its} (reason {reason})", f"{cpu:.1f}"])
            print(f"    {label:22s} FGMRES its {its:4d} (reason {reason}) CPU {cpu:.1f} s", flush=True)
    print()
    print(study.md_table(["grid", "variant", "outer FGMRES its to 1e-5", "CPU [s]"], rows))
    print(f"\nLoad average at the end {study.load()}.")


if __name__ == "__main__":
    main()
