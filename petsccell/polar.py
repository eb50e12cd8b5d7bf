r"""The polar map of a star-shaped domain and its finite-volume operators (no PETSc).

Map.  A star-shaped domain Omega(t) = {r < R(phi, t)} around the frame origin X_c(t) is
the image of the fixed rectangle (rho, phi) in [0, 1) x [0, 2 pi) under

    x = X_c + rho R(phi, t) (cos phi, sin phi).

The grid is cell-centred: rho_i = (i + 1/2)/Nr, phi_j = (j + 1/2) 2 pi/Nphi, one 2-D DMDA
of shape (Nr, Nphi), periodic in phi (dim 0 = i = rho, dim 1 = j = phi).

Edge unknown.  Per column j the edge unknown is S_j = R_j^2/2, the area per radian of
column j (the sector of angle dphi and radius R_j has area S_j dphi), so the area of the
discrete domain, sum_j S_j dphi, is *linear* in the unknowns: BDF keeps it to solver
tolerance when S_j' = -(outward volume flux through column j's edge face)/dphi.  Every
row of column j depends on R_j, which lives on the outer row i = Nr - 1, out of reach of
a DMDA stencil: a model carries a copy of S on every radial row (rows S_{i,j} - S_{i+1,j}
= 0) and the operators here read S only at offsets (0, dj), |dj| <= 2.

Geometry of one column (all from S, evaluated at the needed offsets once per residual):
    R_j = sqrt(2 S_j),  s_j = R'/R = (R_{j+1} - R_{j-1})/(2 dphi R_j)      (centred)
    J = rho R^2 (Jacobian), cell area A_ij = 2 rho_i drho dphi S_j (a sector: exact)
    grad rho = (e_r - s e_phi)/R,  grad phi = e_phi/(rho R)   (inverse metric)
    J g^{rho rho} = rho (1 + s^2), J g^{rho phi} = -s, J g^{phi phi} = 1/rho.
Face normals are those of the polygonal mesh whose vertices sit at (rho_{i+1/2},
phi_{j+1/2}) with radius R_{j+1/2} = (R_j + R_{j+1})/2: rho-face normals rho_f N_j with
N_j = rot_{-90}(X_{j+1/2} - X_{j-1/2}) = (Delta y, -Delta x), phi-face normals
drho R_{j+1/2} e_phi(phi_{j+1/2}).  The four normals of every cell sum to zero exactly,
so a constant vector field (the frame velocity V) has zero discrete divergence in every
cell and sum_j V . N_j = 0 over the edge polygon, and a constant pressure exerts no net
force on any cell.  The (sector) areas and the mesh-velocity fluxes rho_f^2 S_j' dphi
through the rho-faces satisfy the geometric conservation law exactly:
    d/dt A_ij = (rho_{i+1/2}^2 - rho_{i-1/2}^2) S_j' dphi.

Gradients at faces (Cartesian, from the chain rule grad c = c_rho grad rho + c_phi grad phi):
  rho-face (i+1/2, j): c_rho = (c_{i+1} - c_i)/drho, c_phi/rho = mean of the two cells'
  centred phi differences over their rho (second order up to the pole); phi-face (i, j+1/2): c_phi = (c_{j+1} - c_j)/dphi, c_rho = mean of the
  two columns' rho differences (centred; one-sided second order at i = 0 and i = Nr - 1).
  At the edge face (rho = 1) with a boundary value c_b: c_rho = (8 c_b - 9 c_{N-1} + c_{N-2})
  /(3 drho), c_phi from c_b of the neighbouring columns; without a boundary value, c_b is
  the quadratic extrapolation (15 c_{N-1} - 10 c_{N-2} + 3 c_{N-3})/8.
The face rho = 0 has zero length (rho_f N_j = 0): zero flux, no pole condition.

Everything is written with numpy expressions and the ``petsccell.ad`` helpers, so the
same code evaluated on ``ad.Dual`` arrays gives the exact Jacobian.
"""
from __future__ import annotations

import numpy as np

from . import ad
from .ad import where
from .fields import Field, Global
from .layout import Grid2D
from .model import SteadyPhase

TWO_PI = 2.0 * np.pi

# the four faces of a cell as (kind, a, b): "r" = rho-face between rows a and a+1 of column
# b, "p" = phi-face between columns b and b+1 of row a; with the sign of the cell's outward
# orientation.  The rho-face (r, 0, 0) of the outer row is the edge; (r, -1, 0) of row 0 is
# the degenerate face rho = 0.
OUTER = ("r", 0, 0)
INNER = ("r", -1, 0)
EAST = ("p", 0, 0)      # towards phi_{j+1}
WEST = ("p", 0, -1)
FACES = ((OUTER, 1.0), (INNER, -1.0), (EAST, 1.0), (WEST, -1.0))

# the unknowns of the moving map, declared once for every model on it: the edge unknown
# (copied on every row), the frame velocity V (algebraic: the centroid condition) and the
# centroid path X_c(t) = int V dt in the lab frame (differential: X_c' - V = 0)
EDGE_S = Field("S", "um^2", "edge unknown S = R^2/2 (area per radian), copied on every row",
               kind="differential", split="edge")
FRAME = (Global("V_x", "um/min", "frame velocity, x", split="flow", vector="V"),
         Global("V_y", "um/min", "frame velocity, y", split="flow", vector="V"))
PATH = (Global("X_c_x", "um", "frame origin (centroid) in the lab frame, x: dX/dt = V_x", split="edge",
               kind="differential", vector="X_c"),
        Global("X_c_y", "um", "frame origin (centroid) in the lab frame, y: dX/dt = V_y", split="edge",
               kind="differential", vector="X_c"))


