"""Linear stability of a steady state of a DAE (``petsccell.dae.DAE``).

The DAE F(t, U, U') = 0 is semi-explicit index 1: differential unknowns d (fields of kind
"differential") with F_d = B_dd U_d' + f_d(U), algebraic unknowns a (fields of kind
"algebraic", the global unknowns, and the identity rows of unused slots) with 0 = f_a(U).  Linearizing about a steady state X,
eliminating the algebraic unknowns (J_aa invertible for index 1) gives

    B_dd x' = -S x,    S = J_dd - J_da J_aa^{-1} J_ad,

so the growth rates are the eigenvalues lambda of  lambda B_dd x = -S x.  B_dd = dF_d/dU_d'
is diagonal here (the row scales), so this is the ordinary eigenproblem of -B_dd^{-1} S.

J_U = dF/dU is the model's analytic Jacobian at shift 0 and J_U' = J(shift 1) - J(shift 0);
rows whose J_U' row is entirely zero are treated as algebraic (this catches the inert rows,
whose J_U row is the identity).

Note: the simplified model's Bell factors use |F_c|, which is not differentiable at F_c = 0;
the analytic Jacobian takes sign(0) = 0 there (the homogeneous state has F_c = 0).
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from . import solvers
from .fdcheck import dense_on_zero, gather_on_zero


def _jacobians(model, X, t=0.0):
    """Dense J_U = dF/dU and J_Udot = dF/dU' at the steady state X (Xdot = 0)."""
    if model.size != 1:
        raise ValueError("leading_eigenvalues needs a one-rank model (comm = COMM_SELF)")
    Xd = X.duplicate()
    Xd.set(0.0)
    J0 = model.jacobian_duplicate()
    J1 = model.jacobian_duplicate()
    model.eval_jacobian(t, X, Xd, 0.0, J0)
    model.eval_jacobian(t, X, Xd, 1.0, J1)
    A = dense_on_zero(J0)
    B = dense_on_zero(J1) - A
    J0.destroy()
    J1.destroy()
    Xd.destroy()
    return A, B


def index_sets(model, B):
    """(differential, algebraic) index arrays of the global unknowns.

    Differential: entries of fields of kind "differential" whose J_Udot row is nonzero;
    algebraic: everything else (algebraic fields, globals, inert rows)."""
    X = model.createGlobalVec()
    X.getArray()[:] = model.layout.kind_mask(model.fields, model.globals, "differential")
    diff = gather_on_zero(X) > 0.5
    X.destroy()
    nonzero_row = np.any(B != 0.0, axis=1)
    diff &= nonzero_row
    return np.flatnonzero(diff), np.flatnonzero(~diff)


def reduced_operator(model, X, t=0.0):
    """The matrix M = -B_dd^{-1} S of the reduced ODE x' = M x (dense) and the index sets.
    Returns (M, d, a)."""
    A, B = _jacobians(model, X, t)
    d, a = index_sets(model, B)
    Bdd = B[np.ix_(d, d)]
    bdiag = np.diag(Bdd).copy()
    off = Bdd - np.diag(bdiag)
    if np.max(np.abs(off), initial=0.0) > 1e-12 * np.max(np.abs(bdiag)):
        raise ValueError("dF/dU' restricted to the differential unknowns is not diagonal")
    if np.any(B[np.ix_(a, np.arange(model.ntot))] != 0.0):
        raise ValueError("an algebraic row depends on U'")
    Jdd, Jda = A[np.ix_(d, d)], A[np.ix_(d, a)]
    Jad, Jaa = A[np.ix_(a, d)], A[np.ix_(a, a)]
    S = Jdd - Jda @ np.linalg.solve(Jaa, Jad)
    M = -S / bdiag[:, None]
    return M, d, a


def leading_eigenvalues(model, X, k=6, t=0.0, vectors=False):
    """The k eigenvalues of largest real part (largest first) of the linearization of the
    1-rank ``model`` about the steady state ``X``: lambda B_dd x = -S x.

    With vectors=True also returns their eigenvectors over the differential unknowns (by
    inverse iteration, columns normalized to unit 2-norm) and the differential index set:
    (lam, V, d)."""
    M, d, _ = reduced_operator(model, X, t)
    lam = np.linalg.eigvals(M)
    lam = lam[np.argsort(-lam.real)][:k]
    if not vectors:
        return lam
    V = np.column_stack([eigenvector(M, z) for z in lam]) if len(lam) else np.zeros((len(d), 0))
    return lam, V, d


def eigenvector(M, lam, its=3):
    """Eigenvector of M for the (computed) eigenvalue lam by shifted inverse iteration."""
    n = M.shape[0]
    scale = max(np.max(np.abs(M)), 1e-300)
    shift = lam + 1e-10 * scale * (1 + 1j if np.iscomplexobj(lam) or np.iscomplex(lam) else 1)
    A = M - shift * np.eye(n)
    x = np.ones(n, dtype=complex if np.iscomplex(lam) else float)
    x = x + 0.1 * np.sin(np.arange(n))          # generic start vector
    for _ in range(its):
        x = np.linalg.solve(A, x)
        x = x / np.linalg.norm(x)
    return x


def homogeneous_state(model):
    """The homogeneous equilibrium of a model built with perturb_amp = 0, with the algebraic
    unknowns made consistent (a global PETSc vector)."""
    X = model.createGlobalVec()
    model.initial_state(X)
    model.solve_algebraic(0.0, X)
    return X


__all__ = ["leading_eigenvalues", "reduced_operator", "index_sets", "homogeneous_state",
           "rightmost_eigenvalues", "mode_parity"]


