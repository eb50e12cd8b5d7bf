r"""The free-boundary Keller-Segel cell (the 2-D version of the Recho-Putelat-Truskinovsky
contraction model, Berlyand-Fuhrmann-Rybalko 2018, Rybalko-Berlyand 2023, Berlyand-
Krupchytskyi-Laux 2025) on the polar core: a verification model with a published answer
for the travelling-wave tools, and its closed forms (pure numpy; docs/keller_segel.md).

Model (nondimensional: lengths, time and stress in the units that make the friction and
the myosin diffusivity 1), in the frame of the centroid moving with V:

    Z Laplace(sigma) = sigma - P m                        in Omega(t)   (stress, Darcy v = grad sigma)
    m_t + div(m (v - V)) = Laplace Phi(m)                 in Omega(t)   (myosin; frame form)
    sigma = -gamma kappa + Pi(t)                          on the edge   (Young-Laplace, Pi below)
    V_n = v . n                                           on the edge   (the edge moves with the gel)
    d Phi(m)/dn = 0                                       on the edge   (no myosin flux)

Readings (named choices the papers leave to the reader, docs/keller_segel.md):
  area = "multiplier": Pi is a Lagrange multiplier that keeps the area fixed (d|Omega|/dt =
      int V_n ds = 0); area = "elastic": Pi = -k (|Omega| - A0)/A0 (Berlyand-Krupchytskyi-
      Laux's nonlocal elastic condition, sigma = -gamma H + 1 - |Omega| for k = A0 = 1).
  diffusion = "linear": Phi(m) = m; "quadratic": Phi(m) = m + a m^2/2 (nonlinear diffusion).

Discretization on ``petsccell.polar``: unknowns sigma (cells, algebraic), mS = m S (cells,
the conserved variable: the myosin of cell ij is A_ij m_ij = 2 rho_i drho dphi mS_ij, so the
total is linear in the unknowns), S = R^2/2 (edge unknown copied on every row), globals
V_x, V_y (frame: centroid kept at the origin, ``cell2d.frame_rows``) and Pi.  Face fluxes
are central (the mean of the two cells' m), second order; the edge face carries no myosin
flux, so the total myosin and (multiplier reading) the area are linear invariants of the
discrete DAE, kept to round-off by BDF.
"""
from __future__ import annotations

import math

import numpy as np

from .ad import where
from .fields import Conserved, Field, Global, Observable
from .model import Model
from .polar import OUTER, PolarGrid, Stencil, area_rows, frame_rows, steady_phase

AREA_READINGS = ("multiplier", "elastic")
DIFFUSION_READINGS = ("linear", "quadratic")


# ======================================================================================
# closed forms (pure numpy)
# ======================================================================================
def phi_derivatives(m, diffusion="linear", a=0.0):
    """(Phi', Phi'', Phi''') at m: linear Phi = m; quadratic Phi = m + a m^2/2."""
    if diffusion == "linear":
        return 1.0, 0.0, 0.0
    if diffusion == "quadratic":
        return 1.0 + a * m, a, 0.0
    raise ValueError(f"unknown diffusion reading {diffusion!r} (one of {DIFFUSION_READINGS})")


def bessel_i(n, z, terms=80):
    """Modified Bessel function I_n(z) (integer n >= 0, real or complex z) by its power
    series sum_k (z/2)^(2k+n)/(k! (k+n)!) (|z| up to ~20 to full accuracy)."""
    z = np.asarray(z, dtype=complex if np.iscomplexobj(z) else float)
    q = (0.5 * z) ** 2
    term = (0.5 * z) ** n / math.factorial(n)
    out = term.copy()
    for k in range(1, terms):
        term = term * q / (k * (k + n))
        out = out + term
    return out


def _ratio_G(zz, terms=80):
    """G(z) = I_2(x)/(x I_1(x)) with x^2 = z, as the ratio of two entire series in z (real
    for real z: z < 0 gives J_2(y)/(y J_1(y)), y^2 = -z)."""
    zz = np.asarray(zz, dtype=float)
    q = zz / 4.0
    num = np.full_like(q, 1.0 / 8.0)        # I_2/x^2 = (1/4) sum q^k/(k!(k+2)!)
    den = np.full_like(q, 1.0 / 2.0)        # I_1/x   = (1/2) sum q^k/(k!(k+1)!)
    tn, td = num.copy(), den.copy()
    for k in range(1, terms):
        tn = tn * q / (k * (k + 2))
        td = td * q / (k * (k + 1))
        num, den = num + tn, den + td
    return num / den


