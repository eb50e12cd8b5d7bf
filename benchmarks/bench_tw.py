"""Cost of the 2-D travelling-wave solves (petsccell/travelling.py), measured side by side
in one process: a wave from a good guess on 32 x 64 and 64 x 128 (Keller-Segel cell; the
2-D cell on 32 x 64 when -cell model is given a wave state), the cost of one Newton step
split into residual, exact Jacobian (Duals + COO), LU factorization and solve for the
linear solvers MUMPS and PETSc's own LU (qmd, nd) on the same matrix, and a 20-point branch.

    OMP_NUM_THREADS=1 .venv/bin/python benchmarks/bench_tw.py [--grids 32x64,64x128] [--branch]

Prints a markdown table (the numbers of benchmarks/README.md, "2-D travelling waves").
Steady problems only (no time integration)."""
from __future__ import annotations

import argparse
import sys
import time

import petsc4py

petsc4py.init([sys.argv[0]])
import numpy as np  # noqa: E402
from petsc4py import PETSc  # noqa: E402

from petsccell import keller_segel as ks  # noqa: E402
from petsccell import params  # noqa: E402
from petsccell.branches2d import read_wave  # noqa: E402
from petsccell.travelling import (WaveDAE, WaveSolver, locate_crossing, radial_solver, transfer,  # noqa: E402,F401
                                  wave_start)


def ks_wave(Nr, Nphi, V=0.1):
    """A KS wave at speed V (found once, untimed) and its solver."""
    al = ks.critical_activity(1.0, 0.1)
    P = params.build({"model": "keller_segel", "Nr": Nr, "Nphi": Nphi, "ks_P": 0.97 * al, "ks_frame_relax": 1.0})
    S, X = radial_solver(ks.KellerSegelCell(P), "ks_P")
    p = S.classify(S.solve(X))
    S.set_param(1.06 * p.lam)
    q = S.classify(S.solve(p.X.copy()))
    lc, pc, vec, slope = locate_crossing(S, p, q)
    SW, first = wave_start(S.m.model, pc.X, S.m, S._transient_model(), vec, lc, "ks_P", [0.5 * V, V])
    return SW, first[-1], lc


def file_wave(path, i, opts):
    """The wave state i of a `petsccell continue` branch file and its solver (the options
    that built the branch)."""
    from petsccell.models import MODELS
    name, lam, fn, gn = read_wave(path, i)
    P = params.from_tokens(list(opts) + [f"-cell_{name}", repr(lam)])
    w = WaveDAE(MODELS[P.model](P), PETSc.COMM_SELF, rotation=True)
    X = w.createGlobalVec()
    w.scatter(fn, gn, X)
    w.set_targets(X)
    SW = WaveSolver(w, param=name)
    q = SW.solve(X)
    return SW, q


