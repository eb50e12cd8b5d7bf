"""Prototypes for the time integration of issue 16 (item 1), attached to petsccell's TS
from the outside: a variable-order BDF controller (a post-step), a Jacobian reuse with the
exact BDF shift (an IJacobian callback), and a benchmark runner that installs them.

Nothing here edits the core: ``run_case`` builds a ``run.Simulation`` like
``study.measure`` does and installs the prototypes through ``Simulation.before_run`` (called
after the TS is set up, before the first record):

* ``OrderController``: after each accepted step of TSBDF at order k, estimates the local
  error of orders k-1, k, k+1 from the history of accepted solutions (the same divided
  difference PETSc's TSBDF uses for its own estimate, ``TSBDF_VecLTE``, in the same
  weighted RMS norm as ``TSErrorWeightedNorm2`` with the TS's vector tolerances) and,
  after k+1 steps at one order, switches to the order whose estimate allows the largest
  next step (the rule of scipy's BDF and of DASSL); the next step is then set from that
  order's estimate.  petsc4py 3.26 does not wrap ``TSBDFSetOrder``: it is called through
  ctypes on the TS handle.  TSBDF changes the order of the next step by itself (it lowers
  at once and raises by one per step: ``k = min(k + 1, order)``), so the controller only
  sets the order.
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

import ctypes
import math
import os
import time

import numpy as np

from petsccell import study

PETSc = study.init()


# ----------------------------------------------------------------- ctypes: TSBDF ----
_LIB = None


def _lib():
    """The libpetsc this process loaded (petsc4py's), from /proc/self/maps."""
    global _LIB
    if _LIB is None:
        path = None
        with open("/proc/self/maps") as fh:
            for line in fh:
                p = line.split()[-1] if line.strip() else ""
                if os.path.basename(p).startswith("libpetsc.so"):
                    path = p
                    break
        if path is None:
            raise RuntimeError("libpetsc.so is not mapped into this process")
        _LIB = ctypes.CDLL(path)
        _LIB.TSBDFSetOrder.argtypes = [ctypes.c_void_p, ctypes.c_int32]
        _LIB.TSBDFGetOrder.argtypes = [ctypes.c_void_p, ctypes.POINTER(ctypes.c_int32)]
        _LIB.TSEvaluateWLTE.argtypes = [ctypes.c_void_p, ctypes.c_int, ctypes.POINTER(ctypes.c_int32),
                                        ctypes.POINTER(ctypes.c_double)]
    return _LIB


def bdf_set_order(ts, k):
    err = _lib().TSBDFSetOrder(ctypes.c_void_p(ts.handle), int(k))
    if err:
        raise RuntimeError(f"TSBDFSetOrder({k}) returned {err}")


def bdf_get_order(ts):
    k = ctypes.c_int32()
    _lib().TSBDFGetOrder(ctypes.c_void_p(ts.handle), ctypes.byref(k))
    return int(k.value)


def petsc_wlte(ts):
    """(order + 1, weighted local error) of the step just taken, as TSBDF's adaptor saw it
    (``TSEvaluateWLTE``, 2-norm): for the check of the controller's own estimate."""
    o, w = ctypes.c_int32(), ctypes.c_double()
    err = _lib().TSEvaluateWLTE(ctypes.c_void_p(ts.handle), 1, ctypes.byref(o), ctypes.byref(w))   # NORM_2 = 1
    if err:
        raise RuntimeError(f"TSEvaluateWLTE returned {err}")
    return int(o.value), float(w.value)


# ------------------------------------------------------------ order controller ----
def lagrange_ders(t, T):
    """d/dt of the Lagrange basis polynomials on the nodes T, at t (TSBDF's
    LagrangeBasisDers)."""
    n = len(T)
    dL = np.zeros(n)
    for k in range(n):              # n <= 8 nodes: a loop over the BDF history, not over grid points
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
    """Weights alpha with lte = sum alpha_i X_i: TSBDF_VecLTE of ``order`` on the history
    times T (newest first, at least order + 2 of them)."""
    n = order + 1
    a = np.append(lagrange_ders(T[0], T[:n]), 0.0)
    b = lagrange_ders(T[0], T[:n + 1])
    return (a - b) / a[0]


class OrderController:
    """Variable-order TSBDF: a post-step (see the module docstring).

    ``kmin``..``kmax`` the admissible orders (TSBDF: 1..6), ``start`` the initial order;
    ``safety``, ``clip``: the next step h_new = h * clip(safety * (1/e_j)^(1/(j+1))) after an
    order change (PETSc's basic adaptor: 0.9, (0.1, 2) for BDF)."""

    def __init__(self, ts, kmin=1, kmax=5, start=2, safety=0.9, clip=(0.2, 2.0), check=False):
        self.kmin, self.kmax = kmin, kmax
        self.safety, self.clip = safety, clip
        self.order = start
        bdf_set_order(ts, start)
        rtol, atol = ts.getTolerances()
        self.rtol = rtol.getArray(readonly=True).copy() if isinstance(rtol, PETSc.Vec) else rtol
        self.atol = atol.getArray(readonly=True).copy() if isinstance(atol, PETSc.Vec) else atol
        self.comm = ts.getComm().tompi4py()
        self.T, self.X = [], []
        self.k = None             # the order TSBDF used in the last step
        self.since = 0            # steps at the current order
        self.changes = 0
        self.orders = {}          # order -> accepted steps
        self.check = check
        self.check_max = 0.0      # max relative difference own estimate / PETSc's (check=True)
        self.t_spent = 0.0

    def _norm(self, X0, lte):
        tol = self.atol + self.rtol * np.maximum(np.abs(X0), np.abs(X0 + lte))
        s = float(np.sum((lte / tol) ** 2))
        n = X0.size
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
        c0 = time.process_time()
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
            o, w = petsc_wlte(ts)
            mine = self.errors([min(k, len(self.T) - 2)])[min(k, len(self.T) - 2)]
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
                h = t - self.T[1]
                lo, hi = self.clip
                dt = h * min(hi, max(lo, self.safety * fac[best]))
                left = ts.getMaxTime() - t          # land on the final time (matchstep)
                if left > 0:
                    dt = min(dt, left)
                ts.setTimeStep(dt)
        self.t_spent += time.process_time() - c0

    def summary(self):
        return {"order_changes": self.changes, "steps_by_order": dict(sorted(self.orders.items())),
                "controller_cpu": self.t_spent, "estimate_vs_petsc": self.check_max}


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
    this process on COMM_SELF, with the prototypes: ``order`` = dict of OrderController
    arguments (or None), ``reuse`` = JacobianReuse max_age (or None).  Returns the stats
    plus cpu_time, final_vb (the headline's final value) and the prototypes' summaries."""
    from petsccell import params
    from petsccell.run import Simulation
    path = os.path.join(study.ROOT, "options", options_file)
    P = params.from_options_file(path, list(extra) + ["-cell_progress", "0"])
    pe = dict(study.file_petsc_options(path), **(petsc or {}))
    ctl = {}

    def before_run(sim, ts):
        if reuse is not None:
            ctl["reuse"] = JacobianReuse(sim.dae, max_age=reuse)
            A, B = ts.getIJacobian()[:2]
            ts.setIJacobian(ctl["reuse"], A, B)
        if order is not None:
            c = ctl["order"] = OrderController(ts, check=check, **order)
            base = sim._poststep

            def post(ts_):
                base(ts_)
                c(ts_)
            sim._poststep = post

    with study.petsc_options(None, pe):
        sim = Simulation(P, comm=PETSc.COMM_SELF, output=output, log=lambda *a, **k: None)
        sim.before_run = before_run
        c0, w0 = time.process_time(), time.perf_counter()
        st = dict(sim.run())
        st["cpu_time"] = time.process_time() - c0
        st["process_wall"] = time.perf_counter() - w0
    st["final_vb"] = float(st.get("final_" + sim.dae.model.headline, sim.records[-1][1]))
    for c in ctl.values():
        st.update(c.summary())
    if keep_records:
        st["records"] = list(sim.records)
    return st
