"""The branch switch at angular mode n >= 2 (-cell_tw_mode; petsccell.travelling.mode_start,
WaveDAE(pin_mode=n), WaveSolver.solve_at_amplitude): the stationary non-circular states
that the n = 2 crossing of the radial branch starts, on the 2-D full model
(options/cell2d_full.opts) on 8 x 16 with the radial grading 64, the smallest grid on which
the circle loses stability through n = 2 first (m_f0 = 4.93 uM; n = 1 only near 5.5 uM).
docs/travelling.md, docs/cell2d.md ("The n = 2 branch")."""
import os
import sys

import h5py
import numpy as np
import pytest
from petsc4py import PETSc

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from helpers import ROOT, perturbed_wave_state, run_cli  # noqa: E402

from petsccell import keller_segel as ks  # noqa: E402
from petsccell import params, study  # noqa: E402
from petsccell.arraycore import ArrayDAE  # noqa: E402
from petsccell.cell2d_full import Cell2DFull  # noqa: E402
from petsccell.fdcheck import check_jacobian  # noqa: E402
from petsccell.polar import rotate_fields  # noqa: E402
from petsccell.rest2d import angular_rates  # noqa: E402
from petsccell.travelling import (WaveDAE, WaveSolver, branch_type, locate_crossing, mode_start,  # noqa: E402
                                  natural, shape_amplitude, transfer)

OPTS = os.path.join(ROOT, "options", "cell2d_full.opts")
GRID = ["-cell_Nr", "8", "-cell_Nphi", "16", "-cell_grade_r", "64"]
SHIFTS = (0.005, 6.0)       # the slow modes near 0 (~1e-3/min apart) converge from 0.005 (0.05: 2-3 of 14)


def full(m_f0):
    return Cell2DFull(study.config(OPTS, "-cell_m_f0", m_f0, *GRID, "-cell_noise_amp", 0).params())


@pytest.fixture(scope="module")
def branch():
    """The radial states at 4.8 and 5.1 uM, the n = 2 branch point between them and the
    stationary states at the amplitudes a, 2a, -a (a = 0.06 um, the default 1 % of the radius:
    the rate of the amplitude mode, ~ -3.5e-5 a/um per min, then lies outside the 1e-6/min
    window of the neutral modes)."""
    w = WaveDAE(full(4.8), PETSc.COMM_SELF)
    X = w.createGlobalVec()
    w.initial_state(X)
    w.set_targets(X)
    S = WaveSolver(w, param="m_f0")
    S.track_modes = (1, 2)
    S.eig_shifts = SHIFTS
    a_ = S.classify(S.solve(X))
    S.set_param(5.1)
    b_ = S.classify(S.solve(a_.X.copy()))
    lc, pc, vec, slope = locate_crossing(S, a_, b_, n=2)
    tm = S._transient_model()
    amp = 0.06
    SW, pts = mode_start(S.m.model, pc.X, S.m, tm, vec, lc, "m_f0", 2, [amp, 2 * amp, -amp])
    SW.eig_shifts = SHIFTS
    for q in pts:
        SW.classify(q)
    return dict(S=S, a=a_, b=b_, lc=lc, pc=pc, slope=slope, SW=SW, pts=pts, amp=amp)


def test_branch_point_is_the_mode_block_crossing(branch):
    """The n = 2 rate of the radial branch crosses zero between 4.8 and 5.1 uM (while n = 1
    stays stable); the independent dense n = 2 block of the array core (rest2d.angular_rates)
    gives the restricted Arnoldi's n = 2 rate at 4.8 uM to 1e-9/min, and at the located
    branch point a rightmost rate within the search's tolerance of 0 (1e-4 of the bracket's
    rates, ~4e-5/min)."""
    a, b, lc = branch["a"], branch["b"], branch["lc"]
    assert a.indicators["eig_n2"] < 0 < b.indicators["eig_n2"]
    assert a.indicators["eig_n1"] < 0 and b.indicators["eig_n1"] < 0
    assert 4.8 < lc < 5.1 and branch["slope"] > 0
    S = branch["S"]
    tm = S._transient_model()
    for p, lam in ((a, a.lam), (branch["pc"], lc)):
        tm.set_param("m_f0", lam)
        f, g = natural(tm, transfer(S.m, p.X, tm))
        arr = ArrayDAE(tm.model)
        r2 = max(z.real for z in angular_rates(arr, arr.pack(f, g), [2], k=2)[2])
        if p is a:
            assert abs(r2 - a.indicators["eig_n2"]) < 1e-9, (r2, a.indicators["eig_n2"])
        else:
            assert abs(r2) < 1e-4 * max(abs(a.indicators["eig_n2"]), abs(b.indicators["eig_n2"])), r2