def frame_rows(st, G, relax, scale):
    """Per-point contributions to the two frame rows: the first moment of the discrete
    domain kept at zero at the derivative level, d/dt sum_j (R_j^3/3) c e_r(phi_j) =
    sum_j R_j S_j' c e_r(phi_j) with S_j' = G_j (the edge flux, so the rows are algebraic
    in V), plus ``relax`` times the moment itself (drift correction; c = 2 sin(dphi/2))."""
    c = 2.0 * np.sin(0.5 * st.pg.dphi)
    R = st.R(0)
    cs, sn = st.trig(0)
    g = c * R * (G + (relax / 3.0) * R * R)
    return {"V_x": where(st.edge, g * cs, 0.0) / scale, "V_y": where(st.edge, g * sn, 0.0) / scale}


def path_rows(U, Ud, scale):
    """The rows X_c' - V = 0 of the centroid path (one each: the contribution of the
    point (0, 0))."""
    I, J = U.index
    at0 = (I == 0) & (J == 0)
    return {"X_c_" + k: where(at0, (Ud.G("X_c_" + k) - U.G("V_" + k)) / scale, 0.0) for k in ("x", "y")}


def edge_copy_rows(st, edge_row, scale):
    """The rows of S: ``edge_row`` on the outer row (its evolution), the copies S_i = S_{i+1}
    inward, scaled."""
    U = st.U
    return where(st.edge, edge_row, (U.C(st.Sname, (0, 0)) - U.C(st.Sname, (1, 0))) * 1.0) / scale


def smooth_modes(pg, n_max, m_max):
    """The smooth functions of the unit disc b_k(rho, phi) = rho^n cos(m pi rho) (cos n phi,
    sin n phi), n = 0..n_max, m = 0..m_max (sin for n >= 1 only), each scaled to unit RMS
    over the disc (area-weighted, by Gauss-Legendre quadrature in rho: the same numbers on
    any grid), evaluated at the cell centres of ``pg``: array (K, Nr, Nphi).  Smooth at the
    pole (rho^n e^{i n phi} times a function of rho^2), grid-independent: a field
    sum_k a_k b_k converges on refinement."""
    x, w = np.polynomial.legendre.leggauss(64)
    rq, wq = 0.5 * (x + 1.0), 0.5 * w                       # on (0, 1)
    out = []
    for n in range(int(n_max) + 1):
        for m in range(int(m_max) + 1):
            rad_q = rq**n * np.cos(m * np.pi * rq)
            ms = np.sum(wq * 2.0 * rq * rad_q**2)           # mean over the disc of the radial part^2
            rad = pg.rho**n * np.cos(m * np.pi * pg.rho)
            for trig, avg in ((np.cos, 1.0 if n == 0 else 0.5), (np.sin, 0.5)):
                if n == 0 and trig is np.sin:
                    continue
                out.append(rad[:, None] * trig(n * pg.phi)[None, :] / np.sqrt(ms * avg))
    return np.array(out)


def _edge_values(cb):
    """Boundary values as a callable of the column offset (constants allowed)."""
    if cb is None or callable(cb):
        return cb
    return lambda dj: cb


def radial_faces(Nr, grade=1.0):
    """The radial faces rho_{i+1/2}, i = -1..Nr-1 (Nr + 1 values from 0 to 1): uniform for
    grade = 1, else the image of the uniform xi-faces under rho(xi) = tanh(beta xi)/tanh(beta)
    with cosh^2(beta) = grade, so that the cell width at the centre is ``grade`` times the
    width at the edge (rho'(0)/rho'(1) = cosh^2 beta) and the grid is smooth (a fixed map:
    refining Nr at fixed grade keeps the schemes' order)."""
    xi = np.arange(Nr + 1) / Nr
    grade = float(grade)
    if grade == 1.0:
        return xi
    beta = np.arccosh(np.sqrt(grade))
    rf = np.tanh(beta * xi) / np.tanh(beta)
    rf[0], rf[-1] = 0.0, 1.0
    return rf


def fd_weights(nodes, x0):
    """Weights of the quadratic (Lagrange) interpolant through three nodes: (value at x0,
    derivative at x0), each a tuple of three numbers (applied to the values at the nodes)."""
    a, b, c = (float(v) for v in nodes)
    x0 = float(x0)
    val = ((x0 - b) * (x0 - c) / ((a - b) * (a - c)), (x0 - a) * (x0 - c) / ((b - a) * (b - c)),
           (x0 - a) * (x0 - b) / ((c - a) * (c - b)))
    der = ((2 * x0 - b - c) / ((a - b) * (a - c)), (2 * x0 - a - c) / ((b - a) * (b - c)),
           (2 * x0 - a - b) / ((c - a) * (c - b)))
    return val, der


