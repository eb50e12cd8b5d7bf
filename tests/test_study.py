"""The study helpers of runs/ and benchmarks/ (petsccell.study), each on a tiny run or on
data with a known answer."""
import json
import math
import os
from types import SimpleNamespace

import h5py
import numpy as np
import pytest
from petsc4py import PETSc

from helpers import run_cli
from petsccell import params, study

TINY = ("-cell_N", "30", "-cell_t_final", "40", "-cell_output_dt", "10", "-cell_progress", "0")


@pytest.fixture(scope="module")
def cfg():
    return study.config("options/simplified.opts", *TINY)


@pytest.fixture(scope="module")
def result(cfg):
    return study.run(cfg)


# ------------------------------------------------------------------ the programs ----
def _fake_program(path, text):
    path.write_text("#!/bin/sh\n" + text)
    path.chmod(0o755)
    return str(path)


def test_program_is_this_environments_and_else_the_one_on_path(tmp_path, monkeypatch):
    import sys
    here = os.path.join(os.path.dirname(sys.executable), "petsccell")
    assert study.program() == here and os.access(here, os.X_OK)
    assert study.shown(here) == ".venv/bin/petsccell" or not here.startswith(study.ROOT)
    assert study.config("options/simplified.opts").command().split()[0] == study.shown(here)
    bindir = tmp_path / "bin"                  # an interpreter without a petsccell beside it
    bindir.mkdir()
    other = _fake_program(bindir / "petsccell", "exit 0\n")
    monkeypatch.setattr(sys, "executable", str(tmp_path / "python"))
    monkeypatch.setenv("PATH", str(bindir))
    assert study.program() == other and study.shown(other) == "petsccell"
    monkeypatch.setenv("PATH", str(tmp_path / "nowhere"))
    assert study.shown(other) == other


@pytest.mark.parametrize("version,root,flags", [
    ("mpiexec (OpenRTE) 4.1.4\n\nReport bugs to http://www.open-mpi.org/community/help/", 0,
     ["--allow-run-as-root", "--oversubscribe"]),
    ("mpiexec (OpenRTE) 4.1.4", 1000, ["--oversubscribe"]),
    ("HYDRA build details:\n    Version: 4.1.2", 0, []),                 # MPICH takes neither flag
])
def test_mpiexec_flags_follow_the_launcher_and_the_user(version, root, flags, tmp_path, monkeypatch):
    import sys
    bindir = tmp_path / "bin"
    bindir.mkdir()
    exe = _fake_program(bindir / "mpiexec", f"cat <<'END'\n{version}\nEND\n")
    monkeypatch.setattr(sys, "executable", str(tmp_path / "python"))
    monkeypatch.setenv("PATH", os.pathsep.join([str(bindir), "/usr/bin", "/bin"]))      # ours first
    monkeypatch.setattr(os, "geteuid", lambda: root)
    study.mpiexec.cache_clear()
    try:
        assert study.mpiexec() == [exe, *flags]
    finally:
        study.mpiexec.cache_clear()


# ---------------------------------------------------------------- configurations ----
def test_config_reads_the_file_then_the_tokens(cfg):
    P = cfg.params()
    assert (P.model, P.N, P.t_final, P.perturb_amp) == ("simplified", 30, 40.0, 0.05)   # 0.05 from the file
    assert cfg.petsc_options() == {"ts_type": "bdf", "ts_adapt_type": "basic"}
    assert cfg.plus("-cell_N", "40").params().N == 40                                   # later tokens win


def test_config_key_is_the_computation_not_the_output(cfg):
    k = cfg.key()
    assert cfg.plus("-cell_progress", "5", "-cell_output", "/tmp/other.h5").key() == k
    assert cfg.plus("-cell_Adh0", "3.0000001").key() != k
    assert cfg.plus(petsc={"ts_rtol": "1e-5"}).key() != k
    # the printed command is the same configuration
    toks = cfg.command("/tmp/x.h5").split()[1:]
    i = toks.index("-options_file")
    again = study.config(toks[i + 1], *(toks[:i] + toks[i + 2:]))
    assert again.key() == k and again.params().output == "/tmp/x.h5"