def radial_state(P, M, R=None, gamma=0.0, area="multiplier", k_area=1.0, A0=None):
    """The radially symmetric stationary state: constant stress and myosin on a disc.

        m0 = M/(pi R^2),  sigma0 = P m0,  Pi = sigma0 + gamma/R,  v = 0.

    ``multiplier``: R given (the fixed area pi R^2).  ``elastic``: R solves P M/(pi R^2) =
    -gamma/R - k (pi R^2 - A0)/A0 (the larger of its roots below the rest radius, the branch
    through R = sqrt(A0/pi) at P M = gamma = 0).  Returns a dict (R, m0, sigma0, Pi)."""
    if area == "multiplier":
        if R is None:
            raise ValueError("the multiplier reading needs R")
        R = float(R)
    elif area == "elastic":
        A0 = float(A0)
        Rr = math.sqrt(A0 / math.pi)
        f = lambda r: P * M / (math.pi * r * r) + gamma / r + k_area * (math.pi * r * r / A0 - 1.0)
        rs = np.linspace(1e-3 * Rr, Rr, 4001)
        fv = np.array([f(r) for r in rs])
        neg = np.flatnonzero(fv < 0.0)
        if fv[-1] == 0.0:
            R = Rr
        elif len(neg) == 0:
            raise ValueError("no radial state: the elastic area stress cannot balance contraction and tension")
        else:
            lo, hi = rs[neg[-1]], rs[neg[-1] + 1]
            for _ in range(200):
                mid = 0.5 * (lo + hi)
                lo, hi = (mid, hi) if f(mid) < 0.0 else (lo, mid)
            R = 0.5 * (lo + hi)
    else:
        raise ValueError(f"unknown area reading {area!r} (one of {AREA_READINGS})")
    m0 = M / (math.pi * R * R)
    s0 = P * m0
    return {"R": R, "m0": m0, "sigma0": s0, "Pi": s0 + gamma / R}


def critical_activity(R, Z, tol=1e-15):
    r"""The critical activity alpha_c = P m0/Phi'(m0) where angular mode n = 1 of the radial
    state has a zero growth rate (the onset of the travelling waves):

        alpha (R^2/Z) G((1 - alpha) R^2/Z) = 1,   G(x^2) = I_2(x)/(x I_1(x)).

    The smallest root in (0, 1 + Z j_{1,1}^2/R^2) (bisection; G has its first pole where
    J_1 vanishes).  For R >> sqrt(Z): alpha_c ~ sqrt(Z)/R (docs/keller_segel.md)."""
    c = R * R / Z
    g = lambda al: al * c * float(_ratio_G((1.0 - al) * c)) - 1.0
    hi = 1.0 + 3.8317059702075125**2 / c          # the pole (J_1(y) = 0 at y = j_{1,1})
    lo = 0.0
    hi = hi * (1.0 - 1e-9)
    if g(hi) < 0.0:
        raise ValueError("no n = 1 crossing before the first pole")
    for _ in range(300):
        mid = 0.5 * (lo + hi)
        if g(mid) < 0.0:
            lo = mid
        else:
            hi = mid
        if hi - lo < tol * max(1.0, hi):
            break
    return 0.5 * (lo + hi)


