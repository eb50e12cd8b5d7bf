"""Linear solver configurations (petsccell/solvers.py, run by petsccell/solverstudy.py): each one, on 1 and 2 ranks, runs
the simplified model (options/simplified.opts, small N, short time) to the v_b of the
1-rank LU run; the 2-rank default is a parallel solver, not PCREDUNDANT; the user's
PETSc options win.

Run as a script (``mpiexec -n 2 python tests/test_solvers.py NAME...``) it prints one JSON
line per configuration: what the 2-rank test reads."""
import json
import os
import subprocess
import sys

import petsc4py

petsc4py.init([sys.argv[0]])

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from petsc4py import PETSc  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from helpers import MPIEXEC, ROOT, clean_env, model  # noqa: E402

from petsccell import params, solvers, solverstudy  # noqa: E402
from petsccell.params import ParamError  # noqa: E402

OPTS = os.path.join(ROOT, "options", "simplified.opts")
SHORT = ["-cell_N", "40", "-cell_t_final", "30", "-cell_output_dt", "5", "-cell_perturb_amp", "0.2",
         "-cell_progress", "0"]
CONFIGS = [n for n in solvers.NAMES if n != "auto"]
# Newton stops at rtol = atol = 1e-10 and the iterative configurations solve to ksp_rtol
# 1e-8, so the runs may differ at the 1e-10 level; measured (2026-12-16): <= 4e-12 of
# max |v_b| on 1 and 2 ranks (bjacobi on 2 ranks the largest)
TOL = 1e-9


def run_case(solver, comm, extra=()):
    return solverstudy.run(params.from_options_file(OPTS, SHORT + list(extra)), solver, comm)[1]


def close(a, ref):
    a, r = np.asarray(a), np.asarray(ref)
    return a.shape == r.shape and np.max(np.abs(a - r)) <= TOL * np.max(np.abs(r))


@pytest.fixture(scope="module")
def ref():
    return run_case("direct", PETSc.COMM_SELF)


# ------------------------------------------------------------ the choices ----
def test_every_cell_solver_choice_expands_and_other_names_are_refused():
    """Each choice -cell_solver offers is accepted as an option and expands, on 1 and 2 ranks,
    with and without a parallel direct package, into KSP and PC types of PETSc (fieldsplit
    with its splits, the others without); a name that is not a choice is refused by the
    option and by the expansion alike, with one line: fails when the option and the
    expansion disagree about a name."""
    kinds = {"actin": "differential", "integrin": "differential", "flow": "algebraic"}
    types = lambda T: {v for k, v in vars(T).items() if not k.startswith("_")}      # noqa: E731
    ksps, pcs = types(PETSc.KSP.Type), types(PETSc.PC.Type)
    choices = params.PARAM_BY_NAME["solver"].choices
    assert {"auto", "direct", "bjacobi", "fieldsplit_schur"} <= set(choices)
    for name in choices:
        assert params.build({"solver": name}).solver == name
        for size in (1, 2):
            for pkg in ("mumps", None):
                opts, splits = solvers.expand(name, kinds, size, pkg=pkg)
                assert opts["ksp_type"] in ksps and opts["pc_type"] in pcs, (name, size, pkg)
                assert all(v in pcs for k, v in opts.items() if k.endswith("pc_type")), (name, opts)
                assert (opts["pc_type"] == "fieldsplit") == bool(splits), (name, size, pkg)
    for bad in ("lu", "fieldsplit", "Direct"):
        with pytest.raises(ParamError, match="not one of") as e:
            params.build({"solver": bad})
        assert "\n" not in str(e.value)
        with pytest.raises(ParamError, match="not one of"):
            solvers.expand(bad, kinds, 1)


def test_symmetric_direct_solves_every_block_directly():
    """fieldsplit_symmetric_direct: the symmetric block Gauss-Seidel of fieldsplit_symmetric
    with a direct solve of every group, the transport ones too (MUMPS on a 2-D grid of one
    rank and on several ranks, PETSc's LU in the given order otherwise), where
    fieldsplit_symmetric has ILU/ASM on the transport groups."""
    kinds = {"actin": "differential", "integrin": "differential", "flow": "algebraic", "edge": "differential"}
    for size, pkg, ordering, want in ((1, "mumps", "qmd", "mumps"), (2, "mumps", "qmd", "mumps"),
                                      (1, "mumps", "natural", None)):
        d, _ = solvers.expand("fieldsplit_symmetric_direct", kinds, size, pkg=pkg, ordering=ordering)
        s, _ = solvers.expand("fieldsplit_symmetric", kinds, size, pkg=pkg, ordering=ordering)
        assert d["pc_fieldsplit_type"] == s["pc_fieldsplit_type"] == "symmetric_multiplicative"
        for g in kinds:
            assert d[f"fieldsplit_{g}_pc_type"] == "lu", (g, size)
            assert d.get(f"fieldsplit_{g}_pc_factor_mat_solver_type") == want, (g, size, ordering)
        assert s["fieldsplit_actin_pc_type"] in ("ilu", "asm")


