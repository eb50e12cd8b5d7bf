r"""Travelling waves of the 2-D models: steady states in the frame of the centroid, their
stability and their branches (issue 15; docs/travelling.md).

A migrating cell is a travelling wave: a fixed shape and fixed fields in the frame of its
centroid, which moves with the constant velocity V.  In that frame it is a steady state of
the model's DAE with V (the frame-velocity globals) an unknown.  The steady problem has
neutral directions that a Newton solve must remove:

  translation   the frame rows hold d(first moment)/dt = 0, which S' = 0 implies: they are
                replaced by the moment itself held at 0 (``SteadyPhase.translation``);
  rotation      a rotated wave is a wave: with ``rotation=True`` the state may rotate
                rigidly at the rate omega (an unknown; U' = omega T U with the rotation
                generator T of the map), and the row V_y = 0 fixes the direction of motion
                (omega = 0 at a travelling wave: the system is square and regular there);
  conserved     totals the dynamics conserve (``Model.CONSERVED``: the myosin) get the
                multipliers of the core's steady mode (``fields.Conserved``);
  invariants    globals whose row a steady state satisfies already (an area-rate
                multiplier) get the row "the functional = its start value" instead;
  path          drift globals (the centroid path X_c, X_c' = V) are held fixed.

Every model declares what it needs in ``Model.steady_phase()`` (``model.SteadyPhase``); no
model is named here.  The residual is the model's own, evaluated on the DMDA core
(``WaveDAE``, a ``dae.DAE`` whose rows are those above): exact Jacobian, any number of
ranks, MUMPS LU (prefix -steady_, -eig_ for the eigenvalues; ``use_mumps``).

Stability: the rightmost eigenvalues of the linearized *transient* DAE at the steady state
(``stability.rightmost_eigenvalues``: shift-invert Arnoldi on the exact Jacobian), each
classified as a neutral mode -- a translation (it changes the first moment), a rotation
(it is the rotation generator T U) or a conserved total (it changes a total) -- or a
regular mode with its angular wavenumber n (``spectrum``).
"""
from __future__ import annotations

import math

import numpy as np
from petsc4py import PETSc

from . import ad, params, solvers
from .ad import where
from .continuation import ContinuationError, SteadySolver
from .dae import DAE
from .fields import Global
from .options import OptionsManager
from .polar import angular_spectrum, rotate_fields
from .stability import rightmost_eigenvalues, shift_invert_arnoldi

DIRECT = {"ksp_type": "preonly", "pc_type": "lu", "pc_factor_mat_solver_type": "mumps"}


def use_mumps(prefix):
    """MUMPS LU as the default of the KSPs of an options prefix (an ``OptionsManager``: a
    context that inserts the defaults and takes them out again), unless the user gave a
    solver for the prefix: the extended systems have zero diagonals (phase rows) and MUMPS
    pivots; it is the parallel direct solver of this build."""
    m = OptionsManager(prefix)
    if not (m.user_gave("pc_type") or m.user_gave("ksp_type")):
        m.update(DIRECT)
    return m


def _allsum(dae, v):
    s = float(np.sum(np.broadcast_to(ad.value(v), dae.layout.owned_shape)))
    return dae.mpi.allreduce(s) if dae.size > 1 else s


def _first(U):
    m = np.ones(U.shape, dtype=bool)
    for ix in U.index:
        m &= ix == 0
    return m


def quiet_model(model):
    """The model with the parameters of its steady phase (e.g. the noise off), and direct
    solves as the default of every KSP built on it (the steady and eigenvalue systems are
    solved by LU, MUMPS: ``use_mumps``)."""
    ph = model.steady_phase()
    if ph is None:
        raise ValueError(f"model '{model.name}' declares no steady mode in a moving frame (Model.steady_phase)")
    want = dict(ph.quiet, solver="direct")
    if model.P is not None and not all(getattr(model.P, k, v) == v for k, v in want.items()):
        model = model.with_params(params.with_values(model.P, **want))
    model.solver_hint = "direct"
    return model


class QuietParams:
    """The parameters of a DAE over a quiet model: a new parameter set re-derives the model
    and keeps it quiet (``quiet_model``)."""

    @property
    def P(self):
        return self.model.P

    @P.setter
    def P(self, P):
        self.model = quiet_model(self.model.with_params(P))

    def set_param(self, name, value):
        """Change one parameter: a new, re-derived parameter set (the model stays quiet)."""
        self.P = params.with_values(self.P, **{name: value})


