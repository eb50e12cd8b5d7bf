"""The 2-D full model (options/cell2d_full.opts): rest state, angular modes, runs.

The computations of ``runs/cell2d_full_study.py`` (its docstring: the command line, what each
part computes and where it writes); ``main`` is that command line.
"""
from __future__ import annotations

import argparse
import csv
import os
import subprocess
import sys
import time

import numpy as np

from ..provenance import ROOT

OUT = os.path.join(ROOT, "runs", "cell2d_full")
OPTS = "options/cell2d_full.opts"

# reading/parameter sets: changes of options/cell2d_full.opts
SETS = {
    "experiment": [],
    "mu_table": ["-cell_mu", "0.625"],
    "psi_source": ["-cell_psi_edge2d", "source"],
    "fixed": ["-cell_myosin2d", "fixed"],
    # the table's stress scale with the edge stresses in the same units (pi0 table = text/400,
    # tau_Gamma and T_d / 400)
    "one": ["-cell_stress_scale2d", "one", "-cell_pi0", "table", "-cell_tau_Gamma", "0.0625", "-cell_disrupt_T", "0.33"],
    "one_raw": ["-cell_stress_scale2d", "one"],
    "drag10": ["-cell_edge_drag", "10"],
    "tip_off": ["-cell_tip2d", "off"],
}


def tokens_of(names, extra):
    toks = []
    for s in names:
        if s in SETS:
            toks += SETS[s]
        else:
            k, v = s.split("=")
            toks += [f"-cell_{k}", v]
    return toks + list(extra)


def maker(toks):
    from .. import study
    from ..cell2d_full import Cell2DFull

    def make(Nr, Nphi):
        P = study.config(OPTS, *toks, "-cell_Nr", str(Nr), "-cell_Nphi", str(Nphi), "-cell_noise_amp", "0").params()
        return Cell2DFull(P)
    return make


def grids(s):
    return [tuple(int(v) for v in g.split("x")) for g in s.split(",")]


def ns_of(s):
    a, b = s.split("-")
    return list(range(int(a), int(b) + 1))


def append_rows(name, rows):
    os.makedirs(OUT, exist_ok=True)
    path = os.path.join(OUT, name + ".csv")
    old = []
    if os.path.exists(path):
        with open(path) as fh:
            old = list(csv.DictReader(fh))
    keys = {(r["set"], r["grid"]) for r in rows}
    old = [r for r in old if (r["set"], r["grid"]) not in keys]
    allr = old + [{k: str(v) for k, v in r.items()} for r in rows]
    cols = []
    for r in allr:
        cols += [k for k in r if k not in cols]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=cols)
        w.writeheader()
        for r in allr:
            w.writerow(r)
    from ..provenance import code_state
    with open(os.path.join(OUT, name + ".md"), "w") as fh:
        fh.write(f"`python runs/cell2d_full_study.py {name} ...` ({code_state()}, 2-core VM, {time.strftime('%Y-%m-%d')}); "
                 f"{'rightmost eigenvalue [1/min] per angular mode n at the rest state (a steady state)' if name == 'rest' else 'frozen-time rates at the homogeneous circle (not a steady state)'}\n\n")
        fh.write("| " + " | ".join(cols) + " |\n|" + "---|" * len(cols) + "\n")
        for r in allr:
            fh.write("| " + " | ".join(r.get(c, "") for c in cols) + " |\n")


def fmt_rate(z):
    z = complex(z)
    return f"{z.real:+.4f}" + (f"{z.imag:+.3f}i" if abs(z.imag) > 1e-6 else "")


