r"""The 2-D free-boundary cell on the polar map (Sec. 4.1 of the paper), its Hele-Shaw
verification model, and array-level tools (residual, exact Jacobian, a small BDF
integrator, linear modes) over natural-order arrays for tests and analysis.

The geometry and the finite-volume operators are in ``petsccell.polar``; its header
states the map, the edge unknown S = R^2/2 and the discretization.
"""
from __future__ import annotations

import numpy as np

from . import ad
from .ad import where
from .fields import Field, Global, Observable
from .layout import ArrayState
from .model import Model
from .polar import OUTER, PolarGrid, Stencil

FRAME = (Global("V_x", "um/min", "frame velocity, x", split="frame"),
         Global("V_y", "um/min", "frame velocity, y", split="frame"))
EDGE_S = Field("S", "um^2", "edge unknown S = R^2/2 (area per radian), copied on every row",
               kind="differential", split="edge")


def frame_rows(st, G, relax, scale):
    """Per-point contributions to the two frame rows: the first moment of the discrete
    domain kept at zero at the derivative level, d/dt sum_j (R_j^3/3) c e_r(phi_j) =
    sum_j R_j S_j' c e_r(phi_j) with S_j' = G_j (the edge flux, so the rows are algebraic
    in V), plus ``relax`` times the moment itself (drift correction; c = 2 sin(dphi/2))."""
    c = 2.0 * np.sin(0.5 * st.pg.dphi)
    R = st.R(0)
    cs, sn = st.trig(0)
    g = c * R * (G + (relax / 3.0) * R * R)
    return {"V_x": where(st.edge, g * cs, 0.0) / scale, "V_y": where(st.edge, g * sn, 0.0) / scale}


# ======================================================================================
# Hele-Shaw flow with surface tension: the verification model of the geometric core
# ======================================================================================
class HeleShaw(Model):
    r"""Interior Hele-Shaw flow with surface tension on the polar map:

        Laplace p = 0 in Omega,  p = gamma kappa on the edge,  edge normal speed = -dp/dn,

    in the frame of the centroid (V_x, V_y keep the first moment at zero).  Unknowns: p
    (cells, algebraic), S (edge unknown with its copies), V_x, V_y.  The circle is steady;
    edge mode n decays at the exact rate gamma n (n^2 - 1)/R^3 (n = 1 is a translation:
    neutral).  Not a physics model: it verifies the geometry, the Laplace operator, the
    edge flux and the area invariant before the cell model uses them."""

    name = "hele_shaw"
    FIELDS = (Field("p", "Pa", "pressure", kind="algebraic", split="flow"), EDGE_S)
    GLOBALS = FRAME
    OBSERVABLES = (Observable("area", "um^2", "area of the discrete domain"),
                   Observable("centroid_x", "um", "first moment / area, x"),
                   Observable("centroid_y", "um", "first moment / area, y"))
    headline = "area"

    def __init__(self, Nr, Nphi, gamma=1.0, R0=1.0, mode=3, amp=0.0, frame_relax=0.0, shape=None):
        super().__init__(None)
        self.pg = PolarGrid(Nr, Nphi)
        self.gamma, self.R0, self.mode, self.amp = float(gamma), float(R0), int(mode), float(amp)
        self.frame_relax = float(frame_relax)
        self.shape = shape            # optional radius function R(phi) of the initial edge
        self.T = self.R0**3 / self.gamma

    def grid(self):
        return self.pg.grid()

    def field_scales(self):
        return {"p": self.gamma / self.R0, "S": 0.5 * self.R0**2, "V_x": self.R0 / self.T,
                "V_y": self.R0 / self.T}

    def initial_fields(self):
        pg = self.pg
        if self.shape is not None:
            S = pg.S_of_R(self.shape)
        else:
            S = pg.S_of_R(lambda ph: self.R0 * (1.0 + self.amp * np.cos(self.mode * ph)))
        f = {"p": np.full(pg.shape, self.gamma / self.R0), "S": np.broadcast_to(S, pg.shape).copy()}
        return f, {"V_x": 0.0, "V_y": 0.0}

    def residual(self, t, U, Ud):
        pg, sc = self.pg, self.field_scales()
        st = Stencil(pg, U, Ud)
        p = st.field("p")
        pb = lambda dj: self.gamma * st.curvature(dj)
        rows = {"p": st.diffusion(p, cb=pb) / sc["p"]}
        # edge: S' dphi = outward volume flux (-grad p . N) minus the frame's V . N
        qn = st.grad_normal(p, OUTER, pb)
        Nx, Ny = st.N(0)
        G = (-qn - (U.G("V_x") * Nx + U.G("V_y") * Ny)) / pg.dphi
        Ss = sc["S"]
        rows["S"] = where(st.edge, (st.Sdot(0) - G) * (self.T / Ss),
                          (U.C("S", (0, 0)) - U.C("S", (1, 0))) / Ss)
        grows = frame_rows(st, G, self.frame_relax, Ss * self.R0 / self.T)
        return rows, grows

    def observables(self, f, g):
        S = f["S"][-1]
        A = self.pg.area(S)
        mx, my = self.pg.moment(S)
        return {"area": A, "centroid_x": mx / A, "centroid_y": my / A}