@pytest.mark.parametrize("x", [0.1 + 0.2, 1e-8, 20000.0, 3.0, 1 / 3])
def test_tokens_are_exact(x):
    assert float(study.token(x)) == x
    P = study.config(None, *study.tokens({"Adh0": x, "N": 40}, {"kappa": "table"})).params()   # back through params
    assert (P.Adh0, P.N, P.readings["kappa"], P.kappa) == (x, 40, "table", 0.5)


def test_petsc_options_are_restored():
    o = PETSc.Options()
    before = o.getString("ts_rtol", None)              # the tests' own 1e-4 (conftest): put back after
    o.setValue("-ts_rtol", "1e-3")
    try:
        with study.petsc_options("options/simplified.opts", {"ts_rtol": "1e-6", "snes_max_it": 7}):
            assert o.getString("ts_type") == "bdf" and o.getString("ts_rtol") == "1e-6"
            assert o.getInt("snes_max_it") == 7 and not o.hasName("cell_N")
        assert not o.hasName("ts_type") and not o.hasName("snes_max_it")
        assert o.getString("ts_rtol") == "1e-3"
    finally:
        if before is None:
            o.delValue("-ts_rtol")
        else:
            o.setValue("-ts_rtol", before)


# -------------------------------------------------------------------------- runs ----
def test_run_in_memory_is_the_clis_run_and_is_memoized(cfg, result, tmp_path):
    st = result.stats
    assert st["final_t"] == pytest.approx(40.0) and st["steps"] > 0 and result.error is None
    assert np.allclose(result.t, np.arange(0.0, 40.1, 10.0))
    # the run in this process is the CLI's run of the printed command (another process, its
    # own options parsing and output): the same records of v_b and the same step count
    r = run_cli(cfg.command(str(tmp_path / "cli.h5")).split()[1:])      # with the tests' TS tolerances
    assert r.returncode == 0, r.stderr
    cli = study.read_run(str(tmp_path / "cli.h5"))
    assert np.allclose(cli["v_b"], result.head, rtol=1e-12, atol=1e-16) and abs(result.head[0]) > 1e-4
    assert cli.stats["steps"] == st["steps"] and result.final == pytest.approx(cli["v_b"][-1], rel=1e-12)
    assert study.run(cfg) is result                                    # same configuration: no new run
    assert study.run(cfg.plus("-cell_progress", "3")) is result
    other = study.run(cfg.plus("-cell_perturb_amp", "0.1"))
    assert other is not result and abs(other.head[0]) > 1.5 * abs(result.head[0])


def test_run_reports_bad_input_without_raising():
    bad = study.config(None, "-cell_model", "simplified", "-cell_N", "20", "-cell_R_scale", "printed")
    r = study.run(bad, check=False)
    assert r.stats is None and "no stable zero" in r.error
    with pytest.raises(ValueError):
        study.run(bad)


def test_run_file_reuses_a_file_of_the_same_configuration(cfg, tmp_path):
    path = str(tmp_path / "a.h5")
    p, r = study.run_file(cfg, path)
    assert p == path and r is not None and study.file_key(path) == cfg.key()
    mtime = os.stat(path).st_mtime_ns
    assert study.run_file(cfg, path) == (path, None) and os.stat(path).st_mtime_ns == mtime
    _, r2 = study.run_file(cfg.plus("-cell_t_final", "20"), path)      # another configuration: re-run
    assert r2 is not None and study.read_run(path).t[-1] == pytest.approx(20.0)
    _, r3 = study.run_file(cfg.plus("-cell_t_final", "20"), path, refresh=True)
    assert r3 is not None


def test_a_restart_is_part_of_the_key(cfg, tmp_path):
    a, b = str(tmp_path / "a.h5"), str(tmp_path / "b.h5")
    study.run_file(cfg, a)
    study.run_file(cfg.plus("-cell_Adh0", "2"), b)
    ka = cfg.plus("-cell_restart", a).key()
    assert ka != cfg.plus("-cell_restart", b).key()
    study.run_file(cfg.plus("-cell_Adh0", "2.5"), a)                    # the restart file changes
    assert cfg.plus("-cell_restart", a).key() != ka


