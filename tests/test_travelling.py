"""The 2-D travelling-wave tools (petsccell.travelling, petsccell.branches2d) on the
free-boundary Keller-Segel cell, whose onset and branch type are known in closed form
(petsccell.keller_segel, docs/keller_segel.md), and on cell2d: the critical value with its
observed order, the branch type and P_2 against the closed form on two grids, the exact
Jacobian of the extended system (phase rows, omega, multipliers) against FD on 1 and 2
ranks, the neutral modes at 0, 2 ranks = 1 rank, a stable wave kept by a TS run, and the
CLI (solve, continue, bad input)."""
import os
import subprocess
import sys

import h5py
import numpy as np
import pytest
from petsc4py import PETSc

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from helpers import MPIEXEC, ROOT, clean_env, perturbed_wave_state, run_cli  # noqa: E402

from petsccell import keller_segel as ks  # noqa: E402
from petsccell import params  # noqa: E402
from petsccell.fdcheck import check_jacobian  # noqa: E402
from petsccell.travelling import (WaveDAE, WaveSolver, branch_type, locate_crossing,  # noqa: E402
                                  transfer, wave_start)

Z, GAMMA = 0.1, 0.05
ALPHA_C = ks.critical_activity(1.0, Z)
KS_OPTS = os.path.join(ROOT, "options", "keller_segel.opts")


def ks_model(Nr, Nphi, P, **kw):
    vals = {"model": "keller_segel", "Nr": Nr, "Nphi": Nphi, "ks_P": P, "ks_Z": Z, "ks_gamma": GAMMA,
            "ks_frame_relax": 1.0}
    rd = {k: kw.pop(k) for k in ("ks_area", "ks_diffusion") if k in kw}
    vals.update(kw)
    return ks.KellerSegelCell(params.build(vals, rd))


def radial(m, param="ks_P"):
    w = WaveDAE(m, PETSc.COMM_SELF)
    X = w.createGlobalVec()
    f, g = m.radial_fields()
    w.scatter(f, g, X)
    w.set_targets(X)
    S = WaveSolver(w, param=param)
    return S, S.solve(X)


def onset(Nr, Nphi, speeds=(0.02, 0.04), **kw):
    """(P_c^h, branch type dict, first waves, solver) of the KS cell on Nr x Nphi."""
    m = ks_model(Nr, Nphi, 0.97 * ALPHA_C * kw.pop("Pfac", 1.0), **kw)
    S, p = radial(m)
    S.classify(p)
    lam1 = p.lam * 1.06
    S.set_param(lam1)
    q = S.solve(p.X.copy())
    S.classify(q)
    assert p.indicators["eig_n1"] < 0 < q.indicators["eig_n1"]
    lc, pc, vec, slope = locate_crossing(S, p, q)
    SW, first = wave_start(S.m.model, pc.X, S.m, S._transient_model(), vec, lc, "ks_P", list(speeds))
    return lc, branch_type(lc, slope, first), first, SW


def test_critical_value_observed_order_and_pitchfork_type():
    """The n = 1 branch point found by the tool (radial steady solves + shift-invert Arnoldi,
    secant in P) converges to the closed form alpha_c with order 2 and equals the array-level
    mode analysis of docs/keller_segel.md (table A: -1.18e-3, -3.22e-4 on 16 x 32, 32 x 64);
    the first waves give P - P_c^h = P_2 V^2 with P_2 within the discretization error of the
    closed form (table C: +9.2e-3 relative on 16 x 32, +4.2e-2 on 8 x 16): supercritical."""
    wn = ks.pitchfork(1.0, Z, GAMMA, 1.0)
    err, p2 = [], []
    for Nr, Nphi in ((8, 16), (16, 32), (32, 64)):
        lc, bt, first, _ = onset(Nr, Nphi)
        err.append(lc / ALPHA_C - 1.0)
        p2.append(bt["c2"] / wn["P_2"] - 1.0)
        assert bt["type"] == "supercritical"
        assert all(abs(q.indicators["omega"]) < 1e-10 for q in first)
    order = np.log2(err[1] / err[2])
    assert 1.8 < order < 2.1, err
    assert err[1] == pytest.approx(-1.18e-3, rel=0.02) and err[2] == pytest.approx(-3.22e-4, rel=0.02)
    assert abs(p2[1]) < 1.2e-2 and abs(p2[2]) < abs(p2[1]) < abs(p2[0]), p2