def test_bad_solver_name_is_one_line_exit_2(tmp_path):
    from helpers import run_cli
    r = run_cli(["-cell_solver", "lu", "-cell_N", "16", "-cell_t_final", "1",
                 "-cell_output", str(tmp_path / "x.h5")])
    lines = [line for line in r.stderr.splitlines() if line.startswith("petsccell")]
    assert r.returncode == 2 and len(lines) == 1 and "-cell_solver: 'lu' is not one of" in lines[0]
    assert "Traceback" not in r.stderr


def test_default_by_ranks_and_build():
    kinds = {"actin": "differential", "flow": "algebraic"}
    # 1 rank, 1-D grid: PETSc's LU in the natural (banded) order
    o1 = solvers.expand("auto", kinds, 1, pkg="mumps", ordering="natural")[0]
    assert (o1["ksp_type"], o1["pc_type"]) == ("preonly", "lu") and "pc_factor_mat_solver_type" not in o1
    assert o1["pc_factor_mat_ordering_type"] == "natural"
    # PETSc's LU does not pivot: zero diagonals (constraint rows) are swapped out first
    assert float(o1["pc_factor_nonzeros_along_diagonal"]) > 0
    # 1 rank, 2-D grid: MUMPS where the build has it (no PETSc ordering passed to it), else
    # PETSc's LU in the qmd order
    o1 = solvers.expand("auto", kinds, 1, pkg="mumps", ordering="qmd")[0]
    assert o1["pc_factor_mat_solver_type"] == "mumps" and "pc_factor_mat_ordering_type" not in o1
    o1 = solvers.expand("auto", kinds, 1, pkg=None, ordering="qmd")[0]
    assert o1["pc_factor_mat_ordering_type"] == "qmd" and "pc_factor_mat_solver_type" not in o1
    o2, _ = solvers.expand("direct", kinds, 2, pkg="mumps")
    assert (o2["pc_type"], o2["pc_factor_mat_solver_type"]) == ("lu", "mumps")
    assert solvers.expand("direct", kinds, 2, pkg=None)[0]["pc_type"] == "redundant"
    assert solvers.expand("auto", kinds, 2, pkg=None)[0]["pc_type"] == "bjacobi"
    assert solvers.expand("auto", kinds, 2, pkg="superlu_dist")[0]["pc_factor_mat_solver_type"] == "superlu_dist"
    # auto: the direct solve on one rank; on two, MUMPS or SuperLU_dist where the build has
    # one (this one has MUMPS: test_this_build_has_a_parallel_direct_solver), else block Jacobi
    assert solvers.resolve("auto", 2, pkg="mumps") == solvers.resolve("auto", 2, pkg="superlu_dist") == "direct"
    assert solvers.resolve("auto", 2, pkg=None) == "bjacobi" and solvers.resolve("auto", 2) == "direct"
    assert solvers.resolve("auto", 1, pkg=None) == solvers.resolve("auto", 1) == "direct"


def test_this_build_has_a_parallel_direct_solver():
    """.ci/bootstrap.sh builds PETSc against Debian's MUMPS and SuperLU_dist."""
    assert PETSc.Sys.hasExternalPackage("mumps") and PETSc.Sys.hasExternalPackage("superlu_dist")
    assert solvers.parallel_direct() == "mumps"


def test_splits_from_the_declarations():
    simp = solvers.group_kinds(*solvers.declarations(model()))
    assert simp == {"actin": "differential", "integrin": "differential", "flow": "algebraic"}
    full = solvers.group_kinds(*solvers.declarations(model(name="full")))
    assert solvers.schur_blocks(full) == [("transport", ["actin", "myosin", "integrin"]),
                                          ("constraint", ["flow"])]
    star = solvers.group_kinds(*solvers.declarations(model(name="full", readings={"myosin": "star"})))
    assert star["myosin"] == "algebraic"          # quasi-static myosin joins the constraint block
    opts, splits = solvers.expand("fieldsplit_additive", simp, 1)
    assert splits == [("actin", ["actin"]), ("integrin", ["integrin"]), ("flow", ["flow"])]
    assert opts["fieldsplit_flow_pc_type"] == "lu" and opts["fieldsplit_actin_pc_type"] == "ilu"


