"""Restart is a continuation (issue 8, items 5-7): a run restarted from T/2 continues at the
restored time, with every global unknown, the step size and the protocol clock, and agrees
with the uninterrupted run; a file of another model or grid is refused; SIGTERM and Ctrl-C
write a final record, leave a file that opens normally, and exit 143/130."""
import json
import os
import signal
import subprocess
import time

import h5py
import numpy as np
import pytest

from helpers import PETSCCELL, ROOT, clean_env, run_cli
from petsccell.output import run_status

# simplified model, N = 32: polarizes within 10 min after the perturbation at t = 30
RUN = ["-cell_N", "32", "-cell_perturb_amp", "0.3", "-cell_perturb_time", "30", "-ts_max_time", "40",
       "-cell_output_dt", "2", "-cell_progress", "0", "-ts_rtol", "1e-6", "-ts_atol", "1e-6"]
TOL = 1e-6


@pytest.fixture(scope="module")
def full_run(tmp_path_factory):
    d = tmp_path_factory.mktemp("restart")
    out = d / "full.h5"
    r = run_cli(RUN + ["-cell_output", str(out)])
    assert r.returncode == 0, r.stderr
    assert r.stdout.count("perturbation of theta applied at t = 30 min") == 1
    ref = d / "ref.h5"                    # 10 x tighter: about the integration error of the run above
    r = run_cli(RUN + ["-ts_rtol", "1e-7", "-ts_atol", "1e-7", "-cell_output", str(ref)])
    assert r.returncode == 0, r.stderr
    return d, out, ref


def _compare(a, b):
    """max relative differences of v_b and theta at the output times of b (all in a)."""
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        ta, tb = fa["t"][:], fb["t"][:]
        i = np.searchsorted(ta, tb - 1e-9)
        np.testing.assert_allclose(ta[i], tb, rtol=0, atol=1e-9)
        va, vb = fa["globals/v_b"][:][i], fb["globals/v_b"][:]
        tha, thb = fa["fields/theta"][:][i], fb["fields/theta"][:]
        return tb, np.max(np.abs(va - vb)) / np.max(np.abs(va)), np.max(np.abs(tha - thb)) / np.max(tha)


# before the protocol, at its switch time, after it
@pytest.mark.parametrize("t_restart,fires", [(20, 1), (30, 1), (36, 0)])
def test_restart_continues_the_run(full_run, t_restart, fires):
    d, full, ref = full_run
    out = d / f"from{t_restart}.h5"
    r = run_cli(RUN + ["-cell_restart", str(full), "-cell_restart_time", str(t_restart), "-cell_output", str(out)])
    assert r.returncode == 0, r.stderr
    assert f"t = {t_restart} .. 40 min" in r.stdout
    # the protocol fires once, at its time (also when the restart starts on the switch), and
    # not again after it
    assert r.stdout.count("perturbation of theta applied at t = 30 min") == fires
    tb, dv, dth = _compare(full, out)
    assert tb[0] == t_restart and tb[-1] == 40.0
    # the step size is restored: the restart's first record holds the source's step at that
    # record (PETSc's initial step 1e-3 min otherwise)
    with h5py.File(full, "r") as fs, h5py.File(out, "r") as fo:
        i = int(np.argmin(np.abs(fs["t"][:] - t_restart)))
        assert fo["ts/dt"][0] == fs["ts/dt"][i] and fs["ts/dt"][i] != 1e-3
    with h5py.File(full, "r") as f:
        assert np.max(np.abs(f["globals/v_b"][:])) > 1e-3          # it really migrates after t = 30
    # the restart changes the result by less than the integration error of the run itself
    # (measured 2026-12-16, -ts_rtol = -ts_atol = 1e-6: restart - uninterrupted 3.8e-6, 4.3e-6,
    # 3.0e-5 in v_b for restarts at 20, 30, 36; uninterrupted - 100x tighter 1.7e-4 .. 3.3e-4; the
    # test compares with a 10x tighter run)
    _, err_v, err_th = _window_error(ref, full, t_restart)
    assert dv < 0.5 * err_v and dth < 0.5 * err_th, (dv, err_v, dth, err_th)


def _window_error(ref, run, t0):
    """(None, v_b, theta) relative differences of run and ref at the output times >= t0."""
    with h5py.File(ref, "r") as fa, h5py.File(run, "r") as fb:
        ta, tb = fa["t"][:], fb["t"][:]
        ia, ib = ta >= t0 - 1e-9, tb >= t0 - 1e-9
        va, vb = fa["globals/v_b"][:][ia], fb["globals/v_b"][:][ib]
        tha, thb = fa["fields/theta"][:][ia], fb["fields/theta"][:][ib]
        return None, np.max(np.abs(va - vb)) / np.max(np.abs(va)), np.max(np.abs(tha - thb)) / np.max(tha)


