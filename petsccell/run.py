"""Time integration of a model: TS/SNES/KSP set-up from options, monitor, output.

Defaults are set programmatically (or held by an ``options.OptionsManager`` while the
TS reads its options) and then ``setFromOptions`` is called once, so every PETSc option on
the command line or in an options file wins:
  TS   bdf (order 2), adaptive (basic), -ts_max_time = -cell_t_final, matchstep;
       ``defaults.TS_DEFAULTS``: -ts_rtol = -ts_atol = 1e-5, relative to each field's
       typical magnitude (vector atol);
  SNES newtonls with backtracking;
  KSP  ``solvers.configure`` (-cell_solver; LU on one rank, MUMPS on several).
"""
from __future__ import annotations

import json
import math
import os
import platform
import signal
import sys
import time

import numpy as np
import petsc4py
from petsc4py import PETSc
from mpi4py import MPI  # noqa: I001  (after PETSc: PetscInitialize starts MPI, as without mpi4py)

from . import __version__, solvers
from . import params as prm
from .dae import make
from .model import Model
from .defaults import TS_DEFAULTS
from .options import OptionsManager
from .output import RunWriter, human_bytes, read_record, record_bytes, static_bytes


class SimulationError(RuntimeError):
    """A run that cannot go on (diverged solver, non-finite state): one line, exit 3."""


# PETSc error codes that, while the solvers are set up, mean a bad option value or type:
# ARG_WRONGSTATE, ARG_WRONG, ARG_OUTOFRANGE, UNKNOWN_TYPE, MISSING_FACTOR
BAD_INPUT_CODES = {56, 62, 63, 86, 92}


def petsc_message(e):
    """One line from a PETSc error: its code and the innermost message."""
    lines = [l.split("] ", 1)[-1].strip() for l in str(e).splitlines()]
    msgs = [l for l in lines if l and "() at " not in l and not l.startswith("See ")
            and not l.startswith("error code")]
    msg = msgs[-1].rstrip(").") if msgs else "unknown"
    return f"PETSc error {getattr(e, 'ierr', '?')}: {msg}"


def snes_reason(r):
    """'DIVERGED_LINE_SEARCH' etc. for a SNES converged reason."""
    names = {v: k for k, v in vars(PETSc.SNES.ConvergedReason).items() if not k.startswith("_")}
    return f"ended with {names.get(r, r)}"


def ts_failure(ts, reason):
    """Why the time integration stopped, at what model time, in one line."""
    t, dt = ts.getTime(), ts.getTimeStep()
    snes = ts.getSNES()
    if reason == -1:
        why = (f"the Newton solve of a step failed {ts.getSNESFailures()} times (last: "
               f"{snes_reason(snes.getConvergedReason())[10:]}); -ts_max_snes_failures is the limit")
    elif reason == -2:
        why = f"steps were rejected {ts.getStepRejections()} times (-ts_max_reject)"
    elif reason == -3:
        why = "a linear solve failed"
    else:
        why = f"TS reason {reason}"
    return f"time integration failed at t = {t:.6g} min (step size {dt:.3g} min): {why}"


def bad_input(e):
    """A PETSc error met while setting up: a ValueError (exit 2) if its code says bad option
    input, else the error itself."""
    if getattr(e, "ierr", 0) in BAD_INPUT_CODES:
        return ValueError("bad PETSc option: " + petsc_message(e))
    return e


MAX_RECORDS = 1_000_000

# a SIGINT/SIGTERM received by this process (set by the handlers of install_stop_handlers)
STOP = {"signal": 0}


class Interrupted(KeyboardInterrupt):
    """A run stopped by SIGINT/SIGTERM after writing a final record (exit 128 + signal)."""

    def __init__(self, signum, t, msg):
        super().__init__(msg)
        self.signum, self.t = signum, t


def signal_name(signum):
    try:
        return signal.Signals(signum).name
    except ValueError:
        return f"signal {signum}"


def install_stop_handlers(raise_now=False):
    """SIGINT and SIGTERM ask the running integration to stop after its current step (it
    then writes a final record and closes the file); a second signal ends the process at
    once.  With ``raise_now`` (drivers without a time loop) the first one also raises
    KeyboardInterrupt."""

    def handler(signum, frame):
        if STOP["signal"]:
            signal.signal(signum, signal.SIG_DFL)
            os.kill(os.getpid(), signum)
            return
        STOP["signal"] = signum
        if raise_now:
            raise KeyboardInterrupt(signal_name(signum))

    signal.signal(signal.SIGINT, handler)
    signal.signal(signal.SIGTERM, handler)

# ------------------------------------------------------ variable-order TSBDF ----
_LIBPETSC = None


def _libpetsc():
    """The libpetsc this process loaded (petsc4py's), from /proc/self/maps: petsc4py 3.26
    wraps neither TSBDFSetOrder nor TSEvaluateWLTE."""
    global _LIBPETSC
    if _LIBPETSC is None:
        import ctypes
        path = None
        with open("/proc/self/maps") as fh:
            for line in fh:
                p = line.split()[-1] if line.strip() else ""
                if os.path.basename(p).startswith("libpetsc.so"):
                    path = p
                    break
        if path is None:
            raise RuntimeError("libpetsc.so is not mapped into this process")
        lib = ctypes.CDLL(path)
        lib.TSBDFSetOrder.argtypes = [ctypes.c_void_p, ctypes.c_int32]
        lib.TSBDFGetOrder.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_int32)]
        lib.TSEvaluateWLTE.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(ctypes.c_int32),
                                       ctypes.POINTER(ctypes.c_double)]
        _LIBPETSC = lib
    return _LIBPETSC