# ----------------------------------------------------------------- 1 rank ----
@pytest.mark.parametrize("solver", CONFIGS)
def test_one_rank_matches_lu(solver, ref):
    r = run_case(solver, PETSc.COMM_SELF)
    assert close(r["head"], ref["head"]), (r["head"][-1], ref["head"][-1])
    assert r["headline"] == "v_b"                 # the simplified model's headline observable
    if solver in ("direct", "redundant"):
        assert (r["ksp"], r["pc"], r["linear_its"]) == ("preonly", "lu", r["newton_its"])
    else:
        assert r["ksp"] in ("gmres", "fgmres") and r["linear_its"] >= r["newton_its"]
    if solver.startswith("fieldsplit_schur"):
        assert r["splits"] == ["fieldsplit_transport_", "fieldsplit_constraint_"]
        assert r["sub_pc"][0] == ("gamg" if solver.endswith("amg") else "ilu")
    elif solver.startswith("fieldsplit"):
        assert r["splits"] == ["fieldsplit_actin_", "fieldsplit_integrin_", "fieldsplit_flow_"]


def test_user_options_win(ref):
    opts = PETSc.Options()
    opts.setValue("pc_type", "lu")
    opts.setValue("ksp_type", "preonly")
    try:
        r = run_case("fieldsplit_schur", PETSc.COMM_SELF)
        leaked = [k for k in opts.getAll() if k.startswith("fieldsplit_")]
    finally:
        opts.delValue("pc_type")
        opts.delValue("ksp_type")
    assert (r["ksp"], r["pc"]) == ("preonly", "lu") and leaked == []
    assert close(r["head"], ref["head"])


def test_sub_solver_option_of_the_user_is_kept():
    opts = PETSc.Options()
    opts.setValue("fieldsplit_transport_pc_type", "jacobi")
    try:
        r = run_case("fieldsplit_schur", PETSc.COMM_SELF)
        assert opts.getString("fieldsplit_transport_pc_type") == "jacobi"
    finally:
        opts.delValue("fieldsplit_transport_pc_type")
    assert r["sub_pc"][0] == "jacobi"


# ------------------------------------------------- steady Newton (1 rank) ----
def test_steady_solve_with_a_multiplier():
    """The steady KSP (no DM; a conserved-myosin multiplier, a global-only split group):
    the Schur and block-Jacobi configurations reach the direct solve's state; the per-group
    ones refuse with one line (zero diagonal block)."""
    from helpers import simulate
    from petsccell.continuation import SteadySolver, steady_model_from
    s = simulate({"model": "full", "N": 40, "t_final": 200.0, "output_dt": 50.0, "perturb_amp": 0.0,
                  "perturb_sym": 0.1, "mu": 10.0})
    states = {}
    for name in ("direct", "bjacobi", "fieldsplit_schur", "fieldsplit_additive"):
        sm, Xs = steady_model_from(s.dae, s.X)
        S = SteadySolver(sm, param="Adh0")
        try:
            S.ksp_options = solvers.configure(S.ksp, sm, name, role="steady")
        except params.ParamError as e:
            states[name] = str(e)
            continue
        with S.ksp_options:
            S.ksp.setFromOptions()
        states[name] = (S.solve(Xs).X, S.ksp.getIterationNumber())
        # the sub-solver defaults were in the database only while the steady KSP used them
        assert not [k for k in PETSc.Options().getAll() if k.startswith("steady_")]
    X0 = states["direct"][0]
    for name in ("bjacobi", "fieldsplit_schur"):
        X, its = states[name]
        d = X.copy()
        d.axpy(-1.0, X0)
        assert d.norm(PETSc.NormType.INFINITY) <= 1e-8 * X0.norm(PETSc.NormType.INFINITY)
        assert its >= 1
    assert "'conserved' has global unknowns only" in states["fieldsplit_additive"]


# ---------------------------------------------------------------- 2 ranks ----
@pytest.mark.mpi
def test_two_ranks_match_one_rank_lu(ref):
    cmd = [*MPIEXEC, "-n", "2", sys.executable, os.path.abspath(__file__), "auto", *CONFIGS]
    p = subprocess.run(cmd, capture_output=True, text=True, timeout=600, cwd=ROOT, env=clean_env())
    assert p.returncode == 0, p.stderr[-3000:]
    res = {r["solver"]: r for r in (json.loads(line) for line in p.stdout.splitlines() if line.startswith("{"))}
    assert set(res) == {"auto", *CONFIGS}
    for name, r in res.items():
        assert r["ranks"] == 2
        assert close(r["head"], ref["head"]), (name, r["head"][-1], ref["head"][-1])
    d = res["auto"]
    assert (d["used"], d["ksp"], d["pc"], d["package"]) == ("direct", "preonly", "lu", "mumps")
    assert res["redundant"]["pc"] == "redundant"
    assert res["bjacobi"]["pc"] == "bjacobi" and res["bjacobi"]["linear_its"] > res["bjacobi"]["newton_its"]


if __name__ == "__main__":
    for name in sys.argv[1:]:
        r = run_case(name, PETSc.COMM_WORLD)
        if PETSc.COMM_WORLD.getRank() == 0:
            print(json.dumps(r), flush=True)
