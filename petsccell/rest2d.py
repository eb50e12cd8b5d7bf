"""Rest states of the 2-D models and their angular modes (array level, small grids).

The rotation-invariant steady state of the unpolarized circle (pseudo-transient continuation
on ``arraycore.ArrayDAE``), its embedding on a finer angular grid, the rightmost eigenvalue of
each angular mode n there (``ArrayDAE.mode_matrices``), and the integrins behind an edge
protruding over fresh substrate (a steady state in the edge frame, 1-D).  Used by
runs/cell2d_full_study.py (petsccell.studies.cell2d_full) and tests/test_cell2d_full.py.
"""
from __future__ import annotations

import numpy as np

from .arraycore import ArrayDAE, mode_rates
from .blocks import actin, integrins


# ======================================================================================
# the unpolarized rest state and its angular modes (array level: ArrayDAE, small grids)
# ======================================================================================
def rest_state(model, x=None, dt0=0.1, dt_max=1e9, t_max=1e12, tol=1e-9, maxit=12, log=None):
    """The radially symmetric steady state of the unpolarized circle (the model with its
    noise off; a rotation-invariant start stays rotation invariant): pseudo-transient
    continuation, backward Euler (x - x_prev)/dt from the model's consistent initial state
    (or x) with steps growing by 2 after a Newton solve of <= 4 iterations (shrinking by 3
    after a failure) up to dt_max, so the conserved totals (area, myosin) stay those of the
    start and the last steps are Newton on the steady equations.  With a polymerizing edge
    the homogeneous circle is not steady (its edge polymerizes: inflow theta_in V_in, a
    retrograde flow); this state is.  Large steps damp transients, so the state reached may
    be unstable in n = 0: check with ``angular_rates``.  Returns (ArrayDAE, x, t)."""
    if model.P.noise_amp != 0.0:
        raise ValueError("rest_state: the noise must be off (-cell_noise_amp 0)")
    A = banded(ArrayDAE(model))
    if x is None:
        x = A.consistent(0.0, A.pack(*model.initial_fields()), tol=tol)
    t, dt = 0.0, dt0
    while True:
        xp = x.copy()
        try:
            x, it, _ = A.newton(t + dt, xp, lambda y: (y - xp) / dt, 1.0 / dt, tol=tol, maxit=maxit)
        except (RuntimeError, FloatingPointError, np.linalg.LinAlgError) as e:
            x, dt = xp, dt / 3.0
            if dt < 1e-6 * dt0:
                raise RuntimeError(f"rest_state: no convergence at t = {t:g} min ({e})") from None
            continue
        t += dt
        if log is not None:
            log(t, dt, it, A.unpack(x))
        if dt >= dt_max and it <= 2:
            return A, x, t
        if t > t_max:
            raise RuntimeError(f"rest_state: not steady by t = {t:g} min")
        dt = min(dt * (2.0 if it <= 4 else 1.0), dt_max)


NARROW = 32     # angular points up to which the natural (banded) LU order is used


def banded(A):
    """A (an ArrayDAE) with the sparse LU in the natural order when the angular dim is narrow
    (Nphi <= NARROW): the natural order is banded with bandwidth Nphi x fields, which on
    N_r x 8 / 16 is far cheaper than nested dissection for every N_r (64 x 16: one LU 16 s
    with nd at the rest state); wider grids: MUMPS.  Returns A."""
    if A.shape[-1] <= NARROW:
        A.lu_ordering = "natural"
    else:                   # wide angular grids: MUMPS with its own ordering (16 x 128: 1.1 s, nd 2.7 s, natural 60 s)
        A.lu_package = "mumps"
    return A


def embed_rotation_invariant(src, f, g, dst):
    """A rotation-invariant state of model ``src`` (natural-order arrays f, g) on the grid
    of model ``dst`` with the same Nr: column 0 of every scalar field on every column, the
    velocity as its (v_r, v_phi) profile; V = 0.  Returns the packed vector of ArrayDAE(dst)."""
    Nphi = dst.pg.Nphi
    ph0 = src.pg.phi[0]
    vr = f["v_x"][:, 0] * np.cos(ph0) + f["v_y"][:, 0] * np.sin(ph0)
    vp = -f["v_x"][:, 0] * np.sin(ph0) + f["v_y"][:, 0] * np.cos(ph0)
    out = {k: np.repeat(a[:, :1], Nphi, axis=1) for k, a in f.items()}
    ph = dst.pg.phi[None, :]
    out["v_x"] = vr[:, None] * np.cos(ph) - vp[:, None] * np.sin(ph)
    out["v_y"] = vr[:, None] * np.sin(ph) + vp[:, None] * np.cos(ph)
    return ArrayDAE(dst).pack(out, {k: 0.0 for k in g})


