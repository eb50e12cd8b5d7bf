"""Which block of the 2-D cell's Jacobian needs a better solver: GMRES iterations of each
field-group block (actin | integrin | flow | myosin | edge) alone, with candidate
preconditioners, on growing grids (issue 16, item 3).

    .venv/bin/python benchmarks/bench_blocks2d.py [--quick] [--grids 32x64,64x128,128x256] [--dt 0.02]

For each grid: the DAE of options/cell2d.opts at its consistent initial state, the Jacobian
J = dF/dU + shift dF/dUdot with the shift of a BDF2 step of dt (default 0.02 min, the
experiment's typical step), each diagonal block A_ii = J[is_i, is_i] (the blocks the
symmetric block Gauss-Seidel of -cell_solver fieldsplit_symmetric inverts), and a random
right-hand side: GMRES(100) iterations to a relative residual of 1e-6 with each candidate
preconditioner (ILU(0), ILU(1), GAMG, LU (1 iteration), for the flow block also its Schur
complement u | p with GAMG + rigid-body modes on u).  An iteration count that grows with the
grid marks the block that makes the outer FGMRES iterations grow.  With LU on every block
the outer iteration needs 2.0 iterations per Newton step (bench_pc2d, sym-allLU): the block
coupling is not the problem, the block solves are.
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

import numpy as np  # noqa: E402

from petsccell import study  # noqa: E402

PETSc = study.init()
from petsccell import params, solvers  # noqa: E402
from petsccell.dae import make  # noqa: E402

CANDIDATES = {"ilu0": {"pc_type": "ilu"}, "ilu1": {"pc_type": "ilu", "pc_factor_levels": "1"},
              "gamg": {"pc_type": "gamg"}, "lu": {"pc_type": "lu", "pc_factor_mat_ordering_type": "qmd",
                                                  "pc_factor_nonzeros_along_diagonal": "1e-10"}}


def block_its(A, b, opts, prefix, rtol=1e-6, max_it=400, nns=None):
    ksp = PETSc.KSP().create(comm=A.getComm())
    ksp.setOptionsPrefix(prefix)
    db = PETSc.Options(prefix)
    for k, v in dict(ksp_type="gmres", ksp_gmres_restart="100", **opts).items():
        db.setValue(k, v)
    ksp.setOperators(A)
    ksp.setTolerances(rtol=rtol, atol=1e-50, max_it=max_it)
    if nns is not None:
        A.setNearNullSpace(nns)
    ksp.setFromOptions()
    x = b.duplicate()
    c0 = time.process_time()
    try:
        ksp.solve(b, x)
        its, reason = ksp.getIterationNumber(), ksp.getConvergedReason()
    except PETSc.Error as e:
        its, reason = -1, getattr(e, "ierr", -1)
    cpu = time.process_time() - c0
    ksp.destroy()
    return its, reason, cpu


def rigid_body_modes(dae, X, iu_global, comm):
    """(v_x, v_y) translations and rotation at the points' positions, in the velocity
    sub-block's numbering (interleaved by point, sorted global index)."""
    L = dae.layout
    U = dae.state(X)
    S = np.asarray(U.C("S"))
    rho = (L.index[0] + 0.5) / L.shape[0]
    phi = (L.index[1] + 0.5) * 2 * np.pi / L.shape[1]
    R = np.sqrt(2.0 * np.maximum(S, 0.0))
    x, y = (rho * R * np.cos(phi)).ravel(), (rho * R * np.sin(phi)).ravel()
    g = L.point_gidx(0).ravel()
    order = np.argsort(g)
    x, y = x[order], y[order]
    vecs = []
    for mode in range(3):
        a = np.zeros((len(g), 2))
        if mode < 2:
            a[:, mode] = 1.0
        else:
            a[:, 0], a[:, 1] = -y, x
        v = PETSc.Vec().createMPI((2 * len(g), PETSc.DECIDE), bsize=2, comm=comm)
        v.setArray(a.ravel())
        vecs.append(v)
    for i in range(3):
        for j in range(i):
            vecs[i].axpy(-vecs[i].dot(vecs[j]), vecs[j])
        vecs[i].normalize()
    return PETSc.NullSpace().create(constant=False, vectors=vecs, comm=comm)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--quick", action="store_true", help="grids 32x64, 64x128")
    ap.add_argument("--grids", default="")
    ap.add_argument("--dt", type=float, default=0.02)
    a = ap.parse_args(argv)
    grids = ([tuple(map(int, g.split("x"))) for g in a.grids.split(",")] if a.grids else
             ([(32, 64), (64, 128)] if a.quick else [(32, 64), (64, 128), (128, 256)]))
    shift = 1.5 / a.dt
    cmd = "benchmarks/bench_blocks2d.py " + " ".join(argv if argv is not None else sys.argv[1:])
    print(study.header("2-D Jacobian blocks: GMRES iterations per block and preconditioner",
                       ".venv/bin/python " + cmd.strip()))
    print(f"J = dF/dU + {shift:g} dF/dUdot (BDF2, dt = {a.dt:g} min) at the consistent initial state of "
          f"options/cell2d.opts; GMRES(100) to 1e-6 relative on a random right-hand side.\n", flush=True)
    rows = []
    comm = PETSc.COMM_WORLD
    for nr, nphi in grids:
        P = params.from_options_file(os.path.join(study.ROOT, "options", "cell2d.opts"),
                                     ["-cell_Nr", str(nr), "-cell_Nphi", str(nphi), "-cell_progress", "0"])
        dae = make(P, comm)
        X = dae.createGlobalVec()
        dae.initial_state(X)
        dae.solve_algebraic(0.0, X)
        Xd = X.duplicate()
        Xd.set(0.0)
        J = dae.jacobian_duplicate()
        dae.eval_jacobian(0.0, X, Xd, shift, J)
        ises = dict(solvers.split_ises(dae))
        rng = np.random.default_rng(1)
        for name, iset in ises.items():
            A = J.createSubMatrix(iset, iset)
            b = A.createVecLeft()
            b.setArray(rng.normal(size=b.getLocalSize()))
            res = {}
            for cname, opts in CANDIDATES.items():
                res[cname] = block_its(A, b, opts, f"blk_{name}_{cname}_")
            if name == "flow":
                flow = iset.getIndices()
                fi, dof = dae.fidx, dae.dof
                grid_e = flow < dae.nda
                vel = np.zeros(len(flow), dtype=bool)
                vel[grid_e] = np.isin(flow[grid_e] % dof, [fi["v_x"], fi["v_y"]])
                iu = PETSc.IS().createGeneral(np.flatnonzero(vel).astype(PETSc.IntType), comm=comm)
                ip = PETSc.IS().createGeneral(np.flatnonzero(~vel).astype(PETSc.IntType), comm=comm)
                Au = A.createSubMatrix(iu, iu)
                bu = Au.createVecLeft()
                bu.setArray(rng.normal(size=bu.getLocalSize()))
                ns = rigid_body_modes(dae, X, iu, comm)
                res["u-block gamg"] = block_its(Au, bu, CANDIDATES["gamg"], "blk_u_gamg_")
                res["u-block gamg+RBM"] = block_its(Au, bu, CANDIDATES["gamg"], "blk_u_gamgns_", nns=ns)
                res["u-block ilu0"] = block_its(Au, bu, CANDIDATES["ilu0"], "blk_u_ilu_")
                for label, popts in (("schur(u gamg+RBM, S lu)", {"fieldsplit_p_pc_type": "lu"}),
                                     ("schur(u gamg+RBM, S gamg)", {"fieldsplit_p_pc_type": "gamg"}),
                                     ("schur(u gamg+RBM, S ilu0)", {"fieldsplit_p_pc_type": "ilu"})):
                    pre = f"blk_fs_{len(res)}_"
                    db = PETSc.Options(pre)
                    for k, v in {"pc_type": "fieldsplit", "pc_fieldsplit_type": "schur",
                                 "pc_fieldsplit_schur_fact_type": "full", "pc_fieldsplit_schur_precondition": "selfp",
                                 "fieldsplit_u_ksp_type": "preonly", "fieldsplit_u_pc_type": "gamg",
                                 "fieldsplit_p_ksp_type": "preonly", **popts}.items():
                        db.setValue(k, v)
                    ksp = PETSc.KSP().create(comm=comm)
                    ksp.setOptionsPrefix(pre)
                    ksp.setType("fgmres")
                    ksp.setGMRESRestart(100)
                    ksp.setOperators(A)
                    ksp.setTolerances(rtol=1e-6, atol=1e-50, max_it=400)
                    iu.compose("nearnullspace", ns)
                    ksp.getPC().setType("fieldsplit")
                    ksp.getPC().setFieldSplitIS(("u", iu), ("p", ip))
                    ksp.setFromOptions()
                    x = b.duplicate()
                    c0 = time.process_time()
                    try:
                        ksp.solve(b, x)
                        res[label] = (ksp.getIterationNumber(), ksp.getConvergedReason(), time.process_time() - c0)
                    except PETSc.Error as e:
                        res[label] = (-1, getattr(e, "ierr", -1), time.process_time() - c0)
                    ksp.destroy()
            for cname, (its, reason, cpu) in res.items():
                rows.append([f"{nr}x{nphi}", name, A.getSize()[0], cname,
                             its if reason > 0 else f"{its} (reason {reason})", f"{cpu:.2f}"])
                print(f"  {nr}x{nphi} {name:9s} n={A.getSize()[0]:7d} {cname:26s} its {its:4d} reason {reason:3d} "
                      f"CPU {cpu:.2f} s", flush=True)
    print()
    print(study.md_table(["grid", "block", "rows", "preconditioner", "GMRES its to 1e-6", "CPU [s]"], rows))
    print(f"\nLoad average at the end {study.load()}.")


if __name__ == "__main__":
    main()
