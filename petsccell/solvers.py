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
  fieldsplit_schur          FGMRES + Schur complement of the constraint block
                            (algebraic groups and globals: the flow block) with the transport
                            block (groups with a time derivative) by ASM/ILU
  fieldsplit_schur_amg      the same with algebraic multigrid (hypre BoomerAMG if in the
                            build, else GAMG) for the transport block

Field groups come from the declarations (``fields.split_groups``); nothing here knows a
model's field names.  Defaults of the sub-solvers (``fieldsplit_<split>_...``,
``sub_...``) are put into the options database only where the user gave none, and not at
all when the user names a ``-[prefix]pc_type`` or ``-[prefix]ksp_type`` of this KSP.
"""
from __future__ import annotations

import numpy as np
from petsc4py import PETSc

from .fields import split_groups
from .params import ParamError

from .params import SOLVER_NAMES as NAMES

# relative tolerance of the iterative configurations, by the role of the KSP: the Newton
# iterations stop at rtol 1e-10 (TS, init) and the Arnoldi iteration needs accurate
# inverses
RTOL = {"ts": 1e-8, "init": 1e-8, "steady": 1e-10, "eig": 1e-12}
# fieldsplit_symmetric in the time steps: an inexact Newton step of relative accuracy 1e-5
# took as many Newton iterations as 1e-8 on the 2-D cell (64 x 128, docs/solvers.md)
RTOL_SYMMETRIC_TS = 1e-5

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
    """(fields, globals) of a DAE object (core v1: ``dae.fields``; core v2: its model)."""
    for obj in (dae, getattr(dae, "model", None)):
        if obj is None:
            continue
        f = getattr(obj, "fields", None) or getattr(obj, "FIELDS", None)
        if f is not None:
            g = getattr(obj, "globals", None)
            if g is None:
                g = getattr(obj, "GLOBALS", ())
            return tuple(f), tuple(g)
    raise TypeError("solver configuration: the DAE declares no fields")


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
    if size == 1:
        # PETSc's LU does not pivot: zero diagonals (the constraint rows of the globals, the
        # multipliers) are swapped out first.  Ordering (``ordering``, by the grid: see
        # ordering_for): nested dissection, PETSc's default, is at the mercy of the dense
        # rows and columns of the globals (1-D simplified model, N = 400, 50 min: 1.2e11 LU
        # flops against 9.3e7 in the natural order, once the pattern had grown by blocks)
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
    it; qmd took 15 s for the consistent initial state at N = 1600, natural 0.1 s); 2-D,
    quotient minimum degree (cell2d's flow block, 32 x 64, 4 model minutes: 12.0 s with nd,
    8.5 s with qmd)."""
    return "natural" if dim == 1 else "qmd"


def expand(name, kinds, size, rtol=1e-8, pkg="?", ordering="qmd"):
    """The PETSc options (relative to the KSP's prefix) and the splits (split name ->
    list of field groups) of configuration ``name`` on ``size`` ranks, for field groups
    ``kinds`` (``group_kinds``).  ``pkg``: the parallel direct package ('?' = this build's)."""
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
    if name in ("fieldsplit_additive", "fieldsplit_multiplicative", "fieldsplit_symmetric"):
        opts["pc_fieldsplit_type"] = {"fieldsplit_symmetric": "symmetric_multiplicative"}.get(
            name, name.split("_")[1])
        lone = [g for g, k in kinds.items() if k == "global"]
        if lone:       # a block of global unknowns only has a zero diagonal block
            raise ParamError(f"-cell_solver {name}: the split group '{lone[0]}' has global unknowns "
                             f"only (zero diagonal block); use -cell_solver fieldsplit_schur")
        splits = [(g, [g]) for g in kinds]
        for g, k in kinds.items():
            sub = _direct_opts(size, pkg, ordering) if k == "algebraic" else _transport_opts(size)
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
_ours = {}          # KSP prefix -> {option name: value} this module put into the database
_split_dms = set()  # handles of DMs whose field decomposition configure() set


def _user_gave(db, key):
    ours = {k: v for d in _ours.values() for k, v in d.items()}
    return db.hasName(key) and ours.get(key) != db.getString(key)


