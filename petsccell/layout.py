"""Grids and layouts: every index map of the DAE core lives here.

A model declares its grid (``Grid1D``, ``Grid2D``); a *layout* places the grid's points,
``dof`` fields per point and ``ng`` global unknowns (appended after all point entries) in
a vector, and answers the index questions of assembly: the grid indices of the points a
process owns (``index``), the vector index of the neighbour at a stencil offset of every
owned point (``gidx``: -1 outside a non-periodic domain), of a global unknown
(``global_index``), the unused slots of each field's location.  Two layouts, one
interface (``LayoutBase``):

- ``ArrayLayout``: every point owned, natural order (points in the C order of the grid
  shape, the last dim fastest; the fields of a point fastest): whole numpy arrays, no
  PETSc (``petsccell.arraycore``).
- ``DMDALayout``: a PETSc DMDA (1-D or 2-D, periodic dims as the grid says), the owned box
  of this rank, ghosts from the DMDA, global indices through the DMDA's local-to-global
  mapping (valid for PETSc's per-rank box ordering on any number of ranks), natural-order
  gather on rank 0 and scatter; the globals on the last rank (``petsccell.dae``).

A residual sees the unknowns through a state: ``U.C(name, offset)`` is a field at the
owned points shifted by a stencil offset, ``U.G(name)`` a global unknown, ``U.index`` the
grid indices of the owned points (``State`` on a DMDA, ``ArrayState`` over whole arrays).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import ad
from .fields import split_groups


def _petsc():
    # petsc4py starts PETSc at its first import: models and `petsccell plot` import this module without PETSc
    from petsc4py import PETSc
    return PETSc


@dataclass(frozen=True)
class Grid1D:
    """N cells on a line: a DMDA of N+1 points; location "cell" = points 0..N-1, "face" =
    points 0..N."""
    N: int
    stencil_width: int = 1

    @property
    def shape(self):
        return (self.N + 1,)

    @property
    def periodic(self):
        return (False,)

    stencil = "box"

    def location_shape(self, loc):
        if loc == "cell":
            return (self.N,)
        if loc == "face":
            return (self.N + 1,)
        raise ValueError(f"Grid1D has no location '{loc}'")


@dataclass(frozen=True)
class Grid2D:
    """A logically rectangular grid of shape (N0, N1), periodic in the dims flagged; every
    field lives on every point (location "cell").  stencil "box" (all offsets with
    |di|, |dj| <= width) or "star"."""
    shape: tuple
    periodic: tuple = (False, True)
    stencil_width: int = 2
    stencil: str = "box"

    def location_shape(self, loc):
        if loc == "cell":
            return tuple(self.shape)
        raise ValueError(f"Grid2D has no location '{loc}'")


def as_offset(o, dim):
    """Normalize a stencil offset: an int in 1-D, a tuple of ints in 2-D."""
    if dim == 1:
        if isinstance(o, tuple):
            (o,) = o
        return int(o)
    if not isinstance(o, tuple) or len(o) != dim:
        if o == 0:
            return (0,) * dim
        raise ValueError(f"a {dim}-D offset must be a tuple of {dim} ints, got {o!r}")
    return tuple(int(x) for x in o)


def offset_tuple(o):
    return o if isinstance(o, tuple) else (o,)


def pad_array(a, sw, periodic):
    """Pad the leading dims of ``a`` by ``sw``: periodic wrap where flagged, else edge copies."""
    for d, per in enumerate(periodic):
        w = [(0, 0)] * a.ndim
        w[d] = (sw, sw)
        a = np.pad(a, w, mode="wrap" if per else "edge")
    return a


# ======================================================================== states ====
class StateBase:
    """Common part of the states seen by a residual: ``C``, ``G``, ``index``, ``shape``.

    Subclasses provide ``self._pad`` (array of shape owned_shape + 2 sw per dim, plus a
    trailing field axis), ``self.fidx``, ``self.sw``, ``self.dim``, ``self.gvals``,
    ``self.index``, ``self.shape``."""

    def _setup(self, dual, deriv, ix=None):
        self.dual, self.deriv = dual, deriv
        self._cache = {}
        # (name, offset as given) -> (index into the padded array, seed key): shared by the
        # states of one layout (they have the same shape, fields and width), else per state
        self._ix = {} if ix is None else ix

    def C(self, name, o=0):
        raw = (name, o)
        c = self._cache.get(raw)
        if c is not None:
            return c
        e = self._ix.get(raw)
        if e is None:
            oo = as_offset(o, self.dim)
            ot = offset_tuple(oo)
            s = self.sw
            if any(abs(x) > s for x in ot):
                raise ValueError(f"offset {oo} exceeds the stencil width {s}")
            sl = tuple(slice(s + x, s + x + n) for x, n in zip(ot, self.shape))
            e = self._ix[raw] = (sl + (self.fidx[name],), (name, oo))
        ix, key = e
        v = self._pad[ix]
        if self.dual:
            v = ad.Dual.seed(v, key, self.deriv)
        self._cache[raw] = v
        return v

    def G(self, name):
        v = self.gvals[name]
        if self.dual:
            return ad.Dual.seed(np.full(self.shape, v), (name, None), self.deriv)
        return v

    def inner(self):
        """The owned point values (owned shape + (fields,)), without the stencil padding."""
        return self._pad[tuple(slice(self.sw, self.sw + n) for n in self.shape)]


class ArrayState(StateBase):
    """A ``State`` over whole natural-order arrays (every point owned), no PETSc.

    ``fields``: name -> array in its location's shape (padded to the grid's point shape
    with the field's ``fill`` value); ``globals_``: name -> float."""

    def __init__(self, grid, field_names, fields, globals_=None, dual=False, deriv=1.0, fill=None):
        self.grid = grid
        self.dim = len(grid.shape)
        self.sw = grid.stencil_width
        self.shape = tuple(grid.shape)
        self.fidx = {n: k for k, n in enumerate(field_names)}
        arr = np.empty(self.shape + (len(field_names),))
        for n, k in self.fidx.items():
            a = np.asarray(fields[n], dtype=float)
            full = np.full(self.shape, (fill or {}).get(n, 1.0))
            full[tuple(slice(0, m) for m in a.shape)] = a
            arr[..., k] = full
        self._pad = pad_array(arr, self.sw, grid.periodic)
        self.gvals = dict(globals_ or {})
        self.index = tuple(np.meshgrid(*[np.arange(n) for n in self.shape], indexing="ij"))
        self._setup(dual, deriv)