def rest(sets, gr, ns, extra):
    from ..rest2d import angular_rates, rest_on_grid
    for s in sets:
        make = maker(tokens_of([s], extra))
        rows = []
        for Nr, Nphi in gr:
            t0 = time.time()
            # Newton's tolerance 1e-9, 1e-8 from N_r = 128 on (it stalls at round-off above 1e-9 there)
            A, x = rest_on_grid(make, Nr, Nphi, tol=1e-9 if Nr < 128 else 1e-8)
            m = A.model
            f, g = A.unpack(x)
            mb = f["Sm_b"] / f["S"]
            E = m.edge_diagnostics(f, g)
            lam = angular_rates(A, x, ns)
            row = {"set": " ".join([s] + list(extra)), "grid": f"{Nr}x{Nphi}",
                   "theta c/e": f"{f['theta'][0, 0]:.4f}/{f['theta'][-1, 0]:.4f}",
                   "m_b c/e [uM]": f"{mb[0, 0]:.3g}/{mb[-1, 0]:.3g}",
                   "c_sa c/e": f"{f['c_sa'][0, 0]:.4g}/{f['c_sa'][-1, 0]:.4g}",
                   "V_in [um/min]": f"{E['V_in'][0]:.3f}", "sticky": f"{np.mean(E['sticky']):.2f}"}
            row.update({f"n={n}": fmt_rate(lam[n][0]) for n in ns})
            # the exact upwind Jacobian (H(0) = 0: bare substrate entering at every zero-flux face)
            row["n=1 exact upwind"] = fmt_rate(angular_rates(A, x, [1], eps=0)[1][0])
            row["wall [s]"] = f"{time.time() - t0:.0f}"
            rows.append(row)
            print(row, flush=True)
        append_rows("rest", rows)


REFINE_COLS = ("set", "grid", "Nr", "Nphi", "dr [um]", "m_f0_c [uM]", "d rate/dm_f0 [1/(min uM)]", "evaluations",
               "theta c/e", "m_b c/e [uM]", "m_f e [uM]", "c_sa c/e [1/um2]", "V_in [um/min]", "r tip [Pa min/um]",
               "D [Pa]", "p c/e [Pa]", "dv_r/dr e [1/min]", "Newton tol", "sym change / residual", "wall [s]")


def maker_mf(toks):
    """make(Nr, Nphi, m_f0) -> the model of options/cell2d_full.opts with toks, noise off."""
    from .. import study
    from ..cell2d_full import Cell2DFull

    def make(Nr, Nphi, mf):
        P = study.config(OPTS, *toks, "-cell_m_f0", repr(float(mf)), "-cell_Nr", str(Nr), "-cell_Nphi", str(Nphi),
                         "-cell_noise_amp", "0").params()
        return Cell2DFull(P)
    return make


def refine(sets, gr, extra, bracket, tol=1e-6, mode=1):
    """The n = ``mode`` onset m_f0_c of the rest state (rest2d.rate_crossing on the dense mode
    block; n = 1 by default) on each grid, with the rest state's edge layers there
    (rest2d.rest_profile); rows into runs/cell2d_full/onset_refine.csv and the tables
    (increments, observed orders) into onset_refine.md (a mode other than 1 is named in the
    set label, "(n = 2)").  The start of each grid's secant: the previous grid's onset and
    +0.05 uM (the first: ``bracket``)."""
    from ..rest2d import RestFamily, rate_crossing, rest_profile
    for s in sets:
        make = maker_mf(tokens_of([s], extra))
        a, b = bracket
        for Nr, Nphi in gr:
            t0 = time.time()
            fam = RestFamily(make, Nr, Nphi, n=mode)
            c, slope, k = rate_crossing(fam, a, b, tol=tol)
            a, b = c, c + 0.05
            q = rest_profile(*fam.state(c))
            asym = max(fam.asym.values())
            row = {"set": " ".join([s] + list(extra) + ([f"(n = {mode})"] if mode != 1 else [])), "grid": f"{Nr}x{Nphi}", "Nr": Nr, "Nphi": Nphi,
                   "dr [um]": f"{q['dr']:.4f}", "m_f0_c [uM]": f"{c:.6f}", "d rate/dm_f0 [1/(min uM)]": f"{slope:.3e}",
                   "evaluations": k, "theta c/e": f"{q['theta_c']:.4f}/{q['theta_e']:.4f}",
                   "m_b c/e [uM]": f"{q['m_b_c']:.3f}/{q['m_b_e']:.3f}", "m_f e [uM]": f"{q['m_f_e']:.4f}",
                   "c_sa c/e [1/um2]": f"{q['c_sa_c']:.0f}/{q['c_sa_e']:.1f}", "V_in [um/min]": f"{q['V_in']:.4f}",
                   "r tip [Pa min/um]": f"{q['r_tip']:.2f}", "D [Pa]": f"{q['D']:.3f}",
                   "p c/e [Pa]": f"{q['p_c']:.3f}/{q['p_b']:.3f}", "dv_r/dr e [1/min]": f"{q['dvr_e']:.4f}",
                   "Newton tol": f"{fam.tol:g}", "sym change / residual": f"{asym[0]:.1e}/{asym[1]:.1e}",
                   "wall [s]": f"{time.time() - t0:.0f}"}
            print(row, flush=True)
            write_refine([row])


