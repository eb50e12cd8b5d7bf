"""The travelling-wave solver on the 2-D full model (options/cell2d_full.opts, 8 x 16): the
radial steady state of the steady solver is rest2d's rest state, its n = 1 rate from the
mode-restricted Arnoldi (petsccell.travelling) is rest2d.angular_rates' (the independent dense
mode-block analysis), and the conserved myosin total follows m_f0 through the initial state."""
import os
import sys

import numpy as np
from petsc4py import PETSc

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from helpers import ROOT  # noqa: E402

from petsccell import study  # noqa: E402
from petsccell.arraycore import ArrayDAE  # noqa: E402
from petsccell.cell2d_full import Cell2DFull  # noqa: E402
from petsccell.rest2d import angular_rates, rest_on_grid  # noqa: E402
from petsccell.travelling import WaveDAE, WaveSolver, mode_eigenvalues, transfer  # noqa: E402

OPTS = os.path.join(ROOT, "options", "cell2d_full.opts")


def make(m_f0):
    def mk(Nr, Nphi):
        return Cell2DFull(study.config(OPTS, "-cell_m_f0", m_f0, "-cell_Nr", Nr, "-cell_Nphi", Nphi,
                                       "-cell_noise_amp", 0).params())
    return mk


def radial(model, param=None):
    w = WaveDAE(model, PETSc.COMM_SELF)
    X = w.createGlobalVec()
    w.initial_state(X)
    w.set_targets(X)
    S = WaveSolver(w, param=param)
    return w, S, S.solve(X)


def test_radial_state_is_the_rest_state_and_its_n1_rate_the_mode_block_rate():
    """8 x 16, m_f0 = 2 uM: Newton on the steady problem (phase conditions, multipliers) from
    the model's initial state reaches rest2d.rest_state's state (pseudo-transient continuation
    from the same start) to the solvers' tolerance; the mode-restricted shift-invert Arnoldi on
    the DMDA core's exact Jacobian (the steady phase's smooth upwind reading) gives the n = 1
    rate of the dense n = 1 block of rest2d.angular_rates to 1e-8; angular_rates has the
    neutral conserved modes (area, myosin) at 0 in n = 0 (with v_x, v_y taken as a vector: as
    scalars the n = 0 and n = 1 blocks are not invariant subspaces and the rates are wrong)."""
    w, S, p = radial(make(2.0)(8, 16))
    tm = w.transient()
    Xt = transfer(w, p.X, tm)
    f, g = tm.gather(Xt)
    A, x = rest_on_grid(make(2.0), 8, 16)
    fr, gr = A.unpack(x)
    for k, a in fr.items():
        assert np.abs(np.asarray(f[k]) - a).max() < 1e-6 * np.abs(a).max(), k
    assert abs(g["V_x"]) + abs(g["V_y"]) < 1e-12
    assert tm.model.P.upwind_eps == 1e-9 and A.model.P.upwind_eps == 0.0
    got = mode_eigenvalues(tm, Xt, 1, k=2)
    z = got[0][0]
    for _, v in got:
        v.destroy()
    ref = angular_rates(A, x, [0, 1], k=3)               # at rest_state's state
    arr = ArrayDAE(tm.model)
    same = {s: angular_rates(arr, arr.pack(f, dict(g, V_x=s * 1e-19, V_y=0.0)), [1])[1][0] for s in (1.0, -1.0)}
    # to 1e-9 /min (the Arnoldi keeps Ritz values converged to 1e-6 in the shift-inverted
    # spectrum, 1/(sigma - lambda) ~ 20 min: ~5e-8 /min at worst), at the same state whatever
    # the round-off sign of V, and at rest_state's state (2e-8 away)
    for s, r in same.items():
        assert abs(z - r) < 1e-9, (s, z, r)
    assert abs(z - ref[1][0]) < 1e-9, (z, ref[1])
    assert z.real < 0 < abs(z.real) < 1e-2              # m_f0 = 2: below the branch point, n = 1 stable
    assert np.abs(ref[0][:2]).max() < 1e-8, ref[0]        # the neutral totals in n = 0
    # the state's own array core: the smooth-upwind rate does not depend on V's round-off sign
    assert abs(same[1.0] - same[-1.0]) < 1e-12