def angular_rates(A, x, ns, k=1, eps=1e-9):
    """The k rightmost eigenvalues (complex, 1/min) of the linearization at the
    rotation-invariant state x restricted to each angular mode n in ns (mode blocks of the
    exact Jacobian, ``ArrayDAE.mode_matrices``); n = 0 includes the neutral modes of the
    conserved totals (area, myosin: eigenvalue 0).

    At a rest state the substrate-carried integrins (c_f, c_s, c_sa: velocity -V, u = 0)
    have zero face fluxes everywhere, where the exact upwind flux w c_upwind is not
    differentiable (its derivative in w jumps from c_right to c_left across w = 0, and with
    a radial gradient c_left != c_right): the n = 1 block, which holds the frame velocity V,
    then depends on the sign convention (16 x 32: 0.094 at V = 0 exactly, 0.103 at V ~ 1e-19
    in some direction).  The Jacobian is therefore taken with the smooth upwind flux of width
    ``eps`` um/min (derivative (c_left + c_right)/2 at w = 0: the consistent linearization of
    c w; the residual changes by O(eps)); eps = 0 or a model with -cell_upwind_eps > 0: as
    it is."""
    import copy
    if eps and A.model.P.upwind_eps == 0.0:
        Q = copy.copy(A.model.P)
        Q.upwind_eps = float(eps)
        A = ArrayDAE(type(A.model)(Q))
    ph = A.model.steady_phase()
    vec = tuple(ph.vectors) if ph is not None else ()
    out = {}
    for n in ns:
        Am, Bm, _ = A.mode_matrices(0.0, x, n, vector=vec)
        out[n] = mode_rates(Am, Bm)[0][:k]
    return out


def rest_on_grid(make, Nr, Nphi, Nphi0=8, log=None, tol=1e-9):
    """The rest state on the grid (Nr, Nphi): ``rest_state`` of make(Nr, Nphi0) (a narrow grid:
    the state is rotation invariant), embedded on make(Nr, Nphi) and polished there (the
    discrete radial problem depends on Nphi through the polygon normals).  make(Nr, Nphi) ->
    a model with its noise off.  Returns (ArrayDAE, x)."""
    m0 = make(Nr, Nphi0)
    A0, x0, _ = rest_state(m0, log=log, tol=tol)
    if Nphi == Nphi0:
        return A0, x0
    m = make(Nr, Nphi)
    A, x, _ = rest_state(m, x=embed_rotation_invariant(m0, *A0.unpack(x0), m), dt0=1e9, tol=tol)
    return A, x


def edge_integrin_layer(P, V, theta=None, L=10.0, N=400):
    """The integrins behind an edge that protrudes at speed V [um/min] over fresh substrate,
    in the frame of the edge (x >= 0: distance behind it), steady and unloaded (F_c = 0): the
    substrate (u = 0) and the network (v = 0 in the lab frame: attached, kappa v = 0) pass
    the edge at +V, so
        V c_f' = D_f c_f'' + K_f,  V c_a' = K_a,  V c_s' = K_s,  V c_sa' = K_sa,
    c_f = c_f0 at the edge (the reservoir, Dirichlet on the edge face), the fresh substrate
    and network bare (c_a = c_s = c_sa = 0 flowing in), zero c_f gradient at x = L; F-actin
    theta(x) (a callable, default theta*).  Upwind finite volumes, N cells, one dense linear
    solve (the kinetics are linear at F_c = 0).  The integrin block of the 2-D model reduced to
    the edge's normal line: what the c_f reservoir can supply at a protruding edge.  Returns
    (x, {c_f, c_a, c_s, c_sa}) on the cell centres."""
    h = L / N
    x = (np.arange(N) + 0.5) * h
    th = np.full(N, actin.equilibrium(P)) if theta is None else np.asarray(theta(x), dtype=float)
    a = P.a_max * th
    dp, bp = P.delta0_plus, P.beta0_plus
    bm, gm = P.beta0_minus, P.gamma0_minus
    z = np.zeros(N)
    Km = np.array([[-(dp * a + P.alpha_plus), P.delta_minus + z, P.alpha_minus + z, z],
                   [dp * a, -(P.delta_minus + P.gamma_plus) + z, z, gm + z],
                   [P.alpha_plus + z, z, -(P.alpha_minus + bp * a), bm + z],
                   [z, P.gamma_plus + z, bp * a, -(bm + gm) + z]])          # (4, 4, N)
    n = 4 * N
    M = np.zeros((n, n))
    b = np.zeros(n)
    idx = lambda i, s: 4 * i + s
    for s in range(4):                 # assembly over species (4) and the two neighbours: vectorized in i
        i = np.arange(N)
        r = idx(i, s)
        M[r, r] += V / h
        M[r[1:], idx(i[:-1], s)] -= V / h
        for q in range(4):
            M[r, idx(i, q)] -= Km[s, q]
    # c_f: diffusion with c_f0 on the edge face and zero flux at x = L; inflow c_f0 at the edge
    i = np.arange(N)
    r = idx(i, 0)
    D = P.D_f / h**2
    M[r, r] += 2.0 * D
    M[r[1:], idx(i[:-1], 0)] -= D
    M[r[:-1], idx(i[1:], 0)] -= D
    M[r[0], r[0]] += D                 # Dirichlet face: ghost 2 c_f0 - c_0
    M[r[-1], r[-1]] -= D               # Neumann at L
    b[r[0]] += 2.0 * D * P.c_f0 + V / h * P.c_f0
    c = np.linalg.solve(M, b).reshape(N, 4)
    return x, dict(zip(integrins.NAMES, c.T))