def test_subcritical_branch_with_quadratic_diffusion():
    """Phi = m + a m^2/2 with a = -0.5, gamma = 0.5: closed form P_2 = -0.2582 (an inverse
    pitchfork); the tool finds the waves below the onset, P_2 within 2 % on 16 x 32, and
    the waves unstable (the n = 1 speed mode grows: exchange of stability)."""
    global GAMMA
    g0 = GAMMA
    try:
        GAMMA = 0.5
        wn = ks.pitchfork(1.0, Z, 0.5, 1.0, D=ks.phi_derivatives(1.0, "quadratic", -0.5))
        lc, bt, first, SW = onset(16, 32, ks_diffusion="quadratic", ks_a=-0.5, Pfac=0.5)
    finally:
        GAMMA = g0
    assert wn["P_2"] < 0 and bt["type"] == "subcritical"
    assert bt["c2"] == pytest.approx(wn["P_2"], rel=0.02)
    q = SW.classify(first[0])
    assert q.stable is False and q.parities[0] == 1 and q.eigs[0].real > 0


def test_neutral_modes_at_zero_on_a_wave():
    """At a wave: two translations at -frame_relax, the rotation and the two conserved
    totals (myosin, area) at 0, each to 1e-9; the regular spectrum starts with the n = 1
    speed mode, which is stable on the supercritical branch."""
    _, _, first, SW = onset(16, 32, speeds=(0.05, 0.1))
    q = SW.classify(first[1])
    kinds = sorted(k for k, _ in q.neutral)
    assert kinds == ["conserved:Pi", "conserved:myosin", "rotation", "translation", "translation"], q.neutral
    for k, z in q.neutral:
        target = -1.0 if k == "translation" else 0.0
        assert abs(z - target) < 1e-9, (k, z)
    assert q.stable and q.parities[0] == 1 and -0.2 < q.eigs[0].real < -1e-3


def test_extended_jacobian_against_fd_one_rank():
    """The exact Jacobian of the extended system (moment rows, omega and its V_y row, the
    area invariant, the myosin multiplier) against central differences, at a generic state
    (omega != 0, perturbed fields) of the KS cell and of cell2d."""
    for m in (ks_model(5, 10, 0.5, ks_amp=0.1, ks_mode=3),
              __import__("petsccell.cell2d", fromlist=["Cell2D"]).Cell2D(
                  params.build({"model": "cell2d", "Nr": 4, "Nphi": 8, "perturb_sym": 0.1}))):
        w = WaveDAE(m, PETSc.COMM_SELF, rotation=True)
        X, Xd = perturbed_wave_state(w, 3, theta_range=(1e-2, 0.5))
        A, D = check_jacobian(w, 0.0, X, Xd, 0.0)
        err = np.linalg.norm(A - D) / np.linalg.norm(D)
        assert err < 1e-6, (m.name, err)
        # the extra rows and columns are there and nonzero
        io, iv = w.global_index("omega"), w.global_index("V_y")
        assert D[io, iv] != 0.0 and np.any(D[:, io] != 0.0)


def _mpi_main(which):
    import petsc4py
    petsc4py.init([sys.argv[0]])
    from petsc4py import PETSc as P4
    comm = P4.COMM_WORLD
    if which == "fd":
        m = ks_model(5, 10, 0.5, ks_amp=0.1, ks_mode=3)
        w = WaveDAE(m, comm, rotation=True)
        X = w.createGlobalVec()
        w.initial_state(X)
        data = w.gather(X)
        data = comm.tompi4py().bcast(data, root=0)
        f, g = data
        rng = np.random.default_rng(3)
        f = {k: a * (1 + 0.02 * rng.uniform(-1, 1, a.shape)) for k, a in sorted(f.items())}
        g = dict(g, omega=0.3, V_x=0.1)
        w.scatter(f, g, X)
        w.set_targets(X)
        Xd = X.duplicate()
        Xd.set(0.0)
        res = check_jacobian(w, 0.0, X, Xd, 0.0)
        if comm.getRank() == 0:
            A, D = res
            err = np.linalg.norm(A - D) / np.linalg.norm(D)
            print(f"ok fd {err:.2e}" if err < 1e-6 else f"FAIL fd {err:.2e}", flush=True)


