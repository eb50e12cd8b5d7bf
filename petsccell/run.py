"""Time integration of a model: TS/SNES/KSP set-up from options, monitor, output.

Defaults are set programmatically and then ``setFromOptions`` is called once, so every
PETSc option on the command line or in an options file wins:
  TS   bdf (order 2), adaptive (basic), -ts_max_time = -cell_t_final, matchstep;
       the TS tolerances are relative to each field's typical magnitude (vector atol);
  SNES newtonls with backtracking;
  KSP  preonly + LU on one rank, preonly + redundant LU on several ranks (1-D systems are
       small; -pc_type fieldsplit with the named splits of the field declarations works).
"""
from __future__ import annotations

import time

import numpy as np
from petsc4py import PETSc

from . import __version__, solvers
from .models import make


class SimulationError(RuntimeError):
    """A run that cannot go on (diverged solver, non-finite state): one line, exit 3."""


STATS = ("wall_time", "steps", "rejected_steps", "snes_failures", "newton_its", "linear_its",
         "residual_evals", "jacobian_evals", "final_t", "n_outputs")


def _default_option(prefix, name, value):
    """Put a default into the options database unless the user gave the option."""
    opts = PETSc.Options(prefix)
    if not opts.hasName(name):
        opts.setValue(name, value)