class PolarGrid:
    """The (Nr, Nphi) cell-centred grid of the unit disc and natural-order geometry.

    ``grade`` (>= 1) grades the radial cells towards the edge (``radial_faces``): the cell
    centres rho_i are the midpoints of their faces, the cell areas (rho_{i+1/2}^2 -
    rho_{i-1/2}^2) S_j dphi (sectors: exact), and every operator of ``Stencil`` uses the
    nonuniform distances (three-point formulas; linear interpolation to the faces); grade = 1
    is the uniform grid, evaluated by the uniform formulas (bitwise the same numbers)."""

    PAD = 3      # ghost rows of the padded radial arrays (stencil offsets -2..+3)

    def __init__(self, Nr, Nphi, grade=1.0):
        Nr, Nphi = int(Nr), int(Nphi)
        if Nr < 3 or Nphi < 6:
            raise ValueError(f"the polar grid needs Nr >= 3 and Nphi >= 6 (got {Nr} x {Nphi})")
        grade = float(grade)
        if not (grade >= 1.0 and np.isfinite(grade)):
            raise ValueError(f"the radial grading needs grade >= 1 (got {grade:g})")
        self.Nr, self.Nphi = Nr, Nphi
        self.grade = grade
        self.graded = grade != 1.0
        self.drho = 1.0 / Nr                       # the nominal (uniform xi) spacing
        self.dphi = TWO_PI / Nphi
        self.phi = (np.arange(Nphi) + 0.5) * self.dphi
        self.shape = (Nr, Nphi)
        if not self.graded:
            self.rho = (np.arange(Nr) + 0.5) * self.drho
            self.rho_faces = np.arange(Nr + 1) * self.drho
            self.weights = 2.0 * self.rho * self.drho
            self.widths = np.full(Nr, self.drho)
        else:
            rf = radial_faces(Nr, grade)
            self.rho_faces = rf
            self.rho = 0.5 * (rf[1:] + rf[:-1])
            self.weights = rf[1:] ** 2 - rf[:-1] ** 2          # A_ij = w_i S_j dphi
            self.widths = rf[1:] - rf[:-1]
            if np.any(self.widths <= 0.0):
                raise ValueError(f"the radial grading {grade:g} on {Nr} cells gives cells of zero width")
        # padded copies (rows -PAD .. Nr - 1 + PAD) for stencil offsets: the ghost centres are
        # mirrored about 0 and 1 (they enter only where a mask discards them)
        P = self.PAD
        k = np.arange(-P, Nr + P)                               # rows
        r = self.rho
        self.rho_pad = np.where(k < 0, -r[np.clip(-k - 1, 0, Nr - 1)],
                                np.where(k >= Nr, 2.0 - r[np.clip(2 * Nr - 1 - k, 0, Nr - 1)],
                                         r[np.clip(k, 0, Nr - 1)]))
        self.width_pad = np.where(k < 0, self.widths[np.clip(-k - 1, 0, Nr - 1)],
                                  np.where(k >= Nr, self.widths[np.clip(2 * Nr - 1 - k, 0, Nr - 1)],
                                           self.widths[np.clip(k, 0, Nr - 1)]))
        f = self.rho_faces
        q = k + 1                                               # the face rho_{i+1/2} of row i
        self.face_pad = np.where(q < 0, -f[np.clip(-q, 0, Nr)],
                                 np.where(q > Nr, 2.0 - f[np.clip(2 * Nr - q, 0, Nr)], f[np.clip(q, 0, Nr)]))
        # scalar three-point weights at the pole and the edge (graded grids)
        x = self.rho
        self.w_extrap = fd_weights((x[-1], x[-2], x[-3]), 1.0)[0]          # c_b from the last 3 cells
        self.w_edge_grad = fd_weights((1.0, x[-1], x[-2]), 1.0)[1]         # d/drho at rho = 1 from c_b, c_N-1, c_N-2
        self.w_last_grad = fd_weights((1.0, x[-1], x[-2]), x[-1])[1]       # d/drho at the last centre
        self.w_first_grad = fd_weights((x[0], x[1], x[2]), x[0])[1]        # d/drho at the first centre

    def grid(self):
        return Grid2D(shape=self.shape, periodic=(False, True), stencil_width=2)

    # ------------------------------------------------- natural-order geometry ----
    # S: array (Nphi,) of the edge unknown; fields: arrays (Nr, Nphi)
    @staticmethod
    def radius(S):
        return np.sqrt(2.0 * np.asarray(S, dtype=float))

    def cell_areas(self, S):
        """A_ij = 2 rho_i drho dphi S_j (sectors; graded: (rho_{i+1/2}^2 - rho_{i-1/2}^2)
        dphi S_j), shape (Nr, Nphi)."""
        if self.graded:
            return self.weights[:, None] * self.dphi * np.asarray(S)[None, :]
        return 2.0 * self.rho[:, None] * self.drho * self.dphi * np.asarray(S)[None, :]

    def area_weights(self):
        """Cell areas per unit S, A_ij / S_j, shape (Nr, 1)."""
        if self.graded:
            return (self.weights * self.dphi)[:, None]
        return (2.0 * self.rho * self.drho * self.dphi)[:, None]

    def area(self, S):
        """Area of the discrete domain: sum_j S_j dphi (= sum of the cell areas)."""
        return float(np.sum(S) * self.dphi)

    def centres(self, S):
        """Cell centres x_ij = rho_i R_j (cos phi_j, sin phi_j) relative to the frame origin."""
        R = self.radius(S)
        r = self.rho[:, None] * R[None, :]
        return r * np.cos(self.phi)[None, :], r * np.sin(self.phi)[None, :]

    def moment(self, S):
        """First moment int (x - X_c) dA of the discrete domain (exact for the sectors):
        sum_j (R_j^3/3) 2 sin(dphi/2) (cos phi_j, sin phi_j)."""
        R = self.radius(S)
        w = R**3 / 3.0 * 2.0 * np.sin(0.5 * self.dphi)
        return float(np.sum(w * np.cos(self.phi))), float(np.sum(w * np.sin(self.phi)))

    def vertices(self, S):
        """Edge polygon vertices X_{j+1/2} = R_{j+1/2} e_r(phi_{j+1/2}) (Nphi, 2)."""
        R = self.radius(S)
        Rh = 0.5 * (R + np.roll(R, -1))
        ph = self.phi + 0.5 * self.dphi
        return np.stack([Rh * np.cos(ph), Rh * np.sin(ph)], axis=1)

    def edge_normals(self, S):
        """Length-weighted outward normals N_j = (Delta y, -Delta x) of the edge polygon."""
        X = self.vertices(S)
        d = X - np.roll(X, 1, axis=0)
        return np.stack([d[:, 1], -d[:, 0]], axis=1)

    def corners(self, S):
        """Cell corners (x, y), each (Nr + 1, Nphi + 1), relative to the frame origin: ring 0
        is the origin, corner (i, j) = rho_{i-1/2} R_{j-1/2} e_r(phi_{j-1/2}) with the polygon's
        vertex radius; column Nphi repeats column 0 (a closed mesh for pcolormesh/XDMF)."""
        X = np.roll(self.vertices(S), 1, axis=0)          # vertex j - 1/2 for column j
        X = np.concatenate([X, X[:1]], axis=0)
        r = self.rho_faces[:, None] if self.graded else (np.arange(self.Nr + 1) / self.Nr)[:, None]
        return r * X[None, :, 0], r * X[None, :, 1]

    def edge_points(self, S):
        """Edge points R_j e_r(phi_j) (Nphi, 2), relative to the frame origin."""
        R = self.radius(S)
        return np.stack([R * np.cos(self.phi), R * np.sin(self.phi)], axis=1)

    def derivatives(self, S):
        """R, R' and R'' at the column centres (centred differences)."""
        R = self.radius(S)
        Rp, Rm = np.roll(R, -1), np.roll(R, 1)
        return R, (Rp - Rm) / (2.0 * self.dphi), (Rp - 2.0 * R + Rm) / self.dphi**2

    def curvature(self, S):
        """kappa = (R^2 + 2R'^2 - R R'')/(R^2 + R'^2)^{3/2} at the column centres."""
        R, d1, d2 = self.derivatives(S)
        return (R * R + 2.0 * d1 * d1 - R * d2) / (R * R + d1 * d1) ** 1.5

    def cos_alpha(self, S):
        """Star-shape monitor cos(alpha) = R/sqrt(R^2 + R'^2) (1 on a circle; the map
        degenerates as it approaches 0)."""
        R, d1, _ = self.derivatives(S)
        return R / np.sqrt(R * R + d1 * d1)

    def integral(self, S, c):
        """sum_ij A_ij c_ij."""
        return float(np.sum(self.cell_areas(S) * c))

    def S_of_R(self, Rfun):
        """S_j = R(phi_j)^2/2 for a radius function R(phi)."""
        return 0.5 * np.asarray(Rfun(self.phi), dtype=float) ** 2