def bdf_set_order(ts, k):
    import ctypes
    err = _libpetsc().TSBDFSetOrder(ctypes.c_void_p(ts.handle), int(k))
    if err:
        raise RuntimeError(f"TSBDFSetOrder({k}) returned {err}")


def bdf_get_order(ts):
    import ctypes
    k = ctypes.c_int32()
    _libpetsc().TSBDFGetOrder(ctypes.c_void_p(ts.handle), ctypes.byref(k))
    return int(k.value)


def petsc_wlte(ts):
    """(order + 1, weighted local error in the 2-norm) of the step just taken, as TSBDF's
    adaptor saw it (TSEvaluateWLTE): the check of the controller's own estimate."""
    import ctypes
    o, w = ctypes.c_int32(), ctypes.c_double()
    err = _libpetsc().TSEvaluateWLTE(ctypes.c_void_p(ts.handle), 1, ctypes.byref(o), ctypes.byref(w))  # NORM_2
    if err:
        raise RuntimeError(f"TSEvaluateWLTE returned {err}")
    return int(o.value), float(w.value)


def lagrange_ders(t, T):
    """d/dt at t of the Lagrange basis polynomials on the nodes T (TSBDF's LagrangeBasisDers)."""
    n = len(T)
    dL = np.zeros(n)
    for k in range(n):       # at most 8 nodes: a loop over the BDF history, not over grid points
        for j in range(n):
            if j == k:
                continue
            L = 1.0 / (T[k] - T[j])
            for i in range(n):
                if i != j and i != k:
                    L *= (t - T[i]) / (T[k] - T[i])
            dL[k] += L
    return dL


def lte_weights(T, order):
    """Weights a with lte = sum a_i X_i: TSBDF_VecLTE of ``order`` on the history times T
    (newest first, at least order + 2 of them)."""
    n = order + 1
    a = np.append(lagrange_ders(T[0], T[:n]), 0.0)
    b = lagrange_ders(T[0], T[:n + 1])
    return (a - b) / a[0]


# the highest order of -cell_bdf_adapt_order without -ts_bdf_order: 5 oscillates between
# orders 4 and 5 with step rejections on the simplified model at N = 200 (benchmarks/README.md)
ADAPT_MAX_ORDER = 4


class BDFOrderController:
    """Variable-order TSBDF (-cell_bdf_adapt_order): a post-step.

    After each accepted step at order k it estimates the local error of orders k-1, k, k+1
    from the history of accepted solutions (TSBDF's own divided difference, TSBDF_VecLTE, in
    the weighted RMS norm of TSErrorWeightedNorm2 with the TS's vector tolerances) and, after
    k+1 steps at one order, switches to the order whose estimate allows the largest next
    step (the rule of scipy's BDF and of DASSL), then sets that step:
    h * clip(safety (1/e)^(1/(j+1))) (PETSc's basic adaptor's safety 0.9; clip (0.2, 2)).
    TSBDF itself lowers the order at once and raises it by one per step, and restarts at
    every ts.solve (``restart``)."""

    def __init__(self, ts, kmin=1, kmax=5, start=2, safety=0.9, clip=(0.2, 2.0), check=False):
        self.kmin, self.kmax = kmin, kmax
        self.safety, self.clip = safety, clip
        self.order = min(start, kmax)
        bdf_set_order(ts, self.order)
        rtol, atol = ts.getTolerances()
        self.rtol = rtol.getArray(readonly=True).copy() if isinstance(rtol, PETSc.Vec) else rtol
        self.atol = atol.getArray(readonly=True).copy() if isinstance(atol, PETSc.Vec) else atol
        self.comm = ts.getComm().tompi4py()
        self.T, self.X = [], []
        self.k = None             # the order TSBDF used in the last step (None: a restart)
        self.since = 0            # steps at the current order
        self.changes = 0
        self.orders = {}          # order -> accepted steps
        self.check = check
        self.check_max = 0.0      # max relative difference own estimate / PETSc's (check=True)

    def restart(self):
        """TSBDF starts afresh (a new ts.solve: a protocol segment)."""
        self.k = None

    def _norm(self, X0, lte):
        tol = self.atol + self.rtol * np.maximum(np.abs(X0), np.abs(X0 + lte))
        s, n = float(np.sum((lte / tol) ** 2)), X0.size
        if self.comm.Get_size() > 1:
            s, n = self.comm.allreduce(s), self.comm.allreduce(n)
        return math.sqrt(s / n)

    def errors(self, orders):
        T = np.array(self.T)
        out = {}
        for j in orders:
            w = lte_weights(T, j)
            lte = sum(wi * Xi for wi, Xi in zip(w, self.X[:j + 2]))
            out[j] = self._norm(self.X[0], lte)
        return out

    def __call__(self, ts):
        t = ts.getTime()
        X = ts.getSolution().getArray(readonly=True).copy()
        first = self.k is None
        self.k = min(2, self.order) if first else min(self.k + 1, self.order)
        self.orders[self.k] = self.orders.get(self.k, 0) + 1
        if first:        # TSBDF's restart: a half step of BDF1, then the step (history of 2)
            self.T, self.X = [t], [X]
        else:
            self.T.insert(0, t)
            self.X.insert(0, X)
            del self.T[self.kmax + 3:], self.X[self.kmax + 3:]
        self.since += 1
        k = self.k
        if self.check and len(self.T) >= k + 2:
            _, w = petsc_wlte(ts)
            mine = self.errors([k])[k]
            if w > 1e-12:
                self.check_max = max(self.check_max, abs(mine - w) / w)
        if k == self.order and self.since >= k + 1 and len(self.T) >= k + 3:
            cand = [j for j in (k - 1, k, k + 1) if self.kmin <= j <= self.kmax]
            e = self.errors(cand)
            fac = {j: (1.0 / max(e[j], 1e-16)) ** (1.0 / (j + 1)) for j in cand}
            best = max(cand, key=lambda j: fac[j])
            if best != k and fac[best] > fac[k]:
                self.order = best
                bdf_set_order(ts, best)
                self.changes += 1
                self.since = 0
                lo, hi = self.clip
                dt = (t - self.T[1]) * min(hi, max(lo, self.safety * fac[best]))
                left = ts.getMaxTime() - t          # land on the segment's end (matchstep)
                if left > 0:
                    dt = min(dt, left)
                ts.setTimeStep(dt)

    def summary(self):
        return {"order_changes": self.changes, "steps_by_order": dict(sorted(self.orders.items())),
                "estimate_vs_petsc": self.check_max}