def test_restart_from_another_model_is_one_line(full_run):
    d, full, _ = full_run
    r = run_cli(["-cell_model", "full", "-cell_N", "32", "-cell_restart", str(full), "-cell_output",
                 str(d / "x.h5")])
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "model simplified in the file, full here" in lines[0], r.stderr
    assert not (d / "x.h5").exists()


@pytest.mark.parametrize("values,time,msg", [
    ({"N": 40}, -1.0, "-cell_N 32 in the file, 40 here"),
    ({"N": 32}, 7.5, "no record at t = 7.5 min"),
])
def test_restart_from_another_grid_or_time_is_refused(full_run, values, time, msg):
    from petsc4py import PETSc
    from petsccell import params
    from petsccell.dae import make
    from petsccell.output import read_record
    d, full, _ = full_run
    dae = make(params.build(values), PETSc.COMM_SELF)
    with pytest.raises(ValueError, match=msg.replace(".", r"\.")) as e:
        read_record(str(full), dae, time)
    assert "\n" not in str(e.value)


def test_restart_needs_a_final_time_after_the_record(full_run):
    from petsc4py import PETSc
    from petsccell import params
    from petsccell.run import Simulation
    d, full, _ = full_run
    sim = Simulation(params.build({"N": 32, "restart": str(full), "t_final": 40.0, "progress": 0.0}),
                     comm=PETSc.COMM_SELF)
    with pytest.raises(ValueError, match="not before the final time"):
        sim.run()