class Stencil:
    """Geometry and face operators of the polar map over the owned points of one residual
    evaluation (``U`` a state of ``petsccell.layout``: ``U.C(name, (di, dj))``,
    ``U.index``).  Geometric quantities are computed once per offset and cached.

    A cell quantity is passed as a callable ``c(di, dj)`` (see ``field``, ``derived``);
    an edge (boundary) value as a callable ``cb(dj)`` giving it on the edge face of column
    j + dj (used on the outer row only)."""

    def __init__(self, pg, U, Ud=None, S="S", contents=None):
        self.pg, self.U, self.Ud, self.Sname = pg, U, Ud, S
        # concentrations whose unknown is the content per unit map area, c S (so that their
        # total int c dA = sum_i 2 rho_i drho dphi sum_j (c S)_ij is linear in the unknowns and
        # BDF conserves it exactly): concentration name -> unknown name
        self.contents = dict(contents or {})
        I, J = U.index
        self.I, self.J = I, J
        self.pole = I == 0
        self.edge = I == pg.Nr - 1
        self.interior_rows = ~self.edge
        self.graded = pg.graded
        self.rho0 = pg.rho_pad[I + pg.PAD] if self.graded else (I + 0.5) * pg.drho
        self.phi0 = (J + 0.5) * pg.dphi
        self._cache = {}

    # radial geometry of the rows at offset a (graded grids; arrays over the owned points)
    def rc(self, a):
        """Centre rho of row i + a."""
        if a == 0:
            return self.rho0
        return self._memo(("rc", a), lambda: self.pg.rho_pad[self.I + a + self.pg.PAD])

    def rfc(self, a):
        """The face rho_{i+a+1/2} between rows i + a and i + a + 1."""
        return self._memo(("rf", a), lambda: self.pg.face_pad[self.I + a + self.pg.PAD])

    def hrow(self, a):
        """Radial width of row i + a."""
        return self._memo(("h", a), lambda: self.pg.width_pad[self.I + a + self.pg.PAD])

    def lam(self, a):
        """Weight of row i + a + 1 in the linear interpolation to the face between rows
        i + a and i + a + 1 (1/2 on a uniform grid)."""
        return self._memo(("lam", a), lambda: (self.rfc(a) - self.rc(a)) / (self.rc(a + 1) - self.rc(a)))

    def area_weight(self):
        """Cell area per unit S: A_ij/S_j (2 rho_i drho dphi; graded: (rho_{i+1/2}^2 -
        rho_{i-1/2}^2) dphi)."""
        if self.graded:
            return self._memo("aw", lambda: self.pg.weights[self.I] * self.pg.dphi)
        return (2.0 * self.pg.drho * self.pg.dphi) * self.rho0

    # ------------------------------------------------------------- accessors ----
    def field(self, name, state=None):
        """A cell quantity as a callable c(di, dj); a concentration held as a content (see
        ``contents``) is the content divided by S of its column."""
        st = self.U if state is None else state
        if name in self.contents:
            key, U = self.contents[name], st
            return self.derived(lambda di, dj: U.C(key, (di, dj)) / U.C(self.Sname, (0, dj)), ("conc", name, id(st)))
        return lambda di, dj: st.C(name, (di, dj))

    def value(self, name):
        """The cell value of a field (a concentration held as a content: content/S)."""
        if name in self.contents:
            return self.field(name)(0, 0)
        return self.U.C(name)

    def unknown(self, name):
        """The unknown that holds a field: its content's name for a concentration in
        ``contents``, else itself."""
        return self.contents.get(name, name)

    def rate_parts(self, name):
        """The cell's (A c)'/A = c' + A' c/A as (c', A' c), or (content'/S, None) for a
        concentration held as its content c S (A = 2 rho drho dphi S: (A c)'/A = (c S)'/S)."""
        if name in self.contents:
            return self.Ud.C(self.contents[name]) / self.S(0), None
        return self.Ud.C(name), self.area_dot() * self.U.C(name)

    def derived(self, fn, key):
        """A cached cell quantity fn(di, dj) (e.g. a coefficient built from fields)."""
        def c(di, dj):
            k = ("derived", key, di, dj)
            v = self._cache.get(k)
            if v is None:
                v = fn(di, dj)
                self._cache[k] = v
            return v
        return c

    def _memo(self, key, fn):
        v = self._cache.get(key)
        if v is None:
            v = fn()
            self._cache[key] = v
        return v

    # ------------------------------------------------------------- geometry ----
    def trig(self, h):
        """(cos, sin) of phi_j + h dphi (h a multiple of 1/2)."""
        return self._memo(("trig", h), lambda: (np.cos(self.phi0 + h * self.pg.dphi),
                                                np.sin(self.phi0 + h * self.pg.dphi)))

    def S(self, b=0):
        return self.U.C(self.Sname, (0, b))

    def Sdot(self, b=0):
        return self.Ud.C(self.Sname, (0, b))

    def R(self, b=0):
        return self._memo(("R", b), lambda: ad.sqrt(2.0 * self.S(b)))

    def Rh(self, b):
        """R at the vertex phi_{j+b+1/2}: (R_b + R_{b+1})/2."""
        return self._memo(("Rh", b), lambda: 0.5 * (self.R(b) + self.R(b + 1)))

    def vert(self, b):
        """Edge polygon vertex X_{j+b+1/2}."""
        def f():
            c, s = self.trig(b + 0.5)
            return self.Rh(b) * c, self.Rh(b) * s
        return self._memo(("vert", b), f)

    def N(self, b=0):
        """Length-weighted outward normal of column b's edge face (polygon), (Delta y, -Delta x)."""
        def f():
            x1, y1 = self.vert(b)
            x0, y0 = self.vert(b - 1)
            return y1 - y0, x0 - x1
        return self._memo(("N", b), f)

    def s(self, b=0):
        """s = R'/R at the column centre."""
        return self._memo(("s", b), lambda: (self.R(b + 1) - self.R(b - 1)) / (2.0 * self.pg.dphi * self.R(b)))

    def sh(self, b):
        """s = R'/R at the phi-face j + b + 1/2."""
        return self._memo(("sh", b), lambda: (self.R(b + 1) - self.R(b)) / (self.pg.dphi * self.Rh(b)))

    def area(self):
        """Cell area A_ij = 2 rho_i drho dphi S_j (graded: ``area_weight`` S_j)."""
        return self._memo("area", lambda: self.area_weight() * self.S(0))

    def area_dot(self):
        return self.area_weight() * self.Sdot(0)

    def dR(self, b=0):
        """R' and R'' at column b (centred)."""
        def f():
            dp = self.pg.dphi
            Rp, R0, Rm = self.R(b + 1), self.R(b), self.R(b - 1)
            return (Rp - Rm) / (2.0 * dp), (Rp - 2.0 * R0 + Rm) / dp**2
        return self._memo(("dR", b), f)

    def curvature(self, b=0):
        """Edge curvature at column b (|b| <= 1)."""
        def f():
            R = self.R(b)
            d1, d2 = self.dR(b)
            q = R * R + d1 * d1
            return (q + d1 * d1 - R * d2) / (q * ad.sqrt(q))
        return self._memo(("kappa", b), f)

    def tangent(self, b=0):
        """Unit tangent (counter-clockwise) of the edge at column b."""
        def f():
            R = self.R(b)
            d1, _ = self.dR(b)
            c, s = self.trig(b)
            inv = 1.0 / ad.sqrt(R * R + d1 * d1)
            return (d1 * c - R * s) * inv, (d1 * s + R * c) * inv
        return self._memo(("tan", b), f)

    def edge_point(self, b=0):
        """Edge point R_b e_r(phi_b) of column b."""
        def f():
            c, sn = self.trig(b)
            return self.R(b) * c, self.R(b) * sn
        return self._memo(("P", b), f)

    def chord_tangent(self, b):
        """Unit tangent of the chord from edge point b to edge point b + 1."""
        def f():
            x0, y0 = self.edge_point(b)
            x1, y1 = self.edge_point(b + 1)
            dx, dy = x1 - x0, y1 - y0
            inv = 1.0 / ad.sqrt(dx * dx + dy * dy)
            return dx * inv, dy * inv
        return self._memo(("chord", b), f)

    def curvature_force(self):
        """-(kappa nu) |dx| over column 0's edge face as the difference of the unit chord
        tangents t_{j+1/2} - t_{j-1/2} (chords between neighbouring edge points): compact
        (it sees the two-grid mode phi_j -> (-1)^j) and it sums to zero exactly over the edge."""
        tx1, ty1 = self.chord_tangent(0)
        tx0, ty0 = self.chord_tangent(-1)
        return tx1 - tx0, ty1 - ty0

    def cos_alpha(self, b=0):
        R = self.R(b)
        d1, _ = self.dR(b)
        return R / ad.sqrt(R * R + d1 * d1)

    # -------------------------------------------------------- face metrics ----
    def metric(self, face):
        """(rho_f, grad rho, grad phi, normal) of a face; vectors as (x, y) pairs."""
        def f():
            kind, a, b = face
            pg = self.pg
            if kind == "r":
                rho_f = self.rfc(a) if self.graded else self.rho0 + (a + 0.5) * pg.drho
                R, s = self.R(b), self.s(b)
                c, sn = self.trig(b)
                Nx, Ny = self.N(b)
                n = (rho_f * Nx, rho_f * Ny)
            else:
                rho_f = self.rc(a) if self.graded else self.rho0 + a * pg.drho
                R, s = self.Rh(b), self.sh(b)
                c, sn = self.trig(b + 0.5)
                h = self.hrow(a) if self.graded else pg.drho
                n = (h * self.Rh(b) * (-sn), h * self.Rh(b) * c)
            inv = 1.0 / R
            gr = ((c + s * sn) * inv, (sn - s * c) * inv)          # (e_r - s e_phi)/R
            rs = np.where(rho_f > 0.0, rho_f, 1.0)                 # rho = 0 only on the pole face
            ip = inv / rs
            gp = (-sn * ip, c * ip)                                 # e_phi/(rho R)
            return rho_f, gr, gp, n
        return self._memo(("metric", face), f)

    def normal(self, face):
        return self.metric(face)[3]

    def mesh_flux(self, face):
        """Volume swept by the moving mesh through a face per unit time: rho_f^2 S_b' dphi
        through rho-faces, 0 through phi-faces (radial segments move radially)."""
        kind, a, b = face
        if kind != "r":
            return 0.0
        return self._memo(("mesh", face), lambda: (self.metric(face)[0] ** 2 * self.pg.dphi) * self.Sdot(b))

    # ---------------------------------------------------------- face values ----
    def extrapolated(self, c):
        """Quadratic extrapolation of a cell quantity to the edge: cb(dj)."""
        if self.graded:
            w0, w1, w2 = self.pg.w_extrap
            return lambda dj: w0 * c(0, dj) + w1 * c(-1, dj) + w2 * c(-2, dj)
        return lambda dj: (15.0 * c(0, dj) - 10.0 * c(-1, dj) + 3.0 * c(-2, dj)) / 8.0

    def neighbours(self, c, face):
        """(c on the cell behind the face, c on the cell in front), w.r.t. its normal."""
        kind, a, b = face
        if kind == "r":
            return c(a, b), c(a + 1, b)
        return c(a, b), c(a, b + 1)

    def face_value(self, c, face, cb=None):
        """Face value: mean of the two cells; on the edge face the boundary value cb (default:
        the extrapolation)."""
        kind, a, b = face
        if kind == "r":
            if self.graded:
                lm = self.lam(a)
                v = (1.0 - lm) * c(a, b) + lm * c(a + 1, b)
            else:
                v = 0.5 * (c(a, b) + c(a + 1, b))
            if a == 0:
                cb = _edge_values(cb) or self.extrapolated(c)
                v = where(self.edge, cb(b), v)
            return v
        return 0.5 * (c(a, b) + c(a, b + 1))

    def grad(self, c, face, cb=None):
        """Cartesian gradient (gx, gy) of a cell quantity at a face (see the module header);
        cb: boundary values for the edge face and the phi-faces of the outer row."""
        kind, a, b = face
        pg = self.pg
        dr, dp = pg.drho, pg.dphi
        cb = _edge_values(cb)
        if kind == "r" and self.graded:
            r0, r1, rf = self.rc(a), self.rc(a + 1), self.rfc(a)
            cr = (c(a + 1, b) - c(a, b)) / (r1 - r0)
            # c_phi/rho interpolated linearly from the two cells to the face, times rho_f
            lm = self.lam(a)
            w0 = (1.0 - lm) * np.where(r0 > 0.0, rf / np.where(r0 > 0.0, r0, 1.0), 0.0)
            w1 = lm * rf / r1
            cp = (w0 * (c(a, b + 1) - c(a, b - 1)) + w1 * (c(a + 1, b + 1) - c(a + 1, b - 1))) / (2.0 * dp)
            if a == 0:   # the outer row's rho-face is the edge
                cb = cb or self.extrapolated(c)
                e0, e1, e2 = self.pg.w_edge_grad
                cr = where(self.edge, e0 * cb(b) + e1 * c(0, b) + e2 * c(-1, b), cr)
                cp = where(self.edge, (cb(b + 1) - cb(b - 1)) / (2.0 * dp), cp)
        elif kind == "r":
            cr = (c(a + 1, b) - c(a, b)) / dr
            # c_phi/rho averaged over the two cells (exact for c_phi ~ rho g + rho^2 h: keeps
            # the gradient second order next to the pole), times rho_f
            r0 = self.rho0 + a * dr
            rf = r0 + 0.5 * dr
            w0 = np.where(r0 > 0.0, rf / np.where(r0 > 0.0, r0, 1.0), 0.0)
            w1 = rf / (r0 + dr)
            cp = (w0 * (c(a, b + 1) - c(a, b - 1)) + w1 * (c(a + 1, b + 1) - c(a + 1, b - 1))) / (4.0 * dp)
            if a == 0:   # the outer row's rho-face is the edge
                cb = cb or self.extrapolated(c)
                cr = where(self.edge, (8.0 * cb(b) - 9.0 * c(0, b) + c(-1, b)) / (3.0 * dr), cr)
                cp = where(self.edge, (cb(b + 1) - cb(b - 1)) / (2.0 * dp), cp)
        else:
            assert a == 0, "phi-faces of the own row only"
            cp = (c(0, b + 1) - c(0, b)) / dp
            cb = cb or self.extrapolated(c)
            if self.graded:
                wm, w0c, wp = self._centred_weights()
                f0, f1, f2 = self.pg.w_first_grad
                l0, l1, l2 = self.pg.w_last_grad

                def drho(col):
                    centred = wm * c(-1, col) + w0c * c(0, col) + wp * c(1, col)
                    first = f0 * c(0, col) + f1 * c(1, col) + f2 * c(2, col)
                    last = l0 * cb(col) + l1 * c(0, col) + l2 * c(-1, col)
                    return where(self.pole, first, where(self.edge, last, centred))
            else:
                def drho(col):
                    centred = (c(1, col) - c(-1, col)) / (2.0 * dr)
                    first = (-3.0 * c(0, col) + 4.0 * c(1, col) - c(2, col)) / (2.0 * dr)
                    last = (4.0 * cb(col) - 3.0 * c(0, col) - c(-1, col)) / (3.0 * dr)
                    return where(self.pole, first, where(self.edge, last, centred))
            cr = 0.5 * (drho(b) + drho(b + 1))
        _, gr, gp, _ = self.metric(face)
        return cr * gr[0] + cp * gp[0], cr * gr[1] + cp * gp[1]

    def _centred_weights(self):
        """Three-point weights of d/drho at the cell centre from rows i - 1, i, i + 1 (graded
        grids; arrays over the owned points; the pole and edge rows use one-sided ones)."""
        def f():
            xm, x0, xp = self.rc(-1), self.rc(0), self.rc(1)
            hm, hp = x0 - xm, xp - x0
            return -hp / (hm * (hm + hp)), (hp - hm) / (hm * hp), hm / (hp * (hm + hp))
        return self._memo("cw", f)

    def grad_normal(self, c, face, cb=None):
        """(grad c) . n over the face (n length-weighted)."""
        gx, gy = self.grad(c, face, cb)
        nx, ny = self.normal(face)
        return gx * nx + gy * ny

    # ------------------------------------------------------------- operators ----
    def face_sum(self, flux, edge=None):
        """sum over the cell's faces of the outward fluxes, given flux(face) for the face
        orientation (outer, east = +); the degenerate face rho = 0 carries none; ``edge``
        replaces the outer face's flux on the outer row."""
        fo = flux(OUTER)
        if edge is not None:
            fo = where(self.edge, edge, fo)
        fi = where(self.pole, 0.0, flux(INNER))
        return fo - fi + flux(EAST) - flux(WEST)

    def diffusion(self, c, k=None, cb=None, kb=None, edge=None):
        """sum over faces of k grad c . n (the finite-volume div(k grad c) times the area).
        k: cell coefficient (callable; face value = mean, kb on the edge) or None (k = 1);
        cb: boundary values of c (Dirichlet data) for the edge face; ``edge``: the outer
        face's flux given instead (e.g. a Neumann flux)."""
        def flux(face):
            q = self.grad_normal(c, face, cb)
            if k is not None:
                q = self.face_value(k, face, kb) * q
            return q
        return self.face_sum(flux, edge)

    def divergence(self, vx, vy, vb=None, edge=None):
        """sum over faces of v . n (vx, vy cell callables; vb = (vbx, vby) edge values)."""
        def flux(face):
            nx, ny = self.normal(face)
            cbx = vb[0] if vb is not None else None
            cby = vb[1] if vb is not None else None
            return self.face_value(vx, face, cbx) * nx + self.face_value(vy, face, cby) * ny
        return self.face_sum(flux, edge)

    def transport(self, c, wflux, cout=0.0, eps=0.0):
        """sum over faces of the upwind flux of c with the face volume fluxes wflux(face)
        (outward, relative to the moving mesh); on the edge face the outside value ``cout``
        enters where the flux is inward (zero inflow for cout = 0; cout = None: no flux
        through the edge)."""
        def flux(face):
            cl, cr = self.neighbours(c, face)
            if face == OUTER and cout is not None:
                cr = where(self.edge, cout, cr)
            return ad.upwind_flux(wflux(face), cl, cr, eps)
        return self.face_sum(flux, 0.0 if cout is None else None)

    def rel_flux(self, ux, uy, face, ub=None):
        """Volume flux of a velocity field (u - mesh velocity) through a face: u_f . n -
        rho_f^2 S' dphi (u in the frame of the map origin)."""
        nx, ny = self.normal(face)
        ubx = ub[0] if ub is not None else None
        uby = ub[1] if ub is not None else None
        q = self.face_value(ux, face, ubx) * nx + self.face_value(uy, face, uby) * ny
        return q - self.mesh_flux(face)

    def frame_flux(self, Vx, Vy, face):
        """Volume flux V . n of the (uniform) frame velocity through a face."""
        nx, ny = self.normal(face)
        return Vx * nx + Vy * ny

    def viscous_traction(self, vx, vy, eta, face, sym="half", vb=None):
        """eta_f E(v) n over a face, E = (grad v + grad v^T)/2 (sym 'half') or grad v +
        grad v^T ('full'); eta a cell callable (face mean)."""
        cbx = vb[0] if vb is not None else None
        cby = vb[1] if vb is not None else None
        ax, ay = self.grad(vx, face, cbx)      # grad v_x
        bx, by = self.grad(vy, face, cby)      # grad v_y
        nx, ny = self.normal(face)
        f = 0.5 if sym == "half" else 1.0
        off = ay + bx                          # d v_x/dy + d v_y/dx
        e = self.face_value(eta, face)
        tx = (2.0 * f) * ax * nx + f * off * ny
        ty = f * off * nx + (2.0 * f) * by * ny
        return e * tx, e * ty

    def stress_divergence(self, vx, vy, eta, q, sym="half", edge=None):
        """sum over faces of (eta E(v) + q I) n: the finite-volume div(eta E(v)) + grad q
        times the area.  q: cell callable (scalar stress, face mean); ``edge`` = (tx, ty):
        the total traction on the edge face (replaces the outer face's)."""
        cache = {}

        def both(face):
            if face not in cache:
                tx, ty = self.viscous_traction(vx, vy, eta, face, sym)
                qf = self.face_value(q, face)
                nx, ny = self.normal(face)
                cache[face] = (tx + qf * nx, ty + qf * ny)
            return cache[face]
        ex = edge[0] if edge is not None else None
        ey = edge[1] if edge is not None else None
        fx = self.face_sum(lambda f: both(f)[0], ex)
        fy = self.face_sum(lambda f: both(f)[1], ey)
        return fx, fy