class WaveDAE(QuietParams, DAE):
    """The steady problem in the model's moving frame on the DMDA core (module header).

    Unknowns: the model's, the conserved multipliers q_*, and with ``rotation=True`` the
    rotation rate ``omega``, whose row fixes the direction: V_y = 0 (a travelling wave), or
    with ``pin_mode=n`` (n >= 2, a stationary state of n-fold symmetry, V = 0, where V_y = 0
    is degenerate) the sin(n phi) coefficient of the edge = 0 (``SteadyPhase.shape_mode``).
    ``set_targets(X)`` takes the invariants' and the path's values from a start state X
    (collective)."""

    def __init__(self, model, comm=None, rotation=False, pin_mode=None):
        model = quiet_model(model)
        self.rotation = bool(rotation) or pin_mode is not None
        self.pin_mode = None if pin_mode is None else int(pin_mode)
        ph = model.steady_phase()
        if self.pin_mode is not None and (self.pin_mode < 2 or ph.shape_mode is None):
            raise ValueError(f"pin_mode {pin_mode}: a stationary state needs n >= 2 and a geometry with shape modes")
        self.extra_globals = [Global("q_" + k, "1", f"steady-state multiplier of the {k}", split="conserved")
                              for k in ph.multipliers]
        if self.rotation:
            self.extra_globals.append(Global("omega", "1/time", "rotation rate of the frame (0 at a travelling "
                                             "wave)", split="flow"))
        super().__init__(model, comm, steady=True)
        self.phase_targets = {g: 0.0 for g in list(ph.invariants) + list(ph.path) + list(ph.multipliers)}
        self._ph = (None, None)
        self._init_base = None

    # The conserved totals follow the parameters through the model's initial state: a
    # parameter that sets an initial content (cell2d_full's m_f0: m_f = m_f0, m_b = m_b*)
    # moves the total by the change of the initial state's total (the start state's total
    # otherwise, ``set_targets``), so a steady state at m_f0 is the one rest2d.rest_state
    # reaches from the initial state at m_f0.
    @property
    def model(self):
        return self._model

    @model.setter
    def model(self, m):
        old = getattr(self, "_model", None)
        self._model = m
        if old is not None and m is not old and self.conserved and self._init_base is not None:
            base, init0 = self._init_base
            now = self._initial_totals()
            self.targets = {k: base[k] + now[k] - init0[k] for k in base}

    def _initial_totals(self):
        X0 = self.createGlobalVec()
        self.initial_state(X0)
        out = self.conserved_totals(X0)
        X0.destroy()
        return out

    # the model may be replaced by set_param (continuation): its phase with it
    def phase(self):
        if self._ph[0] is not self.model:
            self._ph = (self.model, self.model.steady_phase())
        return self._ph[1]

    def _rows(self, t, U, Ud):
        ph = self.phase()
        om = U.G("omega") if self.rotation else None
        rate = ph.rotation(U, om)
        rows, grows = DAE._rows(self, t, U, rate)
        first = _first(U)
        sc = self.field_scales()
        Vx, Vy = ph.frame
        tr = ph.translation(U)
        grows[Vx], grows[Vy] = tr["x"], tr["y"]
        for g, fn in ph.invariants.items():
            grows[g] = fn(U) - where(first, self.phase_targets[g], 0.0)
        for g in ph.path:
            grows[g] = where(first, (U.G(g) - self.phase_targets[g]) / sc.get(g, 1.0), 0.0)
        for k, (fn, src, mask) in ph.multipliers.items():
            rows[src] = rows[src] - U.G("q_" + k) * mask(U)
            grows["q_" + k] = fn(U) - where(first, self.phase_targets[k], 0.0)
        if self.pin_mode is not None:
            grows["omega"] = ph.shape_mode(self.pin_mode)(U)["sin"]
        elif self.rotation:
            grows["omega"] = where(first, U.G(Vy) / sc.get(Vy, 1.0), 0.0)
        return rows, grows

    def set_targets(self, X):
        """Invariant and path targets from the state X (collective)."""
        ph = self.phase()
        U = self.state(X)
        for g, fn in ph.invariants.items():
            self.phase_targets[g] = _allsum(self, fn(U))
        for k, (fn, _, _) in ph.multipliers.items():
            self.phase_targets[k] = _allsum(self, fn(U))
        gv = self.globals_of(X)
        for g in ph.path:
            self.phase_targets[g] = gv[g]
        self.targets = self.conserved_totals(X)
        self._init_base = (dict(self.targets), self._initial_totals()) if self.conserved else None

    def indicators(self, X):
        """The model's indicators; with ``pin_mode`` n also the amplitude (``amp``, ``amp_sin``:
        ``shape_amplitude``) and the shape (``shape_measures``), so that a fold of the branch
        (``SteadySolver._refine_fold``) records them (collective)."""
        out = DAE.indicators(self, X)
        if self.pin_mode is not None:
            out = dict(out)
            out["amp"], out["amp_sin"] = shape_amplitude(self, X, self.pin_mode)
            data = self.gather(X)
            sm = shape_measures(self.model, *data, along=0.0) if data is not None else None
            out.update(self.mpi.bcast(sm, root=0) if self.size > 1 else sm)
        return out

    def transient(self):
        """The model's transient DAE (same parameters, quiet), for stability and runs."""
        return _TransientDAE(self.model, self.comm, steady=False)


class _TransientDAE(QuietParams, DAE):
    """The transient DAE of a quiet model (its parameter changes stay quiet and direct)."""


# ======================================================================================
# states between the transient and the wave layouts
# ======================================================================================
def natural(dae, X):
    """(f, g) natural-order arrays of X on every rank (collective)."""
    data = dae.gather(X)
    return dae.mpi.bcast(data, root=0) if dae.size > 1 else data


def rotated(dae, X, Y=None):
    """X rotated rigidly so that its frame velocity points along +x (``polar.rotate_fields``
    through the model's geometry); returns (Y, angle)."""
    ph = dae.model.steady_phase()
    f, g = natural(dae, X)
    Vx, Vy = ph.frame
    ang = -math.atan2(g[Vy], g[Vx]) if math.hypot(g[Vx], g[Vy]) > 0 else 0.0
    f2, g2 = rotate_fields(dae.model.pg, f, g, ang, ph.vectors, ph.frame)
    Y = Y or dae.createGlobalVec()
    dae.scatter(f2, g2, Y)
    return Y, ang


def transfer(src, X, dst, Y=None):
    """The state X of DAE ``src`` as a state of DAE ``dst`` (fields and globals by name)."""
    Y = Y or dst.createGlobalVec()
    dst.copy_state_from(src, X, Y)
    return Y


def shape_amplitude(dae, X, n):
    """(cos, sin) Fourier coefficients of the edge in angular mode n of the state X, in units
    of the model's length (``SteadyPhase.shape_mode`` times its length: R_n to first order in
    a perturbation R_n cos n phi of a circle; linear in X; collective)."""
    ph = dae.model.steady_phase()
    r = ph.shape_mode(n)(dae.state(X))
    return ph.length * _allsum(dae, r["cos"]), ph.length * _allsum(dae, r["sin"])


