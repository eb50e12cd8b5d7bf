"""The options of issue 16 in the time integration (benchmarks/README.md):

- the preconditioner after a growth of the Jacobian's pattern: with the KSPReset
  (``-cell_pc_reset 1``, the default; ``solvers.reset``) or without it (0: PCSetUp redoes
  the symbolic set-up) the sub-solvers are the configured ones and the user's;
- the variable-order TSBDF (``-cell_bdf_adapt_order``, ``run.BDFOrderController``): its
  local-error estimate is TSBDF's own, it uses the orders above 2, it delivers the accuracy
  its tolerance asks for, and it refuses a TS that is not BDF.
"""
import os

import numpy as np
import pytest

from petsccell import study

PETSc = study.init()

from petsccell import params  # noqa: E402
from petsccell.run import BDFOrderController, Simulation, lte_weights  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _run(opts, extra, petsc=None, before_run=None):
    path = os.path.join(ROOT, "options", opts)
    P = params.from_options_file(path, list(extra) + ["-cell_progress", "0"])
    pe = dict(study.file_petsc_options(path), **(petsc or {}))
    with study.petsc_options(None, pe):
        sim = Simulation(P, comm=PETSc.COMM_SELF, output=None, log=lambda *a, **k: None)
        sim.before_run = before_run
        st = sim.run()
    return sim, st


CELL2D = ["-cell_Nr", "8", "-cell_Nphi", "16", "-cell_t_final", "0.05"]


def _sub_pcs(sim):
    pc = sim.ts.getSNES().getKSP().getPC()
    return {k.getOptionsPrefix(): k.getPC().getType() for k in pc.getFieldSplitSubKSP()}


@pytest.mark.parametrize("reset", [False, True])
def test_fieldsplit_subsolvers_survive_a_pattern_growth(reset):
    """cell2d on 8 x 16 with fieldsplit_symmetric: the pattern grows in the first steps.
    The sub-solvers after it are the configured ones, with and without the reset
    (-cell_pc_reset 1 | 0): in the time steps ILU on every block (the flow and myosin blocks
    too: defaults.SYMMETRIC_TS_APPROXIMATE_ALGEBRAIC); and a user's -fieldsplit_* options
    hold after the reset (before solvers.reset, PCFIELDSPLIT's recreated sub-solvers were
    PETSc's defaults and the user's LU on the flow block silently became ILU)."""
    flag = ["-cell_pc_reset", "1" if reset else "0"]
    sim, st = _run("cell2d.opts", CELL2D + flag)
    assert sim.dae.counters["pattern_growth"] >= 1
    assert set(_sub_pcs(sim).values()) == {"ilu"}, _sub_pcs(sim)
    user = {"fieldsplit_flow_pc_type": "lu", "fieldsplit_actin_pc_type": "jacobi"}
    sim_u, st_u = _run("cell2d.opts", CELL2D + flag, petsc=user)
    assert sim_u.dae.counters["pattern_growth"] >= 1
    pcs = _sub_pcs(sim_u)
    assert pcs["fieldsplit_flow_"] == "lu" and pcs["fieldsplit_actin_"] == "jacobi", pcs
    assert pcs["fieldsplit_myosin_"] == "ilu" and pcs["fieldsplit_edge_"] == "ilu", pcs
    # with LU on the flow block the outer FGMRES needs few iterations per Newton step
    assert st_u["linear_its"] <= 4 * st_u["newton_its"] < st["linear_its"], (st_u, st)


def test_reset_or_not_the_same_iterations_with_fieldsplit():
    """With the sub-solvers kept over the reset, -cell_pc_reset 1 and 0 run the same
    preconditioner: the same steps, Newton and FGMRES iterations, the same state to 1e-10
    (cell2d, 8 x 16, fieldsplit_symmetric)."""
    a, sa = _run("cell2d.opts", CELL2D + ["-cell_pc_reset", "0"])
    b, sb = _run("cell2d.opts", CELL2D + ["-cell_pc_reset", "1"])
    assert b.dae.counters["pattern_growth"] >= 1
    for k in ("steps", "newton_its", "linear_its"):
        assert sa[k] == sb[k], (k, sa[k], sb[k])
    xa, xb = a.X.getArray(), b.X.getArray()
    assert np.max(np.abs(xa - xb)) <= 1e-10 * np.max(np.abs(xa))