# ======================================================================================
# steady states in the centroid frame (petsccell.travelling): what the map declares
# ======================================================================================
def moment_rows(pg, scale):
    """Per-point contributions whose sums are the first moment of the discrete domain about
    the frame origin, sum_j (R_j^3/3) 2 sin(dphi/2) e_r(phi_j) (``PolarGrid.moment``), over
    ``scale``: the translation phase condition of a steady solve (the moment held at 0
    replaces the frame rows, which are implied by S' = 0).  Returns a callable of a state."""
    c = 2.0 * np.sin(0.5 * pg.dphi)

    def rows(U):
        st = Stencil(pg, U)
        R = st.R(0)
        cs, sn = st.trig(0)
        w = (c / 3.0) * R * R * R
        return {"x": where(st.edge, w * cs, 0.0) / scale, "y": where(st.edge, w * sn, 0.0) / scale}
    return rows


def edge_mode_rows(pg, n, scale):
    """Per-point contributions whose sums are the Fourier coefficients of the edge unknown
    S = R^2/2 in angular mode n, (2/Nphi) sum_j S_j (cos n phi_j, sin n phi_j), over
    ``scale`` (``length^2``: dimensionless, R_n/length to first order in a perturbation R_n
    cos n phi of a circle of radius length): the shape-mode rows of a steady solve
    (``SteadyPhase.shape_mode``; linear in the state).  Returns a callable of a state ->
    {"cos": .., "sin": ..}."""
    n = int(n)
    c = 2.0 / (pg.Nphi * scale)

    def rows(U):
        st = Stencil(pg, U)
        S = U.C(st.Sname)
        ph = n * st.phi0
        return {"cos": where(st.edge, (c * np.cos(ph)) * S, 0.0), "sin": where(st.edge, (c * np.sin(ph)) * S, 0.0)}
    return rows