def _phi_interp(a, n_to):
    """Trigonometric interpolation of (..., N) cell-centred values in phi to n_to centres."""
    N = a.shape[-1]
    F = np.fft.rfft(a, axis=-1) / N
    k = np.arange(F.shape[-1])
    w = np.where((k == 0) | ((N % 2 == 0) & (k == N // 2)), 1.0, 2.0)
    phi = (np.arange(n_to) + 0.5) * 2 * np.pi / n_to - np.pi / N
    E = np.exp(1j * np.outer(k, phi))
    return np.real(np.tensordot(F * w, E, axes=([-1], [0])))


def refined_wave(path, i, opts, factor=2):
    """The wave state i of a branch file interpolated to a grid refined by ``factor`` in both
    directions (phi: trigonometric, rho: linear in the cell centres, extrapolated), solved
    there at the same parameter: returns (seconds, Newton its, speed coarse, speed fine, unknowns)."""
    from petsccell.models import MODELS
    name, lam, fn, gn = read_wave(path, i)
    Nr, Nphi = fn["S"].shape
    rc = (np.arange(Nr) + 0.5) / Nr
    rf = (np.arange(factor * Nr) + 0.5) / (factor * Nr)
    out = {}
    for k, a in fn.items():
        b = _phi_interp(a, factor * Nphi)
        if k == "S":
            out[k] = np.broadcast_to(b[-1], (factor * Nr, factor * Nphi)).copy()
        elif k == "pb":
            out[k] = np.zeros((factor * Nr, factor * Nphi))
            out[k][-1] = b[-1]
        else:
            c = np.empty((factor * Nr, factor * Nphi))
            for j in range(factor * Nphi):
                c[:, j] = np.interp(rf, rc, b[:, j])
                lo, hi = rf < rc[0], rf > rc[-1]
                c[lo, j] = b[0, j] + (rf[lo] - rc[0]) * (b[1, j] - b[0, j]) / (rc[1] - rc[0])
                c[hi, j] = b[-1, j] + (rf[hi] - rc[-1]) * (b[-1, j] - b[-2, j]) / (rc[-1] - rc[-2])
            out[k] = c
    P = params.from_tokens(list(opts) + [f"-cell_{name}", repr(lam), "-cell_Nr", str(factor * Nr),
                                         "-cell_Nphi", str(factor * Nphi)])
    w = WaveDAE(MODELS[P.model](P), PETSc.COMM_SELF, rotation=True)
    X = w.createGlobalVec()
    w.scatter(out, gn, X)
    w.set_targets(X)
    SW = WaveSolver(w, param=name)
    t0 = time.perf_counter()
    q = SW.solve(X)
    return time.perf_counter() - t0, q.newton_its, float(np.hypot(gn["V_x"], gn["V_y"])), q.value, w.ntot


def newton_step_costs(SW, X, solver):
    """(residual, Jacobian, factorization, solve) seconds of one Newton step at X with the
    linear solver ('mumps', 'petsc-qmd', 'petsc-nd'), and the factor's nonzeros if known."""
    F = SW.F
    t0 = time.perf_counter()
    SW.residual(X, F)
    t1 = time.perf_counter()
    SW.m.eval_jacobian(0.0, X, SW.Xd, 0.0, SW.J)
    t2 = time.perf_counter()
    ksp = PETSc.KSP().create(comm=SW.m.comm)
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType("lu")
    if solver == "mumps":
        pc.setFactorSolverType("mumps")
    else:
        pc.setFactorSolverType("petsc")
        pc.setFactorOrdering(solver.split("-")[1])
        pc.setFactorShift(shift_type=PETSc.Mat.FactorShiftType.NONZERO, amount=1e-12)
        PETSc.Options().setValue("pc_factor_nonzeros_along_diagonal", "1e-10")
        ksp.setOptionsPrefix("")
        pc.setFromOptions()
    ksp.setOperators(SW.J)
    t3 = time.perf_counter()
    ksp.setUp()
    t4 = time.perf_counter()
    dX = X.duplicate()
    ksp.solve(F, dX)
    t5 = time.perf_counter()
    r = F.duplicate()
    SW.J.mult(dX, r)
    r.axpy(-1.0, F)
    rel = r.norm() / F.norm()
    nnz = None
    try:
        nnz = int(pc.getFactorMatrix().getInfo()["nz_used"])
    except Exception:  # noqa: BLE001
        pass
    for o in (ksp, dX, r):
        o.destroy()
    return t1 - t0, t2 - t1, t4 - t3, t5 - t4, nnz, rel


def eig_compare(SW, q, k=8):
    """The rightmost eigenvalues of the transient DAE at the wave q: the hand-written
    shift-invert Arnoldi (``stability.rightmost_eigenvalues``, sigma = 0.05, 80 vectors,
    MUMPS) against SLEPc (Krylov-Schur, shift-and-invert at the same sigma, MUMPS) on the
    same matrices; prints the eigenvalues and the seconds of each (one process, in turn).
    Both factor by MUMPS (the hand-written one as ``travelling.spectrum`` does, ``use_mumps``:
    without it the 1-rank default, PETSc's own LU in the qmd order, made the hand-written one
    8x slower than SLEPc on Keller-Segel 64 x 128: benchmarks/README.md, "SLEPc")."""
    from petsccell.stability import rightmost_eigenvalues
    from petsccell.travelling import use_mumps
    tm = SW._transient_model()
    tm.set_param(SW.param, q.lam)
    Xt = transfer(SW.m, q.X, tm)
    t0 = time.perf_counter()
    with use_mumps("eig_"):
        lam = rightmost_eigenvalues(tm, Xt, k=k, m=80, ritz_tol=1e-6)
    t_own = time.perf_counter() - t0
    try:
        import slepc4py
        slepc4py.init([sys.argv[0]])
        from slepc4py import SLEPc
    except ImportError:
        print(f"eigenvalues (hand-written Arnoldi, {t_own:.2f} s): {np.round(lam[:k], 6)}; slepc4py not installed")
        return
    t0 = time.perf_counter()
    Xd = Xt.duplicate()
    Xd.set(0.0)
    J0, J1 = tm.jacobian_duplicate(), tm.jacobian_duplicate()
    tm.eval_jacobian(0.0, Xt, Xd, 0.0, J0)
    tm.eval_jacobian(0.0, Xt, Xd, 1.0, J1)
    B = J1.copy()
    B.axpy(-1.0, J0)
    A = J0.copy()
    A.scale(-1.0)                          # lambda B x = -J0 x
    eps = SLEPc.EPS().create(comm=tm.comm)
    eps.setOperators(A, B)
    eps.setProblemType(SLEPc.EPS.ProblemType.GNHEP)
    eps.setDimensions(k, 80)
    eps.setTarget(0.05)
    eps.setWhichEigenpairs(SLEPc.EPS.Which.TARGET_MAGNITUDE)
    st = eps.getST()
    st.setType(SLEPc.ST.Type.SINVERT)
    st.setShift(0.05)
    ksp = st.getKSP()
    ksp.setType("preonly")
    ksp.getPC().setType("lu")
    ksp.getPC().setFactorSolverType("mumps")
    eps.setTolerances(1e-10, 500)
    eps.solve()
    nc = eps.getConverged()
    ev = np.array([eps.getEigenvalue(i) for i in range(nc)])
    ev = ev[np.argsort(-ev.real)]
    t_sl = time.perf_counter() - t0
    print(f"eigenvalues, hand-written Arnoldi ({t_own:.2f} s incl. Jacobians and LU): {np.round(lam[:k].real, 6)}")
    print(f"eigenvalues, SLEPc Krylov-Schur ({t_sl:.2f} s incl. Jacobians and LU, {nc} converged, "
          f"{eps.getIterationNumber()} restarts): {np.round(ev[:k].real, 6)}")


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--grids", default="32x64,64x128")
    ap.add_argument("--branch", action="store_true", help="also a 20-point branch on 32 x 64")
    ap.add_argument("--file", default="", help="a branch file (petsccell continue): bench its wave --index")
    ap.add_argument("--index", type=int, default=-1)
    ap.add_argument("--dv", type=float, default=1.05, help="the good guess: the wave at speed V, solved at dv V")
    ap.add_argument("--opts", default="", help="the options that built the branch file (one string)")
    ap.add_argument("--eigs", action="store_true", help="also the rightmost eigenvalues: Arnoldi against SLEPc")
    ap.add_argument("--refine", action="store_true", help="the --file wave interpolated to the grid refined 2x, solved")
    a = ap.parse_args()
    print("| grid | unknowns | J nonzeros | wave from a good guess [s] (Newton its) | solver | residual [s] | "
          "Jacobian [s] | LU factorization [s] | solve [s] | factor nonzeros | rel. residual |")
    print("|---|---|---|---|---|---|---|---|---|---|---|")
    if a.refine:
        dt, its, v0, v1, n = refined_wave(a.file, a.index, a.opts.split())
        print(f"wave of {a.file} [{a.index}] interpolated to the grid refined 2x ({n} unknowns) and solved there: "
              f"{dt:.1f} s, {its} Newton iterations, |V| {v0:.6f} -> {v1:.6f}")
        return
    jobs = [("file", None)] if a.file else [("ks", g) for g in a.grids.split(",")]
    for kind, gr in jobs:
        if kind == "file":
            SW, q = file_wave(a.file, a.index, a.opts.split())
            Nr, Nphi = SW.m.layout.shape
        else:
            Nr, Nphi = (int(x) for x in gr.split("x"))
            SW, q, lc = ks_wave(Nr, Nphi)
        # the good guess: the wave at V for the wave at dv V (the speed held)
        Y = q.X.copy()
        t0 = time.perf_counter()
        q2 = SW.solve_at_speed(Y, a.dv * q.value)
        tw = time.perf_counter() - t0
        info = SW.J.getInfo()
        for solver in ("mumps", "petsc-qmd", "petsc-nd"):
            res, jac, fac, sol, nnz, rel = newton_step_costs(SW, q2.X, solver)
            print(f"| {SW.m.model.name} {Nr}x{Nphi} | {SW.m.ntot} | {int(info['nz_used'])} | {tw:.2f} ({q2.newton_its}) | {solver} | "
                  f"{res:.3f} | {jac:.3f} | {fac:.2f} | {sol:.3f} | {nnz or '-'} | {rel:.1e} |")
            sys.stdout.flush()
        if a.eigs:
            eig_compare(SW, q2)
    if a.branch:
        SW, q, lc = ks_wave(32, 64, V=0.04)
        t0 = time.perf_counter()
        pts = SW.arclength(q.X, 2.0, ds=0.05, ds_max=0.1, max_points=20, stability=True, on_stall="stop")
        dt = time.perf_counter() - t0
        print(f"\n20-point branch (Keller-Segel 32x64, from the wave at V = 0.04, pseudo-arclength in ks_P with "
              f"the classification of every point): {len(pts)} points, {SW.counters['newton']} Newton "
              f"iterations, {dt:.1f} s; speeds {pts[0].value:.3f} .. {pts[-1].value:.3f}")


if __name__ == "__main__":
    main()
