"""Parameters, readings and validation (no PETSc: a stand-in for the options database)."""
import os

import pytest

from petsccell import params
from petsccell.params import ParamError

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


class FakeOptions:
    def __init__(self, d):
        self.d = {k.lstrip("-"): v for k, v in d.items()}
        self.read = set()

    def getAll(self):
        return dict(self.d)

    def getString(self, k, default=None):
        self.read.add(k)
        return self.d.get(k, default)


def opts(**kw):
    return FakeOptions({f"cell_{k}": str(v) for k, v in kw.items()})


def test_defaults_are_the_table():
    P = params.build()
    table = dict(a_g=30, a_max=800, k_on=696, k_off=258, omega=1250, r=0.2, epsilon=0.75, Arp0=10, nu_a=60,
                 K_a=3, m_f0=10, D_m=0.5, alpha_m=0.5, delta_m0=3, a_opt=40, c_f0=50, D_f=0.5, Adh0=3,
                 Talin=0.0125, Fifactor=50, Fefactor=50, alpha=5, rho_beta=11.7, rho_gamma=11.7, A=50,
                 kappa_Gamma=0.5, alpha0_f=2, psi0=0.0163, sigma0=0.125, mu=0.625, varphi=2, Phi0=0.02, L=10,
                 tau0=25, K=158.1, mu_Gamma0=0.1, mu_Gamma_mb=45, ac_ratio=0.1)
    for k, v in table.items():
        assert getattr(P, k) == pytest.approx(v), k
    assert P.Phi_u == pytest.approx(18.0)          # Adh0 * 6


def test_readings_pick_defaults_and_explicit_values_win():
    assert params.build(readings={"pi0": "table"}).pi0_f == 0.0125
    assert params.build(readings={"pi0": "text"}).pi0_f == 5.0
    assert params.build(readings={"kappa": "table"}).kappa == 0.5
    assert params.build({"kappa": 0.7}, readings={"kappa": "table"}).kappa == 0.7
    P = params.from_options(opts(kappa_reading="table", pi0="table", R_scale="amax2"))
    assert (P.kappa, P.pi0_f, P.readings["R_scale"]) == (0.5, 0.0125, "amax2")


# the option of each reading as the docs and options files write it: the reading's name, with
# "_reading" where a parameter has that name (-cell_kappa 0.7 is a value, -cell_kappa_reading
# table a reading; docs/model.md, options/simplified_printed.opts)
READING_OPTION = {"kappa": "kappa_reading", "kappa_Gamma": "kappa_Gamma_reading"}


def test_every_reading_is_selected_by_its_option():
    """Each choice of each reading given as -cell_<option> (the name users write) reaches the
    parameter set and marks the option read, and a wrong choice is refused: fails if a
    reading's option is not wired to it, or if a reading's option is a parameter's name."""
    for r in params.READINGS:
        assert r.default in r.choices and r.printed in r.choices
        opt = READING_OPTION.get(r.name, r.name)
        assert opt not in params.PARAM_BY_NAME, opt       # one option, one meaning
        for ch in r.choices:
            o = FakeOptions({f"cell_{opt}": ch})
            P = params.from_options(o)
            assert P.readings[r.name] == ch, (r.name, ch)
            assert f"cell_{opt}" in o.read
        with pytest.raises(ParamError, match="not one of"):
            params.from_options(FakeOptions({f"cell_{opt}": "no-such-choice"}))
    P = params.from_options_file(os.path.join(ROOT, "options", "simplified_printed_R.opts"))
    assert (P.readings["kappa"], P.kappa, P.readings["R_scale"], P.readings["psi_form"]) == ("table", 0.5, "amax2", "exp")


def test_from_options_parses_and_marks_read():
    o = opts(Adh0="0.2", N="64", plot="", perturb_amp="-0.1")
    P = params.from_options(o)
    assert (P.Adh0, P.N, P.plot, P.perturb_amp) == (0.2, 64, True, -0.1)
    assert P.alpha_plus == pytest.approx(1.0)