def test_no_reset_gives_the_same_solution_with_a_direct_solver():
    """With one LU of the whole Jacobian the preconditioner is exact either way: the runs
    with and without the reset agree to round-off, and the pattern did grow."""
    a, sa = _run("cell2d.opts", CELL2D + ["-cell_solver", "direct", "-cell_pc_reset", "0"])
    b, sb = _run("cell2d.opts", CELL2D + ["-cell_solver", "direct", "-cell_pc_reset", "1"])
    assert a.dae.counters["pattern_growth"] >= 1
    assert sa["steps"] == sb["steps"] and sa["newton_its"] == sb["newton_its"]
    xa, xb = a.X.getArray(), b.X.getArray()
    assert np.max(np.abs(xa - xb)) <= 1e-9 * np.max(np.abs(xa))


def test_lte_weights_annihilate_polynomials():
    """TSBDF_VecLTE of order k is the difference of the order-k and order-(k+1) derivative
    formulas: zero on polynomials of degree k, nonzero on degree k + 1."""
    T = np.array([1.0, 0.9, 0.75, 0.7, 0.5, 0.45, 0.3])
    for k in (1, 2, 3, 4, 5):
        w = lte_weights(T, k)
        assert abs(w.sum()) < 1e-12
        assert abs(np.dot(w, T[:k + 2] ** k)) < 1e-9
        assert abs(np.dot(w, T[:k + 2] ** (k + 1))) > 1e-6


def test_bdf_adapt_order_estimate_orders_and_accuracy():
    """Simplified model, N = 100, 1500 min (bench_peer's case): the controller's error
    estimate equals TSBDF's own (TSEvaluateWLTE) at every step, it runs at orders 3-5 for most
    steps, and v_b(1500 min) at -ts_rtol 1e-6 is within 1e-4 relative of a TSBDF 5 run at
    1e-9 (bench_peer: 3.8e-5 with one Newton step per time step)."""
    extra = ["-cell_N", "100", "-cell_t_final", "1500", "-cell_output_dt", "1500"]
    ref, st_ref = _run("simplified.opts", extra, {"ts_bdf_order": "5", "ts_rtol": "1e-9", "ts_atol": "1e-9"})
    ctl = {}

    def checked(sim, ts):
        sim.bdf_control = ctl["c"] = BDFOrderController(ts, kmax=5, check=True)

    sim, st = _run("simplified.opts", extra + ["-cell_bdf_adapt_order", "1"],
                   {"ts_rtol": "1e-6", "ts_atol": "1e-6"}, before_run=checked)
    c = ctl["c"].summary()
    assert c["estimate_vs_petsc"] < 1e-8, c
    by = c["steps_by_order"]
    assert sum(n for k, n in by.items() if k >= 3) > 0.5 * sum(by.values()), c
    assert c["order_changes"] >= 2
    err = abs(st["final_v_b"] - st_ref["final_v_b"]) / abs(st_ref["final_v_b"])
    assert err < 1e-4, (err, st["final_v_b"], st_ref["final_v_b"])


def test_bdf_adapt_order_through_the_option_uses_high_orders():
    """-cell_bdf_adapt_order 1 installs the controller (orders up to 4) and -ts_bdf_order
    sets its highest order."""
    extra = ["-cell_N", "50", "-cell_t_final", "300", "-cell_output_dt", "300", "-cell_bdf_adapt_order", "1"]
    sim, _ = _run("simplified.opts", extra)
    assert max(sim.bdf_control.summary()["steps_by_order"]) == 4
    sim3, _ = _run("simplified.opts", extra, {"ts_bdf_order": "3"})
    assert max(sim3.bdf_control.summary()["steps_by_order"]) == 3