# ---------------------------------------------------------------------- run files ----
def test_read_run_gives_the_records_and_stats(cfg, result, tmp_path):
    path, r = study.run_file(cfg, str(tmp_path / "r.h5"))
    d = study.read_run(path)
    assert d.finished and np.allclose(d.t, result.t)
    assert np.allclose(d["v_b"], result.head, rtol=0, atol=1e-15)       # same records as in memory
    assert np.array_equal(d["v_b"], d.series["globals/v_b"])
    assert d.fields["theta"].shape == (30,) and d.fields["v"].shape == (31,)
    assert d.coords["x"][0] == pytest.approx(0.5 * d.params["L"] / 30)
    f, g = r.arrays()
    assert np.allclose(d.fields["theta"], f["theta"], rtol=1e-14)
    assert d.stats["steps"] == r.stats["steps"] and d.stats["newton_its"] == r.stats["newton_its"]
    f0, _ = result.dae.model.initial_fields()                           # record 0 is the initial state
    assert np.allclose(d.field("theta", 0), f0["theta"], rtol=1e-14) and d.field("theta", 0).shape == (30,)
    assert np.array_equal(d.field("theta", -1), d.fields["theta"])      # the last record, read both ways
    assert np.max(np.abs(d.field("theta", 2) - f0["theta"])) > 1e-6    # and the records differ
    with pytest.raises(KeyError):
        d["no_such_series"]


def test_read_stats_parses_names_as_json_not_python(tmp_path):
    p = str(tmp_path / "s.h5")
    with h5py.File(p, "w") as f:
        ds = f.create_dataset("run/stats", data=np.array([3.0, 4.5]))
        ds.attrs["names"] = json.dumps(["steps", "wall_time"])
    assert study.read_stats(p) == {"steps": 3.0, "wall_time": 4.5}
    with h5py.File(p, "a") as f:
        f["run/stats"].attrs["names"] = "['steps'] + ['wall' + '_time']"     # an expression: eval would accept it
    with pytest.raises(json.JSONDecodeError):
        study.read_stats(p)


# ---------------------------------------------------------- steady states, branches ----
def test_steady_from_a_run_and_from_its_file_agree(cfg, result, tmp_path):
    path, _ = study.run_file(cfg, str(tmp_path / "s.h5"))
    S1, p1 = study.steady(result, classify=False)
    S2, p2 = study.steady(path, cfg.params(), classify=True)
    F = p1.X.duplicate()
    S1.residual(p1.X, F)
    assert F.norm(PETSc.NormType.INFINITY) < 1e-9
    assert p1.value == pytest.approx(p2.value, abs=1e-12) and abs(p1.value) < 1e-6   # N = 30: homogeneous
    assert p2.stable is True and np.all(p2.eigs.real < 0) and p1.stable is None


def test_branch_is_in_branch_order_and_polish_lands_on_the_value(result):
    start = lambda: study.steady(result, param="Adh0", classify=False)      # noqa: E731
    pts, folds = study.branch(start, 2.0, 4.0, ds=0.1, ds_max=0.3, max_points=30)
    lam = np.array([q.lam for q in pts])
    assert folds == [] and np.all(np.diff(lam) > 0)                        # no fold on the homogeneous branch
    assert lam[0] <= 2.0 and lam[-1] >= 4.0 and np.any(np.isclose(lam, 3.0))
    S, p = start()
    q = study.polish(S, p, 3.5, classify=False)
    assert q.lam == 3.5 and S.newton(q.X.copy()) == 0
    rows = [study.point_row(x, "Adh0", ("csa_rear",)) for x in pts]
    assert rows[0][0] == lam[0] and rows[0][1] == pts[0].value and len(rows[0]) == 7


def test_crossing_and_leading():
    assert study.crossing([1, 2, 3], [1.0, -1.0, -3.0]) == pytest.approx(1.5)
    assert study.crossing([1, 10], [1.0, -1.0], log=True) == pytest.approx(math.sqrt(10))
    assert study.crossing([1, 2, 3, 4], [np.nan, -2.0, -1.0, 1.0]) == pytest.approx(3.5)
    assert study.crossing([1, 2], [1.0, 2.0]) is None
    pts = [SimpleNamespace(eigs=np.array([0.3, -0.1 + 1j]), parities=["even", "odd"]),
           SimpleNamespace(eigs=np.array([0.2]), parities=["even"])]
    assert study.leading(pts)[0] == 0.3 and study.leading(pts, "odd")[0] == -0.1
    assert np.isnan(study.leading(pts, "odd")[1])