def rightmost_eigenvalues(model, X, k=6, sigma=0.05, m=60, t=0.0, seed=0, vectors=False, start=None,
                          ritz_tol=None):
    """The eigenvalues of the pencil  lambda J_U' x = -J_U x  nearest the shift ``sigma``
    [1/min] (by default just right of the growth rates of interest, so these are the
    rightmost ones), by shift-invert Arnoldi with the sparse LU of J_U + sigma J_U':

        (J_U + sigma J_U')^{-1} J_U' x = nu x,   lambda = sigma - 1/nu,

    the algebraic (infinite) eigenvalues map to nu = 0.  Works on any number of ranks
    (PETSc vectors, redundant LU in parallel); m Krylov vectors.  Returns the k values of
    largest real part (largest first).  ``start``: the Krylov start vector (default random;
    a vector of an invariant subspace, e.g. one angular mode of a radial state, keeps the
    iteration in it).  ``ritz_tol``: keep only the Ritz pairs whose residual estimate
    |h_{k+1,k} y_k| is below ritz_tol |nu| (an unconverged Ritz value nu ~ 0 maps to a
    spurious large lambda; default: keep all)."""
    Xd = X.duplicate()
    Xd.set(0.0)
    J0 = model.jacobian_duplicate()
    J1 = model.jacobian_duplicate()
    Js = model.jacobian_duplicate()
    model.eval_jacobian(t, X, Xd, 0.0, J0)
    model.eval_jacobian(t, X, Xd, 1.0, J1)
    model.eval_jacobian(t, X, Xd, sigma, Js)
    ksp = PETSc.KSP().create(comm=model.comm)
    ksp.setOptionsPrefix("eig_")
    options = solvers.configure(ksp, model)
    ksp.setOperators(Js)
    with options:
        ksp.setFromOptions()
        vals = shift_invert_arnoldi(model, X, ksp, J0, J1, k, sigma, m, seed, vectors, start, ritz_tol)
    for obj in (J0, J1, Js, Xd, ksp):
        obj.destroy()
    return vals


def shift_invert_arnoldi(model, X, ksp, J0, J1, k, sigma, m, seed, vectors, start=None, ritz_tol=None,
                         project=None, zero_tol=1e-12):
    """Shift-invert Arnoldi with the set-up ``ksp`` (of J_U + sigma J_U'), J0 = J_U and
    J1 = J_U + J_U'.  ``project(a, b)``: b = P a, applied to every Krylov vector (e.g. onto one
    angular mode, ``travelling.mode_project``); Ritz values |nu| below zero_tol max|nu| are
    the infinite (algebraic) eigenvalues and those polluted by them, dropped."""
    n = X.getSize()
    m = min(m, n - 1)
    V = [X.duplicate() for _ in range(m + 1)]
    H = np.zeros((m + 1, m))
    rnd = PETSc.Random().create(comm=model.comm)
    rnd.setSeed(seed + 12345)
    V[0].setRandom(rnd)
    if start is not None:
        start.copy(V[0])
    w, t1, t2 = X.duplicate(), X.duplicate(), X.duplicate()

    def apply_B(x, out):                 # out = (J1 - J0) x
        J1.mult(x, t1)
        J0.mult(x, t2)
        t1.axpy(-1.0, t2)
        t1.copy(out)

    def op(x, out):                      # out = [P] (J0 + sigma B)^{-1} B x (out may be x)
        apply_B(x, w)
        if project is None:
            ksp.solve(w, out)
        else:
            ksp.solve(w, t2)
            project(t2, out)

    # start in the range of T (removes the components along the infinite eigenvectors)
    op(V[0], V[0])
    V[0].scale(1.0 / V[0].norm())
    kk = m
    for j in range(m):
        op(V[j], V[j + 1])
        for _ in range(2):               # classical Gram-Schmidt, twice
            for i in range(j + 1):
                hij = V[j + 1].dot(V[i])
                H[i, j] += hij
                V[j + 1].axpy(-hij, V[i])
        H[j + 1, j] = V[j + 1].norm()
        if H[j + 1, j] < 1e-14 * max(1.0, abs(H[: j + 1, j]).max()):
            kk = j + 1
            break
        V[j + 1].scale(1.0 / H[j + 1, j])
    nu, Y = np.linalg.eig(H[:kk, :kk])
    keep = np.abs(nu) > zero_tol * max(np.abs(nu).max(), 1e-300)
    if ritz_tol is not None and kk == m:
        keep &= np.abs(H[kk, kk - 1] * Y[kk - 1, :]) < ritz_tol * np.abs(nu)
    nu, Y = nu[keep], Y[:, keep]
    lam = sigma - 1.0 / nu
    order = np.argsort(-lam.real)[:k]
    out = lam[order]
    vecs = None
    if vectors:                        # Ritz vectors (real and imaginary parts) as PETSc Vecs
        vecs = []
        for c in order:
            re, im = X.duplicate(), X.duplicate()
            re.set(0.0)
            im.set(0.0)
            for i in range(kk):
                re.axpy(Y[i, c].real, V[i])
                im.axpy(Y[i, c].imag, V[i])
            vecs.append((re, im))
    for obj in V + [w, t1, t2, rnd]:
        obj.destroy()
    return (out, vecs) if vectors else out


def mode_parity(model, vec):
    """The model's symmetry class of a (real) mode ``vec`` of the DAE ``model``
    (``Model.mode_parity`` on its natural-order fields; 1-D: 'odd'/'even' under the
    mirror y -> L - y, with the ratio of the smaller to the larger part), or None if the
    model has no symmetry to test.  Collective."""
    data = model.gather(vec)
    out = None
    if data is not None and hasattr(model.model, "mode_parity"):
        out = model.model.mode_parity(data[0])
    return model.mpi.bcast(out, root=0) if model.size > 1 else out