class Dispersion:
    r"""Growth rates lambda of angular mode n of the radial state (docs/keller_segel.md):
    a perturbation (s, mu, rho) e^{i n phi + lambda t} of (sigma, m, R) solves

        Z Laplace s = s - P mu,   lambda mu = D0 Laplace mu - m0 Laplace s     (D0 = Phi'(m0))
        mu' = 0,  s = g_n rho,  lambda rho = s'                       at r = R,

    g_n = gamma (1 - n^2)/R^2 (elastic reading, n = 0: minus 2 pi k R/A0).  The solutions
    regular at 0 are combinations of I_n(k r) with k^2 = w a root of

        Z D0 w^2 - (D0 - P m0 + Z lambda) w + lambda = 0,

    and mu = (1 - Z w) s/P.  ``value(lambda)`` is the boundary determinant written with the
    entire functions E_n(w, r) = I_n(sqrt(w) r)/sqrt(w)^n and symmetric in the two roots
    (power sums and complete symmetric polynomials of w1, w2): real for real lambda, no
    branch cuts, no spurious roots at w1 = w2 or w = 0.  n = 1 uses the centroid frame (rho
    = 0, V = s'(R)); n = 0 with the multiplier reading has rho = 0 and Pi free."""

    def __init__(self, n, R, Z, P, m0, D0=1.0, gamma=0.0, area="multiplier", k_area=1.0, A0=None, terms=60):
        self.n, self.R, self.Z, self.P = int(abs(n)), float(R), float(Z), float(P)
        self.m0, self.D0 = float(m0), float(D0)
        self.gamma, self.area, self.k, self.A0 = float(gamma), area, float(k_area), A0
        n, R = self.n, self.R
        k = np.arange(terms)
        lg = np.array([math.lgamma(j + 1) + math.lgamma(j + n + 1) for j in k])
        # E_n(w, R) = sum_j e_j w^j,  e_j = (R/2)^n (R^2/4)^j/(j! (j + n)!)
        self.e = np.exp(n * math.log(R / 2.0) + k * math.log(R * R / 4.0) - lg)
        self.de = (n + 2 * k) * self.e / R                    # d/dr of the coefficients
        self.ade = self.de - Z * np.concatenate([[0.0], self.de[:-1]])   # (1 - Z w) dE
        g = gamma * (1.0 - n * n) / (R * R)
        if n == 0 and area == "elastic":
            g -= 2.0 * math.pi * self.k * R / float(A0)
        self.g = g

    def _sym(self, lam):
        Z, D0 = self.Z, self.D0
        s = (D0 - self.P * self.m0 + Z * lam) / (Z * D0)
        p = lam / (Z * D0)
        K = len(self.e)
        pk = [2.0 + 0.0 * lam, s]
        hk = [0.0 * lam, 1.0 + 0.0 * lam]          # h_{k-1} for k = 0, 1
        for _ in range(2, K):
            pk.append(s * pk[-1] - p * pk[-2])
            hk.append(s * hk[-1] - p * hk[-2])
        pk, hk = np.array(pk[:K]), np.array(hk[:K])
        return 0.5 * pk, hk

    def columns(self, lam):
        """The two solution columns (symmetric mean, divided difference) of the rows
        (mu'(R) times P, s(R), s'(R))."""
        a, b = self._sym(lam)
        rows = (self.ade, self.e, self.de)
        return [np.array([r @ a for r in rows]), np.array([r @ b for r in rows])]

    def value(self, lam):
        c1, c2 = self.columns(lam)
        n = self.n
        if n == 1:       # rho = 0 (centroid frame): rows mu'(R), s(R)
            return c1[0] * c2[1] - c2[0] * c1[1]
        if n == 0 and self.area == "multiplier":   # rho = 0, Pi free: rows mu'(R), s'(R)
            return c1[0] * c2[2] - c2[0] * c1[2]
        # unknowns (a1, a2, rho): rows mu' = 0, s - g rho = 0, s' - lambda rho = 0
        Mx = np.array([[c1[0], c2[0], 0.0 * lam], [c1[1], c2[1], -self.g + 0.0 * lam],
                       [c1[2], c2[2], -lam]])
        return np.linalg.det(Mx)

    def root(self, guess, tol=1e-13, maxit=100):
        """A root near ``guess`` (secant, complex allowed)."""
        x0 = complex(guess)
        x1 = x0 * (1.0 + 1e-4) + 1e-6
        f0, f1 = self.value(x0), self.value(x1)
        for _ in range(maxit):
            if f1 == f0:
                break
            x2 = x1 - f1 * (x1 - x0) / (f1 - f0)
            x0, f0 = x1, f1
            x1, f1 = x2, self.value(x2)
            if abs(x1 - x0) < tol * max(1.0, abs(x1)):
                break
        return x1.real if abs(x1.imag) < 1e-12 * max(1.0, abs(x1)) else x1

    def real_roots(self, lo, hi, num=2000):
        """Real roots in [lo, hi] (sign changes on a grid, then bisection)."""
        xs = np.linspace(lo, hi, num)
        fs = np.array([self.value(x) for x in xs])
        out = []
        for i in np.flatnonzero(np.sign(fs[:-1]) * np.sign(fs[1:]) < 0):
            a, b, fa = xs[i], xs[i + 1], fs[i]
            for _ in range(200):
                c = 0.5 * (a + b)
                fc = self.value(c)
                if np.sign(fc) == np.sign(fa):
                    a, fa = c, fc
                else:
                    b = c
                if b - a < 1e-15 * max(1.0, abs(c)):
                    break
            out.append(0.5 * (a + b))
        return np.array(out)


def radial_mode0_rates(R, Z, P, m0, D0=1.0, count=4):
    """n = 0, multiplier reading: lambda_l = -q^2 (D0 - P m0/(1 + Z q^2)), q = j_{1,l}/R
    (the zeros of J_1 = those of J_0'): the radial myosin modes with the area fixed."""
    q = bessel_j1_zeros(count) / R
    return -q * q * (D0 - P * m0 / (1.0 + Z * q * q))