# ------------------------------------------------------------------------- numbers ----
def test_peaks_counts_prominent_maxima_and_their_widths():
    x = np.arange(200.0)
    two = np.exp(-0.5 * ((x - 60) / 4) ** 2) + np.exp(-0.5 * ((x - 140) / 8) ** 2)
    n, w = study.peaks(two + 0.05 * np.exp(-0.5 * ((x - 100) / 2) ** 2))     # a 5 % bump is not a peak
    assert n == 2
    assert w == pytest.approx(np.median([2.355 * 4, 2.355 * 8]), abs=1.5)   # FWHM = 2.355 sigma, in cells
    assert study.peaks(np.full(50, 0.07)) == (0, pytest.approx(np.nan, nan_ok=True))
    n, w = study.peaks(np.linspace(0, 1, 50))                               # the maximum is the last cell
    assert n == 1 and np.isnan(w)


def test_series_indicators():
    t = np.linspace(0, 100, 1001)
    v = 1 - np.exp(-t / 5)
    s = study.series_indicators(t, v)
    assert s["n_extrema"] == 0 and s["late_change"] < 1e-5
    assert s["t_settle"] == pytest.approx(5 * math.log(100), abs=0.11)     # within 1 % after 5 ln 100
    osc = np.exp(-t / 50) * np.cos(2 * np.pi * t / 10)
    assert study.series_indicators(t, osc)["n_extrema"] == 19


def test_growth_rates():
    t = np.linspace(0, 600, 1201)
    assert study.log_growth(t, 1e-6 * np.exp(0.01 * t), 200.0) == pytest.approx(0.01, rel=1e-9)
    amp, rate = study.amplitude_growth(t, 1e-8 * np.exp(5e-3 * t) * np.sin(2 * np.pi * t / 12.5), 600.0)
    assert len(amp) == 6 and rate == pytest.approx(5e-3, rel=0.05)


def test_observed_orders_of_a_second_order_sequence():
    Ns = np.array([50, 100, 200, 400, 800])
    d, p = study.observed_orders(1.0 + 3.0 / Ns ** 2)
    assert np.isnan(p[0]) and np.allclose(p[1:], 2.0) and d[0] == pytest.approx(3 / 100**2 - 3 / 50**2)


def test_orient_puts_the_front_on_the_right():
    L, N = 10.0, 5
    x, xf = (np.arange(N) + 0.5) * L / N, np.arange(N + 1) * L / N
    f = {"c_sa": np.arange(N, dtype=float), "v": np.linspace(-1, 1, N + 1) ** 3}
    F = np.arange(N + 1, dtype=float)
    assert study.orient(f, F, +0.1, x, xf, L)[2]["c_sa"] is f["c_sa"]
    x2, xf2, g, F2 = study.orient(f, F, -0.1, x, xf, L)
    assert np.allclose(x2, x) and np.allclose(xf2, xf)
    assert np.array_equal(g["c_sa"], f["c_sa"][::-1]) and np.array_equal(g["v"], -f["v"][::-1])
    assert np.array_equal(F2, -F[::-1])
    assert study.front_rear(-0.1) == ("left", "right") and study.front_rear(0.0) == ("right", "left")


def test_field_of_and_field_shares(result):
    m = result.dae
    perm = m.layout.natural_permutation()
    theta = perm[np.arange(30) * m.dof + m.fidx["theta"]]                   # theta at every cell
    assert study.field_of(m, theta) == ["theta"] * 30
    assert study.field_of(m, [m.global_index("v_b")]) == ["v_b"]
    csa = perm[np.arange(30) * m.dof + m.fidx["c_sa"]]
    idx = np.concatenate([theta, csa])
    sc = m.field_scales()
    vec = np.concatenate([np.full(30, 1.0 * sc["theta"]), np.full(30, 3.0 * sc["c_sa"])])   # 1 : 9 in scaled units
    sh = study.field_shares(m, idx, vec)
    assert sh == pytest.approx({"theta": 0.1, "c_sa": 0.9})


