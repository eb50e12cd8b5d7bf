"""What each reading of the full model gives (Sec. 4.2): resting state and migration.

The computations of ``runs/full_readings.py`` (its docstring: the command line, what each
part computes and where it writes); ``main`` is that command line.
"""
from __future__ import annotations

import os

import numpy as np

from .. import study

OUT = os.path.join(study.ROOT, "runs", "full_readings")
POLARIZED = os.path.join(study.ROOT, "runs", "full", "polarized.h5")

# (label, extra options) -- each a change from options/full.opts
VARIANTS = [
    ("experiments' set (x400_internal, mu 2.5)", []),
    ("mu as in the table (0.625 -> 250 Pa min)", ["-cell_mu", "0.625"]),
    ("mu 4 (1600 Pa min)", ["-cell_mu", "4"]),
    ("mu 5 (2000 Pa min)", ["-cell_mu", "5"]),
    ("mu 10 (4000 Pa min)", ["-cell_mu", "10"]),
    ("stress_scale one (all as printed), mu 0.625", ["-cell_stress_scale", "one", "-cell_mu", "0.625"]),
    ("stress_scale x400 (Phi0, varphi too)", ["-cell_stress_scale", "x400"]),
    ("pi0 table", ["-cell_pi0", "table"]),
    ("kappa table (0.5)", ["-cell_kappa_reading", "table"]),
    ("tip_resistance cell", ["-cell_tip_resistance", "cell"]),
    ("tip_law_theta inflow", ["-cell_tip_law_theta", "inflow"]),
    ("force_sign printed", ["-cell_force_sign", "printed"]),
    ("myosin star", ["-cell_myosin", "star"]),
    ("Bell active: rho x 100", ["-cell_rho_beta", "1170", "-cell_rho_gamma", "1170"]),
]
REST = ["-cell_perturb_amp", "0.02", "-cell_perturb_sym", "0", "-cell_perturb_time", "400", "-cell_t_final", "1000"]
MIGRATION = ["-cell_restart", POLARIZED, "-cell_t_final", "600"]


def job(a):
    label, extra, kind, N, fresh = a
    tag = "".join(c if c.isalnum() else "_" for c in label)[:60] + "_" + kind
    cfg = study.config("options/full.opts", "-cell_N", N, "-cell_progress", "0", "-cell_output_dt", "2",
                       *(REST if kind == "rest" else MIGRATION), *extra)
    path, r = study.run_file(cfg, os.path.join(OUT, tag + ".h5"), refresh=fresh, check=False)
    res = {"label": label, "kind": kind, "rc": 3 if r is not None and r.error else 0,
           "msg": r.error[:90] if r is not None and r.error else ""}
    if res["rc"]:
        return res
    d = study.read_run(path)
    t, v = d.t, d["v_b"]
    res.update(wall=d.stats["wall_time"], v_b_final=float(v[-1]), V_left=float(d["V_left"][-1]),
               V_right=float(d["V_right"][-1]), theta_max=float(d.fields["theta"].max()))
    if kind == "rest":
        res["growth_per_min"] = study.log_growth(t, v, 600.0)
        csa = d.field("c_sa", int(np.searchsorted(t, 400.0)) - 1)
        res["rest_csa_central_max"] = bool(abs(np.argmax(csa) - len(csa) / 2) < len(csa) / 10)
    else:
        tail = v[t >= t[-1] - 100]
        res["v_b_drift_last100"] = float(tail[-1] - tail[0])
    return res


def main(N=400, jobs=2, fresh=False):
    """Rest and migration runs of every reading variant at N cells (``jobs`` workers; ``fresh``:
    re-run existing run files); markdown on stdout, runs/full_readings.csv."""
    if not os.path.exists(POLARIZED):
        raise SystemExit("run runs/full_experiments.py first (it makes runs/full/polarized.h5)")
    res = study.pmap(job, [(lab, ex, kind, N, fresh) for lab, ex in VARIANTS for kind in ("rest", "migration")],
                     jobs=jobs)
    print(study.title("full-model readings", f".venv/bin/python runs/full_readings.py --N {N}") + "\n")
    by = {}
    for r in res:
        by.setdefault(r["label"], {})[r["kind"]] = r
    rows = []
    for lab, _ in VARIANTS:
        rr, mm = by[lab]["rest"], by[lab]["migration"]
        rest = ((f"{rr['growth_per_min']:+.4f}", f"{rr['V_left']:.3f}", str(rr["rest_csa_central_max"]))
                if rr["rc"] == 0 else (rr["msg"], "", ""))
        mig = (f"{mm['v_b_final']:+.4f}", f"{mm['v_b_drift_last100']:+.2e}") if mm["rc"] == 0 else (mm["msg"], "")
        rows.append([lab, *rest, *mig])
    print(study.md_table(["variant", "rest: growth of \\|v_b\\| after a 2 % perturbation [1/min]",
                          "rest: V tips [um/min]", "rest: c_sa max central", "migration: v_b after 600 min [um/min]",
                          "migration: drift of v_b in the last 100 min"], rows))
    study.write_rows(os.path.join(study.ROOT, "runs", "full_readings.csv"), res)