def bessel_j1_zeros(count):
    """The first zeros of J_1 (McMahon's guess refined by Newton on the series J_1)."""
    out = []
    for l in range(1, count + 1):
        b = (l + 0.25) * math.pi
        x = b - 3.0 / (8.0 * b)
        for _ in range(50):
            j1 = _j(1, x)
            dj = 0.5 * (_j(0, x) - _j(2, x))
            dx = j1 / dj
            x -= dx
            if abs(dx) < 1e-15 * x:
                break
        out.append(x)
    return np.array(out)


def _j(n, x, terms=80):
    q = -(0.5 * x) ** 2
    term = (0.5 * x) ** n / math.factorial(n)
    out = term
    for k in range(1, terms):
        term = term * q / (k * (k + n))
        out += term
    return out


def entire_bessel(n, w, r, terms=60):
    """E_n(w, r) = I_n(sqrt(w) r)/sqrt(w)^n = (r/2)^n sum_k (w r^2/4)^k/(k! (n + k)!): entire
    in w (w < 0: J_n(sqrt(-w) r)/sqrt(-w)^n), real for real w."""
    r = np.asarray(r, dtype=float)
    q = w * r * r / 4.0
    term = (0.5 * r) ** n / math.factorial(n)
    out = term
    for k in range(1, terms):
        term = term * q / (k * (k + n))
        out = out + term
    return out