def write_refine(rows):
    """Merge rows into onset_refine.csv (key: set, grid) and rewrite onset_refine.md: every row,
    then per set the radial series (fixed Nphi) and the angular series (fixed Nr) with the
    increments of m_f0_c and the observed order log2(d_k/d_{k+1}) (grids refined by 2)."""
    import fcntl
    os.makedirs(OUT, exist_ok=True)
    with open(os.path.join(OUT, ".onset_refine.lock"), "w") as lk:    # several refine jobs at once
        fcntl.flock(lk, fcntl.LOCK_EX)
        _write_refine(rows)


def _write_refine(rows):
    from ..provenance import code_state
    path = os.path.join(OUT, "onset_refine.csv")
    old = []
    if os.path.exists(path):
        with open(path) as fh:
            old = list(csv.DictReader(fh))
    keys = {(r["set"], r["grid"]) for r in rows}
    allr = [r for r in old if (r["set"], r["grid"]) not in keys] + [{k: str(v) for k, v in r.items()} for r in rows]
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=REFINE_COLS)
        w.writeheader()
        for r in allr:
            w.writerow(r)
    with open(os.path.join(OUT, "onset_refine.md"), "w") as fh:
        fh.write(f"`python runs/cell2d_full_study.py refine SET --grids ...` ({code_state()}, 2-core project VM shared "
                 f"with other jobs, 1 rank, {time.strftime('%Y-%m-%d')}): the n = 1 onset m_f0_c of the rest state (a "
                 "steady state; the m_f0 where the rightmost eigenvalue of the dense n = 1 mode block crosses zero, "
                 "rest2d.rate_crossing to 1e-6 uM) and the rest state there (column 0: the centre and edge cells, "
                 "the edge face's V_in, tip resistance r and drive D, the edge-face pressure p_b: rest2d.rest_profile)\n\n")
        fh.write("| " + " | ".join(REFINE_COLS) + " |\n|" + "---|" * len(REFINE_COLS) + "\n")
        for r in allr:
            fh.write("| " + " | ".join(r.get(c, "") for c in REFINE_COLS) + " |\n")
        for st in dict.fromkeys(r["set"] for r in allr):
            rs = [r for r in allr if r["set"] == st]
            for label, fix, var in (("radial", "Nphi", "Nr"), ("angular", "Nr", "Nphi")):
                for val in sorted({int(r[fix]) for r in rs}):
                    ser = sorted((r for r in rs if int(r[fix]) == val), key=lambda r: int(r[var]))
                    if len(ser) < 2:
                        continue
                    fh.write(f"\n{label} refinement, {st}, {fix} = {val}:\n\n| {var} | m_f0_c [uM] | increment | "
                             "observed order | theta e | m_b e | c_sa e | V_in | r tip | p e | dv_r/dr e |\n"
                             "|---|---|---|---|---|---|---|---|---|---|---|\n")
                    m = [float(r["m_f0_c [uM]"]) for r in ser]
                    d = [float("nan")] + [m[i] - m[i - 1] for i in range(1, len(m))]
                    for i, r in enumerate(ser):
                        p = (np.log2(abs(d[i - 1] / d[i])) if i >= 2 and d[i] != 0 else float("nan"))
                        fh.write(f"| {r[var]} | {m[i]:.6f} | {d[i]:+.6f} | {p:.2f} | {r['theta c/e'].split('/')[1]} | "
                                 f"{r['m_b c/e [uM]'].split('/')[1]} | {r['c_sa c/e [1/um2]'].split('/')[1]} | "
                                 f"{r['V_in [um/min]']} | {r['r tip [Pa min/um]']} | {r['p c/e [Pa]'].split('/')[1]} | "
                                 f"{r['dv_r/dr e [1/min]']} |\n")