def test_read_options_are_marked_used_in_petscs_database(tmp_path):
    """The -cell_ options of a run are marked used in PETSc's own database: -options_left
    lists none of them at exit, but does list an option nothing read (a late prefix, which
    the CLI leaves to PETSc's report)."""
    from helpers import run_cli
    r = run_cli(["-cell_N", "16", "-cell_t_final", "1", "-cell_Adh0", "0.2", "-cell_progress", "0",
                 "-cell_output", str(tmp_path / "x.h5"), "-output_zz_nobody_reads_this", "1", "-options_left", "1"])
    assert r.returncode == 0, r.stderr
    text = r.stdout + r.stderr
    assert "output_zz_nobody_reads_this" in text               # the report is there and lists unread options
    assert "cell_Adh0" not in text and "cell_N" not in text


@pytest.mark.parametrize("kw,match", [
    (dict(D_f="-1"), "must be > 0"),
    (dict(k_on="-5"), "must be >= 0"),
    (dict(alpha="0"), "must be > 0"),
    (dict(Adh0="0"), "must be > 0"),
    (dict(N="1e12"), "at most 1000000 cells"),
    (dict(N="3000000000"), "at most 1000000 cells"),
    (dict(cont_points="1"), r"must be at least 2 \(largest number of points\)"),
    (dict(perturb_amp="20"), "perturbation factor"),
    (dict(perturb_sym="30"), r"theta would leave \(0, 1\)"),
    (dict(L="0"), "must be > 0"),
    (dict(theta_in="1.2"), r"\(0, 1\)"),
    (dict(kappa="1.5"), r"\[0, 1\]"),
    (dict(N="3"), "at least 8 cells"),
    (dict(N="10.5"), "not an integer"),
    (dict(Adh0="abc"), "not a number"),
    (dict(Adh0="nan"), "finite"),
    (dict(R_scale="bogus"), "not one of"),
    (dict(Adh00="3"), "unknown option -cell_Adh00 \\(did you mean -cell_Adh0\\?\\)"),
])
def test_bad_input_is_rejected_with_one_line(kw, match):
    with pytest.raises(ParamError, match=match) as e:
        params.from_options(opts(**kw))
    assert "\n" not in str(e.value)


def test_an_unknown_model_is_refused_by_the_registry():
    """params knows no models: -cell_model is validated by the registry (petsccell.models),
    which is what builds a model."""
    from petsccell import models
    P = params.from_options(opts(model="cubic"))
    with pytest.raises(ParamError, match="-cell_model: 'cubic' is not one of simplified, full, cell2d") as e:
        models.build(P)
    assert "\n" not in str(e.value)
    assert models.model_class("full") is models.MODELS["full"]


def test_help_lists_every_option_with_unit_and_default():
    txt = params.help_text()
    for p in params.PARAMS:
        line = next(l for l in txt.splitlines() if l.strip().startswith(f"-cell_{p.name} "))
        assert p.unit or p.kind != "real", f"-cell_{p.name}: a real value without a unit ('1' if dimensionless)"
        if p.unit:
            assert f"[{p.unit}]" in line, p.name
    lines = txt.splitlines()
    for r in params.READINGS:
        opt = READING_OPTION.get(r.name, r.name)
        i = next(k for k, line in enumerate(lines) if line.split()[:1] == [f"-cell_{opt}"])
        block = []                       # the choice lines below the option: "[*] choice description"
        for line in lines[i + 1:]:
            if not line.startswith("      "):
                break
            block.append(line)
        name = lambda line: line.split()[1] if line.split()[0] == "*" else line.split()[0]   # noqa: E731
        assert [name(line) for line in block] == list(r.choices), r.name
        assert [name(line) for line in block if line.split()[0] == "*"] == [r.default], r.name
        assert [name(line) for line in block if line.endswith("(as printed)")] == [r.printed], r.name


