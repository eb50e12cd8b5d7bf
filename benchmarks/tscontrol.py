"""The benchmark runner of issue 16 (item 1): ``run_case`` builds a ``run.Simulation`` like
``study.measure`` does, with the core's time-integration options of issue 16 switched on by
arguments: ``order`` the variable-order TSBDF (``run.BDFOrderController``,
``-cell_bdf_adapt_order``), ``reuse`` the Jacobian reuse (``run.JacobianReuse``,
``-cell_jacobian_reuse N``).  Both were prototyped here and are in the core since 2026-12-20.

Core port: see benchmarks/README.md ("Issue 16").
"""
from __future__ import annotations

import os
import time

from petsccell import study

PETSc = study.init()


# ------------------------------------------------------------------- the runner ----
def run_case(options_file, extra=(), petsc=None, order=None, reuse=None, output=None, check=False,
             keep_records=False):
    """One run of options/<options_file> + extra -cell_ tokens with ``petsc`` options, in
    this process on COMM_SELF: ``order`` = None or a dict {"kmax": k} (the core's
    variable-order TSBDF, -cell_bdf_adapt_order 1 with -ts_bdf_order k; ``check``: compare
    its error estimate with TSBDF's own), ``reuse`` = the largest age N of the lagged
    Jacobian (-cell_jacobian_reuse N; None: off).
    Returns the stats plus cpu_time, final_vb (the headline's final value) and the
    controllers' summaries."""
    from petsccell import params
    from petsccell.run import BDFOrderController, Simulation
    path = os.path.join(study.ROOT, "options", options_file)
    extra = list(extra) + (["-cell_bdf_adapt_order", "1"] if order is not None else [])
    extra += ["-cell_jacobian_reuse", str(int(reuse))] if reuse is not None else []
    P = params.from_options_file(path, extra + ["-cell_progress", "0"])
    pe = dict(study.file_petsc_options(path), **(petsc or {}))
    if order is not None:
        unknown = set(order) - {"kmax"}
        if unknown:
            raise ValueError(f"run_case: order takes kmax only, not {sorted(unknown)}")
        pe["ts_bdf_order"] = str(order.get("kmax", 5))

    def before_run(sim, ts):
        if order is not None and check:
            sim.bdf_control = BDFOrderController(ts, kmax=sim.bdf_control.kmax, check=True)

    with study.petsc_options(None, pe):
        sim = Simulation(P, comm=PETSc.COMM_SELF, output=output, log=lambda *a, **k: None)
        sim.before_run = before_run
        c0, w0 = time.process_time(), time.perf_counter()
        st = dict(sim.run())
        st["cpu_time"] = time.process_time() - c0
        st["process_wall"] = time.perf_counter() - w0
    st["final_vb"] = float(st.get("final_" + sim.dae.model.headline, sim.records[-1][1]))
    if sim.bdf_control is not None:
        st.update(sim.bdf_control.summary())
    if keep_records:
        st["records"] = list(sim.records)
    return st