def test_seed_mode_scales_by_the_field_scales(result):
    m, X = result.dae, result.X
    perm = m.layout.natural_permutation()
    idx = perm[np.arange(30) * m.dof + m.fidx["c_sa"]]
    mode = np.sin(np.arange(30.0))
    Y = study.seed_mode(m, X, mode, 1e-3, index=idx, consistent=False)
    sc = m.field_scales()["c_sa"]
    d = (Y.getArray(readonly=True) - X.getArray(readonly=True))
    assert np.max(np.abs(d[idx])) / sc == pytest.approx(1e-3, rel=1e-12)
    assert np.count_nonzero(d) == np.count_nonzero(mode)
    vec = m.createGlobalVec()
    vec.getArray()[idx] = mode
    Z = study.seed_mode(m, X, vec, 1e-3, consistent=False)
    assert np.allclose(Z.getArray(readonly=True), Y.getArray(readonly=True), rtol=0, atol=1e-12 * sc)


# -------------------------------------------------------------------------- tables ----
def test_tables_and_report(tmp_path):
    assert study.fmt(None) == study.fmt(float("nan")) == "–" and study.fmt(-0.0181489) == "-1.8149e-02"
    assert study.md_table(["a", "b"], [[1, "x"]]).splitlines() == ["| a | b |", "|---|---|", "| 1 | x |"]
    p = str(tmp_path / "sub" / "t.csv")
    study.write_csv(p, ["a", "b"], [[1, 2.5]])
    assert open(p).read().splitlines() == ["a,b", "1,2.5"]
    rep = study.Report(echo=False)
    rep("# title")
    rep.table(["k"], [["v"]])
    rep.save(str(tmp_path / "r.md"))
    assert open(tmp_path / "r.md").read() == "# title\n| k |\n|---|\n| v |\n"
    t = study.title("a study", ".venv/bin/python runs/x.py --N 4")
    assert t.startswith("# a study — ") and "PETSc 3." in t and "`.venv/bin/python runs/x.py --N 4`" in t


def test_benchmark_header_names_the_machine_it_ran_on(monkeypatch):
    monkeypatch.setattr(study, "machine", lambda: ("Linux bigbox 6.1 x86_64 GNU/Linux", "64"))
    monkeypatch.setattr(study, "load", lambda: "0.50 0.40 0.30")
    h = study.header("a benchmark", ".venv/bin/python benchmarks/x.py")
    assert "machine `Linux bigbox 6.1 x86_64 GNU/Linux`, nproc = 64" in h and "load average at start 0.50" in h
    assert "2-core" not in h and f"PETSc {study.petsc_version()}" in h


def test_savefig_writes_the_figure_and_closes_it(tmp_path):
    plt = study.pyplot()
    fig, ax = plt.subplots(1, 2, figsize=(6.0, 2.5))
    ax[0].plot([0, 1], [1, 0])
    n = len(plt.get_fignums())
    study.savefig(fig, str(tmp_path / "f.png"))
    import matplotlib.image
    assert matplotlib.image.imread(str(tmp_path / "f.png")).shape[:2] == (275, 660)     # 110 dpi
    assert len(plt.get_fignums()) == n - 1


def test_measure_returns_the_benchmark_fields():
    st = study.measure("simplified.opts", ["-cell_N", "20", "-cell_t_final", "5"], petsc={"ts_max_steps": 3})
    assert st["steps"] == 3 and st["final_t"] < 5.0                  # the PETSc option was in effect
    assert st["cpu_time"] > 0 and st["process_wall"] >= st["wall_time"] > 0
    assert st["final_vb"] == st["final_v_b"]
    assert not PETSc.Options().hasName("ts_max_steps")
    assert study.best_of(2, lambda: {"cpu_time": 1.0}) == {"cpu_time": 1.0}
    assert study.verdict(1.0, 2.0) == "yes" and study.verdict(3.0, 2.0) == "**no**"


def test_params_key_sees_every_resolved_value():
    P = params.build({"N": 30})
    assert study.params_key(P) == study.params_key(params.build({"N": 30, "progress": 7.0}))
    assert study.params_key(P) != study.params_key(params.with_values(P, mu=P.mu * (1 + 1e-12)))