def test_states_are_stationary_symmetric_and_not_circular(branch):
    """Every state of the mode-2 branch: V = 0 and omega = 0 to round-off (1e-14 um/min,
    the velocity scale is ~1), invariant under the rotation by pi (rotate_fields: every field
    to 1e-11 of its size), the amplitude held (cos 2 phi coefficient = a, sin = 0 to 1e-14),
    and elongated: R_max - R_min > |a| (about 1.85 |a|), along x for a > 0 (the flattening
    along x has the sign of a)."""
    SW = branch["SW"]
    ph = SW.m.phase()
    for q, a in zip(branch["pts"], (branch["amp"], 2 * branch["amp"], -branch["amp"])):
        f, g = natural(SW.m, q.X)
        assert abs(g["V_x"]) < 1e-14 and abs(g["V_y"]) < 1e-14 and abs(g["omega"]) < 1e-12, g
        assert q.value < 1e-14
        fr, gr = rotate_fields(SW.m.model.pg, f, g, np.pi, ph.vectors, ph.frame)
        for k in f:
            assert np.abs(fr[k] - f[k]).max() <= 1e-11 * np.abs(f[k]).max(), k
        c, s = shape_amplitude(SW.m, q.X, 2)
        assert c == pytest.approx(a, abs=1e-13) and abs(s) < 1e-14
        assert q.indicators["amp"] == pytest.approx(a, abs=1e-13)
        assert q.indicators["R_max"] - q.indicators["R_min"] > abs(a)
        assert np.sign(q.indicators["flattening"]) == np.sign(a)      # a > 0: elongated along x


def test_pitchfork_even_in_the_amplitude_and_supercritical(branch):
    """a and -a give the same m_f0 (to 1e-12 relative: the state at -a is the one at a
    rotated by pi/2, to 1e-9 of every field), m_f0 - m_f0_c has the sign of d rate/d m_f0
    at both (the states lie where the circle is unstable: supercritical), and the first
    states are stable with the rotation among their neutral modes (its small grid rate,
    +1e-7 .. +1e-6/min, is not counted: the rotation rule of a stationary state), the
    rightmost regular eigenvalue the n = 2 amplitude mode, negative (exchange of stability),
    the same at a and -a."""
    pts, lc = branch["pts"], branch["lc"]
    qa, q2a, qm = pts
    assert qm.lam == pytest.approx(qa.lam, rel=1e-12)
    assert 0 < qa.lam - lc < q2a.lam - lc
    SW = branch["SW"]
    ph = SW.m.phase()
    fa, ga = natural(SW.m, qa.X)
    fm, _ = natural(SW.m, qm.X)
    fr, _ = rotate_fields(SW.m.model.pg, fa, ga, 0.5 * np.pi, ph.vectors, ph.frame)
    for k in fa:
        assert np.abs(fr[k] - fm[k]).max() <= 1e-9 * np.abs(fa[k]).max(), k
    bt = branch_type(lc, branch["slope"], pts[:2], key="amp")
    assert bt["type"] == "supercritical"
    for q in pts:
        assert q.stable is True, (q.eigs, q.neutral)
        assert any(lab == "rotation" for lab, _ in q.neutral), q.neutral
        assert -1e-4 < q.eigs[0].real < 0 and q.parities[0] == 2, (q.eigs, q.parities)
    assert qm.eigs[0].real == pytest.approx(qa.eigs[0].real, rel=1e-6)
    assert q2a.eigs[0].real < qa.eigs[0].real


def test_pin_row_jacobian_against_fd():
    """The exact Jacobian of the extended system with the mode-2 pin row (the sin 2 phi
    coefficient of the edge in omega's row) against central differences, at a non-circular
    state of the Keller-Segel cell (5 x 10); the row depends on the edge S, not on V_y."""
    m = ks.KellerSegelCell(params.build({"model": "keller_segel", "Nr": 5, "Nphi": 10, "ks_P": 0.5, "ks_Z": 0.1,
                                         "ks_gamma": 0.05, "ks_frame_relax": 1.0, "ks_amp": 0.1, "ks_mode": 2}))
    w = WaveDAE(m, PETSc.COMM_SELF, pin_mode=2)
    assert w.rotation
    X, Xd = perturbed_wave_state(w, 5)
    A, D = check_jacobian(w, 0.0, X, Xd, 0.0)
    assert np.linalg.norm(A - D) / np.linalg.norm(D) < 1e-6
    io, iv = w.global_index("omega"), w.global_index("V_y")
    assert D[io, iv] == 0.0 and np.count_nonzero(A[io]) >= 9 and np.any(D[:, io] != 0.0)


CONT = ["continue", "-options_file", OPTS, *GRID, "-cell_m_f0", "4.8", "-cell_cont_param", "m_f0", "-cell_cont_to",
        "5.2", "-cell_cont_ds", "0.3", "-cell_cont_points", "3", "-cell_tw_mode", "2", "-cell_eig_shifts", "0.005,6"]


@pytest.fixture(scope="module")
def cli_run(tmp_path_factory):
    stem = str(tmp_path_factory.mktemp("mode2") / "m2")
    r = run_cli(CONT + ["-cell_cont_out", stem])
    return stem, r