def shape_measures(model, f, g, along=None):
    """Shape of a state (natural order): R range, the flattening along the motion
    (R(front) + R(rear) - R(side) - R(side'))/(2 mean R) with front = the direction of V
    (interpolated; ``along``: this angle instead, e.g. 0 for a stationary state of mode n,
    whose V is round-off), and min cos alpha."""
    pg = model.pg
    S = np.asarray(f["S"])[-1]
    R = pg.radius(S)
    ph = model.steady_phase()
    Vx, Vy = (g.get(k, 0.0) for k in ph.frame)
    a = math.atan2(Vy, Vx) if math.hypot(Vx, Vy) > 0 else 0.0
    if along is not None:
        a = float(along)
    c = np.fft.rfft(R) / pg.Nphi
    k = np.arange(len(c))

    def Rat(phi):
        w = np.where((k == 0) | ((pg.Nphi % 2 == 0) & (k == pg.Nphi // 2)), 1.0, 2.0)
        return float(np.real(np.sum(w * c * np.exp(1j * k * (phi - 0.5 * pg.dphi)))))
    flat = (Rat(a) + Rat(a + np.pi) - Rat(a + 0.5 * np.pi) - Rat(a - 0.5 * np.pi)) / (2.0 * R.mean())
    return {"R_min": float(R.min()), "R_max": float(R.max()), "flattening": flat,
            "min_cos_alpha": float(pg.cos_alpha(S).min())}


# ======================================================================================
# stability: rightmost eigenvalues with the neutral modes identified
# ======================================================================================
def _functionals(dae, X):
    """Moment (x, y) and the conserved totals of state X of a transient DAE (collective)."""
    ph = dae.model.steady_phase()
    U = dae.state(X)
    tr = ph.translation(U)
    out = {"moment_x": _allsum(dae, tr["x"]), "moment_y": _allsum(dae, tr["y"])}
    for c in dae.model.conserved_quantities():
        w = dae.model.weights(U)
        out[c.name] = _allsum(dae, w * sum(U.C(fl) for fl in c.fields))
    for g, fn in ph.invariants.items():
        out["inv_" + g] = _allsum(dae, fn(U))
    for k, (fn, _, _) in ph.multipliers.items():
        out[k] = _allsum(dae, fn(U))
    return out


def rotation_vector(dae, X):
    """T X: the rotation generator applied to the state X (a Vec of ``dae``'s layout)."""
    ph = dae.model.steady_phase()
    U = dae.state(X)
    rate = ph.rotation(U, 1.0)
    L = dae.layout
    own = np.zeros(L.owned_shape + (dae.dof,))
    for fl in dae.fields:
        own[..., dae.fidx[fl.name]] = np.broadcast_to(ad.value(rate.C(fl.name)), L.owned_shape)
    T = dae.createGlobalVec()
    a = T.getArray()
    a[:] = 0.0
    L.own_to_vec(own, a)
    if dae.rank == L.gowner:
        for k, gl in enumerate(dae.globals):
            a[L.n_own * dae.dof + k] = float(np.mean(ad.value(rate.G(gl.name)))) if gl.name in ph.frame else 0.0
    return T


def rotation_tangent(dae, X, h=1e-5):
    """d/d angle of the state X rotated rigidly by the angle (``polar.rotate_fields``:
    trigonometric interpolation per ring), at 0, by central differences: the tangent of the
    family of rotated states (a Vec of ``dae``'s layout; collective)."""
    ph = dae.model.steady_phase()
    f, g = natural(dae, X)
    fp, gp = rotate_fields(dae.model.pg, f, g, h, ph.vectors, ph.frame)
    fm, gm = rotate_fields(dae.model.pg, f, g, -h, ph.vectors, ph.frame)
    R = dae.createGlobalVec()
    dae.scatter({k: (fp[k] - fm[k]) / (2 * h) for k in f}, {k: (gp[k] - gm[k]) / (2 * h) for k in g}, R)
    return R


def _wnorm(dae, w, v):
    t = v.copy()
    t.pointwiseMult(t, w)
    r = t.norm()
    t.destroy()
    return r


def _wdot(dae, w, a, b):
    t, u = a.copy(), b.copy()
    t.pointwiseMult(t, w)
    u.pointwiseMult(u, w)
    r = t.dot(u)
    t.destroy()
    u.destroy()
    return r


def angular_mode(dae, v):
    """The dominant angular wavenumber n of a mode (scalar fields, scaled; collective)."""
    ph = dae.model.steady_phase()
    vec = {n for pair in ph.vectors for n in pair}
    data = dae.gather(v)
    n = None
    if data is not None:
        f, _ = data
        sc = dae.field_scales()
        e = sum(angular_spectrum(dae.model.pg, np.asarray(a) / sc.get(k, 1.0)) for k, a in f.items()
                if k not in vec)
        n = int(np.argmax(e))
    return dae.mpi.bcast(n, root=0) if dae.size > 1 else n


def mode_project(tdae, v, n=1, out=None):
    """The part of angular mode n of a state vector: every scalar field filtered to its
    Fourier coefficients +-n in phi, the Cartesian vectors through their polar components
    (v_r, v_phi); the frame velocity kept for n = 1 (it is the n = 1 globals), the globals
    other than the frame and the path (the multipliers of a steady layout) kept for n = 0,
    every other global 0 (collective).  At a rotation-invariant state the linearization
    commutes with it; n = 0 of a state is its rotation-invariant part."""
    ph = tdae.model.steady_phase()
    pg = tdae.model.pg
    f, g = natural(tdae, v)
    c, s_ = np.cos(pg.phi), np.sin(pg.phi)

    def keep(a):
        F = np.fft.rfft(a, axis=-1)
        mask = np.zeros(F.shape[-1])
        if n < len(mask):
            mask[n] = 1.0
        return np.fft.irfft(F * mask, n=pg.Nphi, axis=-1)
    fo = {}
    vec = {x for pair in ph.vectors for x in pair}
    for k, a in f.items():
        if k not in vec:
            fo[k] = keep(np.asarray(a))
    for ax, ay in ph.vectors:
        vr = f[ax] * c + f[ay] * s_
        vp = -f[ax] * s_ + f[ay] * c
        vr, vp = keep(vr), keep(vp)
        fo[ax], fo[ay] = vr * c - vp * s_, vr * s_ + vp * c
    # (the path X_c is an n = 1 global too, but nothing depends on it: dropping it removes its
    # neutral mode and leaves every other eigenvalue of the mode as it is)
    moving = set(ph.frame) | set(ph.path or ())
    glob = set(ph.frame) if n == 1 else {k for k in g if k not in moving} if n == 0 else set()
    go = {k: (val if k in glob else 0.0) for k, val in g.items()}
    out = out or tdae.createGlobalVec()
    tdae.scatter(fo, go, out)
    return out


def mode_eigenvalues(tdae, X, n=1, k=4, sigma=0.05, m=40, seed=7, t=0.0):
    """Rightmost eigenvalues of angular mode n at a rotation-invariant (radial) state X:
    shift-invert Arnoldi as ``stability.rightmost_eigenvalues`` with every Krylov vector
    projected onto the mode (``mode_project``), so round-off cannot bring in the other
    modes (a dense cluster of slow modes of other n, the integrins of cell2d, does not
    mix in).  Returns [(eigenvalue, real Ritz Vec)] largest real part first."""
    Xd = X.duplicate()
    Xd.set(0.0)
    J0, J1, Js = tdae.jacobian_duplicate(), tdae.jacobian_duplicate(), tdae.jacobian_duplicate()
    tdae.eval_jacobian(t, X, Xd, 0.0, J0)
    tdae.eval_jacobian(t, X, Xd, 1.0, J1)
    tdae.eval_jacobian(t, X, Xd, sigma, Js)
    ksp = PETSc.KSP().create(comm=tdae.comm)
    ksp.setOptionsPrefix("eig_")
    solvers.configure(ksp, tdae, role=solvers.role_of(ksp))
    ksp.setOperators(Js)
    with use_mumps("eig_"):
        ksp.setFromOptions()
    # nu ~ 0 are the infinite (algebraic) eigenvalues and Ritz values polluted by them;
    # unconverged Ritz pairs (residual estimate above 1e-6 |nu|) map to spurious large lambda
    vals, vecs = shift_invert_arnoldi(tdae, X, ksp, J0, J1, k, sigma, m, seed, True, ritz_tol=1e-6,
                                      project=lambda a, b: mode_project(tdae, a, n, b), zero_tol=1e-8)
    out = []
    for lam, (re, im) in zip(vals, vecs):
        im.destroy()
        out.append((complex(lam), re))
    for obj in (J0, J1, Js, Xd, ksp):
        obj.destroy()
    return out


def mode_rate(tdae, X, n=1, k=4, sigma=None, m=40):
    """The rightmost eigenvalues of angular mode n at a radial state (``mode_eigenvalues``)."""
    return mode_eigenvalues(tdae, X, n, k, **({} if sigma is None else {"sigma": sigma}), m=m)


def _merge_shifts(runs, rel=1e-5):
    """The union of the Ritz pairs of shift-invert Arnoldi at several shifts: ``runs`` is a
    list of (sigma, eigenvalues, [(re, im) Vecs]).  A value of one shift that equals a value
    kept from another shift to the Ritz accuracy, |z - z'| < rel max(|z - sigma|, |z' -
    sigma'|) (the ``ritz_tol`` 1e-6 of the residual test bounds the error of lambda by about
    1e-6 |lambda - sigma|), is the same eigenvalue: the copy nearer its own shift (the more
    accurate) is kept, the other's Vecs destroyed; each kept value absorbs at most one value
    of every other shift, so a multiple eigenvalue found twice by one shift stays double.
    Before that, a value nearer to another shift than to its own is dropped unless it lies
    right of every value that shift returned.
    Returns (eigenvalues largest real part first, their Vecs, the shift each came from,
    the number of merged duplicates)."""
    # a value nearer another shift s* than its own is kept only right of every value s*
    # returned (there s* ran out; elsewhere s* has it more accurately: a far shift's copies of
    # the neutral eigenvalues at 0 are off by ~1e-6 |sigma|, too much for their labels)
    top = {s: max((complex(z).real for z in lam), default=None) for s, lam, _ in runs}
    shifts = [s for s, _, _ in runs]
    cand = []
    for s, lam, vecs in runs:
        for z, v in zip(lam, vecs):
            z = complex(z)
            near = min(shifts, key=lambda t: abs(z - t))
            if near != s and top[near] is not None and z.real <= top[near]:
                for o in v:
                    o.destroy()
                continue
            cand.append((abs(z - s), s, z, v))
    cand.sort(key=lambda c: c[0])
    kept, merged = [], 0                  # [dist, sigma, z, vecs, {shifts absorbed}]
    for d, s, z, v in cand:
        hit = None
        for kk in kept:
            if kk[1] != s and s not in kk[4] and abs(z - kk[2]) < rel * max(d, kk[0]):
                hit = kk
                break
        if hit is None:
            kept.append([d, s, z, v, set()])
        else:
            hit[4].add(s)
            merged += 1
            for o in v:
                o.destroy()
    kept.sort(key=lambda kk: -kk[2].real)
    return ([kk[2] for kk in kept], [kk[3] for kk in kept], [kk[1] for kk in kept], merged)


def spectrum(tdae, X, k=8, sigma=None, m=80, neutral_tol=1e-6, shifts=None):
    """Rightmost eigenvalues of the transient DAE ``tdae`` at the steady state X, classified.

    ``shifts`` [1/min]: one shift-invert Arnoldi per shift (each returns the eigenvalues
    nearest its shift), their union with the duplicates merged (``_merge_shifts``), then one
    classification (-cell_eig_shifts; default the one shift ``sigma``, itself by default
    ``stability.rightmost_eigenvalues``' 0.05/min).

    Returns a dict: ``regular`` (eigenvalues, largest real part first, of the modes that are
    not neutral), ``modes`` (their angular wavenumbers), ``neutral`` (list of (kind,
    eigenvalue): 'translation' (the mode moves the first moment: its rate is -frame_relax,
    0 without the drift correction), 'rotation' (the mode is the rotation generator T X),
    'conserved:<name>' (it changes a conserved total: rate 0), 'path' (the lab-frame
    position of the frame: rate 0)), and ``vectors`` (real parts
    of the regular modes' Ritz vectors, Vecs of tdae; the caller destroys them), ``shifts``
    ((shift, number of converged Ritz values it returned)) and ``merged`` (duplicates merged)."""
    sc = tdae.scale_vector(tdae.createGlobalVec())
    w = sc.copy()
    w.reciprocal()
    ph = tdae.model.steady_phase()
    runs = []
    for s_ in ([sigma] if shifts is None else list(shifts)):
        kw = {} if s_ is None else {"sigma": s_}
        with use_mumps("eig_"):
            lam, vecs = rightmost_eigenvalues(tdae, X, k=k + 6, m=m, vectors=True, ritz_tol=1e-6, **kw)
        runs.append((0.0 if s_ is None else s_, lam, vecs))
    found = [(s_, len(lam_)) for s_, lam_, _ in runs]
    lam, vecs, _from, merged = _merge_shifts(runs)
    F0 = _functionals(tdae, X)
    T = rotation_vector(tdae, X)
    Tn = _wnorm(tdae, w, T)
    nx = math.sqrt(tdae.ntot)
    # a stationary state that is not rotation invariant (mode n >= 2, -cell_tw_mode): V = 0
    gX = tdae.globals_of(X)
    vsc = tdae.field_scales().get(ph.frame[0], 1.0)
    stationary = (Tn > 1e-6 * _wnorm(tdae, w, X) and all(k in gX for k in ph.frame)
                  and math.hypot(*(gX[k] for k in ph.frame)) < 1e-9 * vsc)
    R = None
    modes = []
    for z, (re, im) in zip(lam, vecs):
        # a conjugate pair spans the real plane (re, im): the one with Im > 0 keeps re, its
        # partner im (a multiple eigenvalue split into a pair by round-off included)
        nre, nim = _wnorm(tdae, w, re), _wnorm(tdae, w, im)
        v = re if (nim <= 1e-8 * nre or (z.imag > 0 and nre > 0)) else im
        (im if v is re else re).destroy()
        nv = _wnorm(tdae, w, v)
        if nv > 0:
            v.scale(nx / nv)                 # entries O(1) in units of the scales
        # central differences of the functionals along the mode
        h = 1e-6
        d = v.copy()
        d.pointwiseMult(d, sc)
        Xp = X.copy()
        Xp.axpy(h, d)
        fp = _functionals(tdae, Xp)
        Xp.axpy(-2 * h, d)
        fm = _functionals(tdae, Xp)
        Xp.destroy()
        d.destroy()
        dfun = {key: (fp[key] - fm[key]) / (2 * h) for key in fp}
        modes.append([complex(z), v, dfun])
    # clusters of (numerically) equal eigenvalues: a neutral eigenvalue is often multiple
    # (translations; rotation and conserved totals at 0), and only the span of a cluster's
    # vectors is determined
    out = {"regular": [], "modes": [], "neutral": [], "vectors": [], "shifts": found, "merged": merged}
    used = [False] * len(modes)
    scale_z = max(1.0, max((abs(m_[0]) for m_ in modes), default=1.0))
    for i in range(len(modes)):
        if used[i]:
            continue
        cl = [j for j in range(i, len(modes)) if not used[j]
              and abs(modes[j][0] - modes[i][0]) < 1e-6 * scale_z]
        for j in cl:
            used[j] = True
        D = np.array([[modes[j][2][key] for key in F0] for j in cl])
        keys = list(F0)
        mom = [keys.index("moment_x"), keys.index("moment_y")]
        labels = []                          # (label, score of each vector of the cluster)
        tol_m = neutral_tol * nx
        z0 = modes[i][0]
        at = lambda rate: abs(z0 - rate) < 1e-6 * max(1.0, abs(rate))
        if at(-ph.relax):                    # translations: the moment moves
            rk = int(np.linalg.matrix_rank(D[:, mom], tol=tol_m))
            labels += [("translation", np.hypot(D[:, mom[0]], D[:, mom[1]]))] * rk
        cl_ok = at(0.0)                      # conserved totals and the rotation: rate 0
        for c, key in enumerate(keys if cl_ok else ()):
            if key.startswith("moment"):
                continue
            if np.max(np.abs(D[:, c])) > neutral_tol * nx * max(abs(F0[key]), 1e-300):
                labels.append(("conserved:" + key.replace("inv_", ""), np.abs(D[:, c])))
        if cl_ok and Tn > 1e-8 * _wnorm(tdae, w, X):
            # the rotation generator in the span of the cluster (w-orthonormalized)
            Q = []
            for j in cl:
                q = modes[j][1].copy()
                for _ in range(2):
                    for qq in Q:
                        q.axpy(-_wdot(tdae, w, q, qq), qq)
                nq = _wnorm(tdae, w, q)
                if nq > 1e-10 * nx:
                    q.scale(1.0 / nq)
                    Q.append(q)
                else:
                    q.destroy()
            r = T.copy()
            for qq in Q:
                r.axpy(-_wdot(tdae, w, r, qq), qq)
            if _wnorm(tdae, w, r) < 0.2 * Tn:
                labels.append(("rotation", np.array([abs(_wdot(tdae, w, modes[j][1], T)) for j in cl])))
            for o in Q + [r]:
                o.destroy()
        if stationary and abs(z0) < 1e-4 and not any(lab == "rotation" for lab, _ in labels):
            # the rotation of a stationary non-circular state (V = 0: no path part) with the
            # small rate of the grid's error of the symmetry: a vector parallel to T X
            # (the tangent of the rigid rotations by trigonometric interpolation: the centred
            # differences of T X differ from it by the grid's error, w-cosine 0.66 on 8 x 16)
            if R is None:
                R = rotation_tangent(tdae, X)
                Rn = _wnorm(tdae, w, R)
            cs = np.array([abs(_wdot(tdae, w, modes[j][1], R)) / (_wnorm(tdae, w, modes[j][1]) * Rn) for j in cl])
            if np.any(cs > 0.9):
                labels.append(("rotation", cs))
        if ph.path and abs(z0) < 1e-4:      # the lab-frame position X_c (X_c' = V): neutral (its
            # Ritz value is the least accurate of a dense cluster of slow modes: 1e-4 here)
            sc_ = tdae.field_scales()
            sp, pm = [], []
            for j in cl:
                gv = tdae.globals_of(modes[j][1])
                pm.append([gv[g] / sc_.get(g, 1.0) for g in ph.path])
                sp.append(math.sqrt(sum(x * x for x in pm[-1])))
            sp = np.array(sp)
            # the rotation at a travelling wave: T X is a generalized eigenvector of the path
            # (X_c' = V turns with V), so a rate eps != 0 of the rotation (the polar grid is not
            # invariant under every rotation) makes the eigenvector T X + (dV/eps) e_Xc, its path
            # part large: a vector whose part off the path is the rotation generator (w-cosine
            # > 0.9) is the rotation, not the path
            rot = []
            for j in cl:
                f_, g_ = natural(tdae, modes[j][1])
                q = tdae.createGlobalVec()
                tdae.scatter(f_, {k_: (0.0 if k_ in ph.path else val) for k_, val in g_.items()}, q)
                nq = _wnorm(tdae, w, q)
                rot.append(abs(_wdot(tdae, w, q, T)) / (nq * Tn) if nq > 1e-12 * nx and Tn > 0 else 0.0)
                q.destroy()
            rot = np.array(rot)
            is_rot = (rot > 0.9) & (sp > 0.5 * nx)
            if is_rot.any() and not any(lab == "rotation" for lab, _ in labels):
                labels.append(("rotation", rot))
                sp = np.where(is_rot, 0.0, sp)
            if stationary:
                # V = 0: every path direction is an eigenvector at 0 (X_c enters no row); the
                # Ritz vectors of the zero cluster mix them with the conserved totals, so their
                # number is the rank of the path parts of the vectors at 0 (to round-off)
                zero = np.array([abs(modes[j][0]) < 1e-9 for j in cl])
                npath = int(np.linalg.matrix_rank(np.array(pm)[zero], tol=1e-8 * nx)) if zero.any() else 0
                labels += [("path", np.where(zero, sp, 0.0))] * min(npath, len(ph.path))
            else:
                labels += [("path", sp)] * int(np.sum(sp > 0.5 * nx))
        # each label to the vector of the cluster that carries it most (greedy, no reuse)
        lab_of = {}
        for lab, score in labels:
            free = [c for c in range(len(cl)) if c not in lab_of]
            if not free:
                break
            c = max(free, key=lambda c_: score[c_])
            lab_of[c] = lab
        for c, j in enumerate(cl):
            lab = lab_of.get(c)
            z, v, _ = modes[j]
            if lab:
                out["neutral"].append((lab, z))
                v.destroy()
            else:
                out["regular"].append(z)
                out["modes"].append(angular_mode(tdae, v))
                out["vectors"].append(v)
    T.destroy()
    if R is not None:
        R.destroy()
    sc.destroy()
    w.destroy()
    out["regular"] = np.array(out["regular"][:k])
    out["modes"] = out["modes"][:k]
    for v in out["vectors"][k:]:
        v.destroy()
    out["vectors"] = out["vectors"][:k]
    return out


def leading_of_mode(spec, n):
    """(eigenvalue, index) of the rightmost regular mode of angular wavenumber n, or (None, None)."""
    for i, (z, nn) in enumerate(zip(spec["regular"], spec["modes"])):
        if nn == n:
            return z, i
    return None, None


# ======================================================================================
# the solver: Newton, pinned-speed solves, continuation, classification
# ======================================================================================
class WaveSolver(SteadySolver):
    """``continuation.SteadySolver`` on a ``WaveDAE`` (MUMPS LU), with the 2-D
    classification of its points and the solve at a given speed (the parameter unknown)."""

    def __init__(self, wave, param=None, log=False, tol=None, max_it=25):
        if tol is None:       # the round-off floor of the scaled rows grows with the grid (64 x 128: 1.5e-9)
            tol = 1e-9 * max(1.0, wave.ntot / 5000.0)
        with use_mumps("steady_"):
            super().__init__(wave, param=param, log=log, tol=tol, max_it=max_it)
        self.k_eigs = 8
        self.eig_shifts = None        # the shifts of ``spectrum`` (-cell_eig_shifts; None: its default)
        # the angular modes whose rightmost rate a radial point records (indicators eig_n<n>, by
        # the mode-restricted iteration) and a point of the other branches its rightmost regular
        # one of (``leading_of_mode``); -cell_tw_mode n >= 2 adds n
        self.track_modes = (1,)

    def newton(self, X):
        """``SteadySolver.newton``; a radial state (no rotation unknown) is then replaced by its
        rotation-invariant part (``mode_project`` n = 0: V = 0 exactly).  At the branch point
        the n = 1 direction is near-null, so Newton leaves round-off along it (|V| ~ 1e-12 on
        8 x 16), where the smooth upwind of width upwind_eps = 1e-9 um/min changes the
        linearization, and with it the n = 1 rate, by ~1e-6/min."""
        its = super().newton(X)
        if not self.m.rotation:
            mode_project(self.m, X, 0, out=X)
        return its

    def _transient_model(self):
        if getattr(self, "_tm_model", None) is not self.m.model:
            self._tm = self.m.transient()
            self._tm_model = self.m.model
        return self._tm

    def point(self, X, its, tangent_l=float("nan")):
        p = super().point(X, its, tangent_l)
        data = self.m.gather(X)
        sm = (shape_measures(self.m.model, *data, along=None if self.m.pin_mode is None else 0.0)
              if data is not None else None)
        sm = self.m.mpi.bcast(sm, root=0) if self.m.size > 1 else sm
        p.indicators.update(sm)
        p.natural = data                       # natural-order state (rank 0; None elsewhere)
        if self.m.rotation:
            p.indicators["omega"] = self.m.globals_of(X)["omega"]
        return p

    def classify(self, p, transient_model=None, k=None):
        tm = transient_model or self._transient_model()
        if self.param and np.isfinite(p.lam):       # the parameter of the point, not the current one
            tm.set_param(self.param, p.lam)
        Xt = transfer(self.m, p.X, tm)
        spec = spectrum(tm, Xt, k=k or self.k_eigs, shifts=self.eig_shifts)
        if not self.m.rotation:                  # a radial state: n = 1 by the restricted iteration
            for n in self.track_modes:
                _mode_into(spec, tm, Xt, self.eig_shifts, n)
        for v in spec["vectors"]:
            v.destroy()
        spec.pop("vectors")
        p.eigs = spec["regular"]
        p.parities = list(spec["modes"])
        p.parity = spec["modes"][0] if spec["modes"] else None
        p.stable = bool(np.all(p.eigs.real < 0)) if len(p.eigs) else None
        p.neutral = spec["neutral"]
        for n in self.track_modes:
            z1, _ = leading_of_mode(spec, n)
            p.indicators[f"eig_n{n}"] = z1.real if z1 is not None else float("nan")
        Xt.destroy()
        return p

    # ------------------------------------------------------------ fixed speed ----
    def solve_at_speed(self, Y, V, tol=None, max_it=None):
        """Newton on (the wave, the parameter) with the speed V_x = V held (the row replaces
        the arclength condition; bordering with dF/dmu): from the guess Y (in place).
        Returns the point."""
        Vx = self.m.phase().frame[0]
        iv = self.m.global_index(Vx)
        owner = self.m.layout.gowner
        vs = self.m.field_scales().get(Vx, 1.0)
        return self._solve_held(Y, lambda Y_: (self.m.globals_of(Y_)[Vx] - V) / vs,
                                lambda a: self._entry(a, iv, owner) / vs,
                                f"no travelling wave at speed {V:g}", tol, max_it, "speed")

    def solve_at_amplitude(self, Y, amp, tol=None, max_it=None):
        """Newton on (the state, the parameter) with the cos(n phi) coefficient of the edge
        held at ``amp`` (n = the DAE's ``pin_mode``; ``shape_amplitude``, in the model's
        length unit; bordering with dF/dmu as ``solve_at_speed``): a stationary state of mode
        n near its branch point, where the parameter is not a coordinate of the branch (its
        tangent there is the critical mode with dmu/ds = 0).  From the guess Y (in place);
        returns the point."""
        n = self.m.pin_mode
        L = self.m.phase().length
        return self._solve_held(Y, lambda Y_: (shape_amplitude(self.m, Y_, n)[0] - amp) / L,
                                lambda a: shape_amplitude(self.m, a, n)[0] / L,      # (linear in the state)
                                f"no stationary state of mode {n} at amplitude {amp:g}", tol, max_it, "amplitude")

    def _solve_held(self, Y, held, d_held, what, tol=None, max_it=None, kind="speed"):
        """Bordered Newton on F(Y; mu) = 0 and held(Y) = 0 (a scaled functional of the state,
        linear: its change along a step a is d_held(a)), mu the parameter."""
        tol = tol or self.tol
        max_it = max_it or self.max_it
        Fm, a, b = self.F.duplicate(), Y.duplicate(), Y.duplicate()
        mu = self._mu(self.param_value())
        ok = False
        try:
            for it in range(max_it + 1):
                self.set_param(self._lam(mu))
                if not self.residual(Y, self.F):
                    raise ContinuationError(f"the fixed-{kind} Newton left the admissible domain")
                # (every trial step below is kept admissible by halving)
                g = held(Y)
                r = self.fnorm(self.F)
                if r < tol and abs(g) < 1e-12:
                    ok = True
                    break
                if it == max_it or not np.isfinite(r):
                    break
                self.jacobian(Y)
                self.counters["newton"] += 1
                self.dF_dmu(Y, Fm)
                self.F.scale(-1.0)
                self.ksp.solve(self.F, a)
                Fm.scale(-1.0)
                self.ksp.solve(Fm, b)
                av = d_held(a)
                bv = d_held(b)
                dmu = -(g + av) / bv
                if not np.isfinite(dmu):
                    break
                a.axpy(dmu, b)                     # the full step; halved while not admissible
                step = 1.0
                while True:
                    Y.axpy(step, a)
                    self.set_param(self._lam(mu + step * dmu))
                    if self.residual(Y, self.F) or step < 1e-6:
                        break
                    Y.axpy(-step, a)
                    step *= 0.5
                mu += step * dmu
        finally:
            Fm.destroy()
            a.destroy()
            b.destroy()
        if not ok:
            raise ContinuationError(f"{what} (|F| = {r:.3e})")
        return self.point(Y, it)

    def _entry(self, v, i, owner):
        val = 0.0
        if self.m.rank == owner:
            lo, _ = v.getOwnershipRange()
            val = float(v.getArray(readonly=True)[i - lo])
        return self.m.mpi.bcast(val, root=owner) if self.m.size > 1 else val


def radial_solver(model, param, comm=None):
    """A steady solver in the centroid frame (``WaveSolver`` over ``param``) started from the
    model's radial state (``model.radial_fields()``, its targets set there): (solver, X)."""
    w = WaveDAE(model, comm or PETSc.COMM_SELF)
    X = w.createGlobalVec()
    f, g = model.radial_fields()
    w.scatter(f, g, X)
    w.set_targets(X)
    return WaveSolver(w, param=param), X


def radial_guess(wave, tdae, Xr, vec, V):
    """The wave-layout guess Xr + eps vec with the frame velocity of eps vec equal to (V, 0):
    the mode rotated so that its V points along +x (``rotated``).  Xr: a radial state of
    ``wave``'s layout; vec: a mode of ``tdae``'s layout."""
    Vr, _ = rotated(tdae, vec)
    ph = wave.phase()
    gx = tdae.globals_of(Vr)[ph.frame[0]]
    if abs(gx) < 1e-300:
        raise ContinuationError("the critical mode has no frame velocity (not an n = 1 mode?)")
    Vr.scale(V / gx)
    d = transfer(tdae, Vr, wave)
    Y = Xr.copy()
    Y.axpy(1.0, d)
    for o in (Vr, d):
        o.destroy()
    return Y


# ======================================================================================
# the branch point of the radial branch and the switch to the travelling waves
# ======================================================================================
def n1_rate(S, X, lam, n=1):
    """Radial steady state at lam from the guess X (in place) and its rightmost regular
    eigenvalue of angular mode n (default 1); returns (point, spectrum with vectors)."""
    S.set_param(lam)
    its = S.newton(X)
    p = S.point(X, its)
    tm = S._transient_model()
    tm.set_param(S.param, lam)
    Xt = transfer(S.m, X, tm)
    spec = spectrum(tm, Xt, k=S.k_eigs, shifts=S.eig_shifts)
    _mode_into(spec, tm, Xt, S.eig_shifts, n)
    Xt.destroy()
    return p, spec


def _n1_into(spec, tm, Xt, shifts=None):
    """``_mode_into`` for n = 1."""
    _mode_into(spec, tm, Xt, shifts, 1)


def _mode_into(spec, tm, Xt, shifts=None, n=1):
    """Replace the n entries of a radial state's spectrum by the rightmost mode of the
    Arnoldi iteration restricted to angular mode n (reliable where the full spectrum is a
    dense cluster of slow modes: the integrins of cell2d).  The restricted iteration is at
    the first shift only (it serves the crossing of zero); an n entry of the several-shift
    spectrum right of its mode and nearer another shift than the first is kept (isolated,
    far from the cluster)."""
    r = mode_rate(tm, Xt, n, sigma=shifts[0] if shifts else None)
    if not r:
        return
    z, v = r[0]
    for o in r[1:]:
        o[1].destroy()
    s0 = shifts[0] if shifts else None
    far = lambda x: (shifts is not None and len(shifts) > 1 and x.real > z.real + 1e-6 * max(1.0, abs(x))
                     and min(abs(x - s) for s in shifts[1:]) < abs(x - s0))
    keep = [i for i, nn in enumerate(spec["modes"]) if nn != n or far(spec["regular"][i])]
    for i, vv in enumerate(spec["vectors"]):
        if i not in keep:
            vv.destroy()
    regs = [spec["regular"][i] for i in keep] + [z]
    modes = [spec["modes"][i] for i in keep] + [n]
    vecs = [spec["vectors"][i] for i in keep] + [v]
    o = np.argsort([-x.real for x in regs], kind="stable")
    spec["regular"] = np.array([regs[i] for i in o])
    spec["modes"] = [modes[i] for i in o]
    spec["vectors"] = [vecs[i] for i in o]


def locate_crossing(S, a, b, tol=1e-4, max_it=20, log=None, n=1):
    """The parameter where the rightmost rate of angular mode n (default 1) of the radial
    branch crosses zero between the classified radial points a and b (indicator eig_n<n>;
    secant, safeguarded by bisection; to ``tol`` of the bracket's rates).  Returns (lam_c,
    point, critical mode Vec of the transient layout, d rate/d lam)."""
    key = f"eig_n{n}"
    la, fa = a.lam, a.indicators[key]
    lb, fb = b.lam, b.indicators[key]
    X = b.X.copy()
    best = None
    for it in range(max_it):
        lc = lb - fb * (lb - la) / (fb - fa) if fb != fa else 0.5 * (la + lb)
        if not (min(la, lb) < lc < max(la, lb)):
            lc = 0.5 * (la + lb)
        p, spec = n1_rate(S, X, lc, n)
        z, i = leading_of_mode(spec, n)
        fc = z.real if z is not None else float("nan")
        if z is None:
            for v in spec["vectors"]:
                v.destroy()
            break
        if log:
            log(f"  branch point search: {S.param} = {lc:.10g}, n = {n} rate {fc:+.3e}")
        if best is not None:
            for v in best[2]["vectors"]:
                v.destroy()
        best = (lc, p, spec, i, fc)
        if not np.isfinite(fc):
            break
        # the rates are accurate to ~1e-7 relative (Arnoldi): stop at tol of the bracket's rates
        if abs(fc) < tol * max(abs(fa), abs(fb)) or abs(lb - la) < 1e-3 * tol * max(1.0, abs(lc)):
            break
        if np.sign(fc) == np.sign(fa):
            la, fa = lc, fc
        else:
            lb, fb = lc, fc
    X.destroy()
    lc, p, spec, i, fc = best
    if log:
        log(f"  branch point: bracket ({la:.10g}, {lb:.10g}), rates ({fa:+.3e}, {fb:+.3e})")
    p.indicators[f"eig_n{n}_c"] = complex(spec["regular"][i])      # the critical eigenvalue (complex: a Hopf)
    vec = spec["vectors"][i].copy()
    for v in spec["vectors"]:
        v.destroy()
    slope = (b.indicators[key] - a.indicators[key]) / (b.lam - a.lam)
    return lc, p, vec, slope


def _first_points(SW, Xw, values, first, solve, describe, log=None):
    """The first points of a branch switch, each with one quantity held at ``values[k]``
    (a speed, an amplitude) and the parameter free: the guess ``first(value)`` for the
    first, then linear in the held value from the radial state Xw and the last point.
    ``solve(Y, value)`` -> point; ``describe(value, point)``: the log line.  Xw is destroyed."""
    pts = []
    for k, x in enumerate(values):
        if k == 0:
            Y = first(x)
        else:
            Y = Xw.copy()
            Y.scale(1.0 - x / values[k - 1])
            Y.axpy(x / values[k - 1], pts[-1].X)
        q = solve(Y, x)
        Y.destroy()
        pts.append(q)
        if log:
            log(describe(x, q))
    Xw.destroy()
    return pts


def _switch_solver(ww, src, Xr_src, param, cls=None):
    """(solver over ``ww``, the radial state in ``ww``'s layout, its targets set)."""
    Xw = transfer(src, Xr_src, ww)
    ww.set_targets(Xw)
    return (cls or WaveSolver)(ww, param=param), Xw


def wave_start(model_at_c, Xr_src, src, tdae, vec, lam_c, param, speeds, log=None, cls=None):
    """The first travelling waves at the given small speeds, from the radial state at the
    branch point plus the critical mode (the branch's tangent there); each solve holds the
    speed and finds the parameter.  Returns (solver, points)."""
    ww = WaveDAE(model_at_c, src.comm, rotation=True)
    SW, Xw = _switch_solver(ww, src, Xr_src, param, cls)
    SW.set_param(lam_c)
    pts = _first_points(SW, Xw, speeds, lambda V: radial_guess(ww, tdae, Xw, vec, V), SW.solve_at_speed,
                        lambda V, q: f"  wave at speed {V:.4g}: {param} = {q.lam:.10g} ({q.newton_its} Newton "
                                     f"iterations)", log)
    return SW, pts


def mode_guess(st, tdae, Xr, vec, amp):
    """The guess Xr + eps vec of a stationary state of mode n = ``st.pin_mode`` (a DAE with
    the pin row) with the cos(n phi) coefficient of the edge equal to ``amp``: the critical
    mode rotated rigidly so that its sin(n phi) coefficient vanishes (``polar.rotate_fields``;
    the pin row holds it at 0).  Xr: a radial state of ``st``'s layout; vec: a mode of
    ``tdae``'s layout."""
    n = st.pin_mode
    ph = st.phase()
    c, s_ = shape_amplitude(tdae, vec, n)
    if math.hypot(c, s_) < 1e-300:
        raise ContinuationError(f"the critical mode does not move the edge in mode {n}")
    f, g = natural(tdae, vec)
    # the mode ~ cos(n (phi - phi0)), phi0 = atan2(s, c)/n: rotated by -phi0
    f2, g2 = rotate_fields(tdae.model.pg, f, g, -math.atan2(s_, c) / n, ph.vectors, ph.frame)
    Vr = tdae.createGlobalVec()
    tdae.scatter(f2, g2, Vr)
    c2, _ = shape_amplitude(tdae, Vr, n)
    Vr.scale(amp / c2)
    d = transfer(tdae, Vr, st)
    Y = Xr.copy()
    Y.axpy(1.0, d)
    for o in (Vr, d):
        o.destroy()
    return Y


def mode_start(model_at_c, Xr_src, src, tdae, vec, lam_c, param, n, amps, log=None, cls=None):
    """The first stationary states of mode n >= 2 at the given small amplitudes (the cos(n
    phi) coefficient of the edge, ``shape_amplitude``), from the radial state at the branch
    point plus the critical mode; each solve holds the amplitude and finds the parameter,
    the rotation pinned by the sin(n phi) coefficient = 0 (``WaveDAE(pin_mode=n)``; the speed
    is 0 by the n-fold symmetry).  Returns (solver, points)."""
    ww = WaveDAE(model_at_c, src.comm, rotation=True, pin_mode=n)
    SW, Xw = _switch_solver(ww, src, Xr_src, param, cls)
    SW.track_modes = (1, n)
    SW.set_param(lam_c)
    pts = _first_points(SW, Xw, amps, lambda a: mode_guess(ww, tdae, Xw, vec, a), SW.solve_at_amplitude,
                        lambda a, q: f"  mode-{n} state at amplitude {a:.4g}: {param} = {q.lam:.10g} "
                                     f"({q.newton_its} Newton iterations)", log)
    return SW, pts


def branch_type(lam_c, slope, pts, key=None):
    """Sub- or supercritical from the first waves: supercritical when they lie where the
    radial state is unstable (sign(lam - lam_c) = sign(d rate/d lam)).  Two fits of the two
    smallest speeds: lam - lam_c = c2 V^2 + c4 V^4 (a smooth pitchfork: the mirror symmetry
    V -> -V makes lam even in V) and = c1 |V| + c2' V^2 (a model whose rows depend on |v|
    at the radial state, v = 0: Bell factors exp(rho |F|), exact upwinding, is not smooth
    there, and c1 != 0 shows it).  ``key``: an indicator of the points in place of the speed
    (the amplitude ``amp`` of the stationary states of mode n >= 2: a -> -a is a rotation by
    pi/n, so lam is even in a there too)."""
    V = np.array([abs(q.indicators[key] if key else q.value) for q in pts[:2]])
    L = np.array([q.lam for q in pts[:2]]) - lam_c
    if len(V) >= 2:
        c2, c4 = np.linalg.solve(np.column_stack([V**2, V**4]), L)
        c1, c2b = np.linalg.solve(np.column_stack([V, V**2]), L)
    else:
        c2, c4, c1, c2b = L[0] / V[0] ** 2, float("nan"), float("nan"), float("nan")
    kind = "supercritical" if np.sign(L[0]) == np.sign(slope) else "subcritical"
    return {"c2": float(c2), "c4": float(c4), "c1": float(c1), "c2_abs": float(c2b), "type": kind}
