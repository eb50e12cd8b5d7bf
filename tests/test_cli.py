"""The command line: bad input gets one line and a non-zero exit; the output contract; -help;
a killed run keeps its records; two ranks give the one-rank result."""
import os
import signal
import subprocess
import time

import h5py
import numpy as np
import pytest

from helpers import PETSCCELL, ROOT, clean_env, run_cli

BAD = [
    (["-cell_D_f", "-0.5"], "must be > 0"),
    (["-cell_k_on", "-1"], "must be >= 0"),
    (["-cell_L", "0"], "must be > 0"),
    (["-cell_theta_in", "1.5"], "(0, 1)"),
    (["-cell_N", "4"], "at least 8 cells"),
    (["-cell_Adh00", "3"], "unknown option -cell_Adh00"),
    (["-cell_psi_form", "cubic"], "not one of"),
    (["-cell_Adh0", "three"], "not a number"),
    (["-options_file", "options/does_not_exist.opts"], "cannot read options file"),
    (["-cell_R_scale", "printed"], "no stable zero"),
    (["frobnicate"], "unknown command"),
]


@pytest.mark.parametrize("args,msg", BAD)
def test_bad_input_one_line_nonzero_exit(args, msg, tmp_path):
    r = run_cli(args + ["-cell_output", str(tmp_path / "x.h5"), "-cell_t_final", "1"])
    assert r.returncode == 2, r.stderr
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1, r.stderr
    assert msg in lines[0] and lines[0].startswith("petsccell: error:")
    assert "Traceback" not in r.stdout + r.stderr


def test_options_file_run_and_output_contract(tmp_path):
    opts = tmp_path / "short.opts"
    opts.write_text("-cell_N 32\n-cell_t_final 12\n-cell_output_dt 3\n-cell_psi_form hill\n-cell_output_project\n")
    out = tmp_path / "short.h5"
    r = run_cli(["-options_file", str(opts), "-cell_output", str(out), "-cell_plot"])
    assert r.returncode == 0, r.stderr
    assert "final v_b" in r.stdout and "Newton its" in r.stdout
    with h5py.File(out, "r") as f:
        n = len(f["t"])
        np.testing.assert_allclose(f["t"][:], [0, 3, 6, 9, 12])
        assert f["v_b"].shape == (n,) and f["x"].shape == (32,) and f["x_faces"].shape == (33,)
        for k in ("theta", "c_f", "c_a", "c_s", "c_sa"):
            assert f["fields/" + k].shape == (n, 32)
        assert f["fields/v"].shape == (n, 33) and f["force/F"].shape == (n, 33)
        assert f["fields/theta"].attrs["unit"] == "1" and f["v_b"].attrs["unit"] == "um/min"
        assert f.attrs["param:N"] == 32 and f.attrs["param:Adh0"] == 3.0
        assert f.attrs["reading:psi_form"] == "hill" and f.attrs["petsc_version"] == "3.26.1"
        assert "short.opts" in f.attrs["command_line"]
        assert f["run/finished"][()] == 1
        names = eval(f["run/stats"].attrs["names"])
        stats = dict(zip(names, f["run/stats"][:]))
        assert stats["steps"] > 0 and stats["newton_its"] >= stats["steps"]
        # traction integrates to zero: the force balance is the v_b equation
        w = np.full(33, 1.0 / 32 * 10)
        w[[0, -1]] /= 2
        F = f["force/F"][:]
        assert np.max(np.abs(F @ w)) <= 1e-9 * np.max(np.abs(F) @ w)
    assert os.path.getsize(tmp_path / "short.png") > 10000


def test_help_lists_cell_options():
    r = run_cli(["-help"])
    assert r.returncode == 0
    for opt in ("-cell_Adh0", "-cell_k_on", "-cell_pi0_f", "-cell_kappa_Gamma", "-cell_tau0", "-cell_L",
                "-cell_R_scale", "-cell_psi_form", "-ts_type"):
        assert opt in r.stdout, opt
    assert "[1/(min uM)]" in r.stdout


def test_killed_run_keeps_its_records(tmp_path):
    out = tmp_path / "killed.h5"
    p = subprocess.Popen([PETSCCELL, "-cell_N", "200", "-cell_t_final", "1e6", "-cell_output_dt", "0.01",
                          "-cell_psi_form", "hill", "-cell_output", str(out), "-cell_progress", "0"],
                         cwd=ROOT, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=clean_env())
    try:
        n, t0 = 0, time.time()
        while time.time() - t0 < 60:
            time.sleep(0.5)
            if out.exists():
                try:
                    with h5py.File(out, "r", swmr=True) as f:
                        n = len(f["t"])
                except OSError:
                    continue
                if n >= 20:
                    break
        assert n >= 20
    finally:
        p.send_signal(signal.SIGKILL)
        p.wait()
    with h5py.File(out, "r", swmr=True) as f:
        t = f["t"][:]
        m = len(t)
        assert m >= n and np.all(np.diff(t) > 0)
        assert f["fields/theta"].shape[0] >= m and np.all(np.isfinite(f["fields/theta"][:m]))
        assert f["run/finished"][()] == 0


@pytest.mark.mpi
def test_two_ranks_equal_one(tmp_path):
    # frequent progress lines: the progress decision must be collective (it broadcasts v_b)
    args = ["-cell_N", "80", "-cell_t_final", "300", "-cell_output_dt", "10", "-cell_perturb_amp", "0.3",
            "-cell_psi_form", "hill", "-cell_progress", "0.001"]
    r1 = run_cli(args + ["-cell_output", str(tmp_path / "one.h5")])
    r2 = run_cli(args + ["-cell_output", str(tmp_path / "two.h5")], n=2)
    assert r1.returncode == 0 and r2.returncode == 0, r2.stderr
    with h5py.File(tmp_path / "one.h5") as a, h5py.File(tmp_path / "two.h5") as b:
        assert b.attrs["mpi_size"] == 2
        va, vb = a["v_b"][:], b["v_b"][:]
        assert len(va) == len(vb) == 31
        assert np.max(np.abs(va)) > 1e-5
        assert np.max(np.abs(va - vb)) <= 1e-10 * np.max(np.abs(va))
        for k in ("theta", "c_sa", "v"):
            x, y = a["fields/" + k][:], b["fields/" + k][:]
            assert np.max(np.abs(x - y)) <= 1e-10 * np.max(np.abs(x))