class JacobianReuse:
    """IJacobian with a lagged dF/dU (-cell_jacobian_reuse N): J(shift) = A + shift M.

    A = dF/dU from the last fresh (Dual) evaluation, M = dF/dUdot.  M must be constant (every
    differential row is Udot/scale + f(U)): it is evaluated at the initial state and at a
    perturbed state with a random Udot when the object is made, and a model where the two
    differ is refused (ValueError).  A fresh Jacobian is made when A is older than
    ``max_age`` accepted steps, after every step rejection or SNES failure (the counters of
    the TS moved since the last request), at the start of every ts.solve (``restart``) and
    when the matrix's pattern is out of date; in
    between, the matrix is A + shift M (one vector operation and a setValuesCOO) and the
    preconditioner is set up anew: the shift is always exact, only dF/dU is lagged.  With one
    Newton step per time step (``-snes_type ksponly``) and TSBDF's predictor this is a
    W-method (a linearly implicit BDF with an approximate Jacobian)."""

    def __init__(self, dae, max_age):
        self.dae = dae
        self.max_age = int(max_age)
        self.A = None
        self.step = 0             # the TS step number of the last fresh evaluation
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
        """dF/dUdot as COO values (the explicit diagonal entries zeroed) at the initial state
        and at a perturbed one with a random Udot: they must agree (a constant M)."""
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
                rng = np.random.default_rng(5 + dae.comm.getRank())
                Xd.setArray(rng.normal(size=X.getLocalSize()))
            with np.errstate(all="ignore"):
                U = dae.state(X, dual=True, deriv=0.0)
                Ud = dae.state(Xd, dual=True, deriv=1.0)
                m = np.array(dae.assembly.values(*dae._rows(0.0, U, Ud)))
            m[len(m) - dae.nloc:] = 0.0
            Ms.append(m)
        X.destroy()
        Xd.destroy()
        num = float(np.max(np.abs(Ms[0] - Ms[1]), initial=0.0))
        den = float(np.max(np.abs(Ms[0]), initial=0.0))
        mpi = dae.comm.tompi4py()
        if mpi.Get_size() > 1:
            from mpi4py import MPI
            num, den = mpi.allreduce(num, op=MPI.MAX), mpi.allreduce(den, op=MPI.MAX)
        d = num / max(den, 1e-300)
        if d > 1e-12:
            raise ValueError(f"-cell_jacobian_reuse needs a constant dF/dU' (mass matrix); the model "
                             f"{dae.model.name!r} has one that depends on the state (relative change {d:.1e})")
        return Ms[0]

    def restart(self):
        """A new ts.solve (a protocol segment: the state may jump): the next request is fresh."""
        self.A = None

    def __call__(self, ts, t, X, Xdot, shift, J, P):
        dae = self.dae
        rej, fail, step = ts.getStepRejections(), ts.getSNESFailures(), ts.getStepNumber()
        stale = (self.A is None or not 0 <= step - self.step < self.max_age or rej != self._rej
                 or fail != self._fail
                 or dae._mat_pattern.get(P.handle) != dae.pattern.version)
        self._rej, self._fail = rej, fail
        if stale:
            if dae.eval_jacobian(t, X, Xdot, shift, P) and dae.pc_reset:
                solvers.reset(ts.getSNES().getKSP())
            self.A = self._last - shift * self.M
            self.step = step
            self.fresh += 1
        else:
            vals = self.A + shift * self.M
            P.setValuesCOO(vals[dae.pattern.keep_idx], addv=PETSc.InsertMode.INSERT_VALUES)
            P.assemble()
            self.reused += 1
        if J.handle != P.handle:
            J.assemble()

    def summary(self):
        return {"jac_fresh": self.fresh, "jac_reused": self.reused}