class State(StateBase):
    """The unknowns seen by a residual evaluation on the owned points of one rank of a
    layout: ``pad`` the owned point values with their stencil neighbours (``padded``)."""

    def __init__(self, layout, fidx, pad, gvals, dual=False, deriv=1.0):
        self.dim, self.sw = layout.dim, layout.sw
        self.shape = layout.owned_shape
        self.index = layout.index
        self.fidx = fidx
        self._pad = pad
        self.gvals = gvals
        cache = layout._state_ix.get(id(fidx))
        if cache is None or cache[0] is not fidx:
            cache = layout._state_ix[id(fidx)] = (fidx, {})
        self._setup(dual, deriv, cache[1])


# ======================================================================= layouts ====
class LayoutBase:
    """What every layout answers.  A subclass sets grid, dim, shape, periodic, sw, dof, ng,
    owned_shape, index, n_own, npoints, nda, ntot, nloc, rstart, rank, size, gowner and
    implements ``_point_gidx(offset_tuple, valid)``, ``padded(x)``, the collectives
    ``any(flag)``, ``union(array)``, ``sum(array)`` and the owned-entries maps
    ``own_to_vec``/``vec_to_own``."""

    def _setup_common(self, grid, dof, nglobals):
        self.grid = grid
        self.dim = len(grid.shape)
        self.shape = tuple(grid.shape)
        self.periodic = tuple(grid.periodic)
        self.sw = grid.stencil_width
        self.dof = dof
        self.ng = nglobals
        self.npoints = int(np.prod(self.shape))
        self.nda = self.npoints * dof
        self.ntot = self.nda + nglobals
        self._gcache = {}
        self._state_ix = {}      # id(fidx) -> (fidx, the States' index table: StateBase.C)

    def _setup_owned(self, lo, hi):
        self.lo, self.hi = tuple(lo), tuple(hi)
        self.owned_shape = tuple(h - l for l, h in zip(self.lo, self.hi))
        self.n_own = int(np.prod(self.owned_shape))
        self.index = tuple(np.meshgrid(*[np.arange(l, h) for l, h in zip(self.lo, self.hi)], indexing="ij"))

    # ---------------------------------------------------------------- indices ----
    def point_gidx(self, o):
        """Vector index (in points) of the neighbour at offset o of every owned point
        (owned shape), -1 outside a non-periodic domain."""
        o = as_offset(o, self.dim)
        r = self._gcache.get(o)
        if r is None:
            ot = offset_tuple(o)
            valid = np.ones(self.owned_shape, dtype=bool)
            pos = []
            for d in range(self.dim):
                p = self.index[d] + ot[d]          # (unwrapped in a periodic dim: ``_points``)
                if not self.periodic[d]:
                    valid &= (p >= 0) & (p < self.shape[d])
                    p = np.clip(p, 0, self.shape[d] - 1)
                pos.append(p)
            r = np.where(valid, self._points(pos), -1).astype(np.int64)
            self._gcache[o] = r
        return r

    def valid(self, o):
        return self.point_gidx(o) >= 0

    def gidx(self, o, f):
        """Vector index of field f of the neighbour at offset o of every owned point (-1
        outside)."""
        g = self.point_gidx(o)
        return np.where(g >= 0, g * self.dof + f, -1)

    def global_index(self, k):
        return self.nda + k

    # -------------------------------------------------------- owned entries ----
    def owned_entries(self, per_field, per_global=None):
        """This rank's entries of a vector: ``per_field`` (owned shape + (dof,)) and, on
        the rank that holds the globals, ``per_global`` (ng,)."""
        a = np.zeros(self.nloc, dtype=np.asarray(per_field).dtype)
        self.own_to_vec(per_field, a)
        if per_global is not None and self.rank == self.gowner and self.ng:
            a[self.n_own * self.dof:] = per_global
        return a

    def unused_slots(self, fields):
        """{field name: mask over the owned points} of the points outside each field's
        location (1-D: the cell fields at the last point); fields without such points are
        left out."""
        out = {}
        for f in fields:
            shp = self.grid.location_shape(f.loc)
            if tuple(shp) != self.shape:
                m = np.zeros(self.owned_shape, dtype=bool)
                for d in range(self.dim):
                    m |= self.index[d] >= shp[d]
                if m.any():
                    out[f.name] = m
        return out

    def group_entries(self, fields, globals_):
        """{fieldsplit group: sorted vector indices of this rank's entries of its fields and
        globals} (``fields.split_groups``)."""
        out = {}
        for name, (fis, gks) in split_groups(fields, globals_).items():
            idx = [self.gidx(0, fi).ravel() for fi in fis]
            if self.rank == self.gowner:
                idx += [np.array([self.nda + k]) for k in gks]
            out[name] = np.sort(np.concatenate(idx)) if idx else np.zeros(0, dtype=np.int64)
        return out

    def kind_mask(self, fields, globals_, kind):
        """Boolean mask over this rank's entries: the entries of fields and globals of
        ``kind`` ("differential" or "algebraic")."""
        m = np.zeros(self.owned_shape + (self.dof,), dtype=bool)
        for k, f in enumerate(fields):
            m[..., k] = f.kind == kind
        return self.owned_entries(m, np.array([g.kind == kind for g in globals_], dtype=bool))

    def natural_permutation(self):
        """On every rank: perm[i] = vector index of entry i of the natural order: points in
        the C order of the grid shape (the last dim fastest), the fields of a point fastest,
        then the globals.  Collective."""
        nat = np.ravel_multi_index(self.index, self.shape) if self.dim > 1 else self.index[0]
        part = (nat.ravel(), self.point_gidx(0).ravel())
        parts = self.gather_all(part)
        p = np.empty(self.npoints, dtype=np.int64)
        for n_, g_ in parts:
            p[n_] = g_
        perm = (p[:, None] * self.dof + np.arange(self.dof)[None, :]).ravel()
        return np.concatenate([perm, self.nda + np.arange(self.ng)])

    def new_state(self, x, fidx, gvals, dual=False, deriv=1.0):
        return State(self, fidx, self.padded(x), gvals, dual, deriv)