def _drop(db, entries):
    for key, value in entries.items():
        if db.hasName(key) and db.getString(key) == value:
            db.delValue(key)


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


def reset():
    """Remove every default this module put into the options database."""
    db = PETSc.Options()
    for prefix in list(_ours):
        _drop(db, _ours.pop(prefix))


def solver_name(dae):
    """The -cell_solver configuration of a DAE's parameter set ('auto' if none)."""
    for obj in (dae, getattr(dae, "model", None)):
        P = getattr(obj, "P", None)
        if P is not None and getattr(P, "solver", None):
            return P.solver
    return "auto"


def configure(ksp, dae=None, solver=None, role="ts"):
    """Set the default linear solver of ``ksp`` (before the caller's ``setFromOptions``).

    ``solver``: a configuration name (default: the DAE's ``-cell_solver``, else 'auto');
    ``role``: 'ts' | 'init' | 'steady' | 'eig' (the tolerance of iterative solves, RTOL).
    The fieldsplit configurations need ``dae`` (its declarations and ``split_ises()``).
    Returns the configuration name used ('auto' resolved)."""
    size = ksp.getComm().getSize()
    name = solver or solver_name(dae)
    hint = getattr(getattr(dae, "model", None), "solver_hint", None)
    if name in (None, "", "auto") and hint:
        name = hint                       # the model's own choice for 'auto' (2-D: no whole LU)
    name = resolve(name, size)
    if role == "init" and name == "fieldsplit_schur_amg":
        # the transport rows of the consistent-initialization system are fixed (identity):
        # nothing for AMG to coarsen (GAMG's setup fails on 2 ranks); ILU/ASM is exact there
        name = "fieldsplit_schur"
    needs_fields = name.startswith("fieldsplit")
    kinds = group_kinds(*declarations(dae)) if needs_fields else {}
    rtol = RTOL_SYMMETRIC_TS if (name == "fieldsplit_symmetric" and role == "ts") else RTOL[role]
    layout = getattr(dae, "layout", None)
    opts, splits = expand(name, kinds, size, rtol=rtol, ordering=ordering_for(getattr(layout, "dim", 1)))
    pc = ksp.getPC()
    _top_level(ksp, pc, opts)
    prefix = ksp.getOptionsPrefix() or ""
    db = PETSc.Options()
    _drop(db, _ours.pop(prefix, {}))      # the defaults of an earlier configuration of this prefix
    if _user_gave(db, prefix + "pc_type") or _user_gave(db, prefix + "ksp_type"):
        return name                       # the user's solver: no sub-solver defaults
    if splits:
        ises = dict(dae.split_ises())
        idx = [(sname, np.sort(np.concatenate([ises[g].getIndices() for g in groups])).astype(PETSc.IntType))
               for sname, groups in splits]
        comm = ksp.getComm()

        def decomposition(dm=None):
            return ([n for n, _ in idx], [PETSc.IS().createGeneral(i, comm=comm) for _, i in idx], None)

        names, iss, _ = decomposition()
        pc.setFieldSplitIS(*zip(names, iss))
        dm = pc.getDM()
        if dm.handle:
            # the solver's own DM (TS, algebraic SNES, steady KSP) answers with the same
            # splits: a KSP reset (the Jacobian pattern grew) drops the PC's splits, and
            # PCFIELDSPLIT then asks the DM
            dm.setCreateFieldDecomposition(decomposition)
            _split_dms.add(dm.handle)
    elif dae is not None and pc.getDM().handle in _split_dms:
        # an earlier configuration of this DM set its splits: back to the field groups
        _split_dms.discard(pc.getDM().handle)
        pc.getDM().setCreateFieldDecomposition(
            lambda dm=None: tuple(map(list, zip(*dae.split_ises()))) + (None,))
    mine = _ours.setdefault(prefix, {})
    for key, value in opts.items():
        full = prefix + key
        if key not in _TOP and not _user_gave(db, full):
            db.setValue(full, value)
            mine[full] = value
    return name


ROLE_BY_PREFIX = (("eig_", "eig"), ("steady_", "steady"), ("init_", "init"))