@pytest.mark.parametrize("sig,code", [(signal.SIGTERM, 143), (signal.SIGINT, 130)])
def test_signal_writes_a_final_record_and_the_file_opens_normally(tmp_path, sig, code):
    out = tmp_path / "s.h5"
    p = subprocess.Popen([PETSCCELL, "-cell_N", "50", "-cell_t_final", "5000", "-cell_output_dt", "0.01",
                          "-cell_output", str(out), "-cell_progress", "0"], cwd=ROOT, env=clean_env(),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while time.time() - t0 < 60 and "output:" not in (p.stdout.readline() or ""):
        pass
    time.sleep(0.5)                       # a few steps into the run
    p.send_signal(sig)
    stdout, stderr = p.communicate(timeout=60)
    assert p.returncode == code, stderr
    lines = [l for l in stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and f"stopped by {signal.Signals(sig).name} at t = " in lines[0]
    with h5py.File(out, "r") as f:        # no swmr=True needed: the file was closed
        status, reason, t_end = run_status(f)
        t = f["t"][:]
        assert status == "interrupted" and f["run/finished"][()] == 0 and signal.Signals(sig).name in reason
        assert len(t) >= 2 and t[-1] == pytest.approx(t_end) and np.all(np.diff(t) > 0)
        assert np.all(np.isfinite(f["fields/theta"][:]))


def test_a_restart_is_named_by_its_sources_content_not_its_path(tmp_path):
    """Item 2: replacing the source (another run under the same name) and repeating the
    restart gave the same run id, and the earlier continuation was silently replaced."""
    src, cont = tmp_path / "src.h5", tmp_path / "cont.h5"
    base = ["-cell_N", "16", "-cell_output_dt", "1", "-cell_progress", "0"]
    assert run_cli(base + ["-cell_t_final", "3", "-cell_output", str(src)]).returncode == 0
    restart = base + ["-cell_t_final", "5", "-cell_restart", str(src), "-cell_output", str(cont)]
    r = run_cli(restart)
    assert r.returncode == 0, r.stderr
    with h5py.File(src, "r") as f:
        src_id = f.attrs["run_id"]
    with h5py.File(cont, "r") as f:
        first, cfg = f.attrs["run_id"], json.loads(f.attrs["run_config"])
    assert cfg["params"]["restart"] == {"run_id": src_id, "t": 3.0, "index": 3}
    assert str(src) not in f"{cfg}"
    assert run_cli(restart).returncode == 0                     # the same restart again: replaced
    before = cont.read_bytes()
    # another run under the source's name
    assert run_cli(base + ["-cell_t_final", "3", "-cell_Adh0", "2", "-cell_overwrite",
                           "-cell_output", str(src)]).returncode == 0
    r = run_cli(restart)
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert r.returncode == 2 and len(lines) == 1 and "is an output of another petsccell run" in lines[0], r.stderr
    assert cont.read_bytes() == before                         # the earlier continuation is kept
    r = run_cli(restart + ["-cell_overwrite"])
    assert r.returncode == 0, r.stderr
    with h5py.File(cont, "r") as f:
        assert f.attrs["run_id"] != first


def test_a_second_signal_ends_the_run_at_once_and_the_file_still_opens(tmp_path):
    """The first signal asks for a stop after the current step; a second one ends the
    process at once (killed by that signal: no final record, the records flushed so far
    stay).  SIGINT then SIGTERM, sent together (two SIGINTs would merge into one pending
    signal); Python runs the SIGINT handler first."""
    from petsccell.files import open_run
    out = tmp_path / "s.h5"
    p = subprocess.Popen([PETSCCELL, "-cell_N", "50", "-cell_t_final", "5000", "-cell_output_dt", "0.01",
                          "-cell_output", str(out), "-cell_progress", "0"], cwd=ROOT, env=clean_env(),
                         stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while time.time() - t0 < 60 and "output:" not in (p.stdout.readline() or ""):
        pass
    n = 0
    while time.time() - t0 < 90 and n < 2:   # some records flushed
        time.sleep(0.2)
        try:
            with open_run(str(out)) as f:
                n = len(f["t"])
        except (OSError, KeyError, ValueError):
            pass
    p.send_signal(signal.SIGINT)
    p.send_signal(signal.SIGTERM)
    _, stderr = p.communicate(timeout=60)
    assert p.returncode == -signal.SIGTERM, (p.returncode, stderr)    # a shell shows 143
    assert "Traceback" not in stderr
    with open_run(str(out)) as f:         # SWMR: it opens like the file of a killed run
        t = f["t"][:]
        assert len(t) >= 2 and np.all(np.diff(t) > 0)
        assert run_status(f)[0] == "running"


def _under_mpiexec(tmp_path, name):
    out = tmp_path / f"{name}.h5"
    # Open MPI 4.1 on a signal to mpiexec: SIGCONT, odls_base_sigkill_timeout seconds (default 1),
    # SIGTERM, as long again, SIGKILL (docs/usage.md); 5 s for the ranks' clean stop on a loaded
    # machine (with the default 1 s the test failed once in the full suite: the ranks were killed)
    p = subprocess.Popen(["mpiexec", "--allow-run-as-root", "--oversubscribe", "--mca", "odls_base_sigkill_timeout",
                          "5", "-n", "2", PETSCCELL, "-cell_N", "50",
                          "-cell_t_final", "5000", "-cell_output_dt", "0.01", "-cell_progress", "0",
                          "-cell_output", str(out)], cwd=ROOT, env=clean_env(), stdout=subprocess.PIPE,
                         stderr=subprocess.PIPE, text=True)
    t0 = time.time()
    while time.time() - t0 < 90 and "output:" not in (p.stdout.readline() or ""):
        pass
    time.sleep(1.0)
    return p, out


@pytest.mark.mpi
@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signals_under_mpiexec(tmp_path, sig):
    """Item 9 (docs/usage.md): a signal to mpiexec (Ctrl-C in its terminal, a batch system's
    SIGTERM) reaches every rank as SIGTERM, and Open MPI's mpiexec then exits 1 whatever the
    ranks return; a signal to the rank processes gives mpiexec the ranks' 128 + signal."""
    p, out = _under_mpiexec(tmp_path, "to_mpiexec")
    p.send_signal(sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 1, err
    mine = [l for l in err.splitlines() if l.startswith("petsccell")]
    assert len(mine) == 1 and "stopped by SIGTERM at t = " in mine[0], err
    assert "(under mpiexec a Ctrl-C or SIGTERM sent to mpiexec reaches the ranks as SIGTERM, and mpiexec then " \
           "exits 1)" in mine[0], err
    with h5py.File(out, "r") as f:        # closed normally: the final record is written
        status, reason, t_end = run_status(f)
        assert status == "interrupted" and "SIGTERM" in reason and f["t"][-1] == pytest.approx(t_end)
    p, out = _under_mpiexec(tmp_path, "to_ranks")
    ranks = subprocess.run(["pgrep", "-P", str(p.pid)], capture_output=True, text=True).stdout.split()
    assert len(ranks) == 2
    for pid in ranks:
        os.kill(int(pid), sig)
    _, err = p.communicate(timeout=120)
    assert p.returncode == 128 + sig, err
    mine = [l for l in err.splitlines() if l.startswith("petsccell")]
    assert len(mine) == 1 and f"stopped by {signal.Signals(sig).name} at t = " in mine[0], err
    with h5py.File(out, "r") as f:
        assert run_status(f)[0] == "interrupted"