# ======================================================================================
# the n = 1 onset of the rest state in a parameter that enters only through the myosin total
# ======================================================================================
def myosin_total(A, x):
    """int (m_f + m_b) dA of the packed state x of ArrayDAE A (contents S m, cell areas
    ``PolarGrid.area_weights`` S)."""
    f, _ = A.unpack(x)
    w = A.model.pg.area_weights()
    return float(np.sum(w * (f["Sm_f"] + f["Sm_b"])))


def with_myosin_total(A, x, total):
    """x with m_f shifted by one constant so that the myosin total is ``total`` (a start for
    the rest state at another m_f0: m_f0 enters the full model only through the total of the
    initial state, so the steady equations are the same)."""
    f, g = A.unpack(x)
    w = A.model.pg.area_weights()
    S = f["S"][-1][None, :] * np.ones_like(f["Sm_f"])
    f = dict(f)
    f["Sm_f"] = f["Sm_f"] + S * ((total - myosin_total(A, x)) / float(np.sum(w * S)))
    return A.pack(f, g)


def symmetrize(A, x):
    """The rotation-invariant part of the packed state x (angular mode n = 0): every scalar
    field averaged over phi, the vector fields through their polar components (v_r, v_phi),
    the frame velocity 0, the other globals kept.  Near the n = 1 onset the rest state's
    n = 1 direction is nearly null and Newton leaves a round-off V (|V| ~ 1e-12) along it,
    which moves the n = 1 rate by O(1e-6)/min (the rate is then not a smooth function of
    m_f0); the projected state is steady to the solver's tolerance."""
    f, g = A.unpack(x)
    ph = A.model.pg.phi[None, :]
    c, s_ = np.cos(ph), np.sin(ph)
    vec = A.field_vectors()
    invec = {k for pair in vec for k in pair}
    out = {k: np.repeat(a.mean(axis=1, keepdims=True), a.shape[1], axis=1)
           for k, a in f.items() if k not in invec}
    for ax, ay in vec:
        vr = (f[ax] * c + f[ay] * s_).mean(axis=1, keepdims=True)
        vp = (-f[ax] * s_ + f[ay] * c).mean(axis=1, keepdims=True)
        out[ax], out[ay] = vr * c - vp * s_, vr * s_ + vp * c
    frame = A._frame()
    fk = {A.gnames[k] for k in frame[1]} if frame is not None else set()
    return A.pack(out, {k: (0.0 if k in fk else v) for k, v in g.items()})


class RestFamily:
    """Rest states of one grid (Nr, Nphi) as a function of m_f0, and the rightmost rate of
    angular mode n there.  make(Nr, Nphi, m_f0) -> a model (noise off).  The first state is
    ``rest_on_grid``'s; every other one starts from the computed state nearest in m_f0 with
    m_f shifted to the new initial state's myosin total (``with_myosin_total``) and is
    polished by ``rest_state`` with steps of 1e9 min (Newton on the steady equations with the
    totals of the start); if that fails, ``rest_on_grid`` from scratch."""

    def __init__(self, make, Nr, Nphi, n=1, tol=None):
        self.make, self.Nr, self.Nphi, self.n = make, Nr, Nphi, n
        # Newton's tolerance (scaled residual, max norm): 1e-9, 1e-8 from N_r = 128 on and 1e-7
        # from 512 on, where Newton stalls at round-off (measured |F| = 1.5e-9 on 128 x 8,
        # 2.3e-8 on 512 x 16); on a graded grid N_r counts as 1/(the edge cell's width in rho)
        # if that is more (64 x 16 at -cell_grade_r 16, edge cells as of N_r = 480: |F| = 1.45e-9;
        # 256 x 16 at grade 64, as of N_r = 5870: 1.6e-7), and 1e-6 from 4096 on
        if tol is None:
            pg = make(Nr, 8, 1.0).pg
            ne = max(Nr, 1.0 / float(np.min(pg.widths)))
            tol = 1e-9 if ne < 128 else 1e-8 if ne < 512 else 1e-7 if ne < 4096 else 1e-6
        self.tol = tol
        self.states = {}          # m_f0 -> (ArrayDAE, x)
        self.rates = {}
        self.asym = {}            # m_f0 -> (largest change by ``symmetrize``, its residual's max norm)

    def state(self, mf):
        mf = float(mf)
        if mf in self.states:
            return self.states[mf]
        m = self.make(self.Nr, self.Nphi, mf)
        out = None
        if self.states:
            near = min(self.states, key=lambda a: abs(a - mf))
            A0, x0 = self.states[near]
            total = myosin_total(A0, ArrayDAE(m).pack(*m.initial_fields()))
            try:
                A, x, _ = rest_state(m, x=with_myosin_total(A0, x0, total), dt0=1e9, tol=self.tol)
                out = (A, x)
            except RuntimeError:
                out = None
        if out is None:
            out = rest_on_grid(lambda Nr, Nphi: self.make(Nr, Nphi, mf), self.Nr, self.Nphi, tol=self.tol)
        A, x = out
        xs = symmetrize(A, x)
        self.asym[mf] = (float(np.abs(xs - x).max()), float(np.abs(A.residual(0.0, xs, np.zeros(A.n))).max()))
        out = (A, xs)
        self.states[mf] = out
        return out

    def rate(self, mf):
        mf = float(mf)
        if mf not in self.rates:
            A, x = self.state(mf)
            self.rates[mf] = complex(angular_rates(A, x, [self.n])[self.n][0])
        return self.rates[mf]


