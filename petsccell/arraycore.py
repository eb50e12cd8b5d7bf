"""The array core: a residual's rows and its exact Jacobian on any layout, and the
array-level tools over whole natural-order arrays.

Assembly (used by the DMDA core ``petsccell.dae.DAE`` and by ``ArrayDAE``; the two differ
only in the layout's index map: the DMDA's local-to-global mapping, or the natural order of
``layout.ArrayLayout``):

- ``Assembly``: the model's rows at the owned points as the entries of a residual vector
  (the identity rows u = scale of unused slots, the per-point contributions of the global
  rows summed over the ranks); the rows evaluated on ``ad.Dual`` states as COO entries
  (one block per row field or global and residual key: a stencil offset of one field, or a
  global), with the check that no nonzero partial reaches outside the domain.
- ``Pattern``: which of those entries a sparse matrix holds: the structural zeros (entries
  zero at two generic states) are left out; an entry that becomes nonzero later brings its
  whole block in, on every rank at once (docs/architecture.md, "The Jacobian's pattern").

Arrays (``ArrayDAE``: every point owned, no DMDA; for tests, small runs and the
well-posedness tables): packing, the residual and exact Jacobian, a dense FD check, Newton
with a sparse LU, consistent algebraic unknowns, a fixed-step BDF, and the linear modes
along a periodic dim of the grid (``mode_rows``, ``mode_basis``, ``mode_matrices``;
``mode_rates``, ``edge_rate``).
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from . import ad
from .layout import ArrayLayout


# ===================================================================== assembly ====
class Assembly:
    """The rows of a model on a layout: residual entries and COO Jacobian entries.

    ``fields``/``globals_``: the declarations (``fields.Field``/``Global``) in the order
    of the layout's dof and globals; ``unused``: {field: mask over the owned points} of the
    slots outside each field's location (``LayoutBase.unused_slots``) with their fixed
    values ``unused_value`` (the identity rows (u - s)/s = 0)."""

    def __init__(self, layout, fields, globals_, unused=None, unused_value=None):
        self.L = L = layout
        self.fields = list(fields)
        self.globals = list(globals_)
        self.dof = len(self.fields)
        self.fidx = {f.name: i for i, f in enumerate(self.fields)}
        self.gidx = {g.name: k for k, g in enumerate(self.globals)}
        self.unused = dict(unused or {})
        self.unused_value = dict(unused_value or {})
        self._unused_flat = None
        if self.unused:      # flat (point, field) positions of the unused slots, and their values
            um = np.zeros(L.owned_shape + (self.dof,), dtype=bool)
            us = np.ones(L.owned_shape + (self.dof,))
            for name, m in self.unused.items():
                um[..., self.fidx[name]] = m
                us[..., self.fidx[name]] = self.unused_value[name]
            ui = np.flatnonzero(um.reshape(-1))
            self._unused_flat = (ui, us.reshape(-1)[ui])
        self.plan = None

    # ------------------------------------------------------------------ residual ----
    def residual_entries(self, rows, grows, U, out):
        """Write the residual of rows (plain arrays) into ``out`` (this rank's entries):
        field rows at the owned points, identity rows at unused slots, the global rows
        (sums of the per-point contributions over the ranks; a scalar counts at every
        owned point, as in the Duals).  Collective on a parallel layout."""
        L = self.L
        own = np.empty(L.owned_shape + (self.dof,))
        for f in self.fields:
            own[..., self.fidx[f.name]] = rows[f.name]
        if self._unused_flat is not None:        # identity rows u = scale of the unused slots
            ui, us = self._unused_flat
            own.reshape(-1)[ui] = (U.inner().reshape(-1)[ui] - us) / us
        L.own_to_vec(own, out)
        if self.globals:
            gsum = np.array([float(np.sum(np.broadcast_to(ad.value(grows[g.name]), L.owned_shape)))
                             for g in self.globals])
            gsum = L.sum(gsum)
            if L.rank == L.gowner:
                out[L.n_own * self.dof:] = gsum
        return out

    # ----------------------------------------------------------------- Jacobian ----
    def key_cols(self, key):
        """Vector indices of the columns of a residual key at every owned point (-1:
        outside the domain)."""
        name, o = key
        L = self.L
        if o is None:
            return np.full(L.owned_shape, L.global_index(self.gidx[name]), dtype=np.int64)
        return L.gidx(o, self.fidx[name])

    def pattern(self, rows, grows):
        """COO (row, col) lists from the keys the residual produced on Duals (-1 for an
        entry outside the domain), and the block of every entry (``cls``: the unit in which
        a ``Pattern`` grows).  Remembers the key tuple of every row block (``plan``: the
        values are then one concatenation of the stacked partials).  The last ``nloc``
        entries are the diagonal of every row (zero except at unused slots, where it is
        1/value: the identity rows)."""
        L = self.L
        I, Jc, plan, cls = [], [], [], []
        for f in self.fields:
            r = rows[f.name]
            keys = r.k if isinstance(r, ad.Dual) else ()
            rr = L.gidx(0, self.fidx[f.name]).ravel()
            for k in keys:
                I.append(rr)
                Jc.append(self.key_cols(k).ravel())
                cls.append(np.full(len(rr), len(cls), dtype=np.int32))
            plan.append(("row", f.name, keys))
        for g in self.globals:
            r = grows[g.name]
            keys = r.k if isinstance(r, ad.Dual) else ()
            gi = L.global_index(self.gidx[g.name])
            for k in keys:
                c = self.key_cols(k).ravel()
                I.append(np.where(c >= 0, gi, -1))
                Jc.append(c)
                cls.append(np.full(len(c), len(cls), dtype=np.int32))
            plan.append(("grow", g.name, keys))
        # every row has a diagonal entry (Dirichlet rows, LU needs it)
        own = np.arange(L.nloc, dtype=np.int64) + L.rstart
        I.append(own)
        Jc.append(own)
        cls.append(np.full(len(own), len(cls), dtype=np.int32))
        self.cls = np.concatenate(cls)
        # unused slots: their rows are zeroed and their diagonal set to 1/value
        Ic = np.concatenate(I)
        self._coo_unused = None
        if self.unused:
            m = np.zeros(L.owned_shape + (self.dof,), dtype=bool)
            d = np.zeros(L.owned_shape + (self.dof,))
            for name, um in self.unused.items():
                m[..., self.fidx[name]] = um
                d[..., self.fidx[name]] = np.where(um, 1.0 / self.unused_value[name], 0.0)
            unused_rows = L.owned_entries(m)
            diag = L.owned_entries(d)
            own_rows = (Ic >= L.rstart) & (Ic < L.rstart + L.nloc)
            zero = np.zeros(len(Ic), dtype=bool)
            zero[own_rows] = unused_rows[Ic[own_rows] - L.rstart]
            self._coo_unused = (np.flatnonzero(zero), diag)
        I = np.concatenate(I).astype(np.int64)
        Jc = np.concatenate(Jc).astype(np.int64)
        bad = (I < 0) | (Jc < 0)
        I[bad] = -1
        Jc[bad] = -1
        self.plan = plan
        self.I, self.J = I, Jc
        return I, Jc

    def values(self, rows, grows):
        """The COO values (in the order of ``pattern``) of rows evaluated on Duals with the
        keys of the pattern."""
        L = self.L
        vals = []
        n = L.n_own
        for kind, name, keys in self.plan:
            r = rows[name] if kind == "row" else grows[name]
            if not keys:
                continue
            if not isinstance(r, ad.Dual) or r.k != keys:
                raise RuntimeError(f"the residual's dependence of {name} changed between evaluations")
            g = r.g
            if g.shape[1:] != L.owned_shape:
                g = np.broadcast_to(g, (len(keys),) + L.owned_shape)
            vals.append(np.reshape(g, (len(keys), n)).ravel())
        vals.append(np.zeros(L.nloc))
        vals = np.concatenate(vals)
        if self._coo_unused is not None:
            zero, diag = self._coo_unused
            vals[zero] = 0.0
            vals[len(vals) - L.nloc:] = diag
        return vals

    def check_keys(self, rows, grows):
        """Derivatives must not reach outside the domain (rows of unused slots are the
        core's identity rows: what the model computed there is discarded)."""
        L = self.L
        for kind, name, keys in self.plan:
            r = rows[name] if kind == "row" else grows[name]
            if not isinstance(r, ad.Dual):
                continue
            skip = self.unused.get(name) if kind == "row" else None
            for i, k in enumerate(r.k):
                c = self.key_cols(k)
                g = np.broadcast_to(r.g[i], L.owned_shape)
                bad = (c < 0) & (g != 0)
                if skip is not None:
                    bad &= ~skip
                if bad.any():
                    where = tuple(ix[bad][:4] for ix in L.index)
                    raise RuntimeError(f"row {name} depends on {k} outside the domain at points {where}")


class Pattern:
    """The entries of an ``Assembly``'s COO list that a sparse matrix holds.

    The residual's keys give every possible coupling; an entry whose value is zero at two
    generic states (``vals0``, ``vals1``: the initial state and a perturbation of it) is a
    structural zero (a masked boundary term, the unused branch of an upwind switch) and is
    left out; the diagonal of every row is always in.  ``grow(vals)`` checks the entries
    left out: when one is nonzero, its whole block (row field or global, key) enters, on
    every rank at once (a switch that turns on at one point will at others too, and every
    growth costs a new preallocation and preconditioner set-up).  ``version`` counts the
    growths (matrices remember the version they were preallocated with)."""

    def __init__(self, assembly, vals0, vals1):
        self.A = assembly
        L = assembly.L
        valid = (assembly.I >= 0) & (assembly.J >= 0)
        keep = valid & (vals0 != 0.0)
        keep[len(keep) - L.nloc:] = True                  # the diagonal of every row
        keep |= valid & ~(vals1 == 0.0)                   # (NaN counts as nonzero)
        self.valid = valid
        self.keep = keep
        self.version = 0
        self._index()

    def _index(self):
        self.keep_idx = np.flatnonzero(self.keep)
        self.drop_idx = np.flatnonzero(self.valid & ~self.keep)

    def entries(self):
        """(rows, cols) of the entries held."""
        k = self.keep_idx
        return self.A.I[k], self.A.J[k]

    def grow(self, vals):
        """Bring in every block with a nonzero among the entries left out (collective).
        Returns the number of entries added (the same on every rank; 0: unchanged)."""
        dv = vals[self.drop_idx]
        hit = (dv != 0.0) & np.isfinite(dv)
        if not self.A.L.any(hit.any()):
            return 0
        L = self.A.L
        hitcls = L.union(np.unique(self.A.cls[self.drop_idx[hit]]))
        add = self.valid & ~self.keep & np.isin(self.A.cls, hitcls)
        self.keep |= add
        self._index()
        self.version += 1
        return int(add.sum())


# ======================================================================= arrays ====
def coo_lu(n, r, c, v, ordering=None, package=None):
    """A set-up sparse LU (one rank) of the n x n COO matrix (r, c, v), duplicates summed:
    (KSP, Mat); ``ordering`` a PETSc factor ordering, ``package`` a factor package (MUMPS
    pivots, for rows with zero diagonals)."""
    A = PETSc.Mat().createAIJ([n, n], comm=PETSc.COMM_SELF)
    A.setPreallocationCOO(np.asarray(r).astype(PETSc.IntType), np.asarray(c).astype(PETSc.IntType))
    A.setValuesCOO(v, addv=PETSc.InsertMode.ADD_VALUES)
    A.assemble()
    ksp = PETSc.KSP().create(comm=PETSc.COMM_SELF)
    ksp.setOperators(A)
    ksp.setType("preonly")
    pc = ksp.getPC()
    pc.setType("lu")
    if ordering:
        pc.setFactorOrdering(ordering)
    if package:
        pc.setFactorSolverType(package)
    ksp.setUp()
    return ksp, A


class ArrayDAE:
    """A model's residual and exact Jacobian over natural-order arrays (every point owned,
    no PETSc DMDA; ``layout.ArrayLayout``): the unknown vector is the fields in (point,
    field) order (points in the C order of the grid shape), then the globals; unused slots
    of a location hold their field's scale and get identity rows, as on the DMDA.  For
    tests, the linear-mode analysis and small runs."""

    lu_ordering = None       # the sparse LU's PETSc ordering (None: natural below 6000 unknowns, else nd)
    lu_package = None        # a factor package for it (None: PETSc's own)

    def __init__(self, model):
        self.model = model
        self.grid = model.grid()
        self.shape = tuple(self.grid.shape)
        self.fnames = [f.name for f in model.FIELDS]
        self.gnames = [g.name for g in model.GLOBALS]
        self.nf, self.ng = len(self.fnames), len(self.gnames)
        self.L = ArrayLayout(self.grid, self.nf, self.ng)
        self.npts = self.L.npoints
        self.nda = self.L.nda
        self.n = self.L.ntot
        self.kind = np.array([f.kind for f in model.FIELDS])
        unused = self.L.unused_slots(model.FIELDS)
        scales = model.field_scales() if unused else {}
        self.unused_value = {name: float(scales.get(name, 1.0)) for name in unused}
        self.assembly = Assembly(self.L, model.FIELDS, model.GLOBALS, unused, self.unused_value)

    # ---------------------------------------------------------- vectors ----
    def pack(self, f, g):
        """The vector of fields (each in its location's shape; unused slots get their
        field's scale) and globals."""
        pts = np.empty(self.shape + (self.nf,))
        for k, fl in enumerate(self.model.FIELDS):
            shp = self.grid.location_shape(fl.loc)
            full = np.full(self.shape, self.unused_value.get(fl.name, 0.0))
            full[tuple(slice(0, m) for m in shp)] = np.broadcast_to(np.asarray(f[fl.name], dtype=float), shp)
            pts[..., k] = full
        x = np.empty(self.n)
        x[:self.nda] = pts.ravel()
        x[self.nda:] = [g[k] for k in self.gnames]
        return x

    def unpack(self, x):
        """(fields in their locations' shapes, globals) of a vector."""
        a = x[:self.nda].reshape(self.shape + (self.nf,))
        f = {}
        for i, fl in enumerate(self.model.FIELDS):
            shp = self.grid.location_shape(fl.loc)
            f[fl.name] = a[tuple(slice(0, m) for m in shp) + (i,)].copy()
        g = {k: float(x[self.nda + i]) for i, k in enumerate(self.gnames)}
        return f, g

    def index(self, *point_and_name):
        """Vector index of field ``name`` at grid point ``point``: ``index(i, j, name)``."""
        *point, name = point_and_name
        return int(np.ravel_multi_index(tuple(point), self.shape)) * self.nf + self.fnames.index(name)

    def algebraic_mask(self):
        m = np.zeros(self.n, dtype=bool)
        a = np.broadcast_to(self.kind == "algebraic", self.shape + (self.nf,))
        m[:self.nda] = a.ravel()
        m[self.nda:] = [g.kind == "algebraic" for g in self.model.GLOBALS]
        return m

    def states(self, x, xdot, dual=False, shift=1.0):
        gv = dict(zip(self.gnames, map(float, x[self.nda:])))
        gd = dict(zip(self.gnames, map(float, xdot[self.nda:])))
        fidx = self.assembly.fidx
        U = self.L.new_state(x, fidx, gv, dual=dual, deriv=1.0)
        Ud = self.L.new_state(xdot, fidx, gd, dual=dual, deriv=shift)
        return U, Ud

    # ---------------------------------------------------------- residual ----
    def residual(self, t, x, xdot):
        U, Ud = self.states(x, xdot)
        rows, grows = self.model.residual(t, U, Ud)
        return self.assembly.residual_entries(rows, grows, U, np.empty(self.n))

    def rows(self, t, x, xdot):
        U, Ud = self.states(x, xdot)
        return self.model.residual(t, U, Ud)

    def jacobian_coo(self, t, x, xdot, shift):
        """(rows, cols, vals) of dF/dx + shift dF/dxdot, exact (duplicates to be summed;
        entries that are zero here left out).  Raises if a nonzero partial reaches outside
        the domain."""
        U, Ud = self.states(x, xdot, dual=True, shift=shift)
        rows, grows = self.model.residual(t, U, Ud)
        A = self.assembly
        I, J = A.pattern(rows, grows)
        A.check_keys(rows, grows)
        v = A.values(rows, grows)
        ok = (I >= 0) & (J >= 0) & (v != 0.0)
        return I[ok], J[ok], v[ok]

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
        if mask is not None:     # rows of fixed unknowns: identity
            keep = ~mask[r]
            r, c, v = r[keep], c[keep], v[keep]
            idx = np.flatnonzero(mask)
            r = np.concatenate([r, idx])
            c = np.concatenate([c, idx])
            v = np.concatenate([v, np.ones(len(idx))])
        # the natural order is banded (bandwidth ~ the points of the last dim times the
        # fields): cheapest for small grids, and for any Nr when the last dim is narrow
        # (lu_ordering = "natural": rest2d's radial studies on N_r x 8 / 16)
        order = self.lu_ordering or (None if self.lu_package else "natural" if self.n < 6000 else "nd")
        return coo_lu(self.n, r, c, v, ordering=order, package=self.lu_package)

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
        """Algebraic unknowns (fields of kind 'algebraic' and the algebraic globals) solved
        with the differential unknowns fixed and xdot = 0."""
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
    def _mode_dim(self):
        """The periodic dim of the grid (the angle of the polar cell): Fourier modes run
        along it."""
        per = [d for d, p in enumerate(self.grid.periodic) if p]
        if len(per) != 1:
            raise ValueError(f"linear modes need a grid with one periodic dim (periodic: {self.grid.periodic})")
        return per[0]

    def _frame(self):
        """The frame velocity: the first vector-valued pair of globals (``Global.vector``),
        as (vector name, its two global indices), or None."""
        groups = {}
        for k, g in enumerate(self.model.GLOBALS):
            if g.vector:
                groups.setdefault(g.vector, []).append(k)
        for name, ks in groups.items():
            if len(ks) == 2:
                return name, ks
        return None

    def field_vectors(self):
        """The pairs (x, y) of Cartesian components of the model's vector fields
        (``Field.vector``, in declaration order)."""
        groups = {}
        for f in self.model.FIELDS:
            if f.vector:
                groups.setdefault(f.vector, []).append(f.name)
        return tuple(tuple(v) for v in groups.values() if len(v) == 2)

    def mode_rows(self, n, vector=None, idx=None):
        """The basis of angular Fourier mode n along the periodic dim (complex,
        orthonormal): one column per (row r of the other dims, field), e^{i n phi_j}/sqrt N
        with phi_j = (j + 1/2) 2 pi/N, a pair of Cartesian fields (vx, vy) in ``vector``
        (default: the model's vector fields, ``field_vectors``; scalars otherwise, for which
        the mode is not an invariant subspace) represented by its polar components (v_r, v_phi) e^{i n phi}; for n = +-1 the frame
        column (V_x, V_y) = (1, +-i)/sqrt 2 is appended (the first vector pair of globals).
        Returned as at most two (column, value) pairs per unknown: (ca, va, cb, vb) arrays
        over the unknowns ``idx`` (default all; column -1 = none), and the labels (r,
        field) [+ ("global", frame)].  Every row of the basis has at most two nonzeros, so
        mode blocks need no dense basis."""
        pdim = self._mode_dim()
        N1 = self.shape[pdim]
        rest = tuple(s for d, s in enumerate(self.shape) if d != pdim)
        nrest = int(np.prod(rest))
        nf = self.nf
        idx = np.arange(self.n) if idx is None else np.asarray(idx)
        vector = self.field_vectors() if vector is None else vector
        phi = (np.arange(N1) + 0.5) * 2.0 * np.pi / N1
        e = np.exp(1j * n * phi) / np.sqrt(N1)
        ncol = nrest * nf
        labels = [(i, name) for i in range(nrest) for name in self.fnames]
        ca = np.full(idx.shape, -1)
        cb = np.full(idx.shape, -1)
        va = np.zeros(idx.shape, dtype=complex)
        vb = np.zeros(idx.shape, dtype=complex)
        grid = idx < self.nda
        p, k = np.divmod(idx[grid], nf)
        coords = np.unravel_index(p, self.shape)
        j = coords[pdim]
        others = tuple(c for d, c in enumerate(coords) if d != pdim)
        i = np.ravel_multi_index(others, rest) if len(rest) > 1 else (others[0] if rest else np.zeros_like(p))
        a_col = i * nf + k
        ca[grid], va[grid] = a_col, e[j]
        for a, b in vector:
            ka, kb = self.fnames.index(a), self.fnames.index(b)
            c, s_ = np.cos(phi[j]), np.sin(phi[j])
            # (v_r, v_phi) = (1, 0) -> (cos, sin); (0, 1) -> (-sin, cos)
            for kk, (u_r, u_p) in ((ka, (c, -s_)), (kb, (s_, c))):
                sel = k == kk
                g = np.flatnonzero(grid)[sel]
                ca[g], va[g] = (i * nf + ka)[sel], (u_r * e[j])[sel]
                cb[g], vb[g] = (i * nf + kb)[sel], (u_p * e[j])[sel]
        frame = self._frame()
        if frame is not None and abs(n) == 1:
            name, ks = frame
            labels = labels + [("global", name)]
            for kg, val in zip(ks, (1.0 / np.sqrt(2.0), 1j * np.sign(n) / np.sqrt(2.0))):
                sel = idx == self.nda + kg
                ca[sel], va[sel] = ncol, val
        return (ca, va, cb, vb), labels

    def mode_basis(self, n, vector=None):
        """The basis of ``mode_rows`` as a dense matrix (unknowns x columns; small grids)."""
        (ca, va, cb, vb), labels = self.mode_rows(n, vector)
        Pm = np.zeros((self.n, len(labels)), dtype=complex)
        for c, v in ((ca, va), (cb, vb)):
            ok = c >= 0
            Pm[np.flatnonzero(ok), c[ok]] += v[ok]
        return Pm, labels

    def mode_matrices(self, t, x, n, vector=None):
        """(A, B, labels) of the linearization restricted to angular mode n at a
        rotation-invariant state x: A = P^H J_U P, B = P^H J_Udot P with P the mode basis
        (exactly block-diagonal by symmetry, so only the rows at j = 0 of the periodic dim
        are needed); for n = +-1 the frame velocity is appended as the column (V_x, V_y) =
        (1, +-i)/sqrt 2.  Growth rates lambda solve lambda B y = -A y (``mode_rates``)."""
        z = np.zeros(self.n)
        _, labels = self.mode_rows(n, vector, idx=np.zeros(0, dtype=int))
        m = len(labels)
        pdim = self._mode_dim()
        N1 = self.shape[pdim]
        out = []
        key = (t, x.tobytes())
        if getattr(self, "_mode_coo_key", None) != key:
            self._mode_coo = [self.jacobian_coo(t, x, z, shift) for shift in (0.0, 1.0)]
            self._mode_coo_key = key
        for r, c, v in self._mode_coo:
            pt = np.minimum(r, self.nda - 1) // self.nf
            jrow = np.unravel_index(pt, self.shape)[pdim]
            grid0 = (r < self.nda) & (jrow == 0)
            glob = r >= self.nda
            M = np.zeros((m, m), dtype=complex)
            for sel, w in ((grid0, float(N1)), (glob, 1.0 if abs(n) == 1 else 0.0)):
                if w == 0.0 or not np.any(sel):
                    continue
                rr, cc, vv = r[sel], c[sel], v[sel]
                urows, inv = np.unique(rr, return_inverse=True)
                JP = np.zeros((len(urows), m), dtype=complex)
                (ca, va, cb, vb), _ = self.mode_rows(n, vector, cc)
                for col, val in ((ca, va), (cb, vb)):
                    ok = col >= 0
                    np.add.at(JP, (inv[ok], col[ok]), vv[ok] * val[ok])
                (ua, uva, ub, uvb), _ = self.mode_rows(n, vector, urows)
                for col, val in ((ua, uva), (ub, uvb)):
                    ok = col >= 0
                    np.add.at(M, col[ok], w * np.conj(val[ok])[:, None] * JP[ok])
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


def edge_rate(model, A, B, labels, edge="S"):
    """Quasi-static growth rate of an edge mode: in the mode block (A, B) of
    ``ArrayDAE.mode_matrices``, the edge unknown ``edge`` of the outer row is set to 1, the
    differential fields other than it are held (frozen bulk), the algebraic unknowns (flow,
    edge pressure, copies of the edge unknown, frame) follow from their rows, and the rate
    is lambda = -(A y)_e/(B y)_e on the edge row e.  For Hele-Shaw it is the exact decay
    rate; for the cell it isolates the edge's own restoring (or driving) rate from the
    bulk."""
    kinds = {f.name: f.kind for f in model.FIELDS}
    outer = max(i for i, nm in labels if nm == edge)
    keep = [k for k, (i, nm) in enumerate(labels)
            if nm == edge or i == "global" or kinds.get(nm) == "algebraic"]
    e = next(k for k, (i, nm) in enumerate(labels) if nm == edge and i == outer)
    others = [k for k in keep if k != e]
    Aoo = A[np.ix_(others, others)]
    y = np.zeros(A.shape[0], dtype=complex)
    y[e] = 1.0
    y[others] = np.linalg.solve(Aoo, -A[others, e])
    return complex(-(A[e] @ y) / (B[e] @ y))

