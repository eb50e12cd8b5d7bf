"""PROTOTYPE (issue 15): travelling waves of the free-boundary Keller-Segel model only, at
the array level (petsccell.keller_segel is the model and its closed forms).  The generic
2-D steady solver (phase conditions, V an unknown, any model on the polar map, on the DMDA
core) supersedes it; it is kept to measure the branch P(V) near the onset against
``keller_segel.pitchfork`` (tests/test_keller_segel.py, runs/keller_segel_tables.py)."""
from __future__ import annotations

import numpy as np

from .arraycore import ArrayDAE, coo_lu
from .keller_segel import critical_activity, onset_profile


def secant_root(f, a0, a1, tol=1e-13, maxit=30):
    """A zero of f by the secant method from a0, a1 (e.g. the activity where the n = 1 rate of
    the discrete radial state crosses zero)."""
    f0, f1 = f(a0), f(a1)
    for _ in range(maxit):
        a2 = a1 - f1 * (a1 - a0) / (f1 - f0)
        a0, f0, a1 = a1, f1, a2
        f1 = f(a1)
        if abs(a1 - a0) < tol:
            break
    return a1


def _lu_solve(r, c, v, b):
    """Sparse LU (MUMPS on one rank) of the COO matrix (r, c, v) applied to b."""
    n = len(b)
    d = np.arange(n)             # explicit (zero) diagonal: the constraint rows have none
    r, c, v = np.concatenate([r, d]), np.concatenate([c, d]), np.concatenate([v, np.zeros(n)])
    ksp, A = coo_lu(n, r, c, v, package="mumps")      # pivoting: zero diagonals in the constraint rows
    x, y = A.createVecs()
    y.setArray(b)
    ksp.solve(y, x)
    out = x.getArray().copy()
    ksp.destroy()
    A.destroy()
    return out