class ArrayLayout(LayoutBase):
    """Every point owned, natural order: point p = the C-order index of its grid indices,
    entry p * dof + field, then the globals.  Vectors are numpy arrays; no PETSc."""

    rank, size, gowner, rstart = 0, 1, 0, 0

    def __init__(self, grid, dof, nglobals):
        self._setup_common(grid, dof, nglobals)
        self._setup_owned((0,) * self.dim, self.shape)
        self.nloc = self.ntot

    def _points(self, pos):
        pos = tuple(np.mod(p, n) if per else p for p, n, per in zip(pos, self.shape, self.periodic))
        return np.ravel_multi_index(pos, self.shape) if self.dim > 1 else pos[0]

    def padded(self, x):
        own = self.vec_to_own(x)
        return pad_array(own, self.sw, self.periodic)

    def own_to_vec(self, own, a):
        a[:self.nda] = np.asarray(own).ravel()

    def vec_to_own(self, a):
        return np.asarray(a[:self.nda]).reshape(self.shape + (self.dof,))

    def globals_of(self, x):
        return np.asarray(x[self.nda:], dtype=float)

    def any(self, flag):
        return bool(flag)

    def all(self, flag):
        return bool(flag)

    def gather_all(self, obj):
        return [obj]

    def union(self, arr):
        return arr

    def sum(self, arr):
        return arr