def area_rows(pg, scale):
    """Per-point contributions whose sum is the area of the discrete domain, sum_j S_j dphi,
    over ``scale`` (a callable of a state)."""
    def rows(U):
        st = Stencil(pg, U)
        return where(st.edge, (pg.dphi / scale) * U.C(st.Sname), 0.0)
    return rows


class RateState:
    """The time derivative seen by a residual for a state rotating rigidly about the frame
    origin at the rate ``omega`` (a global of U, or 0): U' = omega T U with the rotation
    generator T = -d/dphi on every field (centred differences, second order) plus the
    rotation J(a, b) = (-b, a) of the Cartesian components of each vector in ``vectors``
    (field pairs) and of the frame velocity ``frame``; the drift globals ``path`` (the
    centroid path X_c in the lab frame) move with the frame velocity, X_c' = V.  With
    omega = None every rate is zero except the path's.  Offsets: |dj| <= stencil width - 1."""

    def __init__(self, U, pg, omega=None, vectors=(), frame=("V_x", "V_y"), path=None):
        self.U, self.pg, self.omega = U, pg, omega
        self.index, self.shape, self.dim, self.sw = U.index, U.shape, U.dim, U.sw
        self.partner = {}
        for a, b in vectors:
            self.partner[a] = (b, -1.0)       # (J v)_x = -v_y
            self.partner[b] = (a, 1.0)        # (J v)_y = v_x
        self.frame = tuple(frame)
        self.path = dict(path or {})
        self._cache = {}

    def _zero(self):
        return np.zeros(self.shape)

    def C(self, name, o=0):
        if self.omega is None:
            return self._zero()
        key = (name, o)
        v = self._cache.get(key)
        if v is None:
            di, dj = (0, 0) if o == 0 else o
            h = 1.0 / (2.0 * self.pg.dphi)
            U = self.U
            v = -(U.C(name, (di, dj + 1)) - U.C(name, (di, dj - 1))) * h
            if name in self.partner:
                other, sgn = self.partner[name]
                v = v + sgn * U.C(other, (di, dj))
            v = self.omega * v
            self._cache[key] = v
        return v

    def G(self, name):
        if name in self.path:
            return self.U.G(self.path[name])
        if self.omega is None or name not in self.frame:
            return 0.0
        Vx, Vy = self.frame
        return self.omega * (-self.U.G(Vy) if name == Vx else self.U.G(Vx))