STATS = ("wall_time", "steps", "rejected_steps", "snes_failures", "newton_its", "linear_its",
         "residual_evals", "jacobian_evals", "final_t", "n_outputs")


class Simulation:
    def __init__(self, P, comm=None, output=None, attrs=None, log=print, options_prefix=None):
        self.P = P
        self.comm = comm or PETSc.COMM_WORLD
        self.dae = make(P, self.comm)          # the DAE: model + layout (its .model: the Model)
        self.output = output
        self.attrs = attrs or {}
        self.log = log if self.comm.getRank() == 0 else (lambda *a, **k: None)
        self.prefix = options_prefix
        self.failure = None
        self._n_small = 0
        self._stopped_after_step = False   # the failure came from _check_step (state valid)
        self._t_end = None
        self.records = []          # (t, headline observable) in memory, for summaries/tests
        self.before_run = None     # callable(sim, ts) after set-up, before the first record
        self.t0, self.dt0 = 0.0, None   # start time and step (a restart continues its source)
        self.stopped_by = 0        # the signal (SIGINT/SIGTERM) that stopped the run
        self.steps_done = 0        # completed time steps (set-up errors come before the first)
        self.diag = {}             # scalar diagnostics per record (rank 0)
        self.bdf_control = None    # the variable-order TSBDF controller (-cell_bdf_adapt_order)
        self.jac_reuse = None      # the lagged-Jacobian IJacobian (-cell_jacobian_reuse)

    # --------------------------------------------------------------- solvers ----
    def make_ts(self):
        m, P = self.dae, self.P
        ts = PETSc.TS().create(comm=self.comm)
        if self.prefix:
            ts.setOptionsPrefix(self.prefix)
        ts.setDM(m.dm)
        ts.setProblemType(PETSc.TS.ProblemType.NONLINEAR)
        ts.setType(PETSc.TS.Type.BDF)
        ts.setEquationType(PETSc.TS.EquationType.DAE_IMPLICIT_INDEX1)
        F = m.createGlobalVec()
        J = m.matrix()
        m.pc_reset = bool(P.pc_reset)
        ts.setIFunction(m.ifunction, F)
        ts.setIJacobian(m.ijacobian, J, J)
        ts.setMaxTime(P.t_final)
        ts.setMaxSteps(10**9)
        ts.setExactFinalTime(PETSc.TS.ExactFinalTime.MATCHSTEP)
        ts.setTimeStep(1e-3)
        ts.setMaxSNESFailures(200)
        ts.setMaxStepRejections(-1)
        ts_defaults = OptionsManager(self.prefix, TS_DEFAULTS)
        snes = ts.getSNES()
        snes.setType(PETSc.SNES.Type.NEWTONLS)
        snes.setTolerances(rtol=m.model.snes_rtol, atol=1e-10, stol=1e-14, max_it=30)
        self.ksp_options = solvers.configure(snes.getKSP(), m)
        if P.jac == "fd":
            snes.setUseFD(False)
            ts_defaults.update({"snes_fd_color": ""})
        with ts_defaults, self.ksp_options:      # read now, then out of the database again
            ts.setFromOptions()
        # a linear solve whose solution is not finite (its right-hand side the residual at an
        # inadmissible BDF predictor, set to NaN: -snes_type ksponly takes no norm before the
        # solve) fails the SNES (KSP_DIVERGED_NANORINF -> SNES_DIVERGED_LINEAR_SOLVE), so that
        # TS retries the step with a smaller one instead of stopping with PETSc error 72 in
        # its error norm
        snes.getKSP().setPostSolve(self._ksp_finite)
        atol, rtol = ts.getTolerances()
        if np.isscalar(atol):
            av = m.scale_vector(m.createGlobalVec())
            av.scale(float(atol))
            rv = m.scale_vector(m.createGlobalVec())
            rv.set(float(rtol))
            ts.setTolerances(rtol=rv, atol=av)
        pc_type = snes.getKSP().getPC().getType()
        if not P.pc_reset and self.comm.getSize() > 1 and pc_type in ("fieldsplit", "asm", "bjacobi"):
            # measured: PETSc error 60 "Cannot reuse matrix. wrong number of nonzeros" at the
            # first pattern growth (the sub-matrices of the parallel blocks are reused)
            raise ValueError(f"-cell_pc_reset 0 needs 1 rank with -pc_type {pc_type}: on "
                             f"{self.comm.getSize()} ranks its sub-matrices cannot follow the Jacobian's "
                             f"pattern growth (the default -cell_pc_reset 1 keeps the sub-solvers)")
        self.bdf_control = None
        if P.bdf_adapt_order:
            if ts.getType() != PETSc.TS.Type.BDF:
                raise ValueError(f"-cell_bdf_adapt_order needs -ts_type bdf (not {ts.getType()})")
            given = PETSc.Options(self.prefix).hasName("ts_bdf_order")
            self.bdf_control = BDFOrderController(ts, kmax=bdf_get_order(ts) if given else ADAPT_MAX_ORDER)
        self.jac_reuse = None
        if P.jacobian_reuse:
            if P.jac != "analytic":
                raise ValueError(f"-cell_jacobian_reuse needs -cell_jac analytic (not {P.jac})")
            self.jac_reuse = JacobianReuse(m, P.jacobian_reuse)
            ts.setIJacobian(self.jac_reuse, J, J)
        self.ts = ts
        return ts

    # ------------------------------------------------------------ initial data ----
    def initial(self):
        """Initial fields, with the algebraic unknowns made consistent."""
        m = self.dae
        X = m.createGlobalVec()
        if self.P.restart:
            rec = read_record(self.P.restart, m, self.P.restart_time)
            m.scatter(rec["fields"], rec["globals"], X)
            self.t0, self.dt0 = rec["t"], rec["dt"]
        else:
            m.initial_state(X)
        reason = m.solve_algebraic(self.t0, X)
        if reason < 0:
            raise SimulationError(f"no consistent initial state: the algebraic equations did not converge "
                                  f"(SNES reason {reason}; try -init_snes_monitor)")
        return X

    # -------------------------------------------------------------------- run ----
    def run(self, X=None):
        m = self.dae
        try:
            ts = self.make_ts()
            if X is None:
                X = self.initial()
        except PETSc.Error as e:
            raise bad_input(e) from None
        ts.setTime(self.t0)
        if self.dt0 is not None and np.isfinite(self.dt0) and self.dt0 > 0 and not PETSc.Options(
                self.prefix).hasName("ts_time_step"):
            ts.setTimeStep(self.dt0)
        if self.P.restart and ts.getMaxTime() <= self.t0 + 1e-12:
            raise ValueError(f"the restart continues at t = {self.t0:g} min, which is not before the final time "
                             f"{ts.getMaxTime():g} min (-cell_t_final / -ts_max_time are absolute times)")
        if ts.getMaxTime() <= self.t0 + 1e-12:
            raise ValueError(f"the final time {ts.getMaxTime():g} min is not after the start t = {self.t0:g} min: "
                             f"nothing to integrate (-cell_t_final / -ts_max_time)")
        self.check_records(ts)
        if self.before_run is not None:      # the CLI's checks and banner, before anything is written
            self.before_run(self, ts)
        self.writer = None
        rank0 = self.comm.getRank() == 0
        if self.output and rank0:
            self.writer = RunWriter(self.output, m, self.attrs, STATS)
        self._next_out = 0.0
        self._t_wall0 = self._t_last = time.perf_counter()
        self._steady_count = 0
        self._Xprev = X.copy()
        self._tprev = ts.getTime()
        self._Y = X.duplicate()
        self._D = X.duplicate()
        self._batch_max = max(1, int(64e6 / (8.0 * m.ntot)))    # records per batch: at most ~64 MB
        self.steady = False
        self._scale = m.scale_vector(m.createGlobalVec())
        self._record(ts.getTime(), X)
        ts.setMonitor(self._monitor)
        ts.setPostStep(self._poststep)
        # integrate segment by segment so that steps land on the protocol switch times
        try:
            self._integrate(ts, X)
        except BaseException as e:
            err = e
            if isinstance(e, PETSc.Error):
                if self.steps_done == 0 and isinstance(bad_input(e), ValueError):
                    err = bad_input(e)         # e.g. a solver package that is not there
                else:
                    err = SimulationError(f"time integration failed at t = {ts.getTime():.6g} min (step size "
                                          f"{ts.getTimeStep():.3g} min): {petsc_message(e)}")
            if self.writer is not None:      # keep what was computed, and say why it ended
                status = "interrupted" if isinstance(e, KeyboardInterrupt) else "failed"
                self.writer.finish({}, status=status, reason=str(err) or type(err).__name__, t=ts.getTime())
                self.writer.close()
                if isinstance(err, ValueError) and self.steps_done == 0:
                    # bad input found at the first step (exit 2): nothing was computed, and a
                    # file of this configuration must not block the corrected command
                    self._remove_output()
            if err is e:
                raise
            raise err from None
        reason = ts.getConvergedReason()
        stats = self.stats(ts, X)
        if self.failure is None and reason < 0 and not self.stopped_by:
            self.failure = ts_failure(ts, reason)
        # record the final state if it is past the last output time (also when a check after
        # an accepted step stopped the run: that state is valid, and shows why it stopped)
        if ((self.failure is None or self._stopped_after_step) and self.records
                and ts.getTime() > self.records[-1][0] + 1e-12):
            self._write(ts.getTime(), X)
        stats["n_outputs"] = len(self.records)
        if self.stopped_by and self.failure is None:
            name = signal_name(self.stopped_by)
            msg = f"stopped by {name} at t = {ts.getTime():.6g} min"
            if self.writer is not None:
                self.writer.finish(stats, status="interrupted", reason=msg, t=ts.getTime())
                self.writer.close()
            self.X, self.stats_ = X, stats
            raise Interrupted(self.stopped_by, ts.getTime(), msg)
        self.stop_note = None      # a run the step limit ended before its final time
        if (self.failure is None and not self.steady and reason == PETSc.TS.ConvergedReason.CONVERGED_ITS
                and ts.getTime() < self._t_end - 1e-9 * max(1.0, abs(self._t_end))):
            self.stop_note = (f"stopped by -ts_max_steps {ts.getMaxSteps()} at t = {ts.getTime():.6g} min "
                              f"(before the final time {self._t_end:g} min)")
        if self.writer is not None:
            if self.failure:
                self.writer.finish(stats, status="failed", reason=self.failure, t=ts.getTime())
            elif self.stop_note:
                self.writer.finish(stats, status="stopped", reason=self.stop_note, t=ts.getTime())
            else:
                why = "steady state reached" if self.steady else "final time reached"
                self.writer.finish(stats, status="finished", reason=why, t=ts.getTime())
            self.writer.close()
        self.X = X
        self.stats_ = stats
        if self.failure:
            raise SimulationError(self.failure)
        return stats

    def _ksp_finite(self, ksp, b, x):
        ok = bool(np.isfinite(x.getArray(readonly=True)).all())
        if not self.dae.layout.all(ok):
            ksp.setConvergedReason(PETSc.KSP.ConvergedReason.DIVERGED_NANORINF)

    def _remove_output(self):
        import os
        try:
            os.remove(self.output)
        except OSError:
            pass

    def _integrate(self, ts, X):
        """ts.solve segment by segment, so that steps land on the protocol switch times."""
        m = self.dae
        t_end = ts.getMaxTime()
        self._t_end = t_end
        t0 = ts.getTime()
        eps = 1e-12 * max(1.0, abs(t0))
        # a restart at a switch time continues from the record written just before the switch
        if self.P.restart and t0 > 0 and any(abs(b - t0) <= eps for b in m.model.breakpoints()):
            self._switch(t0, X)
            if m.solve_algebraic(t0, X) < 0:
                self.failure = f"no consistent state after the switch at t = {t0:g} min"
                return
        stops = sorted(b for b in m.model.breakpoints() if t0 + eps < b < t_end) + [t_end]
        self._landings = [b for b in m.model.breakpoints() if t0 - eps <= b <= t_end] + [t_end]
        for tb in stops:
            ts.setMaxTime(tb)
            if self.bdf_control is not None:
                self.bdf_control.restart()
            if self.jac_reuse is not None:
                self.jac_reuse.restart()
            with self.ksp_options:       # the sub-solvers read their defaults when set up
                ts.solve(X)
            if (self.failure is not None or ts.getConvergedReason() < 0 or self.steady or self.stopped_by
                    or ts.getConvergedReason() == PETSc.TS.ConvergedReason.CONVERGED_ITS):   # -ts_max_steps
                break
            if tb < t_end:     # re-make the algebraic unknowns consistent with the new RHS
                self._switch(tb, X)
                if m.solve_algebraic(tb, X) < 0:
                    self.failure = f"no consistent state after the switch at t = {tb:g} min"
                    break
        ts.setMaxTime(t_end)

    def check_records(self, ts):
        """At most MAX_RECORDS output records (a tiny -cell_output_dt would write for ever),
        and an output file of at most -cell_output_max_gb: the projected size (records x
        bytes per record, ``output.record_bytes``) is kept in ``projected_bytes``."""
        span = ts.getMaxTime() - ts.getTime()
        n = span / self.P.output_dt if span > 0 else 0.0
        if n > MAX_RECORDS:
            raise ValueError(f"-cell_output_dt {self.P.output_dt:g} gives {n:.3g} records from t = {ts.getTime():g} "
                             f"to {ts.getMaxTime():g} min; at most {MAX_RECORDS} are written: raise -cell_output_dt")
        self.projected_records = int(n) + 2 + len(self.dae.model.breakpoints())   # first, last, switches
        if not self.output:
            self.projected_bytes = 0
            return
        rb = record_bytes(self.dae)
        self.projected_bytes = self.projected_records * rb + static_bytes(self.dae)
        limit = self.P.output_max_gb * 1e9
        if self.projected_bytes > limit:
            raise ValueError(f"the output file would hold about {human_bytes(self.projected_bytes)} "
                             f"({self.projected_records} records of {human_bytes(rb)}, -cell_output_dt "
                             f"{self.P.output_dt:g} min from t = {ts.getTime():g} to {ts.getMaxTime():g} min), above "
                             f"-cell_output_max_gb {self.P.output_max_gb:g}: raise -cell_output_dt (or the limit)")

    def _switch(self, tb, X):
        """The model's state change at the protocol switch time tb (if any)."""
        m = self.dae
        data = m.gather(X)
        res = m.model.at_breakpoint(tb, *data) if data is not None else None
        res = m.mpi.bcast(res, root=0) if m.size > 1 else res
        if res is not None:
            f, g, msg = res
            m.scatter(f, g, X)
            self.log(f"  {msg}")

    def stats(self, ts, X):
        obs = self.dae.observables(X)
        st = {"wall_time": time.perf_counter() - self._t_wall0, "steps": ts.getStepNumber(),
              "rejected_steps": ts.getStepRejections(), "snes_failures": ts.getSNESFailures(),
              "newton_its": ts.getSNESIterations(), "linear_its": ts.getKSPIterations(),
              "residual_evals": self.dae.counters["residual"],
              "jacobian_evals": self.dae.counters["jacobian"], "final_t": ts.getTime()}
        st.update({"final_" + k: v for k, v in obs.items()})
        if self.jac_reuse is not None:
            st.update(self.jac_reuse.summary())
        return st

    # ---------------------------------------------------------------- monitor ----
    def _write(self, t, X):
        dae = self.dae
        data = dae.gather(X)
        head = None
        if data is not None:
            f, g = data
            if not _finite(f, g):
                self.failure = f"non-finite state at t = {t:.6g} min"
            obs = dae.model.observables(f, g)
            stop = dae.model.stop_reason(t, f, g)
            if stop and self.failure is None:
                self.failure = stop
            diag = dae.model.diagnostics(f, g)
            keep = self.diag
            for k, v in diag.items():
                if type(v) is float or np.ndim(v) == 0:
                    keep.setdefault(k, []).append(float(v))
            if self.writer is not None:
                ts = getattr(self, "ts", None)
                self.writer.write(t, f, g, obs, diag, dt=ts.getTimeStep() if ts is not None else float("nan"))
            head = obs[dae.model.headline]
        if self.comm.getSize() > 1:          # one broadcast, and none on one rank
            head, self.failure = self.comm.tompi4py().bcast((head, self.failure), root=0)
        self.records.append((t, head))

    def _write_batch(self, batch):
        """The records interpolated within one step, [(t, this rank's entries of the state)],
        as one batch: one gather of all of them (``DAE.gather_many``), the finiteness check,
        observables and diagnostics of all at once (``Model.records_batch``), then each
        written and kept as ``_write`` does; the records after the first that fails
        (non-finite, a stop reason) are dropped, as the record loop stops there."""
        if not batch:
            return
        dae = self.dae
        model = dae.model
        heads, fail = [], None
        data = dae.gather_many([a for _, a in batch])
        if data is not None:                         # rank 0
            n = len(batch)
            F, G = data
            ok = _finite_batch(F, G, n)
            obs, diag = model.records_batch(F, G, n)
            own_stop = type(model).stop_reason is not Model.stop_reason
            ts = getattr(self, "ts", None)
            dt = ts.getTimeStep() if ts is not None else float("nan")
            scal = [k for k, v in diag.items() if np.ndim(v) == 1]
            hv = obs[model.headline]
            for i, (t, _) in enumerate(batch):
                f = {k: a[i] for k, a in F.items()}
                g = {k: float(a[i]) for k, a in G.items()}
                if not ok[i]:
                    fail = f"non-finite state at t = {t:.6g} min"
                elif own_stop:
                    fail = model.stop_reason(t, f, g)
                for k in scal:
                    self.diag.setdefault(k, []).append(float(diag[k][i]))
                if self.writer is not None:
                    self.writer.write(t, f, g, {k: float(v[i]) for k, v in obs.items()},
                                      {k: v[i] for k, v in diag.items()}, dt=dt)
                heads.append(float(hv[i]))
                if fail:
                    break
        if self.comm.getSize() > 1:          # one broadcast per batch, and none on one rank
            heads, fail = self.comm.tompi4py().bcast((heads, fail), root=0)
        self.records.extend((t, h) for (t, _), h in zip(batch, heads))
        if fail and self.failure is None:
            self.failure = fail

    def _record(self, t, X):
        self._write(t, X)
        self._next_out = t + self.P.output_dt

    def _stop_requested(self, ts):
        """True (on every rank: collective on more than one) if SIGINT/SIGTERM arrived: the
        run stops after this step (as the post-step does), its remaining records skipped."""
        sig = STOP["signal"]
        if self.comm.getSize() > 1:
            sig = self.comm.tompi4py().allreduce(sig, op=MPI.MAX)
        if sig:
            self.stopped_by = sig
            ts.setConvergedReason(PETSc.TS.ConvergedReason.CONVERGED_USER)
        return bool(sig)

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
        self.steps_done += 1
        if self.bdf_control is not None:
            self.bdf_control(ts)
        if self.failure is None:
            self._check_step(ts, t, dt, X)
        sig = STOP["signal"]
        if self.comm.getSize() > 1:       # the decision must be collective
            sig = self.comm.tompi4py().allreduce(sig, op=MPI.MAX)
        if sig:
            self.stopped_by = sig
            ts.setConvergedReason(PETSc.TS.ConvergedReason.CONVERGED_USER)
        if self.failure is not None:
            ts.setConvergedReason(PETSc.TS.ConvergedReason.CONVERGED_USER)

    # a step that starts or ends within LANDING_STEPS of its own length of a time TS lands
    # on (a protocol switch, the final time) belongs to the approach to that time or to the
    # restart after it, not to a step-size collapse
    LANDING_STEPS = 4

    def _near_landing(self, t, dt):
        """True if the step (t - dt, t] ends on, approaches or restarts from a landing time:
        a breakpoint of the model's protocol (pulse start/end, -cell_perturb_time), the end
        of the run, where TS (matchstep) shortens the steps to land exactly."""
        near = self.LANDING_STEPS * dt
        return any(min(abs(t - b), abs(t - dt - b)) <= near for b in getattr(self, "_landings", ()))

    def _check_step(self, ts, t, dt, X):
        """After an accepted step: the step-size collapse guard (-cell_dt_stop) and, for
        models that ask for it, the model's stop check (collective)."""
        P = self.P
        if P.dt_stop > 0 and 0 < dt < P.dt_stop:
            if not self._near_landing(t, dt):          # steps shortened to land on a time: neither
                self._n_small += 1                     # counted nor a reset
        else:
            self._n_small = 0
        if self._n_small >= 10:
            self.failure = (f"step size collapsed at t = {t:.6g} min: 10 consecutive steps shorter than "
                            f"-cell_dt_stop {P.dt_stop:g} min (the last {dt:.3g} min)")
            self._stopped_after_step = True
            return
        if self.dae.model.stop_check == "step":
            data = self.dae.gather(X)
            stop = self.dae.model.stop_reason(t, *data) if data is not None else None
            if self.comm.getSize() > 1:
                stop = self.comm.tompi4py().bcast(stop, root=0)
            if stop:
                self.failure = stop
                self._stopped_after_step = True

    def _monitor(self, ts, step, t, X):
        P = self.P
        if step == 0:
            return
        eps = 1e-9 * max(1.0, abs(t))
        if self.stopped_by:
            # a stop request (SIGINT/SIGTERM): no more records between steps, so that the run
            # stops at once however many records a step spans; run() writes the state at
            # the stop time as the last record
            return
        batch = []        # the records interpolated within this step (``_write_batch``)
        every = 1 if self.comm.getSize() == 1 else 256    # how often the record loop asks for a stop
        n = 0
        while self.failure is None and self._next_out <= t + eps:
            if abs(self._next_out - t) <= eps:
                self._write_batch(batch)
                batch = []
                if self.failure is None:
                    self._write(t, X)
            elif not P.output_project:
                n += 1
                if n % every == 0 and self._stop_requested(ts):
                    break
                # the BDF interpolant of all unknowns (accurate to the integration tolerance)
                ts.interpolate(self._next_out, self._Y)
                batch.append((self._next_out, self._Y.getArray(readonly=True).copy()))
                if len(batch) >= self._batch_max:     # (bounded memory: a long step, dense records)
                    self._write_batch(batch)
                    batch = []
            else:
                # -cell_output_project: the interpolant's algebraic unknowns projected back
                # onto the constraints at that time (one Newton solve per record)
                ts.interpolate(self._next_out, self._Y)
                r = self.dae.solve_algebraic(self._next_out, self._Y, prefix="output_", lag=5)
                if r < 0:
                    self.failure = (f"the state at t = {self._next_out:g} min (interpolated between steps) has "
                                    f"no consistent flow: Newton on the algebraic equations {snes_reason(r)} "
                                    f"(step size {ts.getTimeStep():.3g} min at t = {t:.6g} min)")
                    return
                self._write(self._next_out, self._Y)
            self._next_out += P.output_dt
        self._write_batch(batch)
        if self.failure is not None:      # stops at the next post-step
            return
        now = time.perf_counter()
        due = P.progress > 0 and now - self._t_last >= P.progress
        if self.comm.getSize() > 1:       # the decision must be collective (_globals broadcasts)
            due = self.comm.tompi4py().bcast(due, root=0)
        if due:
            self._t_last = now
            name = self.dae.model.headline
            val = self.dae.observables(X)[name]
            t_end = ts.getMaxTime() if self._t_end is None else self._t_end
            self.log(f"  t = {t:10.4f} / {t_end:g} min  ({100 * t / t_end:5.1f}%)  "
                     f"{name} = {val:+.6e}  dt = {ts.getTimeStep():.3e}  step {step}  "
                     f"Newton {ts.getSNESIterations()}  [{now - self._t_wall0:.1f} s]")