@pytest.mark.mpi
def test_extended_jacobian_against_fd_two_ranks():
    py = os.path.join(ROOT, ".venv", "bin", "python")
    r = subprocess.run([*MPIEXEC, "-n", "2", py, os.path.abspath(__file__), "fd"], capture_output=True,
                       text=True, timeout=600, cwd=ROOT, env=clean_env())
    assert r.returncode == 0 and "ok fd" in r.stdout, r.stdout[-2000:] + r.stderr[-2000:]


def _speed(path):
    with h5py.File(path, "r") as f:
        return float(f["observables/speed"][-1]), f["fields/S"][-1][-1].copy()


@pytest.mark.mpi
def test_cli_solve_two_ranks_equal_one_and_a_ts_run_keeps_the_wave(tmp_path):
    """`petsccell solve -cell_tw_guess eig` above the onset finds the stable wave; 2 ranks
    give the same state (to 1e-9); a time run started from it keeps its speed and shape for
    30 time units (drift of |V| below 1e-4 relative, of R below 1e-5)."""
    P = 1.02 * ALPHA_C
    base = ["-options_file", KS_OPTS, "-cell_ks_P", f"{P:.12g}", "-cell_tw_guess", "eig", "-cell_tw_speed", "0.1"]
    out = {}
    for n in (1, 2):
        o = str(tmp_path / f"tw{n}.h5")
        r = run_cli(["solve", *base, "-cell_output", o], n=n)
        assert r.returncode == 0, r.stdout + r.stderr
        assert "travelling wave" in r.stdout and "stable;" in r.stdout and "rotation" in r.stdout, r.stdout
        out[n] = _speed(o)
    assert out[1][0] > 0.05
    assert out[2][0] == pytest.approx(out[1][0], rel=1e-9)
    assert np.max(np.abs(out[2][1] - out[1][1])) < 1e-9
    run = str(tmp_path / "ts.h5")
    r = run_cli(["-options_file", KS_OPTS, "-cell_ks_P", f"{P:.12g}", "-cell_restart", str(tmp_path / "tw1.h5"),
                 "-cell_t_final", "30", "-cell_output_dt", "5", "-cell_output", run,
                 "-ts_rtol", "1e-7", "-ts_atol", "1e-7"])
    assert r.returncode == 0, r.stdout + r.stderr
    v, S = _speed(run)
    assert v == pytest.approx(out[1][0], rel=1e-4)
    R0, R1 = np.sqrt(2 * out[1][1]), np.sqrt(2 * S)
    # the shape in the frame: the wave rotates at most by round-off, so compare the R range
    assert abs(R1.max() - R0.max()) < 1e-5 and abs(R1.min() - R0.min()) < 1e-5