def test_sweep_rows_equal_direct_solves(cfg):
    rows = study.sweep(cfg.plus("-cell_N", "20", "-cell_t_final", "200"), "Adh0", [1.0, 3.0, -1.0])
    assert [r["value"] for r in rows] == [1.0, 3.0, -1.0] and [r["status"] for r in rows] == ["ok", "ok", "failed"]
    assert "Adh0" in rows[2]["message"]                              # a bad value fails alone, with its reason
    for r in rows[:2]:
        S, p = study.steady(study.run(cfg.plus("-cell_N", "20", "-cell_t_final", "200", "-cell_Adh0", r["value"])))
        assert r["head_direct"] == pytest.approx(p.value, abs=1e-12) and r["stable"] is p.stable
        assert 0 < r["t_end"] <= 200.0 and r["steps"] > 0


def test_continuation_equals_the_cli(cfg, tmp_path):
    """study.continuation gives the branch `petsccell continue` writes, point for point."""
    import csv
    start, _ = study.run_file(cfg.plus("-cell_N", "20"), str(tmp_path / "start.h5"))
    c = cfg.plus("-cell_N", "20", "-cell_restart", start, "-cell_cont_param", "Arp0", "-cell_cont_to", "6",
                 "-cell_cont_ds", "0.2", "-cell_cont_ds_max", "0.5", "-cell_cont_points", "12")
    pts, folds, stopped = study.continuation(c, str(tmp_path / "mine"))
    r = study.cli(["continue", *c.command().split()[1:], "-cell_cont_out", str(tmp_path / "cli"), "-cell_progress", "0"])
    assert r.rc == 0, r.stderr
    rows = list(csv.DictReader(open(tmp_path / "cli.csv")))
    assert len(rows) == len(pts) >= 3 and folds == []
    assert np.allclose([float(x["Arp0"]) for x in rows], [q.lam for q in pts], rtol=1e-12)
    assert np.allclose([float(x["v_b"]) for x in rows], [q.value for q in pts], rtol=0, atol=1e-14)
    assert [x["stable"] for x in rows] == [str(int(q.stable)) for q in pts]
    assert list(csv.DictReader(open(tmp_path / "mine.csv")))[0]["Arp0"] == rows[0]["Arp0"]


# ------------------------------------------------------- the studies of runs/ ----
def test_calibration_verdicts_on_branches_with_a_known_shape():
    """The Fig. integrins5 verdicts of runs/calibrate.py on made-up branches: saturation
    (|v_b| rising to a plateau up to Adh0 = 20) against a falling one, an interior optimum in
    Arp0 against one at the end of the range."""
    from petsccell.studies.calibration import simplified_verdict
    A = [0.01, 0.1, 1.0, 5.0, 10.0, 20.0]
    sat = [{"Adh0": a, "v_b": -0.1 * a / (1 + a), "stable": True, "fold": False} for a in A]
    fall = [{"Adh0": a, "v_b": -0.1 / (1 + a), "stable": True, "fold": a == 1.0} for a in A]
    arp = [{"Arp0": a, "v_b": 0.05 - 1e-3 * (a - 7) ** 2, "stable": a != 10.0, "fold": False} for a in (1, 4, 7, 10, 15)]
    end = [{"Arp0": a, "v_b": 0.01 * a, "stable": True, "fold": False} for a in (1, 4, 7, 10, 15)]
    s = simplified_verdict({"Adh0": sat, "Arp0": arp})
    assert "saturation in Adh0: yes" in s and "optimum in Arp0: yes" in s and "max 0.0500 at Arp0 = 7" in s
    s = simplified_verdict({"Adh0": fall, "Arp0": end})
    assert "saturation in Adh0: no" in s and "folds at Adh0 = 1" in s and "optimum in Arp0: no" in s
    assert simplified_verdict({}) == "v_b(Adh0): no migrating state; v_b(Arp0): no migrating state"