class DMDALayout(LayoutBase):
    """A model's grid on a PETSc DMDA (1-D or 2-D) with global unknowns appended.

    Owned box ``lo[d] <= i_d < hi[d]``; ``index`` the grid indices of the owned points
    (arrays of the owned shape); ``gidx(offset, field)`` PETSc global indices of the
    neighbours at ``offset`` of every owned point (-1 outside a non-periodic domain),
    from the DMDA's local-to-global mapping, so they hold for PETSc's per-rank box
    ordering on any number of ranks."""

    def __init__(self, grid, field_names, nglobals, comm):
        PETSc = _petsc()
        self._setup_common(grid, len(field_names), nglobals)
        self.comm = comm
        self.mpi = comm.tompi4py()
        self.rank, self.size = comm.getRank(), comm.getSize()
        BT = PETSc.DM.BoundaryType
        st = PETSc.DMDA.StencilType.BOX if getattr(grid, "stencil", "box") == "box" else PETSc.DMDA.StencilType.STAR
        da = PETSc.DMDA().create(dim=self.dim, sizes=self.shape, dof=self.dof, stencil_width=self.sw,
                                 boundary_type=tuple(BT.PERIODIC if p else BT.NONE for p in self.periodic),
                                 stencil_type=st, comm=comm, setup=False)
        da.setUp()
        for k, n in enumerate(field_names):
            da.setFieldName(k, n)
        self.da = da
        rng = da.getRanges()
        grng = da.getGhostRanges()
        self._setup_owned([r[0] for r in rng], [r[1] for r in rng])
        self.glo = tuple(r[0] for r in grng)
        self.ghi = tuple(r[1] for r in grng)
        self.ghost_shape = tuple(h - l for l, h in zip(self.glo, self.ghi))
        self.gowner = self.size - 1
        self.nloc = self.n_own * self.dof + (self.ng if self.rank == self.gowner else 0)
        # padded box -> ghosted local array (edge copies outside non-periodic domains; in a
        # periodic dim the DMDA's ghosts wrap)
        self._pad_idx = []
        for d in range(self.dim):
            pos = np.arange(self.lo[d] - self.sw, self.hi[d] + self.sw)
            if not self.periodic[d]:
                pos = np.clip(pos, 0, self.shape[d] - 1)
            self._pad_idx.append(pos - self.glo[d])
        self._pad_ix = np.ix_(*self._pad_idx) if self.dim > 1 else (self._pad_idx[0],)
        self._gvec = da.createGlobalVec()
        self._lvec = da.createLocalVec()
        # local (ghosted) point -> global point, from the DMDA's mapping
        lg = da.getLGMap()
        bidx = np.asarray(lg.getBlockIndices() if lg.getBlockSize() == self.dof else
                          lg.getIndices()[::self.dof] // self.dof, dtype=np.int64)
        self._ghost_global = bidx.reshape(self.ghost_shape[::-1]).transpose() if self.dim > 1 else bidx
        X = PETSc.Vec().createMPI((self.nloc, self.ntot), comm=comm)
        X.setUp()
        self.template = X
        self.rstart = X.getOwnershipRange()[0]

    def _points(self, pos):
        """PETSc global point index of grid points ``pos`` (neighbours of owned points,
        inside the ghosted box; unwrapped in a periodic dim, where the DMDA's ghosts wrap:
        the ghosted-local position is the index minus the ghost start in every dim)."""
        return self._ghost_global[tuple(p - g for p, g in zip(pos, self.glo))]

    # --------------------------------------------------------------- state access ----
    def padded(self, X):
        """Owned point values with sw neighbours each side in every dim, shape
        owned_shape + 2 sw per dim + (dof,)."""
        n = self.n_own * self.dof
        self._gvec.getArray()[:] = X.getArray(readonly=True)[:n]
        self.da.globalToLocal(self._gvec, self._lvec)
        loc = self._lvec.getArray(readonly=True).reshape(self.ghost_shape[::-1] + (self.dof,))
        if self.dim > 1:
            loc = loc.transpose(tuple(range(self.dim - 1, -1, -1)) + (self.dim,))
        return loc[self._pad_ix]

    def own_to_vec(self, own, a):
        """Write owned point values (owned_shape + (dof,)) into the DMDA part of array a."""
        if self.dim > 1:
            own = own.transpose(tuple(range(self.dim - 1, -1, -1)) + (self.dim,))
        a[:self.n_own * self.dof] = own.ravel()

    def vec_to_own(self, a):
        own = np.asarray(a[:self.n_own * self.dof]).reshape(self.owned_shape[::-1] + (self.dof,))
        if self.dim > 1:
            own = own.transpose(tuple(range(self.dim - 1, -1, -1)) + (self.dim,))
        return own

    def globals_of(self, X):
        vals = np.zeros(self.ng)
        if self.rank == self.gowner and self.ng:
            vals[:] = X.getArray(readonly=True)[-self.ng:]
        if self.size > 1 and self.ng:
            vals = self.mpi.bcast(vals, root=self.gowner)
        return vals

    def gather_points(self, X):
        """On rank 0: (point values in natural order, grid.shape + (dof,), a view of a fresh
        array in which each dof is contiguous, so that its fields are views), global values);
        None elsewhere.  Collective.  On one rank the PETSc order is the natural order: one
        copy; on more the natural vector and the scatter to rank 0 are made once and kept."""
        n = self.n_own * self.dof
        if self.size == 1:
            a = X.getArray(readonly=True)[:n]
        else:
            PETSc = _petsc()
            cache = getattr(self, "_gather_cache", None)
            if cache is None:
                nat = self.da.createNaturalVec()
                sc, out = PETSc.Scatter.toZero(nat)
                cache = self._gather_cache = (nat, sc, out)
            nat, sc, out = cache
            self._gvec.getArray()[:] = X.getArray(readonly=True)[:n]
            self.da.globalToNatural(self._gvec, nat)
            sc.scatter(nat, out, False, PETSc.Scatter.Mode.FORWARD)
            a = out.getArray(readonly=True) if self.rank == 0 else None
        gv = self.globals_of(X)
        if self.rank != 0:
            return None
        # natural order: the first grid index fastest, the dof innermost; one copy into
        # (dof,) + shape[::-1] (each dof contiguous), returned as the view grid.shape + (dof,)
        d = self.dim
        blk = a.reshape(self.shape[::-1] + (self.dof,)).transpose((d,) + tuple(range(d))).copy()
        return blk.transpose(tuple(range(d, 0, -1)) + (0,)), gv

    def scatter_points(self, pts, gvals, X):
        """Fill X from natural-order point values (grid.shape + (dof,), the same on every
        rank) and global values."""
        a = X.getArray()
        box = tuple(slice(l, h) for l, h in zip(self.lo, self.hi))
        self.own_to_vec(np.asarray(pts)[box], a)
        if self.rank == self.gowner and self.ng:
            a[self.n_own * self.dof:] = gvals

    # ---------------------------------------------------------------- collectives ----
    def any(self, flag):
        """True on every rank if ``flag`` is true on some rank."""
        flag = bool(flag)
        return self.mpi.allreduce(flag, op=_mpi().LOR) if self.size > 1 else flag

    def all(self, flag):
        flag = bool(flag)
        return self.mpi.allreduce(flag, op=_mpi().LAND) if self.size > 1 else flag

    def gather_all(self, obj):
        """[obj of every rank] on every rank."""
        return self.mpi.allgather(obj) if self.size > 1 else [obj]

    def union(self, arr):
        """The sorted union of the ranks' integer arrays, on every rank."""
        return np.unique(np.concatenate(self.mpi.allgather(arr))) if self.size > 1 else arr

    def sum(self, arr):
        return self.mpi.allreduce(arr) if self.size > 1 else arr


def _mpi():
    # (as _petsc: mpi4py initializes MPI at its first import)
    from mpi4py import MPI
    return MPI