def test_cli_continue_writes_branches(tmp_path):
    stem = str(tmp_path / "ks")
    r = run_cli(["continue", "-options_file", KS_OPTS, "-cell_Nr", "8", "-cell_Nphi", "16", "-cell_cont_param", "ks_P",
                 "-cell_cont_to", "0.52", "-cell_cont_points", "6", "-cell_cont_out", stem])
    assert r.returncode == 0, r.stdout + r.stderr
    assert "branch point: ks_P = " in r.stdout and "pitchfork: supercritical" in r.stdout, r.stdout
    rows = open(stem + ".csv").read().splitlines()
    assert rows[0].startswith("branch,ks_P,speed,stable")
    assert any(x.startswith("radial,") for x in rows) and any(x.startswith("wave,") for x in rows)
    with h5py.File(stem + ".h5", "r") as f:
        assert f.attrs["type"] == "supercritical"
        assert 0.46 < f.attrs["lam_c"] < 0.49
        assert len(f["wave/speed"]) >= 3 and np.all(np.diff(f["wave/speed"][()]) > 0)
        assert "fields" in f["wave/states/0"]
        speed1 = float(f["wave/speed"][1])
    assert os.path.getsize(stem + ".png") > 10000
    # a wave of the branch file back on its grid (branches2d.read_wave / wave_on_grid: the
    # readers of runs/travelling_ts.py, runs/travelling/eig_sigma.py, bench_tw.py)
    from petsccell.branches2d import read_wave, wave_on_grid
    opts = ["-options_file", KS_OPTS, "-cell_Nr", "8", "-cell_Nphi", "16"]
    name, lam, fn, gn = read_wave(stem + ".h5", 1)
    assert name == "ks_P" and abs(np.hypot(gn["V_x"], gn["V_y"]) - speed1) < 1e-12 * max(speed1, 1e-300)
    P, w, tm, X = wave_on_grid(stem + ".h5", 1, opts)
    assert P.ks_P == lam and abs(tm.globals_of(X)["V_x"] - gn["V_x"]) == 0.0
    r = subprocess.run([sys.executable, os.path.join(ROOT, "runs", "travelling", "eig_sigma.py"), stem + ".h5", "1",
                        "0.05", "--", *opts], capture_output=True, text=True, cwd=ROOT, env=clean_env(), timeout=300)
    assert r.returncode == 0 and f"ks_P = {lam:.8g} sigma = 0.05: regular" in r.stdout, r.stdout + r.stderr


@pytest.mark.parametrize("args, msg", [
    (["solve", "-cell_tw_guess", "fastest"], "-cell_tw_guess"),
    (["continue", "-cell_cont_param", "ks_bogus", "-cell_cont_to", "1"], "ks_bogus"),
    (["solve", "-cell_ks_area", "rigid"], "-cell_ks_area"),
])
def test_cli_bad_input_exit_2(args, msg):
    r = run_cli([args[0], "-options_file", KS_OPTS, *args[1:]])
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and msg in lines[0] and "Traceback" not in r.stderr


if __name__ == "__main__":
    _mpi_main(sys.argv[1])


def test_mode_restricted_arnoldi_equals_the_mode_block_analysis():
    """At the attached circle of cell2d (8 x 16), the n = 1 rates of the mode-restricted
    shift-invert Arnoldi on the DMDA core equal those of the independent dense analysis of
    the n = 1 block (``ArrayDAE.mode_matrices``, docs/cell2d.md) to 1e-8; the same for n = 2."""
    from petsccell.arraycore import ArrayDAE, mode_rates
    from petsccell.cell2d import Cell2D
    from petsccell.travelling import mode_eigenvalues
    P = params.build({"model": "cell2d", "Nr": 8, "Nphi": 16, "perturb_sym": 0.1, "m_f0": 12.0})
    w = WaveDAE(Cell2D(P), PETSc.COMM_SELF)
    X = w.createGlobalVec()
    w.initial_state(X)
    w.set_targets(X)
    p = WaveSolver(w, param="m_f0").solve(X)
    tm = w.transient()
    Xt = transfer(w, p.X, tm)
    f, g = tm.gather(Xt)
    arr = ArrayDAE(tm.model)
    x = arr.pack(f, g)
    for n in (1, 2):
        A, B, _ = arr.mode_matrices(0.0, x, n, vector=(("v_x", "v_y"),))
        lam_ref = mode_rates(A, B)[0]
        got = mode_eigenvalues(tm, Xt, n, k=3)
        z = got[0][0]
        for _, v in got:
            v.destroy()
        # (a real pencil: a complex rate comes with its conjugate, either may be listed first)
        assert min(abs(z - lam_ref[0]), abs(z - np.conj(lam_ref[0]))) < 1e-8 * max(1.0, abs(lam_ref[0])), \
            (n, z, lam_ref[:3])