class Simulation:
    def __init__(self, P, comm=None, output=None, attrs=None, log=print, options_prefix=None):
        self.P = P
        self.comm = comm or PETSc.COMM_WORLD
        self.model = make(P, self.comm)        # the DAE: model + layout
        self.output = output
        self.attrs = attrs or {}
        self.log = log if self.comm.getRank() == 0 else (lambda *a, **k: None)
        self.prefix = options_prefix
        self.failure = None
        self._t_end = None
        self.records = []          # (t, headline observable) in memory, for summaries/tests
        self.diag = {}             # scalar diagnostics per record (rank 0)

    # --------------------------------------------------------------- solvers ----
    def make_ts(self):
        m, P = self.model, self.P
        ts = PETSc.TS().create(comm=self.comm)
        if self.prefix:
            ts.setOptionsPrefix(self.prefix)
        ts.setDM(m.dm)
        ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)
        ts.setType(PETSc.TS.Type.BDF)
        ts.setEquationType(PETSc.TS.EquationType.DAE_IMPLICIT_INDEX1)
        F = m.createGlobalVec()
        J = m.matrix()
        ts.setIFunction(m.ifunction, F)
        ts.setIJacobian(m.ijacobian, J, J)
        ts.setMaxTime(P.t_final)
        ts.setMaxSteps(10**9)
        ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
        ts.setTimeStep(1e-3)
        ts.setMaxSNESFailures(200)
        ts.setMaxStepRejections(-1)
        _default_option(self.prefix, "ts_adapt_dt_min", "1e-10")
        _default_option(self.prefix, "ts_adapt_type", "basic")
        snes = ts.getSNES()
        snes.setType(PETSc.SNES.Type.NEWTONLS)
        snes.setTolerances(rtol=1e-10, atol=1e-10, stol=1e-14, max_it=30)
        solvers.direct(snes.getKSP(), m)
        if P.jac == "fd":
            snes.setUseFD(False)
            _default_option(self.prefix, "snes_fd_color", "")
        ts.setFromOptions()
        atol, rtol = ts.getTolerances()
        if np.isscalar(atol):
            av = m.scale_vector(m.createGlobalVec())
            av.scale(float(atol))
            rv = m.scale_vector(m.createGlobalVec())
            rv.set(float(rtol))
            ts.setTolerances(rtol=rv, atol=av)
        self.ts = ts
        return ts

    # ------------------------------------------------------------ initial data ----
    def initial(self):
        """Initial fields, with the algebraic unknowns made consistent."""
        m = self.model
        X = m.createGlobalVec()
        if self.P.restart:
            from .output import read_state
            f, g = read_state(self.P.restart, m)
            m.scatter(f, g, X)
        else:
            m.initial_state(X)
        reason = m.solve_algebraic(0.0, X)
        if reason < 0:
            raise SimulationError(f"no consistent initial state: the algebraic equations did not converge "
                                  f"(SNES reason {reason}; try -init_snes_monitor)")
        return X

    # -------------------------------------------------------------------- run ----
    def run(self, X=None):
        m = self.model
        ts = self.make_ts()
        if X is None:
            X = self.initial()
        self.writer = None
        rank0 = self.comm.getRank() == 0
        if self.output and rank0:
            from .output import RunWriter
            self.writer = RunWriter(self.output, m, self.attrs, STATS)
        self._next_out = 0.0
        self._t_wall0 = self._t_last = time.perf_counter()
        self._steady_count = 0
        self._Xprev = X.copy()
        self._tprev = ts.getTime()
        self._Y = X.duplicate()
        self._D = X.duplicate()
        self.steady = False
        self._scale = m.scale_vector(m.createGlobalVec())
        self._record(ts.getTime(), X)
        ts.setMonitor(self._monitor)
        ts.setPostStep(self._poststep)
        # integrate segment by segment so that steps land on the protocol switch times
        try:
            self._integrate(ts, X)
        except BaseException:
            if self.writer is not None:      # keep what was computed (Ctrl-C, PETSc errors)
                self.writer.close()
            raise
        reason = ts.getConvergedReason()
        stats = self.stats(ts, X)
        if self.failure is None and reason < 0:
            self.failure = f"time integration failed at t = {ts.getTime():.6g} min: TS reason {reason}"
        # record the final state if it is past the last output time
        if self.failure is None and self.records and ts.getTime() > self.records[-1][0] + 1e-12:
            self._write(ts.getTime(), X)
        stats["n_outputs"] = len(self.records)
        if self.writer is not None:
            self.writer.finish(stats)
            self.writer.close()
        self.X = X
        self.stats_ = stats
        if self.failure:
            raise SimulationError(self.failure)
        return stats

    def _integrate(self, ts, X):
        """ts.solve segment by segment, so that steps land on the protocol switch times."""
        m = self.model
        t_end = ts.getMaxTime()
        self._t_end = t_end
        stops = sorted(b for b in m.model.breakpoints() if ts.getTime() < b < t_end) + [t_end]
        for tb in stops:
            ts.setMaxTime(tb)
            ts.solve(X)
            if self.failure is not None or ts.getConvergedReason() < 0 or self.steady:
                break
            if tb < t_end:     # re-make the algebraic unknowns consistent with the new RHS
                self._switch(tb, X)
                if m.solve_algebraic(tb, X) < 0:
                    self.failure = f"no consistent state after the switch at t = {tb:g} min"
                    break
        ts.setMaxTime(t_end)

    def _switch(self, tb, X):
        """The model's state change at the protocol switch time tb (if any)."""
        m = self.model
        data = m.gather(X)
        res = m.model.at_breakpoint(tb, *data) if data is not None else None
        res = m.mpi.bcast(res, root=0) if m.size > 1 else res
        if res is not None:
            f, g, msg = res
            m.scatter(f, g, X)
            self.log(f"  {msg}")

    def stats(self, ts, X):
        obs = self.model.observables(X)
        st = {"wall_time": time.perf_counter() - self._t_wall0, "steps": ts.getStepNumber(),
              "rejected_steps": ts.getStepRejections(), "snes_failures": ts.getSNESFailures(),
              "newton_its": ts.getSNESIterations(), "linear_its": ts.getKSPIterations(),
              "residual_evals": self.model.counters["residual"],
              "jacobian_evals": self.model.counters["jacobian"], "final_t": ts.getTime()}
        st.update({"final_" + k: v for k, v in obs.items()})
        return st

    # ---------------------------------------------------------------- monitor ----
    def _write(self, t, X):
        dae = self.model
        data = dae.gather(X)
        head = None
        if data is not None:
            f, g = data
            if not all(np.all(np.isfinite(a)) for a in f.values()) or not all(np.isfinite(list(g.values()))):
                self.failure = f"non-finite state at t = {t:.6g} min"
            obs = dae.model.observables(f, g)
            diag = dae.model.diagnostics(f, g)
            for k, v in diag.items():
                if np.ndim(v) == 0:
                    self.diag.setdefault(k, []).append(float(v))
            if self.writer is not None:
                self.writer.write(t, f, g, obs, diag)
            head = obs[dae.model.headline]
        head = self.comm.tompi4py().bcast(head, root=0)
        fail = self.comm.tompi4py().bcast(self.failure, root=0)
        self.failure = fail
        self.records.append((t, head))

    def _record(self, t, X):
        self._write(t, X)
        self._next_out = t + self.P.output_dt

    def _poststep(self, ts):
        """Steady-state criterion (max relative rate of change below -cell_steady_tol on two
        consecutive steps) and stop requests; TSSetConvergedReason belongs in a post-step."""
        P = self.P
        t, X = ts.getTime(), ts.getSolution()
        dt = t - self._tprev
        if P.steady_tol > 0 and dt > 0:
            d = self._D
            d.waxpy(-1.0, self._Xprev, X)
            d.pointwiseDivide(d, self._scale)
            rate = d.norm(PETSc.NormType.INFINITY) / dt
            self._steady_count = self._steady_count + 1 if rate < P.steady_tol else 0
            if self._steady_count >= 2:
                self.log(f"steady state reached at t = {t:.6g} min (max relative rate {rate:.2e}/min)")
                self.steady = True
                ts.setConvergedReason(PETSc.TS.ConvergedReason.CONVERGED_USER)
        X.copy(self._Xprev)
        self._tprev = t
        if self.failure is not None:
            ts.setConvergedReason(PETSc.TS.ConvergedReason.CONVERGED_USER)

    def _monitor(self, ts, step, t, X):
        P = self.P
        if step == 0:
            return
        eps = 1e-9 * max(1.0, abs(t))
        while self.failure is None and self._next_out <= t + eps:
            if abs(self._next_out - t) <= eps:
                self._write(t, X)
            else:
                # the BDF interpolant of all unknowns (accurate to the integration
                # tolerance); with -cell_output_project the algebraic unknowns are then
                # projected back onto the constraints at that time
                ts.interpolate(self._next_out, self._Y)
                if P.output_project and self.model.solve_algebraic(self._next_out, self._Y, prefix="output_",
                                                                   lag=5) < 0:
                    self.failure = f"projection of the output state at t = {self._next_out:g} min failed"
                    return
                self._write(self._next_out, self._Y)
            self._next_out += P.output_dt
        if self.failure is not None:      # stops at the next post-step
            return
        now = time.perf_counter()
        due = P.progress > 0 and now - self._t_last >= P.progress
        if self.comm.getSize() > 1:       # the decision must be collective (_globals broadcasts)
            due = self.comm.tompi4py().bcast(due, root=0)
        if due:
            self._t_last = now
            name = self.model.model.headline
            val = self.model.observables(X)[name]
            t_end = ts.getMaxTime() if self._t_end is None else self._t_end
            self.log(f"  t = {t:10.4f} / {t_end:g} min  ({100 * t / t_end:5.1f}%)  "
                     f"{name} = {val:+.6e}  dt = {ts.getTimeStep():.3e}  step {step}  "
                     f"Newton {ts.getSNESIterations()}  [{now - self._t_wall0:.1f} s]")


def run_attributes(P, argv):
    import json
    import platform
    import sys
    from . import params as prm
    units = {p.name: p.unit for p in prm.PARAMS}
    v = PETSc.Sys.getVersion()
    import petsc4py
    attrs = {f"param:{k}": (json.dumps(val) if isinstance(val, (list, tuple, dict)) else val)
             for k, val in P.as_attrs().items() if not k.startswith("reading:") and val is not None}
    attrs.update({k: v_ for k, v_ in P.as_attrs().items() if k.startswith("reading:")})
    attrs.update({"units": json.dumps(units), "petsccell_version": __version__,
                  "petsc_version": ".".join(map(str, v)), "petsc4py_version": petsc4py.__version__,
                  "command_line": " ".join(argv if argv is not None else sys.argv),
                  "explicit_options": json.dumps(P.explicit), "hostname": platform.node(),
                  "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "mpi_size": PETSc.COMM_WORLD.getSize()})
    return attrs