def rate_crossing(fam, a, b, tol=1e-6, max_it=30):
    """The m_f0 where the rightmost real rate of mode fam.n crosses zero: secant from a, b,
    safeguarded by bisection once a sign change is bracketed (Illinois), to |step| < tol uM.
    Returns (m_f0_c, d rate/d m_f0 there, evaluations)."""
    fa, fb = fam.rate(a).real, fam.rate(b).real
    lo = hi = None
    slope = (fb - fa) / (b - a)
    for _ in range(max_it):
        if fa * fb < 0:
            lo, hi = (a, b) if fa < 0 else (b, a)
        c = b - fb * (b - a) / (fb - fa)
        if lo is not None and not (min(lo, hi) < c < max(lo, hi)):
            c = 0.5 * (lo + hi)
        if c <= 0:
            c = 0.5 * min(a, b)
        fc = fam.rate(c).real
        if c != b:
            slope = (fc - fb) / (c - b)
        step = abs(c - b)
        a, fa, b, fb = b, fb, c, fc
        if step < tol or fc == 0.0:
            # the slope from the evaluated points nearest c but >= 1e-3 uM away (the last
            # steps are below the rates' round-off)
            far = sorted((m for m in fam.rates if abs(m - c) >= 1e-3), key=lambda m: abs(m - c))
            if len(far) >= 2:
                p, q = far[:2]
                slope = (fam.rates[p].real - fam.rates[q].real) / (p - q)
            return c, slope, len(fam.rates)
    raise RuntimeError(f"rate_crossing: no convergence ({a:g}, {b:g}: {fa:g}, {fb:g})")


def rest_profile(A, x):
    """Edge measures of a rotation-invariant rest state (column 0; r the radius of the cell
    centres, um): theta, c_sa, c_f, m_f and m_b at the centre and the edge cell, the edge
    face's V_in, tip resistance r and drive D (``edge_diagnostics``), the edge-face pressure
    p_b, the centre pressure, and the radial velocity gradient at the edge (one-sided, the
    last two cells)."""
    m = A.model
    f, g = A.unpack(x)
    R = float(np.sqrt(2.0 * f["S"][-1, 0]))
    dr = (m.pg.rho[-1] - m.pg.rho[-2]) * R
    ph0 = m.pg.phi[0]
    vr = f["v_x"][:, 0] * np.cos(ph0) + f["v_y"][:, 0] * np.sin(ph0)
    mf, mb = m.concentrations(f)
    E = m.edge_diagnostics(f, g)
    one = lambda k: float(np.ravel(E[k])[0])
    return {"theta_c": float(f["theta"][0, 0]), "theta_e": float(f["theta"][-1, 0]),
            "c_sa_c": float(f["c_sa"][0, 0]), "c_sa_e": float(f["c_sa"][-1, 0]),
            "c_f_e": float(f["c_f"][-1, 0]), "m_f_e": float(mf[-1, 0]),
            "m_b_c": float(mb[0, 0]), "m_b_e": float(mb[-1, 0]),
            "V_in": one("V_in"), "r_tip": one("r"), "D": one("D"),
            "p_b": float(f["pb"][-1, 0]), "p_c": float(f["p"][0, 0]),
            "v_r_e": float(vr[-1]), "dvr_e": float((vr[-1] - vr[-2]) / dr), "dr": float(dr)}