def _csv(stem):
    rows = open(stem + ".csv").read().splitlines()
    return rows[0].split(","), [x.split(",") for x in rows[1:]]


def test_cli_continue_mode2_writes_the_branch(cli_run):
    """`petsccell continue -cell_tw_mode 2` on 8 x 16 grade 64: the n = 2 branch point,
    'pitchfork: supercritical', the rows 'mode2' in the CSV with the speed ~0, the amplitude
    and the n = 2 rate columns, the h5 branch 'mode2' with its states."""
    stem, r = cli_run
    assert r.returncode == 0, r.stdout + r.stderr
    assert "the n = 2 rate crosses zero" in r.stdout and "pitchfork: supercritical" in r.stdout, r.stdout
    rows = open(stem + ".csv").read().splitlines()
    head = rows[0].split(",")
    assert head[:4] == ["branch", "m_f0", "speed", "stable"] and "amp" in head and "eig_n2" in head
    mode = [x.split(",") for x in rows if x.startswith("mode2,")]
    assert len(mode) >= 3
    for x in mode:
        assert abs(float(x[2])) < 1e-12 and float(x[head.index("amp")]) > 0
    with h5py.File(stem + ".h5", "r") as f:
        assert f.attrs["type"] == "supercritical" and f.attrs["tw_mode"] == 2
        assert 4.9 < f.attrs["lam_c"] < 5.0
        assert "fields" in f["mode2/states/0"] and np.all(np.diff(f["mode2/amp"][()]) > 0)
    assert os.path.getsize(stem + ".png") > 10000


@pytest.mark.mpi
def test_cli_continue_mode2_two_ranks_equal_one(cli_run, tmp_path):
    """The same `continue -cell_tw_mode 2` on 2 ranks (the pin and amplitude rows summed over
    the ranks, the turned critical mode scattered): every point's parameter, amplitude, R
    range and rightmost eigenvalue equal to 1e-9 relative."""
    stem1, r1 = cli_run
    assert r1.returncode == 0, r1.stdout + r1.stderr
    stem2 = str(tmp_path / "m2")
    r = run_cli(CONT + ["-cell_cont_out", stem2], n=2)
    assert r.returncode == 0, r.stdout + r.stderr
    (h, a), (_, b) = _csv(stem1), _csv(stem2)
    assert len(a) == len(b) and [x[0] for x in a] == [x[0] for x in b]
    for c in ("m_f0", "amp", "R_min", "R_max", "eig_re", "eig_n2"):
        k = h.index(c)
        for x, y in zip(a, b):
            u, v = float(x[k]), float(y[k])
            assert (np.isnan(u) and np.isnan(v)) or abs(u - v) <= 1e-9 * max(abs(u), 1e-300), (c, u, v)


def test_cli_a_hopf_crossing_starts_no_stationary_branch(tmp_path):
    """The Keller-Segel cell's n = 2 rate crosses zero as a complex pair (P = 1.18 on 8 x 16,
    -7.6e-5 - 1.26i at the crossing): continue says so and writes the radial branch only."""
    stem = str(tmp_path / "ks")
    r = run_cli(["continue", "-options_file", os.path.join(ROOT, "options", "keller_segel.opts"), "-cell_Nr", "8",
                 "-cell_Nphi", "16", "-cell_ks_P", "1.0", "-cell_cont_param", "ks_P", "-cell_cont_to", "1.5",
                 "-cell_cont_ds", "0.2", "-cell_cont_points", "6", "-cell_tw_mode", "2", "-cell_cont_out", stem])
    assert r.returncode == 0, r.stdout + r.stderr
    assert "crosses zero as a complex pair" in r.stdout and "Hopf" in r.stdout, r.stdout
    rows = open(stem + ".csv").read().splitlines()
    assert any(x.startswith("radial,") for x in rows) and not any(x.startswith("mode2,") for x in rows)


@pytest.mark.parametrize("args, msg", [
    (["continue", "-options_file", OPTS, "-cell_tw_mode", "0", "-cell_cont_param", "m_f0", "-cell_cont_to", "5"],
     "-cell_tw_mode"),
    (["continue", "-options_file", OPTS, *GRID, "-cell_tw_mode", "8", "-cell_cont_param", "m_f0",
      "-cell_cont_to", "5"], "Nphi/2"),
    (["solve", "-options_file", OPTS, *GRID, "-cell_tw_mode", "2"], "-cell_tw_mode 2"),
    (["continue", "-options_file", os.path.join(ROOT, "options", "full.opts"), "-cell_tw_mode", "2",
      "-cell_cont_param", "Adh0", "-cell_cont_to", "3"], "1-D"),
])
def test_bad_tw_mode_exit_2(args, msg):
    r = run_cli(args)
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and msg in lines[0] and "Traceback" not in r.stderr, r.stderr