class Radial:
    """Chebyshev collocation on r in [0, R] for the mode-n radial problems of the weakly
    nonlinear expansion: Z (u'' + u'/r - n^2 u/r^2) - kappa2 u = F, u(R) = d, regular at 0
    (u(0) = 0 for n >= 1, u'(0) = 0 for n = 0).  Spectral accuracy (pure numpy)."""

    def __init__(self, R, N=48):
        self.R, self.N = float(R), int(N)
        x = np.cos(np.pi * np.arange(N + 1) / N)
        c = np.ones(N + 1)
        c[0] = c[-1] = 2.0
        c *= (-1.0) ** np.arange(N + 1)
        X = np.tile(x, (N + 1, 1)).T
        dX = X - X.T
        D = np.outer(c, 1.0 / c) / (dX + np.eye(N + 1))
        D -= np.diag(D.sum(axis=1))
        self.r = 0.5 * R * (1.0 + x)          # r[0] = R, r[N] = 0
        self.D = D * (2.0 / R)
        self.D2 = self.D @ self.D
        # Clenshaw-Curtis weights on [0, R]
        w = np.zeros(N + 1)
        th = np.pi * np.arange(N + 1) / N
        v = np.ones(N - 1)
        if N % 2 == 0:
            w[0] = w[N] = 1.0 / (N * N - 1)
            for k in range(1, N // 2):
                v -= 2.0 * np.cos(2 * k * th[1:-1]) / (4 * k * k - 1)
            v -= np.cos(N * th[1:-1]) / (N * N - 1)
        else:
            w[0] = w[N] = 1.0 / (N * N)
            for k in range(1, (N - 1) // 2 + 1):
                v -= 2.0 * np.cos(2 * k * th[1:-1]) / (4 * k * k - 1)
        w[1:-1] = 2.0 * v / N
        self.w = w * (0.5 * R)

    def solve(self, n, Z, kappa2, F, d):
        r, N = self.r, self.N
        rr = np.where(r > 0.0, r, 1.0)
        L = Z * (self.D2 + np.diag(1.0 / rr) @ self.D - n * n * np.diag(1.0 / rr**2)) - kappa2 * np.eye(N + 1)
        b = np.array(F, dtype=float) * np.ones(N + 1)
        L[0] = 0.0
        L[0, 0] = 1.0
        b[0] = d
        if n == 0:
            L[N] = self.D[N]
        else:
            L[N] = 0.0
            L[N, N] = 1.0
        b[N] = 0.0
        return np.linalg.solve(L, b)

    def dR(self, u):
        """u'(R)."""
        return float(self.D[0] @ u)

    def integral(self, f):
        """int_0^R f(r) r dr."""
        return float(self.w @ (f * self.r))


def onset_profile(R, Z):
    """f_1(r) of the order-V travelling wave sigma_1 = f_1(r) cos phi at alpha_c:
    Z L_1 f - (1 - alpha) f = alpha r, f(R) = 0 (then f'(R) = 1):
    f_1 = c (r - R E_1(w, r)/E_1(w, R)), c = -alpha/(1 - alpha), w = (1 - alpha)/Z."""
    al = critical_activity(R, Z)
    w = (1.0 - al) / Z
    c = -al / (1.0 - al)
    ER = entire_bessel(1, w, R)
    return lambda r: c * (np.asarray(r) - R * entire_bessel(1, w, r) / ER)


def pitchfork(R, Z, gamma, m0, D=(1.0, 0.0, 0.0), N=48):
    r"""Weakly nonlinear travelling waves at the n = 1 onset (multiplier reading; docs/
    keller_segel.md): the branch P = P_c + P_2 V^2 + O(V^4) and the shape R(phi) = R +
    V^2 rho_22 cos 2 phi + ..., from the expansion in the speed V of

        Z Laplace sigma = sigma - P h(sigma - V x + C),  sigma = -gamma kappa + Pi,
        d sigma/dn = V n_x on the edge,  |Omega| = pi R^2,  int m = M,

    where m = h(psi) inverts H(m) = int Phi'(m)/m dm (zero myosin flux: m (grad sigma - V)
    = grad Phi(m)); D = (Phi'(m0), Phi''(m0), Phi'''(m0)).  Order V: sigma_1 = f_1(r) cos
    phi, at P_c only (critical_activity); order V^2: modes 0 and 2 (rho_22, C_2, Pi_2); order
    V^3: the solvability of the n = 1 problem (Dirichlet solve; its Neumann condition is
    affine in P_2).  Radial problems by Chebyshev collocation (``Radial``).  P_2 > 0:
    supercritical (the waves exist where the radial state is unstable), P_2 < 0: subcritical.
    Returns a dict (P_c, alpha_c, P_2, rho_22, C_2, Pi_2, onset_check)."""
    D1, D2, D3 = (float(v) for v in D)
    al = critical_activity(R, Z)
    P0 = al * D1 / m0
    k2 = 1.0 - al                                   # Z Laplace u - (1 - alpha) u
    # h', h'', h''' at psi_0 (h = H^{-1}, H' = Phi'/m)
    h1 = m0 / D1
    q0 = (D1 - m0 * D2) / D1**2
    q1 = (-m0 * D3 * D1 - 2.0 * D2 * (D1 - m0 * D2)) / D1**3
    h2 = h1 * q0
    h3 = h2 * q0 + h1 * h1 * q1
    C = Radial(R, N)
    r = C.r
    # order V: Z L_1 f - (1 - alpha) f = alpha r, f(R) = 0 (and f'(R) = 1 at alpha_c)
    f1 = C.solve(1, Z, k2, al * r, 0.0)
    check = C.dR(f1) - 1.0
    g = f1 - r                                      # psi_1 = g cos phi
    f1pp = al * R / Z - 1.0 / R                     # f_1''(R) from the equation
    # order V^2, n = 2: a2 = a2p + t w2, a2'(R) = 0, t = a2(R) = -3 gamma rho22/R^2
    a2p = C.solve(2, Z, k2, -P0 * h2 * g * g / 4.0, 0.0)
    w2 = C.solve(2, Z, k2, 0.0, 1.0)
    t = -C.dR(a2p) / C.dR(w2)
    a2 = a2p + t * w2
    rho22 = -t * R * R / (3.0 * gamma)
    # order V^2, n = 0: a0 = uA + P2 uB + C2 uC + Pi2 uD with a0'(R) = 0 and
    # int_0^R (h1 (a0 + C2) + h2 g^2/4) r dr = 0 (the total myosin)
    uA = C.solve(0, Z, k2, -P0 * h2 * g * g / 4.0, 0.0)
    uB = C.solve(0, Z, k2, -m0, 0.0)
    uC = C.solve(0, Z, k2, -P0 * h1, 0.0)
    uD = C.solve(0, Z, k2, 0.0, 1.0)
    Mx = np.array([[C.dR(uC), C.dR(uD)],
                   [h1 * C.integral(uC + 1.0), h1 * C.integral(uD)]])
    rhs0 = -np.array([C.dR(uA), h1 * C.integral(uA) + h2 * C.integral(g * g) / 4.0])
    rhs1 = -np.array([C.dR(uB), h1 * C.integral(uB)])
    s0, s1 = np.linalg.solve(Mx, rhs0), np.linalg.solve(Mx, rhs1)   # (C2, Pi2) = s0 + P2 s1

    def neumann_defect(P2):
        C2, Pi2 = s0 + P2 * s1
        a0 = uA + P2 * uB + C2 * uC + Pi2 * uD
        F3 = -P0 * (h2 * (g * (a0 + C2) + 0.5 * g * a2) + (h3 / 8.0) * g**3) - P2 * h1 * g
        b = C.solve(1, Z, k2, F3, -0.5 * rho22)
        return C.dR(b) - (-0.5 * rho22 * f1pp - rho22 / R)
    d0, d1 = neumann_defect(0.0), neumann_defect(1.0)
    P2 = -d0 / (d1 - d0)
    C2, Pi2 = s0 + P2 * s1
    return {"P_c": P0, "alpha_c": al, "P_2": P2, "rho_22": rho22, "C_2": C2, "Pi_2": Pi2,
            "onset_check": check}


def quadratic_switch(R, Z, gamma, m0, lo=None, hi=0.0, N=48):
    """The coefficient a* of the quadratic diffusion Phi = m + a m^2/2 where the pitchfork
    changes type (P_2 = 0; subcritical for a < a*), by bisection in (lo, hi] (default lo:
    just above -1/m0, where Phi'(m0) vanishes).  None if P_2 has one sign there."""
    lo = -0.999 / m0 if lo is None else lo
    p2 = lambda a: pitchfork(R, Z, gamma, m0, D=phi_derivatives(m0, "quadratic", a), N=N)["P_2"]
    flo, fhi = p2(lo), p2(hi)
    if np.sign(flo) == np.sign(fhi):
        return None
    for _ in range(80):
        mid = 0.5 * (lo + hi)
        fm = p2(mid)
        if np.sign(fm) == np.sign(flo):
            lo, flo = mid, fm
        else:
            hi = mid
        if hi - lo < 1e-12:
            break
    return 0.5 * (lo + hi)


# ======================================================================================
# the model on the polar core
# ======================================================================================
FRAME = (Global("V_x", "1", "frame (centroid) velocity, x", split="flow", vector="V"),
         Global("V_y", "1", "frame (centroid) velocity, y", split="flow", vector="V"))


class KellerSegel(Model):
    r"""The free-boundary Keller-Segel cell on the polar map (module header): unknowns sigma,
    mS = m S (cells), S (edge, copied on every row), V_x, V_y, Pi (globals)."""

    name = "keller_segel"
    FIELDS = (Field("sigma", "1", "stress (minus the pressure); Darcy velocity v = grad sigma",
                    kind="algebraic", split="flow"),
              Field("mS", "1", "myosin density times S (conserved variable: m = mS/S)", split="myosin"),
              Field("S", "1", "edge unknown S = R^2/2 (area per radian), copied on every row", split="edge"))
    GLOBALS = FRAME + (Global("Pi", "1", "edge stress offset (area multiplier or elastic area stress)",
                              split="flow"),)
    OBSERVABLES = (Observable("speed", "1", "|V|"),
                   Observable("V_x", "1", "frame velocity x"), Observable("V_y", "1", "frame velocity y"),
                   Observable("area", "1", "area of the discrete domain"),
                   Observable("myosin_total", "1", "int m dA"),
                   Observable("centroid_x", "1", "first moment / area, x"),
                   Observable("centroid_y", "1", "first moment / area, y"),
                   Observable("m_max", "1", "max m"), Observable("m_min", "1", "min m"))
    headline = "speed"

    def __init__(self, Nr, Nphi, Z=0.1, P=1.0, gamma=0.05, R0=1.0, M=None, area="multiplier",
                 k_area=1.0, A0=None, diffusion="linear", a=0.0, mode=2, amp=0.0, frame_relax=0.0):
        super().__init__(None)
        if area not in AREA_READINGS:
            raise ValueError(f"unknown area reading {area!r} (one of {AREA_READINGS})")
        phi_derivatives(1.0, diffusion, a)
        self.pg = PolarGrid(Nr, Nphi)
        self.Z, self.Pact, self.gamma = float(Z), float(P), float(gamma)
        self.area_reading, self.k_area = area, float(k_area)
        self.diffusion, self.a = diffusion, float(a)
        self.mode, self.amp, self.frame_relax = int(mode), float(amp), float(frame_relax)
        self.M = float(np.pi * R0 * R0) if M is None else float(M)
        self.A0 = float(np.pi * R0 * R0) if A0 is None else float(A0)
        self.state0 = radial_state(self.Pact, self.M, R0, self.gamma, area, self.k_area, self.A0)
        self.R0 = self.state0["R"]
        s0 = self.state0
        ss = max(abs(s0["sigma0"]), abs(s0["Pi"]), self.gamma / self.R0, 1e-3)
        self.sc = {"sigma": ss, "Pi": ss, "mS": s0["m0"] * 0.5 * self.R0**2, "S": 0.5 * self.R0**2,
                   "V_x": 1.0 / self.R0, "V_y": 1.0 / self.R0}
        self.T = self.R0**2          # diffusive time R^2/D

    # ------------------------------------------------------------ laws ----
    def Phi(self, m):
        if self.diffusion == "linear":
            return m
        return m + (0.5 * self.a) * m * m

    def D0(self):
        return phi_derivatives(self.state0["m0"], self.diffusion, self.a)[0]

    def alpha(self):
        """Activity P m0/Phi'(m0) of the radial state."""
        return self.Pact * self.state0["m0"] / self.D0()

    def grid(self):
        return self.pg.grid()

    def field_scales(self):
        return dict(self.sc)

    # ------------------------------------------------------------ residual ----
    def residual(self, t, U, Ud):
        pg, sc = self.pg, self.sc
        st = Stencil(pg, U, Ud)
        sig = st.field("sigma")
        Pi = U.G("Pi")
        sb = lambda dj: Pi - self.gamma * st.curvature(dj)
        m = st.derived(lambda di, dj: U.C("mS", (di, dj)) / U.C("S", (di, dj)), "m")
        phim = st.derived(lambda di, dj: self.Phi(m(di, dj)), "Phi")
        Vx, Vy = U.G("V_x"), U.G("V_y")
        w0 = st.area_weight()                           # A_ij = w0 S_j, A_ij m_ij = w0 mS_ij
        A = st.area()
        rows = {}
        # stress: Z sum_faces grad sigma . n - A (sigma - P m) = 0, sigma = sigma_b on the edge
        lap = st.diffusion(sig, cb=sb)
        rows["sigma"] = (self.Z * lap / A - U.C("sigma") + self.Pact * m(0, 0)) / sc["sigma"]

        # myosin: (A m)' + sum_faces [m_f (grad sigma - V - x_t) . n - grad Phi(m) . n] = 0,
        # no flux through the edge face
        def flux(face):
            nx, ny = st.normal(face)
            wf = st.grad_normal(sig, face, sb) - (Vx * nx + Vy * ny) - st.mesh_flux(face)
            return wf * st.face_value(m, face) - st.grad_normal(phim, face)
        T = st.face_sum(flux, edge=0.0)
        rows["mS"] = (w0 * Ud.C("mS") + T) * (self.T / (w0 * sc["mS"]))

        # edge: S' dphi = (grad sigma - V) . N (the edge moves with the gel); copies of S
        qn = st.grad_normal(sig, OUTER, sb)
        Nx, Ny = st.N(0)
        G = (qn - (Vx * Nx + Vy * Ny)) / pg.dphi
        Ss = sc["S"]
        rows["S"] = where(st.edge, (st.Sdot(0) - G) * (self.T / Ss), (U.C("S", (0, 0)) - U.C("S", (1, 0))) / Ss)
        grows = frame_rows(st, G, self.frame_relax, Ss * self.R0 / self.T)
        if self.area_reading == "multiplier":      # d|Omega|/dt = sum_j S_j' dphi = 0
            grows["Pi"] = where(st.edge, G * (pg.dphi * self.T / (2.0 * np.pi * Ss)), 0.0)
        else:                                      # Pi + k (sum_j S_j dphi - A0)/A0 = 0
            I, J = U.index
            at0 = (I == 0) & (J == 0)
            kk = self.k_area / self.A0
            grows["Pi"] = (where(at0, Pi - self.k_area, 0.0)
                           + where(st.edge, (kk * pg.dphi) * U.C("S"), 0.0)) / sc["Pi"]
        return rows, grows

    # ------------------------------------------------------------ state ----
    def radial_fields(self):
        """The radial state (closed form, exact on every grid) as (f, g)."""
        pg, s0 = self.pg, self.state0
        S = 0.5 * s0["R"] ** 2
        f = {"sigma": np.full(pg.shape, s0["sigma0"]), "mS": np.full(pg.shape, s0["m0"] * S),
             "S": np.full(pg.shape, S)}
        return f, {"V_x": 0.0, "V_y": 0.0, "Pi": s0["Pi"]}

    def initial_fields(self):
        """The radial state with the edge perturbed by amp cos(mode phi) (myosin density
        and stress kept; not consistent: solve the algebraic rows first)."""
        f, g = self.radial_fields()
        if self.amp:
            pg = self.pg
            S = pg.S_of_R(lambda ph: self.R0 * (1.0 + self.amp * np.cos(self.mode * ph)))
            m = f["mS"] / f["S"]
            f["S"] = np.broadcast_to(S, pg.shape).copy()
            f["mS"] = m * f["S"]
        return f, g

    def admissible(self, U):
        S, mS = U.C("S"), U.C("mS")
        return bool(np.all(S > 0.0) and np.all(np.isfinite(mS)))

    def weights(self, U):
        """Weights of the conserved unknown mS (the myosin of cell ij is 2 rho_i drho dphi mS_ij)."""
        st = Stencil(self.pg, U)
        return st.area_weight() * np.ones(st.rho0.shape)

    CONSERVED = (Conserved("myosin", ("mS",), "mS", "1"),)

    def steady_phase(self):
        """Steady states in the centroid frame (petsccell.travelling): V unknown, the moment
        held at 0; in the multiplier reading the area-rate row of Pi (implied by S' = 0) is
        replaced by the area held at its start value."""
        inv = {"Pi": area_rows(self.pg, np.pi * self.R0**2)} if self.area_reading == "multiplier" else {}
        return steady_phase(self.pg, self.R0, invariants=inv, show=("sigma", "mS"), relax=self.frame_relax, param="ks_P")

    def observables(self, f, g):
        pg = self.pg
        S = f["S"][-1]
        A = pg.area(S)
        mx, my = pg.moment(S)
        w0 = pg.area_weights()
        m = f["mS"] / f["S"]
        return {"speed": float(np.hypot(g["V_x"], g["V_y"])), "V_x": g["V_x"], "V_y": g["V_y"],
                "area": A, "myosin_total": float(np.sum(w0 * f["mS"])), "centroid_x": mx / A,
                "centroid_y": my / A, "m_max": float(m.max()), "m_min": float(m.min())}

    def coordinates(self):
        return {"grid/rho": (self.pg.rho, "1", "cell-centred rho_i of the polar map: the midpoints of the radial faces ((i + 1/2)/Nr on a uniform grid, -cell_grade_r 1)"),
                "grid/phi": (self.pg.phi, "rad", "cell-centred phi_j = (j + 1/2) 2 pi/Nphi")}

    def summary(self):
        return (f"Keller-Segel cell, grid {self.pg.Nr} x {self.pg.Nphi}, Z = {self.Z:g}, P = {self.Pact:g}, "
                f"gamma = {self.gamma:g}, R = {self.R0:g}, area {self.area_reading}, diffusion {self.diffusion}")


# ======================================================================================
# array-level analysis (tests, docs): the rotation-invariant (n = 0) block with Pi
# ======================================================================================
def mode0_matrices(arr, x, t=0.0):
    """(A, B, labels) of the linearization restricted to the rotation-invariant subspace at a
    radial state x: the n = 0 columns of ``ArrayDAE.mode_basis`` plus the global Pi (which
    ``ArrayDAE.mode_matrices`` leaves out: it carries globals for n = +-1 only).  Growth
    rates lambda solve lambda B y = -A y (``cell2d.mode_rates``).  Small grids (dense)."""
    Pm, labels = arr.mode_basis(0)
    k = arr.nda + arr.gnames.index("Pi")
    e = np.zeros((arr.n, 1))
    e[k, 0] = 1.0
    Pm = np.hstack([Pm.real, e])
    labels = list(labels) + [("global", "Pi")]
    z = np.zeros(arr.n)
    out = []
    for shift in (0.0, 1.0):
        r, c, v = arr.jacobian_coo(t, x, z, shift)
        JP = np.zeros((arr.n, Pm.shape[1]))
        np.add.at(JP, r, v[:, None] * Pm[c])
        out.append(Pm.T @ JP)
    return out[0], out[1] - out[0], labels


class KellerSegelCell(KellerSegel):
    """The Keller-Segel cell as a registered configuration (``-cell_model keller_segel``):
    built from the -cell_ks_* parameters, the grid -cell_Nr x -cell_Nphi and the readings
    -cell_ks_area, -cell_ks_diffusion (``KellerSegel``'s arguments one to one)."""

    PARAMS = ("ks_Z", "ks_P", "ks_gamma", "ks_R0", "ks_M", "ks_k_area", "ks_A0", "ks_a", "ks_mode", "ks_amp",
              "ks_frame_relax", "Nr", "Nphi")
    READINGS = ("ks_area", "ks_diffusion")

    def __init__(self, P):
        Q = P.for_model()
        rd = Q.readings
        super().__init__(Q.Nr, Q.Nphi, Z=Q.ks_Z, P=Q.ks_P, gamma=Q.ks_gamma, R0=Q.ks_R0,
                         M=(Q.ks_M or None), area=rd["ks_area"], k_area=Q.ks_k_area, A0=(Q.ks_A0 or None),
                         diffusion=rd["ks_diffusion"], a=Q.ks_a, mode=Q.ks_mode, amp=Q.ks_amp,
                         frame_relax=Q.ks_frame_relax)
        self.P = Q

    def with_params(self, P):
        return type(self)(P)