def test_bdf_adapt_order_refuses_other_ts_types():
    with pytest.raises(ValueError, match="needs -ts_type bdf"):
        _run("simplified.opts", ["-cell_N", "20", "-cell_t_final", "1", "-cell_bdf_adapt_order", "1"],
             {"ts_type": "rosw"})


def test_pc_reset_is_the_default():
    """The default keeps the reset (the 2-D runs of docs/reproduction.md were made with it)."""
    P = params.from_options_file(os.path.join(ROOT, "options", "cell2d.opts"), [])
    assert P.pc_reset is True


def test_no_reset_on_two_ranks_is_refused(tmp_path):
    """-cell_pc_reset 0 with the fieldsplit blocks on 2 ranks: one line and exit 2 before
    any output (it ended in PETSc error 60, 'Cannot reuse matrix', at the first pattern
    growth); the default on 2 ranks runs and its blocks are the configured ASM/ILU."""
    from helpers import run_cli
    out = tmp_path / "r.h5"
    base = ["-options_file", os.path.join(ROOT, "options", "cell2d.opts"), "-cell_Nr", "8", "-cell_Nphi", "16",
            "-cell_t_final", "0.02", "-cell_output", str(out)]
    r = run_cli(base + ["-cell_pc_reset", "0"], n=2)
    assert r.returncode == 2 and "-cell_pc_reset 0 needs 1 rank" in r.stderr, r.stderr
    assert "Traceback" not in r.stderr and not out.exists()
    r = run_cli(base + ["-ksp_view"], n=2)
    assert r.returncode == 0, r.stderr
    views = r.stdout.split("PC Object: (fieldsplit_flow_)")
    assert len(views) > 3                              # -ksp_view after every solve
    assert "type: asm" in views[-1][:200], views[-1][:200]     # the last one: after the growth


def test_direct_on_a_2d_grid_is_mumps_and_agrees_with_petscs_lu():
    """-cell_solver direct on 1 rank on the 2-D cell factors by MUMPS (solvers._direct_opts;
    PETSc's LU in the qmd order took 22x the time on 16 x 32, docs/solvers.md), and its run
    is PETSc's LU's: the same steps and Newton iterations, the state to 1e-9."""
    a, sa = _run("cell2d.opts", CELL2D + ["-cell_solver", "direct"])
    pc = a.ts.getSNES().getKSP().getPC()
    assert pc.getType() == "lu" and pc.getFactorSolverType() == "mumps"
    b, sb = _run("cell2d.opts", CELL2D + ["-cell_solver", "direct"],
                 petsc={"pc_factor_mat_solver_type": "petsc", "pc_factor_mat_ordering_type": "qmd",
                        "pc_factor_nonzeros_along_diagonal": "1e-10"})
    assert b.ts.getSNES().getKSP().getPC().getFactorSolverType() == "petsc"
    for k in ("steps", "newton_its"):
        assert sa[k] == sb[k], (k, sa[k], sb[k])
    xa, xb = a.X.getArray(), b.X.getArray()
    assert np.max(np.abs(xa - xb)) <= 1e-9 * np.max(np.abs(xa))


def test_record_finiteness_check():
    """run._finite (one sum per field): a NaN or an infinity anywhere is caught, also when
    two infinities cancel in a sum; finite values whose sum overflows are finite."""
    from petsccell.run import _finite
    f = {"a": np.ones((3, 4)), "b": np.zeros(5)}
    assert _finite(f, {"V": 1.0})
    for name, where in (("a", (1, 2)), ("b", (4,))):
        for bad in (np.nan, np.inf, -np.inf):
            g = {k: v.copy() for k, v in f.items()}
            g[name][where] = bad
            assert not _finite(g, {"V": 1.0})
    assert not _finite(f, {"V": np.nan})
    assert not _finite({"a": np.array([np.inf]), "b": np.array([-np.inf])}, {})
    assert _finite({"a": np.full(4, 1e308), "b": np.full(2, -1e308)}, {"V": 1e308})