def homog(sets, gr, ns, extra):
    from ..arraycore import ArrayDAE
    from ..rest2d import angular_rates
    for s in sets:
        make = maker(tokens_of([s], extra) + ["-cell_perturb_sym", "0"])
        rows = []
        for Nr, Nphi in gr:
            t0 = time.time()
            m = make(Nr, Nphi)
            A = ArrayDAE(m)
            x = A.consistent(0.0, A.pack(*m.initial_fields()))
            f, g = A.unpack(x)
            E = m.edge_diagnostics(f, g)
            lam = angular_rates(A, x, ns)
            row = {"set": " ".join([s] + list(extra)), "grid": f"{Nr}x{Nphi}", "V_in [um/min]": f"{E['V_in'][0]:.3f}"}
            row.update({f"n={n}": fmt_rate(lam[n][0]) for n in ns})
            row["wall [s]"] = f"{time.time() - t0:.0f}"
            rows.append(row)
            print(row, flush=True)
        append_rows("homog", rows)


def bulk(sets, extra):
    ks = np.array([0.1, 0.25, 0.5, 0.75, 1.0, 1.5, 2.0, 3.0, 5.0, 10.0, 30.0, 1e3])
    for s in sets:
        m = maker(tokens_of([s], extra))(8, 16)
        lam = m.bulk_rate(ks)
        kk = np.linspace(0.01, 10, 4000)
        ll = m.bulk_rate(kk)
        i = int(np.argmax(ll))
        band = kk[ll > 0]
        print(f"| {s} {' '.join(extra)} | " + " | ".join(f"{v:+.3f}" for v in lam)
              + f" | {ll[i]:+.3f} at k = {kk[i]:.2f} | " + (f"{band.min():.2f}-{band.max():.2f}" if len(band) else "none") + " |")
    print("k [1/um]: " + " ".join(f"{k:g}" for k in ks))


INTEGRIN_VARIANTS = [  # name, parameter changes, theta(x) near the edge (None: theta*)
    ("table", {}, None),
    ("D_f x10", {"D_f": 5.0}, None),
    ("D_f x100", {"D_f": 50.0}, None),
    ("c_f0 x10", {"c_f0": 500.0}, None),
    ("Adh0 / 10", {"Adh0": 0.3}, None),
    ("D_f x100, Adh0 / 10", {"D_f": 50.0, "Adh0": 0.3}, None),
    ("theta 2 theta* within 1 um", {}, 2.0),
    ("D_f x100, theta 2 theta* within 1 um", {"D_f": 50.0}, 2.0),
]