def role_of(ksp):
    """The role of a KSP from its options prefix (eig_, steady_, init_; else ts)."""
    prefix = ksp.getOptionsPrefix() or ""
    for end, role in ROLE_BY_PREFIX:
        if prefix.endswith(end):
            return role
    return "ts"


def direct(ksp, dae=None):
    """The default linear solver of a KSP petsccell creates: ``configure`` with the DAE's
    ``-cell_solver`` (default ``auto``: LU on one rank; MUMPS, else SuperLU_dist, on several
    ranks) and the role read from the KSP's prefix.  The name is the core's entry point
    (run, dae, continuation, stability call it before their ``setFromOptions``)."""
    configure(ksp, dae, role=role_of(ksp))
    return ksp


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


# ------------------------------------------------------------------ study ----
def run(P, solver, comm=None, log=None):
    """Run ``P`` (a parameter set) with ``-cell_solver solver`` (every KSP of the run:
    consistent initialization and time steps); returns (simulation, facts): the
    configuration used, the TS's KSP/PC types (factor package, splits and their PC
    types), steps, Newton and linear iterations of the TS, the name of the model's headline
    observable ('headline') and its records ('head', rank 0)."""
    from . import params
    from .run import Simulation

    comm = comm or PETSc.COMM_WORLD
    sim = Simulation(params.with_values(P, solver=solver), comm=comm, log=log or (lambda *a, **k: None))
    try:
        stats = sim.run()
        ksp = sim.ts.getSNES().getKSP()
        pc = ksp.getPC()
        out = {"solver": solver, "used": resolve(solver, comm.getSize()), "ksp": ksp.getType(),
               "pc": pc.getType(), "ranks": comm.getSize(), "steps": int(stats["steps"]),
               "newton_its": int(stats["newton_its"]), "linear_its": int(stats["linear_its"]),
               "wall_time": float(stats["wall_time"]), "headline": sim.model.model.headline,
               "head": [float(v) for _, v in sim.records]}
        if pc.getType() == "lu":
            out["package"] = pc.getFactorSolverType()
        if pc.getType() == "fieldsplit":
            subs = pc.getFieldSplitSubKSP()
            out["splits"] = [k.getOptionsPrefix() for k in subs]
            out["sub_pc"] = [k.getPC().getType() for k in subs]
    finally:
        reset()
    return sim, out


def main(argv=None):
    """python -m petsccell.solvers OPTIONS_FILE [NAME ...] [-cell_... value ...]: one line per
    configuration (default: all) with Newton and linear iterations of the run and the final
    value of the model's headline observable ('headline', 'head_final'; rank 0)."""
    import json
    import sys

    from . import params
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0].startswith("-"):
        print(main.__doc__.strip(), file=sys.stderr)
        return 2
    path, rest = argv[0], argv[1:]
    names = []
    while rest and not rest[0].startswith("-"):
        names.append(rest.pop(0))
    bad = [n for n in names if n not in NAMES]
    if bad:
        print(f"petsccell.solvers: error: unknown configuration '{bad[0]}' (one of {', '.join(NAMES)})",
              file=sys.stderr)
        return 2
    try:
        P = params.from_options_file(path, rest + ["-cell_progress", "0"])
    except params.ParamError as e:
        print(f"petsccell.solvers: error: {e}", file=sys.stderr)
        return 2
    db = PETSc.Options()
    for k in db.getAll():        # -cell_ options of the command line were read above
        if k.startswith("cell_"):
            db.getString(k, "")
    comm = PETSc.COMM_WORLD
    for name in names or NAMES:
        try:
            _, r = run(P, name, comm)
        except Exception as e:          # a configuration that fails is a result: report it
            if comm.getRank() == 0:
                msg = str(e).strip().splitlines()
                print(json.dumps({"solver": name, "ranks": comm.getSize(),
                                  "failed": msg[-1] if msg else type(e).__name__}), flush=True)
            continue
        if comm.getRank() == 0:
            r["head_final"] = r["head"][-1] if r["head"] else float("nan")
            r["linear_per_newton"] = r["linear_its"] / max(r["newton_its"], 1)
            del r["head"]
            print(json.dumps(r), flush=True)
    return 0


if __name__ == "__main__":
    import sys
    sys.exit(main())