def test_the_stress_scale_is_applied_once_by_the_model():
    """The options keep the values as given; the model computes with the scaled ones
    (blocks.stress.physical, the one place of the stress scale): x400_internal scales mu,
    psi0, sigma0 and not varphi, Phi0; x400 all five; a model rebuilt from its own
    parameter set (with_params) or from with_values is not scaled twice."""
    from petsccell.cell2d import Cell2D
    from petsccell.fragment1d_full import FullFragment
    P = params.build({"model": "full", "mu": 2.5}, {"stress_scale": "x400_internal"})
    assert P.mu == 2.5 and params.input_value(P, "mu") == 2.5
    M = FullFragment(P)
    assert (M.P.mu, M.P.psi0, M.P.sigma0) == (1000.0, 400.0 * P.psi0, 400.0 * P.sigma0)
    assert (M.P.varphi, M.P.Phi0) == (P.varphi, P.Phi0) and M.P.stress_factor == 400.0
    assert M.with_params(M.P).P.mu == 1000.0
    assert FullFragment(params.with_values(M.P, Adh0=5.0)).P.mu == 1000.0
    X = FullFragment(params.build({"model": "full"}, {"stress_scale": "x400"})).P
    assert X.varphi == 400.0 * P.varphi and X.Phi0 == 400.0 * P.Phi0
    one = FullFragment(params.build({"model": "full"}, {"stress_scale": "one"})).P
    assert one.stress_factor == 1.0 and one.mu == params.build({"model": "full"}).mu
    # the 2-D cell reads its own reading; the simplified model none
    C = Cell2D(params.build({"model": "cell2d", "Nr": 4, "Nphi": 8}))
    assert C.P.mu == 400.0 * params.build({}).mu and C.P.psi0_tilde == pytest.approx(400.0 * params.build({}).psi0_tilde)
    assert Cell2D(params.build({"model": "cell2d", "Nr": 4, "Nphi": 8}, {"stress_scale2d": "one"})).P.mu == 0.625
    assert params.input_value(P, "Adh0") == 3.0


def test_options_files_as_tokens(tmp_path):
    inner = tmp_path / "inner.opts"
    inner.write_text("-cell_N 64   # a comment\n-cell_psi_form exp\n")
    outer = tmp_path / "outer.opts"
    outer.write_text(f"-options_file {inner}\n-cell_Adh0 0.5\n-cell_plot\n")
    P = params.from_options_file(str(outer), ["-cell_Adh0", "2", "-cell_perturb_amp", "-0.1"])
    assert (P.N, P.Adh0, P.plot, P.perturb_amp, P.readings["psi_form"]) == (64, 2.0, True, -0.1, "exp")
    with pytest.raises(ParamError, match="cannot read options file"):
        params.from_options_file(str(tmp_path / "missing.opts"))


def test_layers_partition_the_parameters_and_models_see_no_driver_options():
    """Every parameter is in exactly one layer; a model is built with the physics, grid and
    numerics layers only (it cannot depend on run length, output or sweeps)."""
    from petsccell.models import MODELS
    P = params.build({"N": 40, "t_final": 77.0, "Adh0": 2.0})
    layers = {name: P.layer(name) for name in params.LAYERS}
    # the layers as docs/architecture.md and layer_of's docstring define them, by name
    assert set(layers["grid"]) == {"N", "Nr", "Nphi", "grade_r"}
    assert {"t_final", "output", "output_dt", "restart", "sweep", "cont_param", "refine"} <= set(layers["driver"])
    assert {"Adh0", "mu", "perturb_amp", "perturb_sym", "perturb_time", "seed", "noise_amp"} <= set(layers["physics"])
    assert {"solver", "starshape_min"} <= set(layers["numerics"])
    assert layers["grid"]["N"] == 40 and layers["driver"]["t_final"] == 77.0
    assert "Adh0" in layers["physics"] and "perturb_amp" in layers["physics"]
    m = MODELS["simplified"](P)
    assert m.P.Adh0 == 2.0 and m.P.h == pytest.approx(10.0 / 40)       # physics, grid, derived
    for k in ("t_final", "output", "output_dt", "sweep", "cont_param", "restart"):
        assert not hasattr(m.P, k), k
    with pytest.raises(KeyError):
        P.layer("output")
