"""The prototype for the time integration of issue 16 (item 1) that is not in the core, a
Jacobian reuse with the exact BDF shift (an IJacobian callback), and a benchmark runner.

``run_case`` builds a ``run.Simulation`` like ``study.measure`` does and installs the
prototype through ``Simulation.before_run`` (called after the TS is set up, before the first
record).  The variable-order BDF controller that was prototyped here is in the core since
2026-12-20 (``run.BDFOrderController``, ``-cell_bdf_adapt_order``); ``run_case(order=...)``
switches it on through that option.

* ``JacobianReuse``: J(shift) = A + shift M with A = dF/dU and M = dF/dUdot.  For the
  1-D models M is constant (every differential row is Udot/scale + f(U); checked at two
  states when the object is made: it refuses models where it is not).  A fresh Jacobian
  (the Dual evaluation) is made at most every ``max_age`` TS Jacobian requests and after
  every step rejection or Newton failure; in between, the matrix is A_old + shift M
  (one vector operation and a setValuesCOO) and the LU is refactored: the shift is always
  exact, only dF/dU is lagged.  With one Newton step per time step
  (``-snes_type ksponly``) and the BDF predictor this is a W-method (a linearly implicit
  BDF with an approximate Jacobian).

Core port: see benchmarks/README.md ("Time integration").
"""
from __future__ import annotations

import os
import time

import numpy as np

from petsccell import study

PETSc = study.init()


# --------------------------------------------------------------- Jacobian reuse ----
class JacobianReuse:
    """IJacobian callback J = A + shift M with a lagged A (see the module docstring)."""

    def __init__(self, dae, max_age=10):
        self.dae = dae
        self.max_age = max_age
        self.A = None
        self.age = 0
        self.fresh = self.reused = 0
        self._rej = self._fail = 0
        self._last = None
        orig = dae.assembly.values

        def stash(rows, grows):                 # keep the values of the last evaluation
            v = orig(rows, grows)
            self._last = v
            return v
        dae.assembly.values = stash
        self.M = self._mass()

    def _mass(self):
        """dF/dUdot as COO values (the explicit diagonal entries zeroed), at the initial
        state and at a perturbed one: they must agree (constant M)."""
        dae = self.dae
        X = dae.createGlobalVec()
        dae.initial_state(X)
        Xd = X.duplicate()
        Xd.set(0.0)
        Ms = []
        if dae._J is None:
            dae.matrix()
        for perturb in (False, True):
            if perturb:
                dae._perturb(X)
                rng = np.random.default_rng(5)
                Xd.setArray(rng.normal(size=X.getLocalSize()))
            with np.errstate(all="ignore"):
                U = dae.state(X, dual=True, deriv=0.0)
                Ud = dae.state(Xd, dual=True, deriv=1.0)
                m = np.array(dae.assembly.values(*dae._rows(0.0, U, Ud)))
            m[len(m) - dae.nloc:] = 0.0
            Ms.append(m)
        d = np.max(np.abs(Ms[0] - Ms[1])) / max(np.max(np.abs(Ms[0])), 1e-300)
        if d > 1e-12:
            raise ValueError(f"JacobianReuse: dF/dUdot is not constant for this model (relative change {d:.1e})")
        return Ms[0]

    def __call__(self, ts, t, X, Xdot, shift, J, P):
        dae = self.dae
        rej, fail = ts.getStepRejections(), ts.getSNESFailures()
        stale = (self.A is None or self.age >= self.max_age or rej != self._rej or fail != self._fail
                 or dae._mat_pattern.get(P.handle) != dae.pattern.version)
        self._rej, self._fail = rej, fail
        if stale:
            if dae.eval_jacobian(t, X, Xdot, shift, P):
                ts.getSNES().getKSP().reset()
            self.A = self._last - shift * self.M
            self.age = 0
            self.fresh += 1
        else:
            vals = self.A + shift * self.M
            P.setValuesCOO(vals[dae.pattern.keep_idx], addv=PETSc.InsertMode.INSERT_VALUES)
            P.assemble()
            self.age += 1
            self.reused += 1
        if J.handle != P.handle:
            J.assemble()

    def summary(self):
        return {"jac_fresh": self.fresh, "jac_reused": self.reused}


# ------------------------------------------------------------------- the runner ----
def run_case(options_file, extra=(), petsc=None, order=None, reuse=None, output=None, check=False,
             keep_records=False):
    """One run of options/<options_file> + extra -cell_ tokens with ``petsc`` options, in
    this process on COMM_SELF: ``order`` = None or a dict {"kmax": k} (the core's
    variable-order TSBDF, -cell_bdf_adapt_order 1 with -ts_bdf_order k; ``check``: compare
    its error estimate with TSBDF's own), ``reuse`` = JacobianReuse max_age (or None).
    Returns the stats plus cpu_time, final_vb (the headline's final value) and the
    controllers' summaries."""
    from petsccell import params
    from petsccell.run import BDFOrderController, Simulation
    path = os.path.join(study.ROOT, "options", options_file)
    extra = list(extra) + (["-cell_bdf_adapt_order", "1"] if order is not None else [])
    P = params.from_options_file(path, extra + ["-cell_progress", "0"])
    pe = dict(study.file_petsc_options(path), **(petsc or {}))
    if order is not None:
        unknown = set(order) - {"kmax"}
        if unknown:
            raise ValueError(f"run_case: order takes kmax only, not {sorted(unknown)}")
        pe["ts_bdf_order"] = str(order.get("kmax", 5))
    ctl = {}

    def before_run(sim, ts):
        if reuse is not None:
            ctl["reuse"] = JacobianReuse(sim.dae, max_age=reuse)
            A, B = ts.getIJacobian()[:2]
            ts.setIJacobian(ctl["reuse"], A, B)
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
    for c in list(ctl.values()) + ([sim.bdf_control] if sim.bdf_control is not None else []):
        st.update(c.summary())
    if keep_records:
        st["records"] = list(sim.records)
    return st