def integrins_table():
    from .. import params
    from ..cell2d_full import Cell2DFull
    from ..rest2d import edge_integrin_layer
    print("| variant | c_tot*/c_f0 | " + " | ".join(f"V = {V:g}: c_sa(1 um), far; max/far" for V in (0.03, 0.1, 0.3, 1.0))
          + " | V* = D_f c_f0/(l c_tot*) [um/min] |")
    print("|---|---|" + "---|" * 5)
    for name, vals, bump in INTEGRIN_VARIANTS:
        P = Cell2DFull(params.build(dict({"model": "cell2d_full", "Nr": 8, "Nphi": 16}, **vals))).P
        eq = Cell2DFull.homogeneous_equilibrium(P)
        th0 = eq["theta"]
        theta = None if bump is None else (lambda x, th0=th0, b=bump: th0 * (1.0 + (b - 1.0) * np.exp(-x)))
        ctot = sum(eq[k] for k in ("c_f", "c_a", "c_s", "c_sa"))
        ell = np.sqrt(P.D_f / (P.delta0_plus * P.a_max * th0 + P.alpha_plus))
        cells = []
        for V in (0.03, 0.1, 0.3, 1.0):
            x, c = edge_integrin_layer(P, V, theta)
            i1 = int(np.searchsorted(x, 1.0))
            cs = c["c_sa"] / eq["c_sa"]
            cells.append(f"{cs[i1]:.3f}, {cs[-1]:.3f}; {c['c_sa'].max() / c['c_sa'][-1]:.2f}")
        print(f"| {name} | {ctot / P.c_f0:.0f} | " + " | ".join(cells) + f" | {P.D_f * P.c_f0 / (ell * ctot):.3f} |")


def cli_run(name, toks, opts=OPTS, log=None):
    """One CLI run into runs/cell2d_full/<name>.h5 (-cell_overwrite); returns the file."""
    os.makedirs(OUT, exist_ok=True)
    h5 = os.path.join(OUT, name + ".h5")
    cmd = [os.path.join(ROOT, ".venv", "bin", "petsccell"), "-options_file", opts, "-cell_progress", "30",
           "-cell_overwrite", "-cell_output", h5] + list(toks)
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    t0 = time.time()
    r = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, env=env)
    tail = (r.stderr.strip().splitlines() or r.stdout.strip().splitlines() or ["?"])[-1]
    print(f"{name}: exit {r.returncode} after {time.time() - t0:.0f} s: {tail}", flush=True)
    return h5


def crossing_times(t, v, levels=(1e-3, 1e-2, 1e-1)):
    """First time |v| exceeds each level (log-linear between records; nan if never)."""
    out = []
    lv = np.log(np.maximum(np.abs(v), 1e-300))
    for L in levels:
        k = np.flatnonzero(np.abs(v) > L)
        if len(k) == 0 or k[0] == 0:
            out.append(float("nan"))
            continue
        i = k[0]
        w = (np.log(L) - lv[i - 1]) / (lv[i] - lv[i - 1])
        out.append(float(t[i - 1] + w * (t[i] - t[i - 1])))
    return out


def summary(h5):
    """Per-record summary lines of a 2-D run file (t, |V|, theta centre/edge ring means, m_b
    centre/edge, c_sa edge/centre, sticky share, V_in max, min cos alpha, mb and adhesion offsets)."""
    import h5py
    lines = []
    with h5py.File(h5, "r", swmr=True, locking=False) as f:
        t = f["t"][:]
        sp = f["observables/speed"][:]
        F = f["fields"]
        for k in range(len(t)):
            th = F["theta"][k]
            csa = F["c_sa"][k]
            s = f"{t[k]:7.2f} {sp[k]:10.3e} {th[0].mean():.4f}/{th[-1].mean():.4f}"
            if "myosin/m_b" in f:
                mb = f["myosin/m_b"][k]
                s += f" {mb[0].mean():7.2f}/{mb[-1].mean():6.2f}"
            s += f" {csa[-1].mean() / csa[0].mean():6.3f} {f['diagnostics/min_cos_alpha'][k]:6.3f}"
            if "observables/sticky_fraction" in f:
                s += f" {f['observables/sticky_fraction'][k]:5.2f} {f['observables/V_in_max'][k]:6.3f}"
            s += f" {f['diagnostics/adhesion_offset'][k]:+.3f}"
            if "diagnostics/mb_offset" in f:
                s += f" {f['diagnostics/mb_offset'][k]:+.3f}"
            lines.append(s)
        status = f["run/status"][()].decode().strip() if "run/status" in f else "?"
        reason = f["run/reason"][()].decode().strip() if "run/reason" in f else ""
    return ("      t    |V|        theta c/e     m_b c/e  csa e/c  cosmin stick Vinmax adh_off mb_off\n"
            + "\n".join(lines) + f"\nstatus {status} {reason}")


