"""Linear solver choices for every KSP petsccell creates (TS Newton, consistent
initialization, steady Newton, shift-invert Arnoldi): one place.

``configure(ksp, dae)`` sets the default of one KSP from the number of ranks, what the
PETSc build has and the ``-cell_solver`` configuration; the caller then runs
``setFromOptions`` once, so the user's PETSc options always win.  The configurations
(docs/solvers.md lists the PETSc options each one expands to):

  auto                      direct where a direct solve is parallel (1 rank, or a parallel
                            direct solver in the build), else bjacobi
  direct                    LU: PETSc's own on 1 rank; MUMPS (else SuperLU_dist) on several
                            ranks; PCREDUNDANT only if the build has neither
  redundant                 sequential LU of the whole system on every rank (the old default)
  bjacobi                   GMRES + block Jacobi, one block per rank, LU of each block
  fieldsplit_additive       FGMRES + one split per field group (block Jacobi over fields)
  fieldsplit_multiplicative FGMRES + one split per field group (block Gauss-Seidel)
  fieldsplit_symmetric      the same, symmetric block Gauss-Seidel (the 2-D models' choice)
  fieldsplit_symmetric_direct  the same with a direct solve of every block (the transport
                            groups too): iterations that do not grow with the grid
  fieldsplit_schur          FGMRES + Schur complement of the constraint block
                            (algebraic groups and globals: the flow block) with the transport
                            block (groups with a time derivative) by ASM/ILU
  fieldsplit_schur_amg      the same with algebraic multigrid (hypre BoomerAMG if in the
                            build, else GAMG) for the transport block

Field groups come from the declarations (``fields.split_groups``); nothing here knows a
model's field names.  Defaults of the sub-solvers (``fieldsplit_<split>_...``,
``sub_...``) are held by the ``options.OptionsManager`` that ``configure`` returns: in the
options database only while the caller's solver reads them, only where the user gave
none, and not at all when the user names a ``-[prefix]pc_type`` or ``-[prefix]ksp_type``
of this KSP.  The solver study (every configuration on one options file) is
``python -m petsccell.solverstudy``.
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from .defaults import KSP_RTOL, KSP_RTOL_SYMMETRIC_TS, ROLE_BY_PREFIX, SYMMETRIC_TS_APPROXIMATE_ALGEBRAIC
from .defaults import SOLVER_NAMES as NAMES
from .fields import split_groups
from .options import OptionsManager
from .params import ParamError

PARALLEL_DIRECT = ("mumps", "superlu_dist")   # in the order of preference


def parallel_direct():
    """The parallel direct solver package of this PETSc build ('mumps', 'superlu_dist')
    or None."""
    for pkg in PARALLEL_DIRECT:
        if PETSc.Sys.hasExternalPackage(pkg):
            return pkg
    return None


def amg():
    """The algebraic multigrid preconditioner of this build: hypre BoomerAMG or GAMG."""
    return "hypre" if PETSc.Sys.hasExternalPackage("hypre") else "gamg"


def resolve(name, size, pkg="?"):
    """The configuration ``auto`` stands for on ``size`` ranks (other names unchanged);
    ``pkg``: the parallel direct package ('?' = this build's)."""
    if name in (None, "", "auto"):
        if pkg == "?":
            pkg = parallel_direct()
        return "direct" if size == 1 or pkg else "bjacobi"
    if name not in NAMES:
        raise ParamError(f"-cell_solver: '{name}' is not one of {', '.join(NAMES)}")
    return name


# ------------------------------------------------------------- declarations ----
def declarations(dae):
    """(fields, globals) of a DAE (steady mode: with the multipliers)."""
    return tuple(dae.fields), tuple(dae.globals)


def split_ises(dae):
    """Named index sets of the fieldsplit groups of a DAE (``fields.split_groups``; this
    rank's entries)."""
    return [(name, PETSc.IS().createGeneral(idx.astype(PETSc.IntType), comm=dae.comm))
            for name, idx in dae.layout.group_entries(dae.fields, dae.globals).items()]


def field_decomposition(dae):
    """(names, index sets, None): a DM's field decomposition of a DAE (fieldsplit)."""
    pairs = split_ises(dae)
    return [n for n, _ in pairs], [i for _, i in pairs], None


def group_kinds(fields, globals_):
    """Ordered field groups -> 'differential' (some unknown has a time derivative),
    'algebraic' (algebraic fields, with or without global unknowns) or 'global' (global
    unknowns only, e.g. the conserved-quantity multipliers of steady mode)."""
    out = {}
    for name, (fis, _gks) in split_groups(fields, globals_).items():
        if not fis:
            out[name] = "global"
        elif any(fields[i].kind == "differential" for i in fis):
            out[name] = "differential"
        else:
            out[name] = "algebraic"
    return out


def schur_blocks(kinds):
    """The two splits of the Schur configurations: transport (the differential groups)
    and constraint (the algebraic and global-only groups: the flow block, and in steady
    mode the multipliers), each a list of group names."""
    tr = [g for g, k in kinds.items() if k == "differential"]
    co = [g for g, k in kinds.items() if k != "differential"]
    if not tr or not co:
        raise ParamError("-cell_solver fieldsplit_schur*: the model needs field groups with and "
                         "without time derivatives (use -cell_solver direct)")
    return [("transport", tr), ("constraint", co)]


# --------------------------------------------------------------- expansion ----
def _direct_opts(size, pkg, ordering="qmd"):
    if size == 1 and ordering != "natural" and pkg == "mumps":
        # 2-D grids on 1 rank: MUMPS (its own ordering, with pivoting), not PETSc's LU in the
        # qmd order: 5.3x less time on cell2d 16 x 32 with -cell_solver direct, 55x less per
        # factorization of a Keller-Segel 64 x 128 wave Jacobian (docs/solvers.md)
        return {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": pkg}
    if size == 1:
        # PETSc's LU does not pivot: zero diagonals (the constraint rows of the globals, the
        # multipliers) are swapped out first.  Ordering (``ordering``, by the grid: see
        # ordering_for): nested dissection, PETSc's default, is at the mercy of the dense
        # rows and columns of the globals (docs/solvers.md)
        return {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_ordering_type": ordering,
                "pc_factor_nonzeros_along_diagonal": "1e-10"}
    if pkg:
        return {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": pkg}
    return {"ksp_type": "preonly", "pc_type": "redundant"}


def _transport_opts(size, amg_pc=None):
    """An approximate solve of a transport block: ILU on one rank, ASM with overlap 1 and
    ILU subdomain solves on several (or AMG)."""
    if amg_pc == "hypre":
        return {"ksp_type": "preonly", "pc_type": "hypre", "pc_hypre_type": "boomeramg"}
    if amg_pc == "gamg":
        return {"ksp_type": "preonly", "pc_type": "gamg"}
    if size == 1:
        return {"ksp_type": "preonly", "pc_type": "ilu"}
    return {"ksp_type": "preonly", "pc_type": "asm", "pc_asm_overlap": "1", "sub_pc_type": "ilu"}


def ordering_for(dim):
    """The fill-reducing order of PETSc's LU on a grid of dimension ``dim``: 1-D, the
    natural order (points in order, the globals last: a band with a border, no fill outside
    it); 2-D, quotient minimum degree (docs/solvers.md has the measurements)."""
    return "natural" if dim == 1 else "qmd"


def expand(name, kinds, size, rtol=1e-8, pkg="?", ordering="qmd", approximate_algebraic=False):
    """The PETSc options (relative to the KSP's prefix) and the splits (split name ->
    list of field groups) of configuration ``name`` on ``size`` ranks, for field groups
    ``kinds`` (``group_kinds``).  ``pkg``: the parallel direct package ('?' = this build's).
    ``approximate_algebraic``: the block configurations solve their algebraic groups as the
    transport groups (ILU/ASM), not by a direct solve."""
    if pkg == "?":
        pkg = parallel_direct()
    name = resolve(name, size, pkg)
    if name == "direct":
        return _direct_opts(size, pkg, ordering), []
    if name == "redundant":
        return ({"ksp_type": "preonly", "pc_type": "lu" if size == 1 else "redundant"}, [])
    it = {"ksp_rtol": f"{rtol:g}", "ksp_atol": "1e-50", "ksp_gmres_restart": "100", "ksp_max_it": "500"}
    if name == "bjacobi":
        return ({"ksp_type": "gmres", **it, "pc_type": "bjacobi", "sub_ksp_type": "preonly",
                 "sub_pc_type": "lu", "sub_pc_factor_mat_ordering_type": ordering,
                 "sub_pc_factor_nonzeros_along_diagonal": "1e-10"}, [])
    opts = {"ksp_type": "fgmres", **it, "pc_type": "fieldsplit"}
    if name in ("fieldsplit_additive", "fieldsplit_multiplicative", "fieldsplit_symmetric",
                "fieldsplit_symmetric_direct"):
        opts["pc_fieldsplit_type"] = ("symmetric_multiplicative" if name.startswith("fieldsplit_symmetric")
                                      else name.split("_")[1])
        lone = [g for g, k in kinds.items() if k == "global"]
        if lone:       # a block of global unknowns only has a zero diagonal block
            raise ParamError(f"-cell_solver {name}: the split group '{lone[0]}' has global unknowns "
                             f"only (zero diagonal block); use -cell_solver fieldsplit_schur")
        splits = [(g, [g]) for g in kinds]
        for g, k in kinds.items():
            direct = name == "fieldsplit_symmetric_direct" or (k == "algebraic" and not approximate_algebraic)
            sub = _direct_opts(size, pkg, ordering) if direct else _transport_opts(size)
            opts.update({f"fieldsplit_{g}_{key}": v for key, v in sub.items()})
        return opts, splits
    if name in ("fieldsplit_schur", "fieldsplit_schur_amg"):
        splits = schur_blocks(kinds)
        opts.update({"pc_fieldsplit_type": "schur", "pc_fieldsplit_schur_fact_type": "full",
                     "pc_fieldsplit_schur_precondition": "selfp"})
        tr = _transport_opts(size, amg() if name.endswith("_amg") else None)
        opts.update({f"fieldsplit_transport_{k}": v for k, v in tr.items()})
        # the Schur complement S = A11 - A10 A00^-1 A01 (applied with the transport solve
        # above), preconditioned by a direct solve of A11 - A10 diag(A00)^-1 A01
        sc = _direct_opts(size, pkg, ordering)
        opts.update({"fieldsplit_constraint_ksp_type": "gmres", "fieldsplit_constraint_ksp_rtol": "1e-2",
                     "fieldsplit_constraint_ksp_max_it": "50",
                     **{f"fieldsplit_constraint_{k}": v for k, v in sc.items() if k != "ksp_type"}})
        return opts, splits
    raise ParamError(f"-cell_solver: '{name}' is not one of {', '.join(NAMES)}")


# ------------------------------------------------------------------ apply ----
_FS_TYPE = {"additive": PETSc.PC.CompositeType.ADDITIVE,
            "multiplicative": PETSc.PC.CompositeType.MULTIPLICATIVE,
            "symmetric_multiplicative": PETSc.PC.CompositeType.SYMMETRIC_MULTIPLICATIVE,
            "schur": PETSc.PC.CompositeType.SCHUR}
# options of the KSP itself and of its PC: set through the API (no database entry)
_TOP = ("ksp_type", "pc_type", "ksp_rtol", "ksp_atol", "ksp_max_it", "ksp_gmres_restart",
        "pc_factor_mat_solver_type", "pc_fieldsplit_type", "pc_fieldsplit_schur_fact_type",
        "pc_fieldsplit_schur_precondition")


def _top_level(ksp, pc, opts):
    ksp.setType(opts["ksp_type"])
    pc.setType(opts["pc_type"])
    if "ksp_rtol" in opts:
        ksp.setTolerances(rtol=float(opts["ksp_rtol"]), atol=float(opts["ksp_atol"]),
                          max_it=int(opts["ksp_max_it"]))
    if "ksp_gmres_restart" in opts:
        ksp.setGMRESRestart(int(opts["ksp_gmres_restart"]))
    if "pc_factor_mat_solver_type" in opts:
        pc.setFactorSolverType(opts["pc_factor_mat_solver_type"])
    if "pc_fieldsplit_type" in opts:
        pc.setFieldSplitType(_FS_TYPE[opts["pc_fieldsplit_type"]])
    if opts.get("pc_fieldsplit_type") == "schur":
        assert opts["pc_fieldsplit_schur_fact_type"] == "full"
        assert opts["pc_fieldsplit_schur_precondition"] == "selfp"
        pc.setFieldSplitSchurFactType(PETSc.PC.FieldSplitSchurFactType.FULL)
        pc.setFieldSplitSchurPreType(PETSc.PC.FieldSplitSchurPreType.SELFP)


def solver_name(dae):
    """The -cell_solver configuration of a DAE's parameter set ('auto' if none)."""
    if dae is None:
        return "auto"
    return getattr(dae.P, "solver", None) or "auto"


def role_of(ksp):
    """The role of a KSP from its options prefix (eig_, steady_, init_; else ts)."""
    prefix = ksp.getOptionsPrefix() or ""
    for end, role in ROLE_BY_PREFIX:
        if prefix.endswith(end):
            return role
    return "ts"


def configure(ksp, dae=None, solver=None, role=None):
    """Set the default linear solver of ``ksp`` (before the caller's ``setFromOptions``).

    ``solver``: a configuration name (default: the DAE's ``-cell_solver``, else 'auto',
    which is the model's ``solver_hint`` if it has one); ``role``: 'ts' | 'init' | 'steady'
    | 'eig' (the tolerance of iterative solves, ``defaults.KSP_RTOL``; default: from the
    KSP's options prefix).  The fieldsplit configurations need ``dae`` (its declarations
    and ``split_ises``).  Returns the ``options.OptionsManager`` of the sub-solver
    defaults of this KSP's prefix: the caller holds it (``with``) around the KSP's
    ``setFromOptions`` and every solve.  A user's ``-[prefix]pc_type`` or
    ``-[prefix]ksp_type`` of this KSP means no sub-solver defaults at all."""
    role = role or role_of(ksp)
    size = ksp.getComm().getSize()
    name = solver or solver_name(dae)
    hint = dae.model.solver_hint if dae is not None else None
    if name in (None, "", "auto") and hint:
        name = hint                       # the model's own choice for 'auto' (2-D: no whole LU)
    name = resolve(name, size)
    if role == "init" and name == "fieldsplit_schur_amg":
        # the transport rows of the consistent-initialization system are fixed (identity):
        # nothing for AMG to coarsen (GAMG's setup fails on 2 ranks); ILU/ASM is exact there
        name = "fieldsplit_schur"
    kinds = group_kinds(*declarations(dae)) if name.startswith("fieldsplit") else {}
    sym_ts = name.startswith("fieldsplit_symmetric") and role == "ts"
    rtol = KSP_RTOL_SYMMETRIC_TS if sym_ts else KSP_RTOL[role]
    opts, splits = expand(name, kinds, size, rtol=rtol, ordering=ordering_for(dae.layout.dim if dae else 1),
                          approximate_algebraic=sym_ts and SYMMETRIC_TS_APPROXIMATE_ALGEBRAIC)
    pc = ksp.getPC()
    _top_level(ksp, pc, opts)
    ksp.setPreSolve(_reread_suboptions)       # after a ``reset``: the sub-solvers' options again
    manager = OptionsManager(ksp.getOptionsPrefix() or "")
    dm = pc.getDM()
    if dae is not None and dm.handle:
        # the solver's own DM (TS, algebraic SNES, steady KSP) answers with the field groups
        # of the declarations, or with the merged splits of this configuration (below): a
        # KSP reset (the Jacobian pattern grew) drops the PC's splits, and PCFIELDSPLIT
        # then asks the DM
        dm.setCreateFieldDecomposition(lambda dm=None: field_decomposition(dae))
    if manager.user_gave("pc_type") or manager.user_gave("ksp_type"):
        return manager                    # the user's solver: no sub-solver defaults
    if splits:
        ises = dict(split_ises(dae))
        idx = [(sname, np.sort(np.concatenate([ises[g].getIndices() for g in groups])).astype(PETSc.IntType))
               for sname, groups in splits]
        comm = ksp.getComm()

        def decomposition(dm=None):
            return ([n for n, _ in idx], [PETSc.IS().createGeneral(i, comm=comm) for _, i in idx], None)

        names, iss, _ = decomposition()
        pc.setFieldSplitIS(*zip(names, iss))
        if dm.handle:
            dm.setCreateFieldDecomposition(decomposition)
    return manager.update({k: v for k, v in opts.items() if k not in _TOP})


def reset(ksp):
    """KSPReset (the Jacobian's pattern grew) such that the sub-solvers of a PCFIELDSPLIT read
    their options again.  PCFIELDSPLIT calls its sub-KSPs' KSPSetFromOptions only at its
    first set-up: after a reset its recreated sub-solvers were PETSc's defaults (ILU on every
    block) and every -fieldsplit_* option, the user's and this module's, was ignored.  The
    KSP's pre-solve hook (installed by ``configure``) sets the PC up and re-reads them before
    the next solve (the options manager of ``configure`` is held around the solves)."""
    ksp.reset()
    ksp.setAttr("petsccell_reread", True)


def _reread_suboptions(ksp, b, x):
    if not ksp.getAttr("petsccell_reread"):
        return
    ksp.setAttr("petsccell_reread", None)
    pc = ksp.getPC()
    if pc.getType() != "fieldsplit":
        return
    ksp.setUp()
    for sub in pc.getFieldSplitSubKSP():
        sub.setFromOptions()


def describe(ksp):
    """One line naming the solver a set-up KSP uses (for logs and tests)."""
    pc = ksp.getPC()
    s = f"{ksp.getType()}+{pc.getType()}"
    if pc.getType() == "lu":
        try:
            s += f"({pc.getFactorSolverType()})"
        except PETSc.Error:
            pass
    return s