def test_full_experiment_numbers_of_a_made_up_resting_state():
    """runs/full_experiments.py's numbers of a resting state: the centre/tip ratio of theta,
    the c_sa maximum's position and the centripetal flow, from profiles with known values."""
    from petsccell.studies.full_experiments import resting_numbers
    N, L = 40, 10.0
    x = (np.arange(N) + 0.5) * L / N
    xf = np.arange(N + 1) * L / N
    fields = {"theta": 1.0 + np.cos(np.pi * (x - L / 2) / L) ** 2, "c_sa": np.exp(-(x - 3.0) ** 2),
              "m_b": np.ones(N), "v": -(xf - L / 2)}
    d = study.RunData("made-up", np.array([0.0]), {"v_b": np.array([0.0]), "tips/V_left": np.array([0.4]),
                      "tips/V_right": np.array([0.4])}, {}, fields, {"x": x, "x_faces": xf}, {}, {"L": L}, {}, True, -1)
    r = resting_numbers(d)
    assert r["theta_centre/tip"] == pytest.approx(fields["theta"][18:22].mean() / fields["theta"][0])
    assert r["argmax_csa_um"] == pytest.approx(x[np.argmin(np.abs(x - 3.0))]) and r["centripetal"] is True
    d.fields["v"] = -d.fields["v"]                                          # centrifugal
    assert resting_numbers(d)["centripetal"] is False and r["V_left"] == 0.4


def test_cell2d_table_reads_what_it_quotes(tmp_path):
    """runs/cell2d_table.py's reader on a synthetic run file with known values: ring means,
    the front/rear edge cells along V (V along -y: the front column is phi = -pi/2), the
    radius range about the centroid, and the crossing times, log-linear between records
    (exact for |V| = 1e-4 e^t: 1e-3 at ln 10, 1e-2 at ln 100)."""
    import h5py

    from petsccell.studies import cell2d_table
    Nr, Nphi = 4, 8
    phi = 2 * np.pi * (np.arange(Nphi) + 0.5) / Nphi - np.pi
    t = np.linspace(0.0, 6.0, 13)
    speed = 1e-4 * np.exp(t)
    path = tmp_path / "synthetic.h5"
    with h5py.File(path, "w") as f:
        f["t"] = t
        f["grid/phi"] = phi
        th = np.broadcast_to(np.linspace(0.2, 0.1, Nr)[:, None] + 0.01 * np.sin(phi)[None, :], (13, Nr, Nphi))
        f["fields/theta"] = th
        for n, v in (("c_sa", 100.0), ("c_a", 10.0), ("p", 1.0), ("v_y", 0.0)):
            f["fields/" + n] = np.full((13, Nr, Nphi), v)
        f["fields/v_x"] = np.zeros((13, Nr, Nphi))
        f["globals/V"] = np.stack([np.zeros(13), -speed], axis=1)
        f["centroid"] = np.tile([1.0, 2.0], (13, 1))
        R = 6.0 + 0.5 * np.cos(phi)
        f["edge"] = np.broadcast_to(np.stack([1.0 + R * np.cos(phi), 2.0 + R * np.sin(phi)], axis=1), (13, Nphi, 2))
        f["observables/speed"] = speed
        f["observables/area"] = np.full(13, 113.0)
        f["diagnostics/force_balance_rel"] = np.full(13, 1e-9)
    with h5py.File(path, "r") as f:
        r = cell2d_table.record(f, 12)
    jf = int(np.argmin(np.abs(phi + np.pi / 2)))
    jr = int(np.argmin(np.abs(phi - np.pi / 2)))
    assert r["theta"] == pytest.approx((0.2, 0.1), abs=1e-15)
    assert r["front_rear_theta"] == pytest.approx((0.1 + 0.01 * np.sin(phi[jf]), 0.1 + 0.01 * np.sin(phi[jr])))
    assert r["R"] == pytest.approx((6.0 + 0.5 * np.cos(phi).min(), 6.0 + 0.5 * np.cos(phi).max()))
    assert r["speed"] == pytest.approx(speed[-1])
    c = cell2d_table.crossing_times(t, speed)
    assert c[0] == pytest.approx(np.log(10.0), rel=1e-12) and c[1] == pytest.approx(np.log(100.0), rel=1e-12)
    assert np.isnan(c[2]) or c[2] == pytest.approx(np.log(1000.0), rel=1e-12)
    out = cell2d_table.table(str(path), [0.0, 6.0])
    assert out.count("\n| ") == 2 and "2.303 / 4.605" in out      # two rows (t = 0, 6)