def test_conserved_total_follows_m_f0():
    """The radial state continued from m_f0 = 2 to 3 uM (set_param: the myosin total moves with
    the initial state's) is the one solved from the initial state at m_f0 = 3; the total
    myosin is the initial state's at 3 (not the start's: then the steady states would not
    depend on m_f0 at all)."""
    w2, S2, p2 = radial(make(2.0)(8, 16), param="m_f0")
    S2.set_param(3.0)
    S2.newton(p2.X)
    w3, _, p3 = radial(make(3.0)(8, 16))
    t2, t3 = w2.conserved_totals(p2.X)["myosin"], w3.conserved_totals(p3.X)["myosin"]
    assert abs(t2 - t3) < 1e-10 * t3
    X0 = w3.createGlobalVec()
    w3.initial_state(X0)
    assert abs(t3 - w3.conserved_totals(X0)["myosin"]) < 1e-10 * t3
    assert t3 > 1.2 * w2._init_base[0]["myosin"]
    d = p2.X.copy()
    d.axpy(-1.0, p3.X)
    assert d.norm() < 1e-7 * p3.X.norm()


def test_branch_point_is_where_the_dense_n1_block_is_neutral_and_the_branch_subcritical():
    """8 x 16: the branch point located by the secant on radial solves and the restricted
    Arnoldi (travelling.locate_crossing) is where the independent dense n = 1 block of
    rest2d.angular_rates has a zero rate (|rate| / (d rate/dm_f0) < 1e-4 uM; the rates at the
    bracket are -3e-4, +7e-4/min); the
    first waves (speed held, m_f0 free) lie below it (subcritical) with omega = 0."""
    from petsccell.travelling import locate_crossing, wave_start
    w, S, _ = radial(make(2.2)(8, 16), param="m_f0")
    X = w.createGlobalVec()
    w.initial_state(X)
    pts = []
    for lam in (2.2, 2.4):
        S.set_param(lam)
        S.newton(X)
        pts.append(S.classify(S.point(X.copy(), 0)))
    assert pts[0].indicators["eig_n1"] < -1e-4 and pts[1].indicators["eig_n1"] > 1e-4
    lam_c, pc, vec, slope = locate_crossing(S, *pts)
    assert 2.2 < lam_c < 2.4 and slope > 0
    tm = S._transient_model()
    tm.set_param("m_f0", lam_c)
    Xt = transfer(w, pc.X, tm)
    f, g = tm.gather(Xt)
    arr = ArrayDAE(tm.model)
    # the radial state is rotation invariant (WaveSolver.newton: V = 0 exactly; Newton alone
    # left |V| ~ 1e-12 along the near-null n = 1 direction, which moved the dense rate by
    # 6.6e-7/min, 1.2e-4 uM) and still a steady state to the solver's tolerance
    assert g["V_x"] == 0.0 and g["V_y"] == 0.0
    assert S.residual(pc.X, S.F) and S.fnorm(S.F) < S.tol
    r = angular_rates(arr, arr.pack(f, g), [1])[1][0]
    assert abs(r) / slope < 1e-4, (r, slope)        # the branch point to 1e-4 uM (measured 5e-6)
    SW, first = wave_start(S.m.model, pc.X, S.m, tm, vec, lam_c, "m_f0", [5e-4, 1e-3])
    vec.destroy()
    assert all(q.lam < lam_c - 1e-3 for q in first), [q.lam for q in first]
    assert all(abs(q.indicators["omega"]) < 1e-12 for q in first)


def test_solve_from_a_restart_says_when_the_myosin_total_is_the_restarts(tmp_path):
    """A 2-D steady state keeps the conserved totals of its start: from a restart at m_f0 = 2
    the solve at -cell_m_f0 3 keeps the restart's myosin and says so (one line, with both
    totals); at the restart's own m_f0 it says nothing (8 x 16)."""
    from helpers import run_cli
    grid = ["-options_file", OPTS, "-cell_Nr", "8", "-cell_Nphi", "16"]
    src = str(tmp_path / "r.h5")
    r = run_cli(grid + ["-cell_m_f0", "2", "-cell_t_final", "0.02", "-cell_output", src])
    assert r.returncode == 0, r.stderr
    notes = {}
    for mf in ("2", "3"):
        r = run_cli(["solve"] + grid + ["-cell_m_f0", mf, "-cell_restart", src, "-cell_output",
                                        str(tmp_path / f"s{mf}.h5")], timeout=600)
        assert r.returncode == 0, r.stderr
        notes[mf] = [line for line in r.stdout.splitlines() if line.startswith("note: the total myosin")]
    assert notes["2"] == []
    assert len(notes["3"]) == 1 and "is the restart's" in notes["3"][0]