# ======================================================================================
# array-level tools: residual, exact Jacobian, BDF, linear modes (no DMDA)
# ======================================================================================
class ArrayDAE:
    """A model's residual and exact Jacobian over natural-order arrays (every point owned,
    no PETSc DMDA): the unknown vector is the fields in (i, j, field) order followed by
    the globals.  For tests, the linear-mode analysis and small runs."""

    def __init__(self, model):
        self.model = model
        self.grid = model.grid()
        self.shape = tuple(self.grid.shape)
        self.fnames = [f.name for f in model.FIELDS]
        self.gnames = [g.name for g in model.GLOBALS]
        self.nf, self.ng = len(self.fnames), len(self.gnames)
        self.npts = int(np.prod(self.shape))
        self.nda = self.npts * self.nf
        self.n = self.nda + self.ng
        self.kind = np.array([f.kind for f in model.FIELDS])

    # ---------------------------------------------------------- vectors ----
    def pack(self, f, g):
        x = np.empty(self.n)
        x[:self.nda] = np.stack([np.broadcast_to(f[k], self.shape) for k in self.fnames], axis=-1).ravel()
        x[self.nda:] = [g[k] for k in self.gnames]
        return x

    def unpack(self, x):
        a = x[:self.nda].reshape(self.shape + (self.nf,))
        f = {k: a[..., i].copy() for i, k in enumerate(self.fnames)}
        g = {k: float(x[self.nda + i]) for i, k in enumerate(self.gnames)}
        return f, g

    def index(self, i, j, name):
        return (i * self.shape[1] + j) * self.nf + self.fnames.index(name)

    def algebraic_mask(self):
        m = np.zeros(self.n, dtype=bool)
        a = np.broadcast_to(self.kind == "algebraic", self.shape + (self.nf,))
        m[:self.nda] = a.ravel()
        m[self.nda:] = True
        return m

    def states(self, x, xdot, dual=False, shift=1.0):
        f, g = self.unpack(x)
        fd, gd = self.unpack(xdot)
        U = ArrayState(self.grid, self.fnames, f, g, dual=dual, deriv=1.0)
        Ud = ArrayState(self.grid, self.fnames, fd, gd, dual=dual, deriv=shift)
        return U, Ud

    # ---------------------------------------------------------- residual ----
    def residual(self, t, x, xdot):
        U, Ud = self.states(x, xdot)
        rows, grows = self.model.residual(t, U, Ud)
        F = np.empty(self.n)
        F[:self.nda] = np.stack([np.broadcast_to(ad.value(rows[k]), self.shape) for k in self.fnames],
                                axis=-1).ravel()
        F[self.nda:] = [float(np.sum(ad.value(grows[k]))) for k in self.gnames]
        return F

    def rows(self, t, x, xdot):
        U, Ud = self.states(x, xdot)
        return self.model.residual(t, U, Ud)

    def jacobian_coo(self, t, x, xdot, shift):
        """(rows, cols, vals) of dF/dx + shift dF/dxdot, exact (duplicates to be summed).
        Raises if a nonzero partial reaches outside the domain in i."""
        U, Ud = self.states(x, xdot, dual=True, shift=shift)
        rows, grows = self.model.residual(t, U, Ud)
        N0, N1 = self.shape
        I, J = np.meshgrid(np.arange(N0), np.arange(N1), indexing="ij")
        R, C, V = [], [], []

        def add(rowidx, d):
            if not isinstance(d, ad.Dual):
                return
            for kk, key in enumerate(d.k):
                val = np.broadcast_to(d.g[kk], self.shape)
                name, o = key
                if o is None:
                    col = np.full(self.shape, self.nda + self.gnames.index(name))
                    ok = np.ones(self.shape, dtype=bool)
                else:
                    ii, jj = I + o[0], (J + o[1]) % N1
                    ok = (ii >= 0) & (ii < N0)
                    if np.any(val[~ok] != 0.0):
                        raise AssertionError(f"nonzero partial outside the domain: {key}")
                    col = (np.clip(ii, 0, N0 - 1) * N1 + jj) * self.nf + self.fnames.index(name)
                ri = np.broadcast_to(rowidx, self.shape)
                R.append(ri[ok])
                C.append(col[ok])
                V.append(val[ok])
        base = (I * N1 + J) * self.nf
        for k, name in enumerate(self.fnames):
            add(base + k, rows[name])
        for k, name in enumerate(self.gnames):
            add(np.full(self.shape, self.nda + k), grows[name])
        return np.concatenate(R), np.concatenate(C), np.concatenate(V)

    def jacobian_dense(self, t, x, xdot, shift):
        r, c, v = self.jacobian_coo(t, x, xdot, shift)
        A = np.zeros((self.n, self.n))
        np.add.at(A, (r, c), v)
        return A

    def fd_jacobian(self, t, x, xdot, shift, h=1e-7):
        """Central finite differences of the residual (dense; small grids only)."""
        A = np.zeros((self.n, self.n))
        for k in range(self.n):
            e = max(abs(x[k]), 1e-3) * h
            xp, xm = x.copy(), x.copy()
            xp[k] += e
            xm[k] -= e
            dp, dm = xdot.copy(), xdot.copy()
            dp[k] += shift * e
            dm[k] -= shift * e
            A[:, k] = (self.residual(t, xp, dp) - self.residual(t, xm, dm)) / (2.0 * e)
        return A

    # ---------------------------------------------------------- solves ----
    def _lu(self, r, c, v, mask=None):
        from petsc4py import PETSc
        if mask is not None:     # rows of fixed unknowns: identity
            keep = ~mask[r]
            r, c, v = r[keep], c[keep], v[keep]
            idx = np.flatnonzero(mask)
            r = np.concatenate([r, idx])
            c = np.concatenate([c, idx])
            v = np.concatenate([v, np.ones(len(idx))])
        A = PETSc.Mat().createAIJ([self.n, self.n], comm=PETSc.COMM_SELF)
        A.setPreallocationCOO(r.astype(PETSc.IntType), c.astype(PETSc.IntType))
        A.setValuesCOO(v, addv=PETSc.InsertMode.ADD_VALUES)
        A.assemble()
        ksp = PETSc.KSP().create(comm=PETSc.COMM_SELF)
        ksp.setOperators(A)
        ksp.setType("preonly")
        ksp.getPC().setType("lu")
        ksp.setUp()
        return ksp, A

    @staticmethod
    def _solve(ksp, A, b):
        x, y = A.createVecs()
        y.setArray(b)
        ksp.solve(y, x)
        return x.getArray().copy()

    def newton(self, t, x, xdot_of, shift, fixed=None, tol=1e-11, maxit=20):
        """Newton on F(t, x, xdot_of(x)) = 0 (fixed: mask of unknowns held).  Returns
        (x, iterations, final scaled residual norm)."""
        x = x.copy()
        for it in range(maxit + 1):
            F = self.residual(t, x, xdot_of(x))
            if fixed is not None:
                F[fixed] = 0.0
            nrm = float(np.linalg.norm(F, np.inf))
            if not np.isfinite(nrm):
                raise FloatingPointError("non-finite residual")
            if nrm < tol:
                return x, it, nrm
            if it == maxit:
                break
            r, c, v = self.jacobian_coo(t, x, xdot_of(x), shift)
            ksp, A = self._lu(r, c, v, fixed)
            x = x - self._solve(ksp, A, F)
        raise RuntimeError(f"Newton did not converge in {maxit} iterations (|F| = {nrm:.3e})")

    def consistent(self, t, x, tol=1e-11):
        """Algebraic unknowns (fields of kind 'algebraic' and the globals) solved with the
        differential unknowns fixed and xdot = 0."""
        fixed = ~self.algebraic_mask()
        z = np.zeros(self.n)
        return self.newton(t, x, lambda y: z, 0.0, fixed=fixed, tol=tol)[0]

    def bdf(self, t0, x0, dt, nsteps, order=2, tol=1e-11, callback=None):
        """Fixed-step BDF (order 1 or 2; the first step of BDF2 is backward Euler) from a
        consistent x0.  Returns (t, x, stats) with Newton iteration counts."""
        hist = [x0.copy()]
        t, its = t0, []
        for n in range(nsteps):
            t = t + dt
            if order == 1 or len(hist) < 2:
                xp = hist[-1]
                xd = lambda y, xp=xp: (y - xp) / dt
                shift = 1.0 / dt
            else:
                x1, x2 = hist[-1], hist[-2]
                xd = lambda y, x1=x1, x2=x2: (3.0 * y - 4.0 * x1 + x2) / (2.0 * dt)
                shift = 1.5 / dt
            x, it, _ = self.newton(t, hist[-1], xd, shift, tol=tol)
            its.append(it)
            hist = [hist[-1], x]
            if callback is not None:
                callback(t, x)
        return t, hist[-1], {"newton": its}

    # ---------------------------------------------------------- linear modes ----
    def mode_basis(self, n, vector=()):
        """Columns of the angular Fourier mode n (complex, orthonormal): one per (row i,
        field); a pair of Cartesian fields (vx, vy) in ``vector`` is represented by its
        polar components (v_r, v_phi) e^{i n phi}.  Globals get no column (they carry
        modes 1 only; see ``mode_matrices``)."""
        N0, N1 = self.shape
        pg_phi = (np.arange(N1) + 0.5) * 2.0 * np.pi / N1
        e = np.exp(1j * n * pg_phi) / np.sqrt(N1)
        pairs = {a: (a, b, 0) for a, b in vector}
        pairs.update({b: (a, b, 1) for a, b in vector})
        cols, labels = [], []
        for i in range(N0):
            for name in self.fnames:
                v = np.zeros(self.n, dtype=complex)
                if name in pairs:
                    a, b, comp = pairs[name]
                    ca, cb = np.cos(pg_phi), np.sin(pg_phi)
                    # (v_r, v_phi) = (1, 0) -> (cos, sin); (0, 1) -> (-sin, cos)
                    ux, uy = (ca, cb) if comp == 0 else (-cb, ca)
                    v[[self.index(i, j, a) for j in range(N1)]] = ux * e
                    v[[self.index(i, j, b) for j in range(N1)]] = uy * e
                else:
                    v[[self.index(i, j, name) for j in range(N1)]] = e
                cols.append(v)
                labels.append((i, name))
        return np.array(cols).T, labels

    def mode_matrices(self, t, x, n, vector=()):
        """(A, B, labels) of the linearization restricted to angular mode n at a
        rotation-invariant state x: A = P^H J_U P, B = P^H J_Udot P with P the mode basis
        (exactly block-diagonal by symmetry, so only the rows of column j = 0 are needed);
        for n = +-1 the frame velocity is appended as the column (V_x, V_y) = (1, +-i)/sqrt 2.
        Growth rates lambda solve lambda B y = -A y (``mode_rates``)."""
        z = np.zeros(self.n)
        Pm, labels = self.mode_basis(n, vector)
        if self.ng and abs(n) == 1:
            gcol = np.zeros(self.n, dtype=complex)
            gcol[self.nda] = 1.0 / np.sqrt(2.0)
            gcol[self.nda + 1] = 1j * np.sign(n) / np.sqrt(2.0)
            Pm = np.concatenate([Pm, gcol[:, None]], axis=1)
            labels = labels + [("global", "V")]
        N1 = self.shape[1]
        out = []
        for shift in (0.0, 1.0):
            r, c, v = self.jacobian_coo(t, x, z, shift)
            jrow = (r // self.nf) % N1
            grid0 = (r < self.nda) & (jrow == 0)
            glob = r >= self.nda
            M = np.zeros((Pm.shape[1], Pm.shape[1]), dtype=complex)
            for sel, w in ((grid0, float(N1)), (glob, 1.0 if abs(n) == 1 else 0.0)):
                if w == 0.0 or not np.any(sel):
                    continue
                rr, cc, vv = r[sel], c[sel], v[sel]
                urows, inv = np.unique(rr, return_inverse=True)
                JP = np.zeros((len(urows), Pm.shape[1]), dtype=complex)
                np.add.at(JP, inv, vv[:, None] * Pm[cc])
                M += w * (Pm[urows].conj().T @ JP)
            out.append(M)
        A, B = out[0], out[1] - out[0]
        return A, B, labels


def mode_rates(A, B, sigma=1.0, tiny=1e-10):
    """Finite eigenvalues lambda of lambda B y = -A y (B singular: algebraic rows), by
    shift-invert: mu = eig((A + sigma B)^-1 B), lambda = sigma - 1/mu for mu != 0.
    Returns (lambda sorted by decreasing real part, eigenvectors)."""
    M = np.linalg.solve(A + sigma * B, B)
    mu, Y = np.linalg.eig(M)
    keep = np.abs(mu) > tiny * max(np.abs(mu).max(), 1e-300)
    lam = sigma - 1.0 / mu[keep]
    Y = Y[:, keep]
    o = np.argsort(-lam.real)
    return lam[o], Y[:, o]