def _finite(f, g):
    """True if every field value and global is finite: one sum per field (a NaN or an
    infinity makes the sum non-finite), the exact test only where a sum is not finite (an
    overflow of finite values)."""
    with np.errstate(over="ignore", invalid="ignore"):
        total = sum(g.values(), 0.0)
        for a in f.values():
            total += float(np.add.reduce(a, axis=None))
    if math.isfinite(total):
        return True
    return bool(np.isfinite(np.fromiter(g.values(), float, len(g))).all()
                and all(np.isfinite(a).all() for a in f.values()))


def _finite_batch(F, G, n):
    """Per record (first axis) True if all its field values and globals are finite (the
    test of ``_finite`` on stacked records)."""
    with np.errstate(over="ignore", invalid="ignore"):
        tot = np.zeros(n)
        for a in G.values():
            tot += a
        for a in F.values():
            tot += np.add.reduce(a.reshape(n, -1), axis=1)
    ok = np.isfinite(tot)
    for i in np.flatnonzero(~ok):         # an overflow of finite values is finite
        ok[i] = (all(np.isfinite(a[i]).all() for a in F.values())
                 and all(np.isfinite(a[i]) for a in G.values()))
    return ok


def run_attributes(P, argv):
    units = {p.name: p.unit for p in prm.PARAMS}
    v = PETSc.Sys.getVersion()
    attrs = {f"param:{k}": (json.dumps(val) if isinstance(val, (list, tuple, dict)) else val)
             for k, val in P.as_attrs().items() if not k.startswith("reading:") and val is not None}
    attrs.update({k: v_ for k, v_ in P.as_attrs().items() if k.startswith("reading:")})
    attrs.update({"units": json.dumps(units), "petsccell_version": __version__,
                  "petsc_version": ".".join(map(str, v)), "petsc4py_version": petsc4py.__version__,
                  "command_line": " ".join(argv if argv is not None else sys.argv),
                  "explicit_options": json.dumps(P.explicit), "hostname": platform.node(),
                  "date": time.strftime("%Y-%m-%dT%H:%M:%S%z"), "mpi_size": PETSc.COMM_WORLD.getSize()})
    return attrs
