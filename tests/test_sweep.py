"""`petsccell sweep`: 2 ranks give the 1-rank table; a killed and resumed sweep gives the
table of an uninterrupted one; bad sweep input is one line."""
import csv
import os
import signal
import subprocess
import time

import pytest

from helpers import PETSCCELL, ROOT, clean_env, run_cli

ARGS = ["sweep", "-cell_N", "80", "-cell_t_final", "600", "-cell_output_dt", "50", "-cell_perturb_amp", "0.3",
        "-cell_sweep", "Adh0"]
NUMERIC = ["v_b", "v_b_direct", "Fc_rear", "Fc_tip", "csa_rear", "csa_tip", "t_end", "steps"]


def table(path):
    with open(os.path.join(path, "sweep.csv")) as fh:
        rows = list(csv.DictReader(fh))
    return rows


def same_tables(a, b, rtol=1e-10):
    assert len(a) == len(b)
    for ra, rb in zip(a, b):
        assert ra["status"] == rb["status"] == "ok"
        assert float(ra["Adh0"]) == float(rb["Adh0"])
        for k in NUMERIC:
            x, y = float(ra[k]), float(rb[k])
            assert abs(x - y) <= rtol * max(abs(x), 1e-30) + 1e-300, (k, x, y)


@pytest.mark.mpi
def test_sweep_two_ranks_equal_one(tmp_path):
    vals = ["-cell_sweep_values", "0.2,1,3,10"]
    r1 = run_cli(ARGS + vals + ["-cell_sweep_out", str(tmp_path / "one")])
    r2 = run_cli(ARGS + vals + ["-cell_sweep_out", str(tmp_path / "two")], n=2)
    assert r1.returncode == 0 and r2.returncode == 0, r2.stderr
    assert "2 group(s)" in r2.stdout
    a, b = table(tmp_path / "one"), table(tmp_path / "two")
    same_tables(a, b)
    assert abs(float(a[0]["v_b"])) > 1e-3                # the points really migrate
    assert os.path.getsize(tmp_path / "two" / "sweep.png") > 5000


def test_killed_and_resumed_sweep_gives_the_same_table(tmp_path):
    vals = ["-cell_sweep_values", "0.2,0.5,1,2,3,5"]
    ref = run_cli(ARGS + vals + ["-cell_sweep_out", str(tmp_path / "ref")])
    assert ref.returncode == 0, ref.stderr
    out = tmp_path / "killed"
    p = subprocess.Popen([PETSCCELL, *ARGS, *vals, "-cell_sweep_out", str(out)], cwd=ROOT, env=clean_env(),
                         stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    pts = out / "points"
    t0 = time.time()
    while time.time() - t0 < 120 and not (pts.exists() and any(f.endswith(".json") for f in os.listdir(pts))):
        time.sleep(0.02)
    p.send_signal(signal.SIGKILL)
    p.wait()
    done = sorted(f for f in os.listdir(pts) if f.endswith(".json"))
    assert 1 <= len(done) < 6                              # killed in the middle
    r = run_cli(ARGS + vals + ["-cell_sweep_out", str(out)])
    assert r.returncode == 0, r.stderr
    assert f"{len(done)} already done" in r.stdout
    same_tables(table(tmp_path / "ref"), table(out))


@pytest.mark.parametrize("args,msg", [
    (["-cell_sweep", "Adh0"], "exactly one of"),
    (["-cell_sweep", "Adhesion", "-cell_sweep_values", "1,2"], "not a real model parameter"),
    (["-cell_sweep", "Adh0", "-cell_sweep_values", "1,x"], "cannot read the sweep values"),
    (["-cell_sweep", "D_f", "-cell_sweep_values", "1,-2"], "must be > 0"),
])
def test_bad_sweep_input(args, msg, tmp_path):
    r = run_cli(["sweep", *args, "-cell_sweep_out", str(tmp_path / "s")])
    assert r.returncode == 2
    lines = [l for l in r.stderr.splitlines() if l.strip()]
    assert len(lines) == 1 and msg in lines[0], r.stderr
