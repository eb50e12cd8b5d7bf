"""The DMDA core: one implicit DAE F(t, U, dU/dt) = 0 on a DMDA plus global unknowns.

``DAE(model)`` joins a model (``petsccell.model.Model``: declarations, grid, residual; no
PETSc) with the layout of its grid (``layout.DMDALayout``: a 1-D or 2-D DMDA, periodic
where the grid says, with the model's global unknowns appended after all DMDA entries on
the last rank, so that a DMDA entry keeps its PETSc global index and global k has index
n_da + k).  The pieces, each in its own unit (docs/architecture.md):

- index maps (owned points, neighbours, globals, unused slots, natural order, kinds,
  field groups): the layout (``petsccell.layout``);
- the residual's rows as vector entries, their Duals as COO entries, and which entries
  the matrix holds: ``arraycore.Assembly`` and ``arraycore.Pattern`` (the same code as the
  whole-array core ``arraycore.ArrayDAE``);
- the FD Jacobian check: ``petsccell.fdcheck``;
- the algebraic (consistent initialization, output projection) Newton solves:
  ``petsccell.algebraic.AlgebraicSolver``; the steady (travelling-wave) Newton solves:
  ``petsccell.continuation.SteadySolver``;
- the choice of every linear solver: ``petsccell.solvers``.

Here: the model's rows in steady mode (conserved-quantity multipliers), the PETSc objects
TS/SNES see (vectors, the AIJ Jacobian preallocated by COO, a DMShell with the named field
decomposition and this DAE as app context) and the callbacks.

Why a DMShell over a DMDA and not DMComposite: petsc4py does not wrap DMRedundant, and
DMComposite's colouring is the block-diagonal union of its parts, which would silently give
wrong finite-difference Jacobians for the dense global rows and columns.  The DMShell that
TS/SNES see supplies exactly what is true of the system: the vector layout, the AIJ matrix
preallocated (by COO) with the residual's true pattern including the dense global rows and
columns, a field decomposition from the field declarations (named fieldsplits), and the DAE
as app context, so callbacks work from any solver that holds the DM.

Residual and Jacobian
---------------------
A model writes ``residual(t, U, Ud)`` once, in numpy, on a ``State``: plain arrays give
the residual; ``ad.Dual`` arrays give the exact derivatives dF_f[p]/dU_g[p+o] (plus shift
dF/dUdot), which are assembled with one ``setValuesCOO`` call.  Rows of a global unknown
are sums of per-point contributions (repeated COO entries are summed by PETSc).  Unused
slots of a location (the cell fields at the last point of a 1-D grid) get identity rows
u = scale; models never see them.
"""
from __future__ import annotations

import os

import numpy as np
from petsc4py import PETSc

from . import models, solvers
from .algebraic import AlgebraicSolver
from .arraycore import Assembly, Pattern
from .fields import Global
from .layout import DMDALayout


def make(P, comm=None, steady=False):
    """The DAE of the configuration ``P.model`` (the registry, ``petsccell.models``) with
    parameters P."""
    return DAE(models.build(P), comm=comm, steady=steady)


