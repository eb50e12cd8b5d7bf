"""The output-file policy, run identity, HDF5 checks and options files (petsccell.files,
params.read_options_file): in-process, no time integration."""
import json
import os
import socket
import time

import h5py
import numpy as np
import pytest

from petsccell import files, params
from petsccell.files import OutputError
from petsccell.params import ParamError


def h5(path, run_id=None, n=200, libver="latest"):
    with h5py.File(path, "w", libver=libver) as f:
        f.create_dataset("t", data=np.arange(n, dtype=float))
        f.create_dataset("fields/theta", data=np.random.default_rng(0).random((n, 64)))
        if run_id is not None:
            f.attrs["run_id"] = run_id
            f.attrs["petsccell_version"] = "test"
    return path


# ------------------------------------------------------------------ claim ----
def test_claim_keeps_foreign_files_and_replaces_the_same_run(tmp_path):
    new = tmp_path / "sub" / "new.h5"
    assert files.claim(str(new), "abc") is False and new.parent.is_dir()      # directories are made
    opts = tmp_path / "my.opts"
    opts.write_text("-cell_N 32\n")
    with pytest.raises(OutputError, match="not a petsccell output"):
        files.claim(str(opts), "abc")
    assert files.claim(str(opts), "abc", overwrite=True) is True
    mine = h5(tmp_path / "run.h5", run_id="abc")
    assert files.claim(str(mine), "abc") is True                             # the same run again
    with pytest.raises(OutputError, match="another petsccell run"):
        files.claim(str(mine), "xyz")
    old = h5(tmp_path / "old.h5", run_id="")
    with pytest.raises(OutputError, match="earlier version"):
        files.claim(str(old), "abc")
    # the restart source is never written over, not even with overwrite
    with pytest.raises(OutputError, match="restarts from"):
        files.claim(str(mine), "abc", overwrite=True, protect=[str(mine)])
    assert opts.read_text() == "-cell_N 32\n"


def test_tables_belong_to_their_run(tmp_path):
    csv_ = tmp_path / "c.csv"
    csv_.write_text("# petsccell convergence run abc: petsccell convergence ...\nseries,value\n")
    assert files.file_owner(str(csv_)) == (True, "abc") and files.claim(str(csv_), "abc") is True
    with pytest.raises(OutputError, match="another petsccell run"):
        files.claim(str(csv_), "xyz")
    paired = tmp_path / "b.csv"                       # a branch table: owned by b.h5 of the same stem
    paired.write_text("Adh0,v_b\n")
    h5(tmp_path / "b.h5", run_id="def")
    assert files.file_owner(str(paired)) == (True, "def")
    lone = tmp_path / "mine.csv"
    lone.write_text("a,b\n")
    with pytest.raises(OutputError, match="not a petsccell output"):
        files.claim(str(lone), "abc")


def test_claim_refuses_paths_that_cannot_be_written(tmp_path):
    (tmp_path / "plain").write_text("x")
    for path, msg in [(str(tmp_path), "is a directory"),
                      (str(tmp_path / "plain" / "x.h5"), "is a file, not a directory"),
                      ("/proc/self/x.h5", "cannot create files in '/proc/self'"),
                      ("/sys/x.h5", "cannot create files in '/sys'")]:
        with pytest.raises(OutputError, match=msg) as e:
            files.claim(path, "abc")
        assert "\n" not in str(e.value)


