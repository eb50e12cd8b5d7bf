"""-cell_jacobian_reuse N (issue 16, ``run.JacobianReuse``): the IJacobian A + shift M with a
lagged dF/dU (A) and the exact shift.

- on the simplified model (options/simplified.opts, N = 100, 1500 min, bench_peer's case)
  v_b(1500 min) with reuse agrees with the run without it: to the SNES tolerance with Newton
  (the same steps; a modified Newton), and within the time-integration accuracy with one
  Newton step per time step (a W-method: different steps);
- the run's Jacobian evaluations (stats["jacobian_evals"], the Dual evaluations) fall;
- a model whose dF/dU' depends on the state is refused (one line, exit 2 at the CLI);
- a step rejection or an SNES failure, an age of N steps and a new ts.solve make a fresh
  Jacobian; otherwise the matrix is A + shift M exactly.
"""
import os
import subprocess
import sys

import pytest

from petsccell import study

PETSc = study.init()

from petsccell import params  # noqa: E402
from petsccell.run import JacobianReuse, Simulation  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
CASE = ["-cell_N", "100", "-cell_t_final", "1500", "-cell_output_dt", "1500", "-cell_bdf_adapt_order", "1"]


def _sim(opts, extra, petsc=None):
    path = os.path.join(ROOT, "options", opts)
    P = params.from_options_file(path, list(extra) + ["-cell_progress", "0"])
    pe = dict(study.file_petsc_options(path), **(petsc or {}))
    return P, pe


def _run(opts, extra, petsc=None):
    P, pe = _sim(opts, extra, petsc)
    with study.petsc_options(None, pe):
        sim = Simulation(P, comm=PETSc.COMM_SELF, output=None, log=lambda *a, **k: None)
        st = sim.run()
    return sim, st


@pytest.fixture(scope="module")
def reference():
    """TSBDF 5 + Newton at -ts_rtol = -ts_atol 1e-9: v_b(1500 min) to better than 1e-6."""
    _, st = _run("simplified.opts", CASE[:-2], {"ts_bdf_order": "5", "ts_rtol": "1e-9", "ts_atol": "1e-9"})
    return st["final_v_b"]


@pytest.mark.parametrize("ksponly", [False, True])
def test_reuse_agrees_and_needs_fewer_jacobians(ksponly, reference):
    """Orders 1-4 at -ts_rtol = -ts_atol 1e-7, with and without -cell_jacobian_reuse 10.
    Newton: the same steps, v_b equal to 1e-8 relative, Jacobians 397 -> 37 on 2026-12-20.
    One Newton step per time step: v_b differs by 7e-6 relative (both 2.6e-5 / 3.3e-5 from the
    reference), Jacobians 309 -> 44."""
    pe = {"ts_rtol": "1e-7", "ts_atol": "1e-7"}
    if ksponly:
        pe["snes_type"] = "ksponly"
    _, off = _run("simplified.opts", CASE, pe)
    sim, on = _run("simplified.opts", CASE + ["-cell_jacobian_reuse", "10"], pe)
    assert off["final_t"] == on["final_t"] == 1500.0
    assert "jac_reused" not in off and on["jac_reused"] > 0
    # every TS request is one of the two; the Dual evaluations outside the TS (the consistent
    # initial state) are the same in both runs
    assert on["jac_fresh"] + on["jac_reused"] == on["newton_its"]
    assert on["jacobian_evals"] - on["jac_fresh"] == off["jacobian_evals"] - off["newton_its"]
    assert on["jacobian_evals"] < 0.25 * off["jacobian_evals"], (on["jacobian_evals"], off["jacobian_evals"])
    a, b = off["final_v_b"], on["final_v_b"]
    d = abs(b - a) / abs(a)
    if ksponly:
        assert d < 1e-4, (a, b, d)
        assert abs(b - reference) / abs(reference) < 1e-4, (b, reference)
        assert d > 1e-12          # a different method (W-method), not the same run
    else:
        assert on["steps"] == off["steps"]
        assert d < 1e-6, (a, b, d)
        assert on["newton_its"] > off["newton_its"]      # a modified Newton converges slower


