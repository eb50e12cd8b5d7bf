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
    A = ArrayDAE(model)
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


def rest_on_grid(make, Nr, Nphi, Nphi0=8, log=None):
    """The rest state on the grid (Nr, Nphi): ``rest_state`` of make(Nr, Nphi0) (a narrow grid:
    the state is rotation invariant), embedded on make(Nr, Nphi) and polished there (the
    discrete radial problem depends on Nphi through the polygon normals).  make(Nr, Nphi) ->
    a model with its noise off.  Returns (ArrayDAE, x)."""
    m0 = make(Nr, Nphi0)
    A0, x0, _ = rest_state(m0, log=log)
    if Nphi == Nphi0:
        return A0, x0
    m = make(Nr, Nphi)
    A, x, _ = rest_state(m, x=embed_rotation_invariant(m0, *A0.unpack(x0), m), dt0=1e9)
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
