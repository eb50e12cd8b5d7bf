"""The options of issue 16 in the time integration (benchmarks/README.md):

- the preconditioner after a growth of the Jacobian's pattern (``-cell_pc_reset 0``; the
  default 1 keeps the KSPReset, which turns every PCFIELDSPLIT block into PETSc's default
  ILU): PCSetUp redoes the symbolic set-up itself and keeps the sub-solvers that
  ``-cell_solver fieldsplit_symmetric`` configured (LU on the flow and myosin blocks);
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
    """cell2d on 8 x 16 with fieldsplit_symmetric: the pattern grows in the first steps;
    without the reset (-cell_pc_reset 0) the flow and myosin blocks are still solved by LU
    afterwards; with it (the default) they are ILU."""
    sim, st = _run("cell2d.opts", CELL2D + ["-cell_pc_reset", "1" if reset else "0"])
    assert sim.dae.counters["pattern_growth"] >= 1
    pcs = _sub_pcs(sim)
    want = "ilu" if reset else "lu"
    assert pcs["fieldsplit_flow_"] == want and pcs["fieldsplit_myosin_"] == want, pcs
    assert pcs["fieldsplit_actin_"] == "ilu"
    if not reset:
        # with LU on the flow block the outer FGMRES needs few iterations per Newton step
        assert st["linear_its"] <= 4 * st["newton_its"], st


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