def rotate_fields(pg, f, g, angle, vectors=(), frame=("V_x", "V_y")):
    """Natural-order fields (Nr, Nphi) and globals of a state rotated rigidly by ``angle``
    about the frame origin: every field shifted in phi by the angle (trigonometric
    interpolation per ring, exact for the resolved modes) and the Cartesian components of
    the vectors and of the frame velocity rotated.  Returns (f, g), new dicts."""
    k = np.fft.rfftfreq(pg.Nphi, d=1.0 / pg.Nphi)
    ph = np.exp(-1j * k * angle)
    if pg.Nphi % 2 == 0:                       # the Nyquist mode: keep it real (cos)
        ph[-1] = np.cos(k[-1] * angle)
    out = {}
    for name, a in f.items():
        a = np.asarray(a, dtype=float)
        out[name] = np.fft.irfft(np.fft.rfft(a, axis=-1) * ph, n=pg.Nphi, axis=-1)
    c, s = np.cos(angle), np.sin(angle)
    for a, b in vectors:
        xa, xb = out[a], out[b]
        out[a], out[b] = c * xa - s * xb, s * xa + c * xb
    g = dict(g)
    Vx, Vy = frame
    if Vx in g and Vy in g:
        g[Vx], g[Vy] = c * g[Vx] - s * g[Vy], s * g[Vx] + c * g[Vy]
    return out, g


