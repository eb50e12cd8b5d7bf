"""The shared DAE core: one implicit DAE F(t, U, dU/dt) = 0 on a DMDA plus global unknowns.

Layout
------
Grid fields live on a 1-D DMDA of N+1 points (``dof`` = number of declared fields).  Point
j carries the cell quantities of cell j (cell j = [x_j, x_{j+1}], j < N) and the face
quantities of face x_j = j h (a staggered grid stored collocated); the cell slots of the
last point are inert (identity rows).  Global unknowns (the migration speed v_b) are
appended after all DMDA entries and owned by the last rank, so a DMDA entry (j, f) has
global index j*dof + f on any number of ranks and v_b has index (N+1)*dof.

Why a DMShell over a DMDA and not DMComposite: petsc4py does not wrap DMRedundant; a
one-point DMDA cannot be distributed over two ranks; and DMComposite's colouring is the
block-diagonal union of its parts, which would silently give wrong finite-difference
Jacobians for the dense v_b row.  The DMShell that the TS/SNES see supplies exactly what
is true of this system: the vector layout, the AIJ matrix preallocated (by COO) with the
stencil plus the dense v_b row and column, a field decomposition built from the field
declarations (named fieldsplits), and no colouring, so that PETSc's -snes_fd_color
computes its colouring from the matrix's true nonzero pattern.

Residual and Jacobian
---------------------
A model implements ``residual(t, U, Ud)`` once, in numpy, on a ``State`` (per-field
arrays over the owned points, with stencil neighbours ``U.C(name, offset)``).  Called
with plain arrays it gives the residual; called with ``petsccell.ad.Dual`` arrays it
gives the exact derivatives dF_f[j]/dU_g[j+o] (+ shift dF/dUdot), which are assembled
with one ``setValuesCOO`` call.  Callbacks fetch the model from the DM (``getAppCtx``),
so they work from any solver that holds the DM.
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from . import ad
from .fields import Global, split_groups


def _land():
    from mpi4py import MPI
    return MPI.LAND


class State:
    """Unknowns seen by a residual evaluation on the owned points [xs, xe) of one rank.

    ``C(name, o)`` is field ``name`` at point j + o for every owned point j (a numpy
    array, or a seeded ``Dual`` when differentiating); ``G(name)`` a global unknown.
    Out-of-domain neighbours are edge copies: models must mask them (``ad.where``); the
    core checks that no derivative reaches outside the domain."""

    def __init__(self, core, arr, gvals, dual=False, deriv=1.0):
        self.core, self.arr, self.gvals = core, arr, gvals
        self.dual, self.deriv = dual, deriv
        self.n = core.xe - core.xs
        self._cache = {}

    def C(self, name, o=0):
        key = (name, o)
        if key in self._cache:
            return self._cache[key]
        c = self.core
        s = c.sw
        if abs(o) > s:
            raise ValueError(f"offset {o} exceeds the stencil width {s}")
        v = self.arr[s + o: s + o + self.n, c.fidx[name]]
        if self.dual:
            v = ad.Dual(v, {key: np.full(self.n, self.deriv)})
        self._cache[key] = v
        return v

    def G(self, name):
        v = self.gvals[name]
        if self.dual:
            return ad.Dual(np.full(self.n, v), {(name, None): np.full(self.n, self.deriv)})
        return v

    def Gvalue(self, name):
        return self.gvals[name]


class StencilDAE:
    """Base class of the models: owns DMDA, DMShell, vectors, Jacobian, TS set-up.

    Subclasses set ``FIELDS``, ``GLOBALS``, ``stencil_width`` and implement
    ``residual(t, U, Ud) -> (rows, grows)`` with ``rows[field]`` an array over the owned
    points and ``grows[global]`` the per-point contributions whose sum over all points is
    that global's equation."""

    FIELDS: tuple = ()
    GLOBALS: tuple = ()
    CONSERVED: tuple = ()
    stencil_width = 1

    def __init__(self, P, comm=None, steady=False):
        """``steady=True`` builds the system for steady (travelling-wave) solves: for each
        conserved quantity a multiplier q is appended (see ``fields.Conserved``)."""
        self.P = P
        self.comm = comm or PETSc.COMM_WORLD
        self.mpi = self.comm.tompi4py()
        self.rank, self.size = self.comm.getRank(), self.comm.getSize()
        self.fields = list(self.FIELDS)
        self.steady = steady
        self.conserved = list(self.conserved_quantities()) if steady else []
        self.targets = {c.name: 0.0 for c in self.conserved}
        self.globals = list(self.GLOBALS) + [
            Global("q_" + c.name, c.unit + "/min", f"steady-state multiplier of the total {c.name}",
                   split="conserved") for c in self.conserved]
        self.dof = len(self.fields)
        self.fidx = {f.name: i for i, f in enumerate(self.fields)}
        self.gidx = {g.name: k for k, g in enumerate(self.globals)}
        self.N = P.N
        self.npts = self.N + 1
        self.sw = self.stencil_width
        self._setup_layout()
        self._J = None
        self._coo = None
        self.counters = {"residual": 0, "jacobian": 0}

    # ---------------------------------------------------------------- layout ----
    def _setup_layout(self):
        da = PETSc.DMDA().create(dim=1, sizes=(self.npts,), dof=self.dof, stencil_width=self.sw,
                                 boundary_type=PETSc.DM.BoundaryType.NONE, comm=self.comm, setup=False)
        da.setUp()
        for f in self.fields:
            da.setFieldName(self.fidx[f.name], f.name)
        self.da = da
        (self.xs, self.xe), = da.getRanges()
        (self.gxs, self.gxe), = da.getGhostRanges()
        self.nda = self.npts * self.dof
        self.ng = len(self.globals)
        self.gowner = self.size - 1
        nloc = (self.xe - self.xs) * self.dof + (self.ng if self.rank == self.gowner else 0)
        self.nloc = nloc
        self.ntot = self.nda + self.ng
        X = PETSc.Vec().createMPI((nloc, self.ntot), comm=self.comm)
        X.setUp()
        self._template = X
        self._gda = da.createGlobalVec()
        self._lda = da.createLocalVec()
        self.j = np.arange(self.xs, self.xe)
        shell = PETSc.DMShell().create(comm=self.comm)
        shell.setGlobalVector(X)
        shell.setCreateMatrix(lambda dm: self._matrix_for(dm))
        shell.setCreateFieldDecomposition(lambda dm: self._field_decomposition())
        shell.setAppCtx(self)
        self.dm = shell

    def createGlobalVec(self):
        return self._template.duplicate()

    def gindex(self, j, f):
        """Global index of field f (index) at DMDA point j."""
        return np.asarray(j) * self.dof + f

    def global_index(self, name):
        return self.nda + self.gidx[name]

    # ------------------------------------------------------------ state access ----
    def _padded(self, X):
        """Owned point values with sw neighbours each side, shape (n + 2 sw, dof); ghost
        values from the DMDA, out-of-domain neighbours as edge copies."""
        n_own = (self.xe - self.xs) * self.dof
        xa = X.getArray(readonly=True)
        self._gda.getArray()[:] = xa[:n_own]
        self.da.globalToLocal(self._gda, self._lda)
        loc = self._lda.getArray(readonly=True).reshape(-1, self.dof)
        s = self.sw
        idx = np.arange(self.xs - s, self.xe + s)
        idx = np.clip(idx, 0, self.npts - 1) - self.gxs
        return loc[idx]

    def _globals(self, X):
        vals = np.zeros(self.ng)
        if self.rank == self.gowner and self.ng:
            vals[:] = X.getArray(readonly=True)[-self.ng:]
        if self.size > 1:
            vals = self.mpi.bcast(vals, root=self.gowner)
        return {g.name: float(vals[k]) for k, g in enumerate(self.globals)}

    def state(self, X, dual=False, deriv=1.0):
        return State(self, self._padded(X), self._globals(X), dual=dual, deriv=deriv)

    def gather(self, X):
        """On rank 0: (dict field -> array over all N+1 points, dict global -> value);
        None elsewhere.  Collective."""
        sc, out = PETSc.Scatter.toZero(X)
        sc.scatter(X, out, False, PETSc.Scatter.Mode.FORWARD)
        res = None
        if self.rank == 0:
            a = out.getArray(readonly=True).copy()
            pts = a[:self.nda].reshape(self.npts, self.dof)
            res = ({f.name: pts[:, i].copy() for i, f in enumerate(self.fields)},
                   {g.name: float(a[self.nda + k]) for k, g in enumerate(self.globals)})
        sc.destroy()
        out.destroy()
        return res

    def copy_state_from(self, src, Xsrc, X):
        """Fill X from the state Xsrc of another model on the same grid (fields and globals
        matched by name; globals missing from src are 0).  Collective."""
        data = src.gather(Xsrc)
        data = self.mpi.bcast(data, root=0) if self.size > 1 else data
        f, g = data
        self.scatter_from(f, {gl.name: g.get(gl.name, 0.0) for gl in self.globals}, X)

    def scatter_from(self, fields, globals_, X):
        """Fill the global vector X from full arrays (every rank passes the same data)."""
        a = X.getArray()
        own = np.zeros((self.xe - self.xs, self.dof))
        for f in self.fields:
            own[:, self.fidx[f.name]] = np.asarray(fields[f.name])[self.xs:self.xe]
        a[:own.size] = own.ravel()
        if self.rank == self.gowner:
            for g in self.globals:
                a[own.size + self.gidx[g.name]] = globals_[g.name]

    # ------------------------------------------------------------------ residual ----
    def residual(self, t, U, Ud):  # pragma: no cover - abstract
        raise NotImplementedError

    def set_param(self, name, value):
        """Change one parameter (sweeps, continuation): a new, re-derived parameter set."""
        from . import params
        self.P = params.with_values(self.P, **{name: value})

    def conserved_quantities(self):
        """The quantities the dynamics conserve (fields.Conserved); models may override."""
        return self.CONSERVED

    def cell_weights(self):
        """Quadrature weights of the owned points for integrals of cell fields."""
        raise NotImplementedError

    def conserved_totals(self, X):
        """{name: integral of the conserved fields} of state X (collective)."""
        U = self.state(X)
        w = self.cell_weights()
        out = {}
        for c in self.conserved_quantities():
            loc = float(np.sum(w * sum(U.C(f) for f in c.fields)))
            out[c.name] = self.mpi.allreduce(loc) if self.size > 1 else loc
        return out

    def _rows(self, t, U, Ud):
        """The model's rows plus, in steady mode, the conserved-quantity multipliers."""
        rows, grows = self.residual(t, U, Ud)
        if self.conserved:
            w = self.cell_weights()
            sc = self.field_scales()
            for c in self.conserved:
                q = U.G("q_" + c.name)
                rows[c.source] = rows[c.source] - q * (w > 0) / sc[c.source]
                target = self.targets[c.name]
                tot = sum(U.C(f) for f in c.fields) * w - np.where(self.j == 0, target, 0.0)
                grows["q_" + c.name] = tot / max(abs(target), 1e-300)
        return rows, grows

    def _check_rows(self, rows, grows):
        missing = [f.name for f in self.fields if f.name not in rows]
        gm = [g.name for g in self.globals if g.name not in grows]
        if missing or gm:
            raise RuntimeError(f"model residual lacks rows for {missing + gm}")

    def in_domain(self, U):
        """True if the unknowns are admissible (models add e.g. 0 < theta < 1)."""
        return bool(np.all(np.isfinite(U.arr)))

    def eval_residual(self, t, X, Xdot, F):
        """F = F(t, X, Xdot).  If X is outside the model's domain (e.g. theta >= 1 in a
        Newton trial step) F is set to NaN and False is returned (collectively): the line
        search, or else the time-step adaptor (SNES failure -> smaller step), backs off.
        (petsc4py does not wrap SNESSetFunctionDomainError.)"""
        self.counters["residual"] += 1
        U, Ud = self.state(X), self.state(Xdot)
        ok = self.in_domain(U)
        if self.size > 1:
            ok = self.mpi.allreduce(ok, op=_land())
        if not ok:
            F.set(np.nan)
            return False
        with np.errstate(all="ignore"):
            rows, grows = self._rows(t, U, Ud)
        n = self.xe - self.xs
        fa = F.getArray()
        own = np.empty((n, self.dof))
        for f in self.fields:
            own[:, self.fidx[f.name]] = rows[f.name]
        fa[:own.size] = own.ravel()
        gsum = np.array([np.sum(grows[g.name]) for g in self.globals])
        if self.size > 1:
            gsum = self.mpi.allreduce(gsum)
        if self.rank == self.gowner and self.ng:
            fa[own.size:] = gsum
        return True

    # ------------------------------------------------------------------ Jacobian ----
    def _dual_rows(self, t, X, Xdot, shift):
        U = self.state(X, dual=True, deriv=1.0)
        Ud = self.state(Xdot, dual=True, deriv=shift)
        return self._rows(t, U, Ud)

    def _valid(self, o):
        jj = self.j + o
        return (jj >= 0) & (jj < self.npts)

    def _build_pattern(self, rows, grows):
        """COO (row, col) lists from the keys the residual produced; remembers the order."""
        n = self.xe - self.xs
        I, Jc, plan = [], [], []
        allk = {}
        for f in self.fields:
            r = rows[f.name]
            keys = sorted(r.d, key=str) if isinstance(r, ad.Dual) else []
            allk[f.name] = keys
            fi = self.fidx[f.name]
            for k in keys:
                name, o = k
                if o is None:       # column of a global unknown
                    I.append(self.gindex(self.j, fi))
                    Jc.append(np.full(n, self.global_index(name)))
                    plan.append(("row", f.name, k, None))
                else:
                    m = self._valid(o)
                    I.append(self.gindex(self.j[m], fi))
                    Jc.append(self.gindex(self.j[m] + o, self.fidx[name]))
                    plan.append(("row", f.name, k, m))
        for g in self.globals:
            r = grows[g.name]
            keys = sorted(r.d, key=str) if isinstance(r, ad.Dual) else []
            gi = self.global_index(g.name)
            for k in keys:
                name, o = k
                if o is None:
                    I.append(np.array([gi]))
                    Jc.append(np.array([self.global_index(name)]))
                    plan.append(("gsum", g.name, k, None))
                else:
                    m = self._valid(o)
                    I.append(np.full(int(m.sum()), gi))
                    Jc.append(self.gindex(self.j[m] + o, self.fidx[name]))
                    plan.append(("grow", g.name, k, m))
        # every row has a diagonal entry (inert rows, Dirichlet rows, LU needs it)
        I.append(np.arange(self.xs * self.dof, self.xe * self.dof))
        Jc.append(np.arange(self.xs * self.dof, self.xe * self.dof))
        plan.append(("diag", None, None, None))
        if self.rank == self.gowner:
            gi = np.arange(self.nda, self.ntot)
            I.append(gi)
            Jc.append(gi)
            plan.append(("gdiag", None, None, None))
        I = np.concatenate(I).astype(PETSc.IntType)
        Jc = np.concatenate(Jc).astype(PETSc.IntType)
        return I, Jc, plan

    def _coo_values(self, rows, grows):
        vals = []
        n = self.xe - self.xs
        for kind, name, k, m in self._coo[2]:
            if kind == "row":
                r = rows[name]
                g = r.d.get(k) if isinstance(r, ad.Dual) else None
                g = np.zeros(n) if g is None else np.broadcast_to(g, (n,))
                vals.append(g if m is None else g[m])
            elif kind == "grow":
                r = grows[name]
                g = r.d.get(k) if isinstance(r, ad.Dual) else None
                g = np.zeros(n) if g is None else np.broadcast_to(g, (n,))
                vals.append(g[m])
            elif kind == "gsum":
                r = grows[name]
                g = r.d.get(k) if isinstance(r, ad.Dual) else None
                vals.append(np.array([0.0 if g is None else float(np.sum(g))]))
            elif kind == "diag":
                vals.append(np.zeros(n * self.dof))
            else:
                vals.append(np.zeros(self.ng))
        return np.concatenate(vals)

    def _check_keys(self, rows, grows):
        """Derivatives must not reach outside the domain, and no new keys may appear."""
        planned = {(kind, name, k) for kind, name, k, _ in self._coo[2]}
        for f in self.fields:
            r = rows[f.name]
            if not isinstance(r, ad.Dual):
                continue
            for k, g in r.d.items():
                if ("row", f.name, k) not in planned:
                    raise RuntimeError(f"row {f.name} gained a dependence on {k} not in the pattern")
                if k[1] is not None:
                    bad = ~self._valid(k[1]) & (np.broadcast_to(g, (len(self.j),)) != 0)
                    if bad.any():
                        raise RuntimeError(f"row {f.name} depends on {k} outside the domain at "
                                           f"points {self.j[bad][:4]}")
        for gl in self.globals:
            r = grows[gl.name]
            if not isinstance(r, ad.Dual):
                continue
            for k, g in r.d.items():
                kind = "gsum" if k[1] is None else "grow"
                if (kind, gl.name, k) not in planned:
                    raise RuntimeError(f"global row {gl.name} gained a dependence on {k}")
                if k[1] is not None:
                    bad = ~self._valid(k[1]) & (np.broadcast_to(g, (len(self.j),)) != 0)
                    if bad.any():
                        raise RuntimeError(f"global row {gl.name} depends on {k} outside the domain")

    def matrix(self):
        """The AIJ Jacobian, preallocated by COO from the pattern of the model's residual."""
        if self._J is None:
            X = self.createGlobalVec()
            self.initial_state(X)
            Xd = X.duplicate()
            Xd.set(0.0)
            rows, grows = self._dual_rows(0.0, X, Xd, 1.0)
            I, Jc, plan = self._build_pattern(rows, grows)
            self._coo = (I, Jc, plan)
            self._check_keys(rows, grows)
            J = PETSc.Mat().create(comm=self.comm)
            J.setSizes(((self.nloc, self.ntot), (self.nloc, self.ntot)))
            J.setType(PETSc.Mat.Type.AIJ)
            J.setPreallocationCOO(I.copy(), Jc.copy())
            self._coo_rows = I
            # positions of the explicit diagonal entries of the DMDA rows in the COO list
            k = 0
            for kind, name, key, m in plan:
                if kind == "diag":
                    break
                k += self._plan_len(kind, m)
            nd = (self.xe - self.xs) * self.dof
            self._coo_diag_pos = np.arange(k, k + nd)
            self._coo_diag_rows = I[k:k + nd]
            J.setValuesCOO(np.zeros(len(I)), addv=PETSc.InsertMode.INSERT_VALUES)
            J.assemble()
            J.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
            self._J = J
            X.destroy()
            Xd.destroy()
        return self._J

    def _plan_len(self, kind, m):
        n = self.xe - self.xs
        if kind == "row":
            return n if m is None else int(m.sum())
        if kind == "grow":
            return int(m.sum())
        if kind == "gsum":
            return 1
        if kind == "diag":
            return n * self.dof
        return self.ng

    def _matrix_for(self, dm):
        J = self.matrix()
        return J.duplicate(copy=False)

    def eval_jacobian(self, t, X, Xdot, shift, J, check=False):
        self.counters["jacobian"] += 1
        with np.errstate(all="ignore"):
            rows, grows = self._dual_rows(t, X, Xdot, shift)
        if check:
            self._check_keys(rows, grows)
        J.setValuesCOO(self._coo_values(rows, grows), addv=PETSc.InsertMode.INSERT_VALUES)
        J.assemble()

    # ------------------------------------------------------------ FD check ----
    def check_jacobian(self, t, X, Xdot, shift, h_rel=1e-7):
        """Compare the assembled Jacobian with central finite differences of the residual
        (dense; for small problems).  Collective.  Returns (A, D) on rank 0 as dense
        arrays (analytic, finite-difference), None elsewhere."""
        J = self.matrix().duplicate(copy=False)
        self.eval_jacobian(t, X, Xdot, shift, J, check=True)
        A = _dense_on_zero(J)
        x0 = X.getArray(readonly=True).copy()
        lo, hi = X.getOwnershipRange()
        Xp, Xdp, Fp, Fm = X.copy(), Xdot.copy(), X.duplicate(), X.duplicate()
        D = np.zeros((self.ntot, self.ntot)) if self.rank == 0 else None
        sc = self.scale_vector(X.duplicate()).getArray(readonly=True).copy()
        for k in range(self.ntot):
            own = lo <= k < hi
            if own:
                hk = h_rel * max(abs(x0[k - lo]), sc[k - lo])
            hk = self.mpi.bcast(hk if own else None, root=self._owner(k))
            for sgn, Fv in ((1.0, Fp), (-1.0, Fm)):
                X.copy(Xp)
                Xdot.copy(Xdp)
                if own:
                    Xp.getArray()[k - lo] += sgn * hk
                    Xdp.getArray()[k - lo] += sgn * shift * hk
                self.eval_residual(t, Xp, Xdp, Fv)
            diff = Fp.copy()
            diff.axpy(-1.0, Fm)
            diff.scale(1.0 / (2 * hk))
            col = _gather_on_zero(diff)
            if self.rank == 0:
                D[:, k] = col
        J.destroy()
        return (A, D) if self.rank == 0 else None

    def _owner(self, k):
        ranges = self._template.getOwnershipRanges()
        return int(np.searchsorted(ranges, k, side="right") - 1)

    # ------------------------------------------------ algebraic / steady solves ----
    def _owned_kind_mask(self, kind):
        """Boolean mask over this rank's owned entries: entries of fields of ``kind``."""
        n = self.xe - self.xs
        m = np.zeros((n, self.dof), dtype=bool)
        for f in self.fields:
            if f.kind == kind:
                m[:, self.fidx[f.name]] = True
        m = m.ravel()
        if self.rank == self.gowner:
            m = np.concatenate([m, np.zeros(self.ng, dtype=bool)])
        return m

    def solve_algebraic(self, t, X, fix="differential", prefix="init_", rtol=1e-12, atol=None, lag=1):
        """Solve F(t, X, 0) = 0 with Newton (LU), in place.

        fix = "differential": only the algebraic rows are solved, the differential unknowns
        stay fixed (consistent initial values of a semi-explicit index-1 DAE, and the
        projection of interpolated output states onto the constraints).
        fix = None: all rows (a steady state in the cell frame).  Options prefix ``prefix``
        (e.g. -init_snes_monitor).  The SNES is kept for the next call with the same
        (fix, prefix); with lag > 1 its Jacobian and factorization are reused for ``lag``
        Newton iterations across solves (cheap repeated projections).  Returns the SNES
        converged reason."""
        if atol is None:          # round-off level of the 2-norm of the scaled rows
            atol = 1e-12 * np.sqrt(self.ntot)
        key = (fix, prefix)
        if not hasattr(self, "_alg"):
            self._alg = {}
        if key not in self._alg:
            self._alg[key] = self._make_algebraic_snes(fix, prefix, rtol, atol, lag)
        snes, ctx = self._alg[key]
        ctx["t"] = t
        X.copy(ctx["X0"])
        snes.solve(None, X)
        self.last_algebraic_its = snes.getIterationNumber()
        reason = snes.getConvergedReason()
        if reason < 0 and lag > 1:
            # a stale (lagged) Jacobian can stall the line search: retry with a fresh one
            ctx["X0"].copy(X)
            return self.solve_algebraic(t, X, fix, prefix + "fresh_", rtol, atol, lag=1)
        return reason

    def _make_algebraic_snes(self, fix, prefix, rtol, atol, lag=1):
        J = self.matrix()
        I = self._coo_rows
        fixed = self._owned_kind_mask("differential") if fix == "differential" else None
        ctx = {"t": 0.0, "X0": self.createGlobalVec(), "Xd": self.createGlobalVec()}
        ctx["Xd"].set(0.0)
        rstart = self.nloc_start()
        if fixed is not None:
            # COO entries whose row is a fixed (differential) row; rows owned elsewhere are
            # only global (v_b) rows, which are never fixed
            own = (I >= rstart) & (I < rstart + self.nloc)
            coo_fixed = np.zeros(len(I), dtype=bool)
            coo_fixed[own] = fixed[I[own] - rstart]
            diag_fixed = self._coo_diag_pos[fixed[self._coo_diag_rows - rstart]]

        def fun(snes, x, f):
            if not self.eval_residual(ctx["t"], x, ctx["Xd"], f):
                return
            if fixed is not None:
                fa, xa = f.getArray(), x.getArray(readonly=True)
                fa[fixed] = xa[fixed] - ctx["X0"].getArray(readonly=True)[fixed]

        def jac(snes, x, A, B):
            self.counters["jacobian"] += 1
            with np.errstate(all="ignore"):
                rows, grows = self._dual_rows(ctx["t"], x, ctx["Xd"], 0.0)
            vals = self._coo_values(rows, grows)
            if fixed is not None:
                vals[coo_fixed] = 0.0
                vals[diag_fixed] = 1.0
            B.setValuesCOO(vals, addv=PETSc.InsertMode.INSERT_VALUES)
            B.assemble()

        snes = PETSc.SNES().create(comm=self.comm)
        snes.setOptionsPrefix(prefix)
        if lag > 1:   # reuse Jacobian and factorization across solves (petsc4py has no setter)
            opts = PETSc.Options(prefix)
            for k, v in (("snes_lag_jacobian", lag), ("snes_lag_jacobian_persists", "1"),
                         ("snes_lag_preconditioner", lag), ("snes_lag_preconditioner_persists", "1")):
                if not opts.hasName(k):
                    opts.setValue(k, v)
        snes.setFunction(fun, self.createGlobalVec())
        Jc = J.duplicate(copy=False)
        snes.setJacobian(jac, Jc, Jc)
        snes.setType(PETSc.SNES.Type.NEWTONLS)
        snes.setTolerances(rtol=rtol, atol=atol, stol=1e-16, max_it=50)
        ksp = snes.getKSP()
        ksp.setType(PETSc.KSP.Type.PREONLY)
        ksp.getPC().setType(PETSc.PC.Type.LU if self.size == 1 else PETSc.PC.Type.REDUNDANT)
        snes.setFromOptions()
        return snes, ctx

    def nloc_start(self):
        """First global index owned by this rank."""
        return self._template.getOwnershipRange()[0]

    # ----------------------------------------------------------- field splits ----
    def split_ises(self):
        """Named index sets of the fieldsplit groups (owned entries of this rank)."""
        out = []
        for name, (fis, gks) in split_groups(self.fields, self.globals).items():
            idx = [self.gindex(self.j, fi) for fi in fis]
            if self.rank == self.gowner:
                idx += [np.array([self.nda + k]) for k in gks]
            idx = np.sort(np.concatenate(idx)) if idx else np.zeros(0)
            out.append((name, PETSc.IS().createGeneral(idx.astype(PETSc.IntType), comm=self.comm)))
        return out

    def _field_decomposition(self):
        pairs = self.split_ises()
        return [n for n, _ in pairs], [i for _, i in pairs], None

    # -------------------------------------------------------------- TS callbacks ----
    @staticmethod
    def _ifunction(ts, t, X, Xdot, F):
        ts.getDM().getAppCtx().eval_residual(t, X, Xdot, F)

    @staticmethod
    def _ijacobian(ts, t, X, Xdot, shift, J, Pm):
        m = ts.getDM().getAppCtx()
        m.eval_jacobian(t, X, Xdot, shift, Pm)
        if J.handle != Pm.handle:
            J.assemble()

    def initial_state(self, X):  # pragma: no cover - abstract
        raise NotImplementedError

    # --------------------------------------------------------------- scales ----
    def field_scales(self):
        """Typical magnitude of each field/global (used for vector atol and row scaling)."""
        return {f.name: 1.0 for f in self.fields} | {g.name: 1.0 for g in self.globals}

    def scale_vector(self, X):
        """X filled with the typical magnitude of each unknown."""
        sc = self.field_scales()
        a = X.getArray()
        n = (self.xe - self.xs) * self.dof
        own = np.empty((self.xe - self.xs, self.dof))
        for f in self.fields:
            own[:, self.fidx[f.name]] = sc[f.name]
        a[:n] = own.ravel()
        if self.rank == self.gowner:
            for g in self.globals:
                a[n + self.gidx[g.name]] = sc.get(g.name, 1.0)
        return X


def _gather_on_zero(v):
    sc, out = PETSc.Scatter.toZero(v)
    sc.scatter(v, out, False, PETSc.Scatter.Mode.FORWARD)
    a = out.getArray(readonly=True).copy() if v.getComm().getRank() == 0 else None
    sc.destroy()
    out.destroy()
    return a


def _dense_on_zero(J):
    """Dense copy of a (small) parallel matrix on rank 0."""
    n = J.getSize()[0]
    lo, hi = J.getOwnershipRange()
    ai, aj, av = J.getValuesCSR()
    local = np.zeros((hi - lo, n))
    local[np.repeat(np.arange(hi - lo), np.diff(ai)), aj] = av
    comm = J.getComm().tompi4py()
    parts = comm.gather(local, root=0)
    return np.vstack(parts) if comm.Get_rank() == 0 else None