def onset(model, gr, t_final):
    opts = {"cell2d": "options/cell2d.opts", "cell2d_full": OPTS}[model]
    rows = []
    for Nr, Nphi in gr:
        h5 = cli_run(f"onset_{model}_{Nr}x{Nphi}", ["-cell_Nr", str(Nr), "-cell_Nphi", str(Nphi), "-cell_t_final",
                                                  str(t_final), "-cell_output_dt", "0.1"], opts)
        import h5py
        with h5py.File(h5, "r") as f:
            t, v = f["t"][:], f["observables/speed"][:]
        rows.append((f"{Nr}x{Nphi}", crossing_times(t, v), float(t[-1])))
        print(rows[-1], flush=True)
    with open(os.path.join(OUT, f"onset_{model}.md"), "w") as fh:
        fh.write(f"`python runs/cell2d_full_study.py onset {model} --grids {','.join(r[0] for r in rows)} "
                 f"--t_final {t_final:g}` ({opts}, seed 0, -cell_noise2d modes; 2-core VM, {time.strftime('%Y-%m-%d')}): "
                 "first time |V| exceeds the level (values at a time)\n\n| grid | 0.001 | 0.01 | 0.1 um/min | reached t |\n"
                 "|---|---|---|---|---|\n")
        for g, c, te in rows:
            fh.write(f"| {g} | " + " | ".join(f"{x:.3f}" for x in c) + f" | {te:.2f} |\n")


def main(argv=None):
    """The command line of runs/cell2d_full_study.py."""
    argv = sys.argv[1:] if argv is None else list(argv)
    if argv[:1] == ["run"]:
        print(summary(cli_run(argv[1], argv[2:])))
        return
    ap = argparse.ArgumentParser()
    ap.add_argument("what", choices=("rest", "homog", "bulk", "integrins", "onset", "run", "refine"))
    ap.add_argument("sets", nargs="*")
    ap.add_argument("--grids", default="16x32,32x64")
    ap.add_argument("--ns", default="0-8")
    ap.add_argument("--extra", default="", help="-cell_ tokens added to every set, comma-separated")
    ap.add_argument("--t_final", type=float, default=10.0)
    ap.add_argument("--bracket", default="2.2,2.4", help="refine: the first grid's two starting m_f0 [uM]")
    ap.add_argument("--mode", type=int, default=1, help="refine: the angular mode n whose onset is refined (default 1)")
    a = ap.parse_args(argv)
    if a.what == "onset":
        onset(a.sets[0], grids(a.grids), a.t_final)
        return
    import petsc4py
    petsc4py.init([sys.argv[0]])
    extra = [t for t in a.extra.split(",") if t]
    if a.what == "rest":
        rest(a.sets, grids(a.grids), ns_of(a.ns), extra)
    elif a.what == "homog":
        homog(a.sets, grids(a.grids), ns_of(a.ns), extra)
    elif a.what == "bulk":
        bulk(a.sets, extra)
    elif a.what == "refine":
        refine(a.sets or ["experiment"], grids(a.grids), extra, tuple(float(v) for v in a.bracket.split(",")),
               mode=a.mode)
    else:
        integrins_table()