class DAE:
    """One model on its DMDA layout: state maps, residual, exact Jacobian, callbacks.

    ``steady=True`` builds the system for steady (travelling-wave) solves: for each
    conserved quantity a multiplier q (a global unknown) is appended (``fields.Conserved``).
    ``model`` may be replaced by the same model with other parameters
    (``dae.model = dae.model.with_params(P)``: sweeps, continuation); the grid and the
    declarations must stay."""

    def __init__(self, model, comm=None, steady=False):
        self.model = model
        self.comm = comm or PETSc.COMM_WORLD
        self.mpi = self.comm.tompi4py()
        self.rank, self.size = self.comm.getRank(), self.comm.getSize()
        self.steady = steady
        self.fields = list(model.FIELDS)
        self.conserved = list(model.conserved_quantities()) if steady else []
        self.targets = {c.name: 0.0 for c in self.conserved}
        self.globals = list(model.GLOBALS) + [
            Global("q_" + c.name, c.unit + "/min", f"steady-state multiplier of the total {c.name}",
                   split="conserved") for c in self.conserved] + list(getattr(self, "extra_globals", ()))
        self.dof = len(self.fields)
        self.fidx = {f.name: i for i, f in enumerate(self.fields)}
        self._gather_cuts = None      # (field name, index into the gathered points), made at the first gather
        self._nat_perm = None         # the natural order of the vector entries (gather_many), at its first call
        self.gidx = {g.name: k for k, g in enumerate(self.globals)}
        self.grid = model.grid()
        self.layout = L = DMDALayout(self.grid, [f.name for f in self.fields], len(self.globals), self.comm)
        self.nda, self.ntot, self.nloc = L.nda, L.ntot, L.nloc
        self.da = L.da
        # unused slots of each field's location and their value: the field's scale when the
        # DAE was built (fixed)
        unused = L.unused_slots(self.fields)
        sc0 = model.field_scales()
        self._unused_value = {name: float(sc0.get(name, 1.0)) for name in unused}
        self.assembly = Assembly(L, self.fields, self.globals, unused, self._unused_value)
        self.pattern = None
        self._J = None
        self._mat_pattern = {}          # matrix handle -> pattern version it was preallocated with
        self._alg = {}                  # (fix, prefix) -> AlgebraicSolver
        self.counters = {"residual": 0, "jacobian": 0, "pattern_growth": 0, "pattern_added": 0}
        self.pc_reset = True            # KSPReset on a pattern growth (ijacobian; run: -cell_pc_reset)
        self.dm = self.new_dm()

    def new_dm(self):
        """A DMShell of this system: vector layout, Jacobian-pattern matrices, the named
        field decomposition (fieldsplit), the DAE as app context.  The TS has ``self.dm``;
        every other solver gets its own (a DM carries its solver's callbacks)."""
        shell = PETSc.DMShell().create(comm=self.comm)
        shell.setGlobalVector(self.layout.template)
        shell.setCreateMatrix(lambda dm: self.jacobian_duplicate())
        shell.setCreateFieldDecomposition(lambda dm: solvers.field_decomposition(self))
        shell.setAppCtx(self)
        return shell

    # ------------------------------------------------------------ the model ----
    @property
    def P(self):
        return self.model.P

    def signature(self):
        """What a state of this system is: model, grid shape, field and global names."""
        return {"model": self.model.name, "grid": list(self.layout.shape),
                "fields": [f.name for f in self.fields], "globals": [g.name for g in self.model.GLOBALS]}

    def createGlobalVec(self):
        return self.layout.template.duplicate()

    def global_index(self, name):
        return self.layout.global_index(self.gidx[name])

    # ------------------------------------------------------------ state access ----
    def state(self, X, dual=False, deriv=1.0):
        return self.layout.new_state(X, self.fidx, self.globals_of(X), dual, deriv)

    def globals_of(self, X):
        """{global name: value} on every rank (collective)."""
        gv = self.layout.globals_of(X)
        return {g.name: float(gv[k]) for k, g in enumerate(self.globals)}

    def gather(self, X):
        """On rank 0: (field name -> natural-order array in its location's shape, global
        name -> value); None elsewhere.  Collective."""
        r = self.layout.gather_points(X)
        if r is None:
            return None
        pts, gv = r
        # views of the fresh array of gather_points, one block per field (no copies)
        cut = self._gather_cuts
        if cut is None:
            cut = self._gather_cuts = [(fl.name, tuple(slice(0, n) for n in self.grid.location_shape(fl.loc))
                                        + (self.fidx[fl.name],)) for fl in self.fields]
        f = {name: pts[ix] for name, ix in cut}
        return f, {g.name: float(gv[k]) for k, g in enumerate(self.globals)}

    def gather_many(self, arrays):
        """On rank 0: the records of ``arrays`` (this rank's entries of n state vectors, as
        numpy arrays) as (field name -> natural-order array with the records on a first
        axis, global name -> array over the records); None elsewhere.  Collective: one
        gather of the stacked local entries, not one scatter per record."""
        L = self.layout
        A = np.stack(arrays) if len(arrays) else np.zeros((0, self.nloc))
        if L.size > 1:
            parts = L.mpi.gather(A, root=0)
            A = np.concatenate(parts, axis=1) if L.rank == 0 else None
        perm = self._nat_perm
        if perm is None:
            perm = self._nat_perm = L.natural_permutation()          # (collective, once)
        if L.rank != 0:
            return None
        n = A.shape[0]
        N = A[:, perm]
        pts = N[:, :self.nda].reshape((n,) + tuple(self.grid.shape) + (self.dof,))
        cut = self._gather_cuts
        if cut is None:
            cut = self._gather_cuts = [(fl.name, tuple(slice(0, m) for m in self.grid.location_shape(fl.loc))
                                        + (self.fidx[fl.name],)) for fl in self.fields]
        F = {name: np.ascontiguousarray(pts[(slice(None),) + ix]) for name, ix in cut}   # (sums as per record)
        G = {g.name: N[:, self.nda + k] for k, g in enumerate(self.globals)}
        return F, G

    def scatter(self, fields, globals_, X):
        """Fill X from natural-order arrays (each field in its location's shape; every rank
        passes the same data); missing globals are 0, unused slots get their fixed value."""
        L = self.layout
        pts = np.empty(L.shape + (self.dof,))
        for fl in self.fields:
            full = np.full(L.shape, self._unused_value.get(fl.name, 0.0))
            a = np.asarray(fields[fl.name], dtype=float)
            full[tuple(slice(0, n) for n in a.shape)] = a
            pts[..., self.fidx[fl.name]] = full
        gv = np.array([float(globals_.get(g.name, 0.0)) for g in self.globals])
        L.scatter_points(pts, gv, X)

    def copy_state_from(self, src, Xsrc, X):
        """Fill X from the state Xsrc of another DAE on the same grid (fields and globals
        matched by name; globals missing from src are 0).  Collective."""
        data = src.gather(Xsrc)
        data = self.mpi.bcast(data, root=0) if self.size > 1 else data
        self.scatter(*data, X)

    def initial_state(self, X):
        f, g = self.model.initial_fields()
        self.scatter(f, g, X)

    def observables(self, X):
        """The model's observables of state X on every rank (collective)."""
        data = self.gather(X)
        out = self.model.observables(*data) if data is not None else None
        return self.mpi.bcast(out, root=0) if self.size > 1 else out

    def indicators(self, X):
        data = self.gather(X)
        out = self.model.indicators(*data) if data is not None else None
        return self.mpi.bcast(out, root=0) if self.size > 1 else out

    # ------------------------------------------------------------------ residual ----
    def conserved_totals(self, X):
        """{name: integral of the conserved fields} of state X (collective)."""
        U = self.state(X)
        w = self.model.weights(U)
        out = {}
        for c in self.model.conserved_quantities():
            loc = float(np.sum(w * sum(U.C(f) for f in c.fields)))
            out[c.name] = self.mpi.allreduce(loc) if self.size > 1 else loc
        return out

    def _rows(self, t, U, Ud):
        """The model's rows and, in steady mode, the conserved-quantity multipliers."""
        rows, grows = self.model.residual(t, U, Ud)
        if self.conserved:
            sc = self.model.field_scales()
            w = self.model.weights(U)
            first = np.ones(U.shape, dtype=bool)
            for d in range(self.layout.dim):
                first &= U.index[d] == 0
            for c in self.conserved:
                q = U.G("q_" + c.name)
                rows[c.source] = rows[c.source] - q * (w > 0) / sc[c.source]
                target = self.targets[c.name]
                tot = sum(U.C(f) for f in c.fields) * w - np.where(first, target, 0.0)
                grows["q_" + c.name] = tot / max(abs(target), 1e-300)
        return rows, grows

    def _check_rows(self, rows, grows):
        missing = [f.name for f in self.fields if f.name not in rows]
        gm = [g.name for g in self.globals if g.name not in grows]
        if missing or gm:
            raise RuntimeError(f"model residual lacks rows for {missing + gm}")

    def admissible(self, U):
        ok = bool(np.all(np.isfinite(U._pad))) and bool(np.all(self.model.admissible(U)))
        return self.layout.all(ok)

    def eval_residual(self, t, X, Xdot, F):
        """F = F(t, X, Xdot).  If X is outside the model's domain (e.g. theta >= 1 in a
        Newton trial step) F is set to NaN and False is returned (collectively): the line
        search, or else the time-step adaptor (SNES failure -> smaller step), backs off.
        (petsc4py does not wrap SNESSetFunctionDomainError.)"""
        self.counters["residual"] += 1
        U, Ud = self.state(X), self.state(Xdot)
        if not self.admissible(U):
            F.set(np.nan)
            return False
        with np.errstate(all="ignore"):
            rows, grows = self._rows(t, U, Ud)
        self.assembly.residual_entries(rows, grows, U, F.getArray())
        return True

    # ------------------------------------------------------------------ Jacobian ----
    def _dual_rows(self, t, X, Xdot, shift):
        U = self.state(X, dual=True, deriv=1.0)
        Ud = self.state(Xdot, dual=True, deriv=shift)
        with np.errstate(all="ignore"):
            return self._rows(t, U, Ud)

    def _values(self, t, X, Xdot, shift, check=False):
        rows, grows = self._dual_rows(t, X, Xdot, shift)
        if check:
            self.assembly.check_keys(rows, grows)
        return self.assembly.values(rows, grows)

    def matrix(self):
        """The AIJ Jacobian, preallocated by COO with the residual's pattern
        (``arraycore.Pattern``: the structural zeros at the initial state and at a
        perturbed one are left out, and every Jacobian evaluation checks them: an entry
        that becomes nonzero grows the pattern by its block, collectively; matrices built
        earlier are re-preallocated before their next assembly), so a structural guess can
        cost a new symbolic factorization, never a wrong Jacobian."""
        if self._J is None:
            X = self.createGlobalVec()
            self.initial_state(X)
            Xd = X.duplicate()
            Xd.set(0.0)
            rows, grows = self._dual_rows(0.0, X, Xd, 1.0)
            self._check_rows(rows, grows)
            self.assembly.pattern(rows, grows)
            self.assembly.check_keys(rows, grows)
            v0 = self.assembly.values(rows, grows)
            self._perturb(X)
            Xd.set(0.0)
            v1 = self._values(0.0, X, Xd, 1.0)
            self.pattern = Pattern(self.assembly, v0, v1)
            J = PETSc.Mat().create(comm=self.comm)
            J.setSizes(((self.nloc, self.ntot), (self.nloc, self.ntot)))
            J.setType(PETSc.Mat.Type.AIJ)
            self._preallocate(J)
            J.setValuesCOO(np.zeros(len(self.pattern.keep_idx)), addv=PETSc.InsertMode.INSERT_VALUES)
            J.assemble()
            self._J = J
            X.destroy()
            Xd.destroy()
        elif self._mat_pattern.get(self._J.handle) != self.pattern.version:
            self._preallocate(self._J)          # the pattern grew since (collective)
            self._J.setValuesCOO(np.zeros(len(self.pattern.keep_idx)), addv=PETSc.InsertMode.INSERT_VALUES)
            self._J.assemble()
        return self._J

    def _perturb(self, X):
        """X + a small random perturbation (relative 1e-3 of the field scales, both signs),
        the same on any number of ranks: a generic state for the pattern."""
        data = self.gather(X)
        data = self.mpi.bcast(data, root=0) if self.size > 1 else data
        f, g = data
        rng = np.random.default_rng(20261216)
        sc = self.field_scales()
        f = {k: a + 1e-3 * sc.get(k, 1.0) * rng.uniform(-1.0, 1.0, np.shape(a)) for k, a in sorted(f.items())}
        g = {k: v + 1e-3 * sc.get(k, 1.0) * rng.uniform(-1.0, 1.0) for k, v in sorted(g.items())}
        self.scatter(f, g, X)

    def _preallocate(self, J):
        I, Jc = self.pattern.entries()
        J.setPreallocationCOO(I.astype(PETSc.IntType), Jc.astype(PETSc.IntType))
        J.setOption(PETSc.Mat.Option.NEW_NONZERO_ALLOCATION_ERR, True)
        self._mat_pattern[J.handle] = self.pattern.version

    def jacobian_duplicate(self):
        """A new matrix with the Jacobian's (current) pattern."""
        J = self.matrix().duplicate(copy=False)
        self._mat_pattern[J.handle] = self.pattern.version
        return J

    def eval_jacobian(self, t, X, Xdot, shift, J, check=False, fixed=None):
        """J = dF/dX + shift dF/dXdot at (t, X, Xdot).  ``fixed``: (zero, one) positions in
        the full COO list to overwrite (``AlgebraicSolver``: the rows of fixed unknowns).
        Returns True (on every rank) if J's nonzero pattern changed: the caller resets its
        KSP (a preconditioner set up on the old pattern must not be reused)."""
        self.counters["jacobian"] += 1
        if self._J is None:
            self.matrix()
        vals = self._values(t, X, Xdot, shift, check=check)
        if fixed is not None:
            zero, one = fixed
            vals[zero] = 0.0
            vals[one] = 1.0
        added = self.pattern.grow(vals)
        if added:                 # an entry left out of the pattern became nonzero
            self.counters["pattern_growth"] += 1
            self.counters["pattern_added"] += added
            if os.environ.get("PETSCCELL_DEBUG_PATTERN"):
                print(f"[pattern] +{added} at t={t:.4g}", flush=True)
        changed = self._mat_pattern.get(J.handle) != self.pattern.version
        if changed:
            self._preallocate(J)
        J.setValuesCOO(vals[self.pattern.keep_idx], addv=PETSc.InsertMode.INSERT_VALUES)
        J.assemble()
        return changed

    # ----------------------------------------------------------- algebraic solves ----
    def solve_algebraic(self, t, X, fix="differential", prefix="init_", rtol=1e-12, atol=None, lag=1):
        """Solve F(t, X, 0) = 0 with Newton, in place (``algebraic.AlgebraicSolver``: fix =
        "differential" solves the algebraic rows with the differential unknowns fixed, fix
        = None all rows; options prefix ``prefix``; the solver is kept for the next call
        with the same (fix, prefix); with lag > 1 its Jacobian and factorization are reused
        across solves, with a retry from a fresh one).  Returns the SNES converged reason."""
        key = (fix, prefix)
        if key not in self._alg:
            self._alg[key] = AlgebraicSolver(self, fix, prefix, rtol, atol, lag)
        S = self._alg[key]
        reason = S.solve(t, X)
        self.last_algebraic_its = S.iterations
        if reason < 0 and lag > 1:
            # a stale (lagged) Jacobian can stall the line search: retry with a fresh one
            S.restore(X)
            return self.solve_algebraic(t, X, fix, prefix + "fresh_", rtol, atol, lag=1)
        return reason

    # -------------------------------------------------------------- TS callbacks ----
    @staticmethod
    def ifunction(ts, t, X, Xdot, F):
        ts.getDM().getAppCtx().eval_residual(t, X, Xdot, F)

    @staticmethod
    def ijacobian(ts, t, X, Xdot, shift, J, Pm):
        dae = ts.getDM().getAppCtx()
        if dae.eval_jacobian(t, X, Xdot, shift, Pm) and dae.pc_reset:
            # the pattern grew: set the PC up anew (-cell_pc_reset, default on; the
            # sub-solvers keep their options: solvers.reset).  Without it PCSetUp sees the
            # new nonzero state and redoes the symbolic set-up
            solvers.reset(ts.getSNES().getKSP())
        if J.handle != Pm.handle:
            J.assemble()

    # --------------------------------------------------------------- scales ----
    def field_scales(self):
        sc = dict(self.model.field_scales())
        for g in self.globals:
            sc.setdefault(g.name, 1.0)
        return sc

    def scale_vector(self, X):
        """X filled with the typical magnitude of each unknown."""
        sc = self.field_scales()
        L = self.layout
        own = np.empty(L.owned_shape + (self.dof,))
        for f in self.fields:
            own[..., self.fidx[f.name]] = sc[f.name]
        a = X.getArray()
        a[:] = L.owned_entries(own, np.array([sc.get(g.name, 1.0) for g in self.globals]))
        return X