def test_png_figures_carry_their_run_id(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots()
    ax.plot([0, 1])
    png = tmp_path / "f.png"
    fig.savefig(png, metadata=files.png_metadata("abc", "run.h5"))
    plt.close(fig)
    assert files.file_owner(str(png)) == (True, "abc")
    assert files.claim(str(png), "abc") is True
    with pytest.raises(OutputError, match="another petsccell run"):
        files.claim(str(png), "xyz")
    other = tmp_path / "g.png"
    other.write_bytes(png.read_bytes()[:8] + b"\0\0\0\rIHDR" + b"\0" * 17)    # a PNG without our chunk
    assert files.file_owner(str(other)) == (False, "")


# ------------------------------------------------------------------- HDF5 ----
@pytest.mark.parametrize("libver", ["latest", "earliest"])       # superblock versions 3 and 0
def test_truncated_hdf5_is_refused_at_once(tmp_path, libver):
    full = h5(tmp_path / "full.h5", run_id="abc", libver=libver)
    assert files.check_hdf5(str(full)) == 0
    with files.open_run(str(full)) as f:
        assert len(f["t"]) == 200
    data = open(full, "rb").read()
    for cut in (len(data) // 2, len(data) - 1, 600):
        bad = tmp_path / f"cut{cut}.h5"
        bad.write_bytes(data[:cut])
        t0 = time.perf_counter()
        with pytest.raises(OutputError, match="truncated|superblock") as e:
            files.open_run(str(bad))
        assert time.perf_counter() - t0 < 1.0
        assert "\n" not in str(e.value)
    junk = tmp_path / "junk.h5"
    junk.write_text("not hdf5 at all\n" * 10)
    with pytest.raises(OutputError, match="not an HDF5 file"):
        files.check_hdf5(str(junk))


# --------------------------------------------------------------- identity ----
class Opts:
    def __init__(self, d):
        self.d = d

    def getAll(self):
        return dict(self.d)


def test_run_id_changes_with_everything_that_determines_the_result():
    P = params.build({"N": 64})
    base = Opts({"ts_type": "bdf", "ts_monitor": None, "cell_N": "64"})
    h = lambda P, o=base, **kw: files.config_hash(files.run_config(P, opts=o, **kw))
    ref = h(P)
    assert h(params.build({"N": 64})) == ref                                  # deterministic
    assert h(params.with_values(P, output="elsewhere.h5", progress=0.0, plot=True)) == ref
    assert h(P, Opts({"ts_type": "bdf", "cell_N": "64"})) == ref              # monitors do not count
    different = [params.with_values(P, Arp0=5.0), params.with_values(P, N=65),
                 params.build({"N": 64}, {"psi_form": "exp"}), params.build({"N": 64, "model": "full"}),
                 params.with_values(P, t_final=300.0), params.with_values(P, grade_r=4.0)]
    hashes = {h(Q) for Q in different}
    assert len(hashes) == len(different) and ref not in hashes
    assert h(P, Opts({"ts_type": "bdf", "ts_rtol": "1e-6"})) != ref            # a solver option counts
    assert files.run_config(P, opts=base)["petsc"] == {"ts_type": "bdf"}
    # a parameter added later is left out at its neutral value (the computation of before):
    # run files written before -cell_grade_r existed keep their identity
    assert "grade_r" not in files.run_config(P, opts=base)["params"]
    assert files.run_config(params.with_values(P, grade_r=4.0), opts=base)["params"]["grade_r"] == 4.0


# ---------------------------------------------------------- options files ----
@pytest.mark.parametrize("text,msg", [
    ("hello world garbage\n", "line 1: 'hello' is not an option"),
    ("-cell_N 32\n-cell_plot -cell_L 5\n", "line 2: two options on one line"),
    ("-ts_type bdf extra\n", "extra text 'extra'"),
    ("-options_file /nonexistent/x.opts\n", "cannot read options file '/nonexistent/x.opts'.*included from"),
    ("\x00\x01\x02", "not a text file"),
])
def test_bad_options_files_are_one_line(tmp_path, text, msg):
    p = tmp_path / "bad.opts"
    p.write_text(text)
    with pytest.raises(ParamError, match=msg) as e:
        params.read_options_file(str(p))
    assert "\n" not in str(e.value)


def test_options_files_read_like_petsc(tmp_path):
    inner = tmp_path / "inner.opts"
    inner.write_text("-cell_perturb_amp -0.1   # negative values are values\n-cell_psi_form \"exp\"\n")
    outer = tmp_path / "outer.opts"
    outer.write_text(f"alias -n -cell_N\n\t-cell_N 64\n-options_file {inner}\n-cell_plot\n")
    assert params.read_options_file(str(outer)) == {"cell_N": "64", "cell_perturb_amp": "-0.1",
                                                    "cell_psi_form": "exp", "cell_plot": None}
    P = params.from_tokens(["-cell_t_final", "5", "-options_file", str(outer), "-cell_N", "32"])
    assert (P.N, P.t_final, P.perturb_amp, P.plot) == (32, 5.0, -0.1, True)      # later tokens win
    assert params.from_tokens(["-cell_N", "32"], files=[str(outer)]).N == 32
    loop = tmp_path / "loop.opts"
    loop.write_text(f"-options_file {loop}\n")
    with pytest.raises(ParamError, match="includes itself"):
        params.read_options_file(str(loop))


# ------------------------------------------------------------------ locks ----
HOLD = """import fcntl, json, os, socket, sys, time
fd = os.open(sys.argv[1], os.O_RDWR | os.O_CREAT)
fcntl.flock(fd, fcntl.LOCK_EX)
os.write(fd, json.dumps({"pid": os.getpid(), "host": socket.gethostname(), "start": "then",
                         "command": "petsccell -cell_output x.h5"}).encode())
print("held", flush=True)
time.sleep(60)
"""


def _holder(lock_file):
    import subprocess
    import sys
    p = subprocess.Popen([sys.executable, "-c", HOLD, str(lock_file)], stdout=subprocess.PIPE, text=True)
    assert p.stdout.readline().strip() == "held"
    return p


def test_a_file_another_process_writes_is_refused_and_its_stale_lock_taken_over(tmp_path):
    out = tmp_path / "run.h5"
    h5(out, run_id="abc")
    before = out.read_bytes()
    p = _holder(files.lock_path(str(out)))
    try:
        # the same run id would be replaced -- but not while another process writes it
        with pytest.raises(OutputError, match=rf"is being written by another petsccell \(pid {p.pid} on ") as e:
            files.claim(str(out), "abc")
        assert "\n" not in str(e.value) and "wait for it to end" in str(e.value)
        with pytest.raises(OutputError, match="being written"):
            files.claim(str(out), "abc", overwrite=True)                   # not even with -cell_overwrite
        assert out.read_bytes() == before and not files.holds_lock(str(out))
    finally:
        p.kill()
        p.wait()
    # its writer is dead (killed: the lock file stays): taken over, with a note
    files.NOTES.clear()
    assert files.claim(str(out), "abc") is True and files.holds_lock(str(out))
    assert len(files.NOTES) == 1 and f"left by pid {p.pid} (no longer running)" in files.NOTES[0]
    rec = json.loads(open(files.lock_path(str(out))).read())
    assert rec["pid"] == os.getpid() and rec["host"] == socket.gethostname() and rec["start"] and "command" in rec
    assert files.claim(str(out), "abc") is True                            # this process again: fine
    files.release(str(out))
    assert not os.path.exists(files.lock_path(str(out)))                   # released: the lock file is gone


def test_a_lock_of_another_host_is_refused_and_a_refused_claim_keeps_no_lock(tmp_path):
    out = tmp_path / "run.h5"
    lp = files.lock_path(str(out))
    with open(lp, "w") as fh:
        json.dump({"pid": 1, "host": "elsewhere.example", "start": "then", "command": "petsccell ..."}, fh)
    with pytest.raises(OutputError, match=f"another host .*delete '{lp}'"):
        files.claim(str(out), "abc")
    os.remove(lp)
    opts = tmp_path / "my.opts"                     # refused by the policy: no lock is kept
    opts.write_text("-cell_N 32\n")
    with pytest.raises(OutputError, match="not a petsccell output"):
        files.claim(str(opts), "abc")
    assert not files.holds_lock(str(opts)) and not os.path.exists(files.lock_path(str(opts)))


def test_a_sweep_directory_has_one_writer(tmp_path):
    d = tmp_path / "sw"
    p = _holder(files.lock_path(str(d)))
    try:
        with pytest.raises(OutputError, match="-cell_sweep_out directory .* is being written by another petsccell"):
            files.claim_dir(str(d))
    finally:
        p.kill()
        p.wait()
    files.claim_dir(str(d))
    assert files.holds_lock(str(d))
    files.release(str(d))


# ------------------------------------------------- restart identity ----
def test_a_restart_is_named_by_its_source_content_and_record_not_its_path(tmp_path):
    import shutil
    src = tmp_path / "src.h5"
    h5(src, run_id="source-run", n=5)
    moved = tmp_path / "elsewhere" / "copy.h5"
    moved.parent.mkdir()
    shutil.copy(src, moved)
    cfg = lambda path, t=-1.0: files.run_config(params.build({"restart": str(path), "restart_time": t}),
                                                opts=Opts({}))
    a = cfg(src)
    assert a["params"]["restart"] == {"run_id": "source-run", "t": 4.0, "index": 4}
    assert str(src) not in json.dumps(a) and cfg(moved) == a                  # by content, not by path
    assert cfg(src, 2.0)["params"]["restart"] == {"run_id": "source-run", "t": 2.0, "index": 2}
    h5(src, run_id="another-run", n=5)                                        # the source replaced
    assert files.config_hash(cfg(src)) != files.config_hash(a)
    nid = tmp_path / "noid.h5"                                                # no run id: the record's data
    h5(nid, n=5)
    r = cfg(nid)["params"]["restart"]
    assert r["run_id"] == "" and len(r["record_sha256"]) == 20
    with h5py.File(nid, "a") as f:
        f["fields/theta"][4, 0] += 1.0
    assert cfg(nid)["params"]["restart"]["record_sha256"] != r["record_sha256"]


# ------------------------------------------------- figures and tables ----
@pytest.mark.parametrize("ext", [".pdf", ".svg", ".png"])
def test_every_figure_type_carries_its_run_id(tmp_path, ext):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    fig, ax = plt.subplots()
    ax.plot([0, 1])
    f = tmp_path / ("f" + ext)
    fig.savefig(f, metadata=files.figure_metadata("abc123", "run.h5", str(f)))
    plt.close(fig)
    assert files.file_owner(str(f)) == (True, "abc123")
    assert files.claim(str(f), "abc123", lock_it=False) is True                # the same plot again
    with pytest.raises(OutputError, match="another petsccell run"):
        files.claim(str(f), "xyz", lock_it=False)


def test_a_sweep_table_is_owned_by_its_sweep_run_id(tmp_path):
    t = tmp_path / "sweep.csv"
    t.write_text("index,Adh0,status,run_id,sweep_run_id\n0,1.0,ok,k1,sweepid\n")
    assert files.file_owner(str(t)) == (True, "sweepid")


def test_one_lock_whatever_name_the_file_is_written_by(tmp_path):
    real = tmp_path / "real.h5"
    h5(real, run_id="abc")
    link = tmp_path / "link.h5"
    link.symlink_to(real)
    assert files.lock_path(str(link)) == files.lock_path(str(real))
    p = _holder(files.lock_path(str(real)))
    try:
        with pytest.raises(OutputError, match="being written by another petsccell"):
            files.claim(str(link), "abc")
    finally:
        p.kill()
        p.wait()