@pytest.mark.parametrize("opts", ["simplified.opts", "polarized.opts"])
def test_batched_records_equal_records_one_at_a_time(opts, tmp_path):
    """The records interpolated within a step are evaluated as one batch (the 1-D models'
    vectorized observables and diagnostics, Model.records_batch).  The same run with the
    model's per-record path gives the same records and diagnostics, and every record in
    the HDF5 file has the diagnostics of its own fields."""
    import h5py
    extra = ["-cell_N", "40", "-cell_t_final", "30", "-cell_output_dt", "0.25", "-cell_steady_tol", "0"]
    runs = []
    for batch in (True, False):
        path = os.path.join(ROOT, "options", opts)
        P = params.from_options_file(path, extra + ["-cell_progress", "0"])
        with study.petsc_options(None, study.file_petsc_options(path)):
            out = str(tmp_path / f"r{int(batch)}.h5")
            sim = Simulation(P, comm=PETSc.COMM_SELF, output=out, log=lambda *a, **k: None)
            sim.dae.model.batch_records = batch
            sim.run()
        runs.append((sim, out))
    (a, fa), (b, fb) = runs
    assert len(a.records) == len(b.records) > 2 * a.stats_["steps"] // 3     # several records per step
    np.testing.assert_array_equal(np.array(a.records), np.array(b.records))
    assert a.diag.keys() == b.diag.keys() and len(a.diag) >= 4
    for k in a.diag:
        np.testing.assert_allclose(a.diag[k], b.diag[k], rtol=1e-14, atol=0, err_msg=k)
    m = a.dae.model
    with h5py.File(fa, "r") as f:
        n = len(f["t"])
        names = [k for k in m.diagnostic_layout() if k in f]
        assert n == len(a.records) and len(names) >= 4
        for i in range(0, n, max(1, n // 7)):
            fi = {fl.name: f["fields/" + fl.name][i] for fl in a.dae.fields}
            gi = {g.name: float(f["globals/" + g.name][i]) for g in m.GLOBALS}
            d = m.diagnostics(fi, gi)
            for k in names:
                np.testing.assert_allclose(f[k][i], d[k], rtol=1e-13, atol=1e-300, err_msg=f"{k} at record {i}")


def test_batched_finiteness_check():
    """run._finite_batch: the records (first axis) with a NaN or an infinity are flagged,
    the others and an overflow of finite values are finite."""
    from petsccell.run import _finite_batch
    F = {"a": np.ones((4, 3, 2)), "b": np.zeros((4, 5))}
    G = {"V": np.ones(4)}
    F["a"][2, 1, 0] = np.nan
    F["b"][3, 0], F["b"][3, 1] = np.inf, -np.inf
    G["V"][0] = np.inf
    np.testing.assert_array_equal(_finite_batch(F, G, 4), [False, True, False, False])
    big = {"a": np.full((2, 3), 1e308)}
    np.testing.assert_array_equal(_finite_batch(big, {}, 2), [True, True])


def test_one_newton_step_survives_an_inadmissible_predictor():
    """-snes_type ksponly takes no residual norm before its linear solve: at an inadmissible
    BDF predictor (the residual NaN) the solution was NaN and TS stopped with PETSc error 72
    in its error norm (simplified model, N = 200, -ts_rtol 1e-3, at t = 33.7 min).  The KSP's
    post-solve check fails the SNES instead, and TS retries with a smaller step."""
    sim, st = _run("simplified.opts", ["-cell_N", "200", "-cell_bdf_adapt_order", "1", "-cell_jacobian_reuse", "10",
                                       "-cell_output_dt", "1500"],
                   petsc={"snes_type": "ksponly", "ts_rtol": "1e-3", "ts_atol": "1e-3"})
    assert st["final_t"] == pytest.approx(1500.0) and st["snes_failures"] >= 1
    assert np.isfinite(st["final_v_b"]) and abs(st["final_v_b"] + 0.0181) < 1e-3     # the polarized state