def angular_spectrum(pg, a):
    """Energy per angular wavenumber n = 0..Nphi/2 of natural-order arrays (..., Nphi)."""
    F = np.fft.rfft(np.asarray(a), axis=-1)
    e = np.abs(F) ** 2
    return e.reshape(-1, e.shape[-1]).sum(axis=0)


def edge_mask(pg):
    """The rows of the outer ring (a callable of a state): where an edge row lives."""
    return lambda U: (U.index[0] == pg.Nr - 1).astype(float)


def steady_phase(pg, length, vectors=(), path=None, invariants=None, quiet=None, frame=("V_x", "V_y"), show=(),
                 relax=0.0, multipliers=None, param=""):
    """The ``model.SteadyPhase`` of a model on the polar map: the first moment as the
    translation condition (scaled by length^3), the rigid rotation ``RateState``, the
    edge's Fourier coefficients as the shape modes (``edge_mode_rows``)."""
    path = dict(path or {})
    return SteadyPhase(frame=tuple(frame), translation=moment_rows(pg, float(length) ** 3),
                       rotation=lambda U, omega: RateState(U, pg, omega, vectors, frame, path),
                       vectors=tuple(vectors), path=path, invariants=dict(invariants or {}),
                       quiet=dict(quiet or {}), length=float(length), show=tuple(show),
                       relax=float(relax), multipliers=dict(multipliers or {}), param=param,
                       shape_mode=lambda n: edge_mode_rows(pg, n, float(length) ** 2))
