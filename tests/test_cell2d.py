"""The 2-D free-boundary cell (petsccell/cell2d.py) and its Hele-Shaw verification model,
evaluated over natural-order arrays (ArrayState / ArrayDAE: no DMDA)."""
import numpy as np
import pytest

from petsccell.cell2d import ArrayDAE, HeleShaw, mode_rates


def rel_frob(A, D):
    return np.linalg.norm(A - D) / max(np.linalg.norm(D), 1e-300)


def order(errs):
    return [np.log2(errs[k] / errs[k + 1]) for k in range(len(errs) - 1)]


# ============================================================================ Hele-Shaw ====
def test_hele_shaw_jacobian_exact():
    """Exact Jacobian (Duals) against central differences, edge, copy and frame rows
    included, at a non-circular state with a nonzero frame velocity and inconsistent U'."""
    m = HeleShaw(6, 10, gamma=1.3, R0=1.0, mode=3, amp=0.2, frame_relax=0.7)
    A = ArrayDAE(m)
    rng = np.random.default_rng(0)
    f, g = m.initial_fields()
    f["p"] = rng.uniform(0.5, 1.5, f["p"].shape)
    f["S"] = f["S"] * (1 + 0.01 * rng.uniform(-1, 1, f["S"].shape))     # copies not yet equal
    g = {"V_x": 0.3, "V_y": -0.2}
    x = A.pack(f, g)
    xd = rng.normal(size=A.n)
    for shift in (0.0, 3.0):
        J = A.jacobian_dense(0.0, x, xd, shift)
        D = A.fd_jacobian(0.0, x, xd, shift)
        assert rel_frob(J, D) < 1e-7
        edge = [A.index(5, j, "S") for j in range(10)]
        assert rel_frob(J[edge], D[edge]) < 1e-7
        assert rel_frob(J[A.nda:], D[A.nda:]) < 1e-7
        assert rel_frob(J[:, A.nda:], D[:, A.nda:]) < 1e-7


def hele_shaw_rate(Nr, Nphi, n, gamma=1.0, R0=1.0):
    m = HeleShaw(Nr, Nphi, gamma=gamma, R0=R0)
    A = ArrayDAE(m)
    f, g = m.initial_fields()
    x = A.consistent(0.0, A.pack(f, g))
    Am, Bm, _ = A.mode_matrices(0.0, x, n)
    lam, _ = mode_rates(Am, Bm)
    return lam


def test_hele_shaw_mode_decay_second_order():
    """Linear decay rate of edge mode n on the circle against the exact -gamma n (n^2 - 1)
    /R^3 (the mode block of the exact Jacobian: eigenvectors are Fourier modes by rotation
    symmetry), with the observed order on 3 grids; n = 1 (a translation) is neutral."""
    gamma, R0 = 2.0, 1.5
    for n in (2, 3, 4):
        exact = -gamma * n * (n * n - 1) / R0**3
        errs = []
        for Nr, Nphi in ((8, 32), (16, 64), (32, 128)):
            lam = hele_shaw_rate(Nr, Nphi, n, gamma, R0)
            assert len(lam) == 1 and abs(lam[0].imag) < 1e-10 * abs(exact)
            errs.append(abs(lam[0].real - exact) / abs(exact))
        o = order(errs)
        assert min(o) > 1.9, (n, errs, o)
        assert errs[-1] < 1e-2
    lam1 = hele_shaw_rate(16, 64, 1, gamma, R0)
    assert np.all(np.abs(lam1) < 1e-9 * gamma / R0**3)


def test_hele_shaw_bdf_area_centroid():
    """A large deformation (mode 3, amplitude 0.3) relaxing under BDF2: the area is a
    linear invariant (drift at round-off), the frame keeps the centroid at the origin, the
    copies of S stay equal, Newton converges in at most 4 iterations per step, and the
    mode amplitude decays."""
    m = HeleShaw(12, 48, gamma=1.0, R0=1.0, mode=3, amp=0.3)
    A = ArrayDAE(m)
    f, g = m.initial_fields()
    x = A.consistent(0.0, A.pack(f, g))
    f0, g0 = A.unpack(x)
    a0 = m.observables(f0, g0)["area"]
    amp = lambda S: 2 * np.abs(np.fft.rfft(np.sqrt(2 * S))[3]) / len(S)
    seen = []

    def cb(t, x):
        f, g = A.unpack(x)
        o = m.observables(f, g)
        seen.append((o["area"] - a0, o["centroid_x"], o["centroid_y"], np.abs(f["S"] - f["S"][-1]).max()))
    t, x, stats = A.bdf(0.0, x, 0.01, 10, order=2, callback=cb)
    s = np.array(seen)
    assert np.abs(s[:, 0]).max() < 1e-13 * a0
    assert np.abs(s[:, 1:3]).max() < 1e-10
    assert np.abs(s[:, 3]).max() < 1e-13
    assert max(stats["newton"]) <= 4
    f, _ = A.unpack(x)
    assert amp(f["S"][-1]) < 0.6 * amp(f0["S"][-1])