class TravellingWave:
    """Steady states of the centroid frame moving with V = (V_x, 0) (PROTOTYPE, multiplier
    reading): unknowns y = (the DAE unknowns at x' = 0, P); the rows are the model's steady
    rows except the redundant ones, replaced by what removes the neutral directions:

      one myosin row (the steady rows sum to zero)   -> total myosin = M
      the two frame rows (trivial at S' = 0)         -> first moment = 0 (translations)
      the area-rate row Pi (implied by S' = 0)       -> area = pi R0^2
      appended                                       -> V_x = the given speed (P is the unknown)
      appended                                       -> V_y = 0 (the direction of motion)

    with the rotation velocity omega as a further unknown: the rows are evaluated at x' =
    omega T x (a rotating wave; T the centred d/dphi of every field and the rotation of V),
    which makes the system regular in the rotation direction; omega = 0 at a travelling wave
    (the mirror-symmetric solution of the grid, which has only the rotations by dphi).
    Newton with the exact Jacobian (Duals) plus the columns dF/dP and dF/domega; sparse LU."""

    def __init__(self, model, solve=None):
        if model.area_reading != "multiplier":
            raise ValueError("the travelling-wave prototype is for the multiplier reading")
        self.m = model
        self.arr = A = ArrayDAE(model)
        self.solve = solve or _lu_solve
        pg = model.pg
        self.i_myo = A.index(0, 0, "mS")
        self.i_vx, self.i_vy, self.i_pi = A.nda, A.nda + 1, A.nda + 2
        self.n = A.n + 2                 # (x, P, omega)
        self.iP, self.iw = A.n, A.n + 1
        self.T = self._rotation_generator()
        self.edge_S = np.array([A.index(pg.Nr - 1, j, "S") for j in range(pg.Nphi)])
        self.mS_idx = np.array([A.index(i, j, "mS") for i in range(pg.Nr) for j in range(pg.Nphi)])
        self.w_mS = np.repeat(pg.area_weights()[:, 0], pg.Nphi)
        self.sig_idx = np.array([A.index(i, j, "sigma") for i in range(pg.Nr) for j in range(pg.Nphi)])
        self.S_idx = np.array([A.index(i, j, "S") for i in range(pg.Nr) for j in range(pg.Nphi)])
        self.M, self.A0 = model.M, np.pi * model.R0**2
        self.cm = 2.0 * np.sin(0.5 * pg.dphi)
        self.sc_M, self.sc_A = model.M, self.A0
        self.sc_mom = model.R0**3

    def _rotation_generator(self):
        """COO (r, c, v) of T: centred d/dphi of every field, (V_x, V_y) -> (-V_y, V_x)."""
        A, pg = self.arr, self.m.pg
        r, c, v = [], [], []
        h = 0.5 / pg.dphi
        for i in range(pg.Nr):
            for j in range(pg.Nphi):
                for name in A.fnames:
                    k = A.index(i, j, name)
                    r += [k, k]
                    c += [A.index(i, (j + 1) % pg.Nphi, name), A.index(i, (j - 1) % pg.Nphi, name)]
                    v += [h, -h]
        r += [self.i_vx, self.i_vy]
        c += [self.i_vy, self.i_vx]
        v += [-1.0, 1.0]
        return np.array(r), np.array(c), np.array(v)

    def _Tx(self, x):
        r, c, v = self.T
        out = np.zeros_like(x)
        np.add.at(out, r, v * x[c])
        return out

    def _constraints(self, x, V):
        pg = self.m.pg
        S = x[self.edge_S]
        R = np.sqrt(2.0 * S)
        c, s = np.cos(pg.phi), np.sin(pg.phi)
        w = self.cm * R**3 / 3.0
        vals = {self.i_myo: (self.w_mS @ x[self.mS_idx] - self.M) / self.sc_M,
                self.i_vx: float(w @ c) / self.sc_mom, self.i_vy: float(w @ s) / self.sc_mom,
                self.i_pi: (np.sum(S) * pg.dphi - self.A0) / self.sc_A}
        dR = self.cm * R                      # d(R^3/3)/dS = R
        grads = {self.i_myo: (self.mS_idx, self.w_mS / self.sc_M),
                 self.i_vx: (self.edge_S, dR * c / self.sc_mom),
                 self.i_vy: (self.edge_S, dR * s / self.sc_mom),
                 self.i_pi: (self.edge_S, np.full(pg.Nphi, pg.dphi / self.sc_A))}
        return vals, grads

    def residual(self, y, V):
        x, P, om = y[:self.iP], y[self.iP], y[self.iw]
        self.m.Pact = P
        F = self.arr.residual(0.0, x, om * self._Tx(x))
        vals, _ = self._constraints(x, V)
        for k, v in vals.items():
            F[k] = v
        return np.concatenate([F, [(x[self.i_vx] - V) * self.m.R0, x[self.i_vy] * self.m.R0]])

    def jacobian(self, y, V):
        """The exact Jacobian but for the term omega (dF/dx') T (omega = 0 at the solution)."""
        x, P, om = y[:self.iP], y[self.iP], y[self.iw]
        self.m.Pact = P
        xd = om * self._Tx(x)
        r, c, v = self.arr.jacobian_coo(0.0, x, xd, 0.0)
        r1, c1, v1 = self.arr.jacobian_coo(0.0, x, xd, 1.0)
        # dF/domega = (dF/dx') T x: the shift-1 minus the shift-0 Jacobian applied to T x
        Tx = self._Tx(x)
        dw = np.zeros_like(x)
        np.add.at(dw, r1, v1 * Tx[c1])
        np.add.at(dw, r, -v * Tx[c])
        cons = list(self._constraints(x, V)[1].keys())
        dw[cons] = 0.0
        keep = ~np.isin(r, cons)
        r, c, v = [r[keep]], [c[keep]], [v[keep]]
        _, grads = self._constraints(x, V)
        for k, (cols, g) in grads.items():
            r.append(np.full(len(cols), k))
            c.append(cols)
            v.append(g)
        # dF/dP: the stress rows (+ m/sigma_scale)
        m = x[self.mS_idx] / x[self.S_idx]
        r.append(self.sig_idx)
        c.append(np.full(len(m), self.iP))
        v.append(m / self.m.sc["sigma"])
        nz = np.flatnonzero(dw)
        r.append(nz)
        c.append(np.full(len(nz), self.iw))
        v.append(dw[nz])
        r.append(np.array([self.iP, self.iw]))
        c.append(np.array([self.i_vx, self.i_vy]))
        v.append(np.array([self.m.R0, self.m.R0]))
        return np.concatenate(r), np.concatenate(c), np.concatenate(v)

    def newton(self, V, y0, tol=1e-9, maxit=25):
        y = y0.copy()
        for it in range(maxit + 1):
            F = self.residual(y, V)
            nrm = float(np.linalg.norm(F, np.inf))
            if not np.isfinite(nrm):
                raise FloatingPointError("non-finite residual")
            if nrm < tol:
                return y, it, nrm
            if it == maxit:
                break
            r, c, v = self.jacobian(y, V)
            y = y - self.solve(r, c, v, F)
        raise RuntimeError(f"travelling-wave Newton did not converge (|F| = {nrm:.3e})")

    def onset_guess(self, V):
        """The order-V travelling wave of the continuum (``onset_profile``) on the grid, at
        the continuum P_c: sigma = sigma0 + V f1(r) cos phi, m = m0 + V h'(psi0) (f1 - r)
        cos phi, the circle, V_x = V."""
        m, pg = self.m, self.m.pg
        s0 = m.state0
        D1 = m.D0()
        al = critical_activity(s0["R"], m.Z)
        f1 = onset_profile(s0["R"], m.Z)
        f, g = m.radial_fields()
        r = pg.rho[:, None] * s0["R"]
        cphi = np.cos(pg.phi)[None, :]
        f["sigma"] = f["sigma"] + V * f1(r) * cphi
        mm = s0["m0"] + V * (s0["m0"] / D1) * (f1(r) - r) * cphi
        f["mS"] = mm * f["S"]
        g["V_x"] = V
        return np.concatenate([self.arr.pack(f, g), [al * D1 / s0["m0"], 0.0]])

    def branch(self, speeds, tol=1e-9):
        """Travelling waves at the given speeds (increasing), each from the secant predictor
        of the previous two (the first from ``onset_guess``).  Returns a list of dicts (V, P,
        omega, y, iterations, residual)."""
        y = self.onset_guess(speeds[0])
        out = []
        for k, V in enumerate(speeds):
            if k >= 2:
                V1, V0 = out[-1]["V"], out[-2]["V"]
                y = out[-1]["y"] + (out[-1]["y"] - out[-2]["y"]) * ((V - V1) / (V1 - V0))
            y, it, nrm = self.newton(V, y, tol)
            out.append({"V": V, "P": float(y[self.iP]), "omega": float(y[self.iw]), "y": y.copy(),
                        "iterations": it, "residual": nrm})
        return out

    def fields(self, y):
        return self.arr.unpack(y[:self.iP])