@pytest.mark.parametrize("opts", ["keller_segel.opts", "cell2d.opts"])
def test_non_constant_mass_matrix_is_refused(opts):
    extra = ["-cell_jacobian_reuse", "5", "-cell_Nr", "8", "-cell_Nphi", "16"] if opts == "cell2d.opts" else \
        ["-cell_jacobian_reuse", "5"]
    P, pe = _sim(opts, extra)
    with study.petsc_options(None, pe):
        sim = Simulation(P, comm=PETSc.COMM_SELF, output=None, log=lambda *a, **k: None)
        with pytest.raises(ValueError, match="needs a constant dF/dU'"):
            sim.make_ts()


def test_refusal_at_the_cli_is_one_line_and_exit_2():
    exe = os.path.join(os.path.dirname(sys.executable), "petsccell")
    r = subprocess.run([exe, "-options_file", os.path.join(ROOT, "options", "keller_segel.opts"),
                        "-cell_jacobian_reuse", "3", "-cell_t_final", "0.01"],
                       capture_output=True, text=True, timeout=300, cwd=ROOT)
    assert r.returncode == 2, (r.returncode, r.stderr)
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and "-cell_jacobian_reuse" in lines[0], r.stderr


def test_the_default_is_off():
    P = params.from_options_file(os.path.join(ROOT, "options", "simplified.opts"), [])
    assert P.jacobian_reuse == 0


class _StubTS:
    """The TS counters the controller reads, set by the test; the real TS's SNES."""

    def __init__(self, ts):
        self.ts, self.rej, self.fail, self.step = ts, 0, 0, 0

    def getStepRejections(self):
        return self.rej

    def getSNESFailures(self):
        return self.fail

    def getStepNumber(self):
        return self.step

    def getSNES(self):
        return self.ts.getSNES()


def test_refresh_after_a_rejection_a_failure_and_the_age():
    """Call the IJacobian directly: the first request is fresh, the next ones (steps 1, 2) are
    A + shift M built from it, and equal the exact Jacobian wherever the state did not change;
    a rejection, an SNES failure, an age of N = 3 steps, a new ts.solve and a step counter
    that went back each make a fresh one."""
    P, pe = _sim("simplified.opts", ["-cell_N", "20", "-cell_jacobian_reuse", "3"])
    with study.petsc_options(None, pe):
        sim = Simulation(P, comm=PETSc.COMM_SELF, output=None, log=lambda *a, **k: None)
        ts = sim.make_ts()
        X = sim.initial()
    dae, ctl = sim.dae, sim.jac_reuse
    assert isinstance(ctl, JacobianReuse) and ctl.max_age == 3
    J = dae.matrix()
    Xd = X.duplicate()
    Xd.set(0.0)
    S = _StubTS(ts)
    n0 = dae.counters["jacobian"]

    def request(shift):
        ctl(S, 0.0, X, Xd, shift, J, J)
        return dae.counters["jacobian"] - n0

    assert request(10.0) == 1
    S.step = 1
    assert request(37.0) == 1 and ctl.reused == 1
    # the reused matrix at the same state is the exact Jacobian with the new shift
    Jex = J.duplicate(copy=True)
    dae.eval_jacobian(0.0, X, Xd, 37.0, Jex)
    n0 += 1                             # that evaluation was the test's own
    Jex.axpy(-1.0, J)
    assert Jex.norm() <= 1e-12 * J.norm()
    S.step = 2
    assert request(5.0) == 1
    S.rej = 1                           # a rejected step: fresh
    assert request(5.0) == 2
    S.step = 3
    assert request(5.0) == 2            # age 1 of the fresh one (made at step 2)
    S.fail = 1                          # an SNES failure: fresh
    assert request(2.0) == 3
    S.step = 5
    assert request(2.0) == 3            # age 2
    S.step = 6
    assert request(2.0) == 4            # age 3 = N: fresh
    ctl.restart()                       # a new ts.solve (a protocol segment): fresh
    assert request(2.0) == 5
    S.step = 0                          # a step counter that went back: fresh
    assert request(2.0) == 6
    assert ctl.summary() == {"jac_fresh": 6, "jac_reused": 4}
