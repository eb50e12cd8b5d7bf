"""The verification tables of docs/travelling.md: the 2-D travelling-wave tool (``runs/travelling_tables.py``).

The computations of runs/travelling_tables.py; the command line is ``main``.
"""
from __future__ import annotations

import math
import os
import subprocess
import sys
import tempfile
import time

import h5py
import numpy as np

from .. import keller_segel as ks
from .. import params
from ..branches import _write_state
from ..provenance import ROOT
from ..travelling import branch_type, locate_crossing, radial_solver, spectrum, transfer, wave_start

OPTS = os.path.join(ROOT, "options", "keller_segel.opts")
CELL = os.path.join(ROOT, ".venv", "bin", "petsccell")
Z = 0.1


def build(Nr, Nphi, P, gamma=0.05, diffusion="linear", a=0.0):
    vals = {"model": "keller_segel", "Nr": Nr, "Nphi": Nphi, "ks_P": P, "ks_Z": Z, "ks_gamma": gamma,
            "ks_frame_relax": 1.0, "ks_a": a}
    return params.build(vals, {"ks_diffusion": diffusion})


def onset(Nr, Nphi, gamma=0.05, diffusion="linear", a=0.0, speeds=(0.02, 0.04)):
    D = ks.phi_derivatives(1.0, diffusion, a)
    Pc0 = ks.critical_activity(1.0, Z) * D[0]
    P = build(Nr, Nphi, 0.97 * Pc0, gamma, diffusion, a)
    m = ks.KellerSegelCell(P)
    S, X = radial_solver(m, "ks_P")
    t0 = time.perf_counter()
    p = S.classify(S.solve(X))
    S.set_param(1.06 * p.lam)
    q = S.classify(S.solve(p.X.copy()))
    lc, pc, vec, slope = locate_crossing(S, p, q)
    t1 = time.perf_counter()
    SW, first = wave_start(S.m.model, pc.X, S.m, S._transient_model(), vec, lc, "ks_P", list(speeds))
    t2 = time.perf_counter()
    return {"lc": lc, "slope": slope, "bt": branch_type(lc, slope, first), "first": first, "SW": SW,
            "t_onset": t1 - t0, "t_waves": t2 - t1, "model": m, "P": P}


def orders(e):
    return [math.log2(abs(e[k] / e[k + 1])) for k in range(len(e) - 1)]


def table_A():
    print("## A. The n = 1 branch point found by the tool against the closed form\n")
    al = ks.critical_activity(1.0, Z)
    print(f"R = 1, Z = {Z}, gamma = 0.05, m0 = 1, multiplier reading; alpha_c = {al:.12f} (closed form).\n")
    print("| grid | P_c^h | relative error | observed order | radial Newton + eigenvalue solves [s] |")
    print("|---|---|---|---|---|")
    errs = []
    out = {}
    for Nr, Nphi in ((16, 32), (32, 64), (64, 128)):
        r = onset(Nr, Nphi, speeds=(0.02,))
        e = r["lc"] / al - 1.0
        errs.append(e)
        o = f"{orders(errs)[-1]:.2f}" if len(errs) > 1 else "-"
        print(f"| {Nr}x{Nphi} | {r['lc']:.10f} | {e:+.3e} | {o} | {r['t_onset']:.1f} |")
        out[(Nr, Nphi)] = r
        sys.stdout.flush()
    print()
    return out


CASES = [("linear", 0.0, 0.05), ("linear", 0.0, 0.5), ("quadratic", -0.5, 0.5), ("quadratic", 1.0, 0.05)]


def table_B():
    print("## B. Branch type: P - P_c^h = c2 V^2 + c4 V^4 from the first waves (V = 0.02, 0.04)\n")
    print("| diffusion | a | gamma | closed-form P_2 | grid | c2 | relative error | type (tool) | "
          "omega | Newton its (V = 0.02, 0.04) |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for dif, a, gam in CASES:
        wn = ks.pitchfork(1.0, Z, gam, 1.0, D=ks.phi_derivatives(1.0, dif, a))
        for Nr, Nphi in ((16, 32), (32, 64)):
            r = onset(Nr, Nphi, gam, dif, a)
            c2 = r["bt"]["c2"]
            om = max(abs(q.indicators["omega"]) for q in r["first"])
            its = ", ".join(str(q.newton_its) for q in r["first"])
            print(f"| {dif} | {a:g} | {gam:g} | {wn['P_2']:+.6f} | {Nr}x{Nphi} | {c2:+.6f} | "
                  f"{c2 / wn['P_2'] - 1:+.2e} | {r['bt']['type']} | {om:.1e} | {its} |")
            sys.stdout.flush()
    print()


def table_C(r):
    print("## C. Speed against the distance from the bifurcation (32 x 64, linear, gamma = 0.05)\n")
    wn = ks.pitchfork(1.0, Z, 0.05, 1.0)
    SW, lc, slope = r["SW"], r["lc"], r["slope"]
    print(f"P_c^h = {lc:.10f}, d(n = 1 rate)/dP = {slope:+.4f} at P_c^h; closed-form P_2 = {wn['P_2']:+.6f}.\n")
    print("| V | P - P_c^h | sqrt((P - P_c^h)/P_2)/V | flattening | rightmost regular eigenvalue (n) | "
          "-2 P_2 slope V^2 | neutral modes | Newton its | s |")
    print("|---|---|---|---|---|---|---|---|---|")
    prev = r["first"][-1]
    for V in (0.05, 0.1, 0.15, 0.2, 0.3):
        Y = prev.X.copy()
        t0 = time.perf_counter()
        q = SW.solve_at_speed(Y, V)
        SW.classify(q)
        dt = time.perf_counter() - t0
        dP = q.lam - lc
        neu = ", ".join(f"{k} {z.real:+.0e}" for k, z in q.neutral)
        print(f"| {V:g} | {dP:.4e} | {math.sqrt(max(dP, 0) / wn['P_2']) / V:.4f} | {q.indicators['flattening']:+.4f} | "
              f"{q.eigs[0].real:+.4e} ({q.parities[0]}) | {-2 * wn['P_2'] * slope * V * V:+.4e} | {neu} | "
              f"{q.newton_its} | {dt:.1f} |")
        sys.stdout.flush()
        prev = q
    print()


def _run(args, tmp):
    r = subprocess.run([CELL, *args], capture_output=True, text=True, cwd=tmp, timeout=3000)
    if r.returncode != 0:
        raise RuntimeError(r.stdout[-2000:] + r.stderr[-2000:])
    return r


def _series(path):
    with h5py.File(path, "r") as f:
        return f["t"][()], f["observables/speed"][()], f["fields/S"][()][:, -1, :]


def table_D():
    print("## D. Consistency with time stepping (16 x 32; values at times of TS runs)\n")
    tmp = tempfile.mkdtemp(prefix="tw_ts_")
    rows = []
    # stable: the supercritical wave (linear, gamma = 0.05) at V = 0.1
    # unstable: the subcritical wave (quadratic a = -0.5, gamma = 0.5) at V = 0.1, perturbed
    for tag, dif, a, gam in (("stable", "linear", 0.0, 0.05), ("unstable", "quadratic", -0.5, 0.5)):
        r = onset(16, 32, gam, dif, a, speeds=(0.05, 0.1))
        q = r["first"][-1]
        SW = r["SW"]
        SW.classify(q)
        tm = SW._transient_model()
        tm.set_param("ks_P", q.lam)
        Xt = transfer(SW.m, q.X, tm)
        spec = spectrum(tm, Xt)
        lam1 = spec["regular"][0]
        if tag == "unstable":        # perturb along the unstable mode (relative 1e-3 in V)
            v = spec["vectors"][0]
            gv = tm.globals_of(v)["V_x"]
            Xt.axpy(1e-4 / gv, v)
        for v in spec["vectors"]:
            v.destroy()
        start = os.path.join(tmp, f"{tag}_start.h5")
        Pq = params.with_values(r["P"], ks_P=q.lam)
        _write_state(tm, Xt, start, Pq, ["travelling_tables.py"])
        run = os.path.join(tmp, f"{tag}_run.h5")
        args = ["-options_file", OPTS, "-cell_Nr", "16", "-cell_Nphi", "32", "-cell_ks_gamma", f"{gam:g}",
                "-cell_ks_diffusion", dif, "-cell_ks_a", f"{a:g}", "-cell_ks_P", repr(q.lam),
                "-cell_restart", start, "-cell_t_final", "30" if tag == "stable" else "100", "-cell_output_dt", "0.5", "-cell_output", run,
                "-ts_rtol", "1e-8", "-ts_atol", "1e-8"]
        t0 = time.perf_counter()
        _run(args, tmp)
        wall = time.perf_counter() - t0
        t, sp, S = _series(run)
        R = np.sqrt(2 * S)
        if tag == "stable":
            drift = np.max(np.abs(sp - q.value)) / q.value
            dR = np.max(np.abs(R.max(axis=1) - R[0].max())) + np.max(np.abs(R.min(axis=1) - R[0].min()))
            rows.append(f"| stable wave (linear, gamma = 0.05), P = {q.lam:.8f} | V* = {q.value:.6f} | "
                        f"{lam1.real:+.4e} | max \\|V(t) - V*\\|/V* over t <= 30: {drift:.2e}; shape (R range) "
                        f"drift {dR:.2e} | {wall:.0f} |")
        else:
            dv = np.abs(sp - q.value)
            sel = (t >= 5.0) & (dv > 0) & (dv < 0.3 * q.value)
            k = np.polyfit(t[sel], np.log(dv[sel]), 1)[0] if np.sum(sel) > 3 else float("nan")
            rows.append(f"| unstable wave (quadratic a = -0.5, gamma = 0.5), P = {q.lam:.8f} | V* = {q.value:.6f} | "
                        f"{lam1.real:+.4e} | growth of \\|V(t) - V*\\| fitted on t in [5, 100] (where < 0.3 V*): "
                        f"{k:+.4e} ({k / lam1.real - 1:+.1e} relative); \\|V - V*\\| {dv[0]:.1e} -> {dv[-1]:.1e} | "
                        f"{wall:.0f} |")
        sys.stdout.flush()
    print("| case | wave | computed rightmost regular eigenvalue | TS run (BDF, rtol = atol = 1e-8) | wall [s] |")
    print("|---|---|---|---|---|")
    for row in rows:
        print(row)
    print()


def main():
    """The command line of runs/travelling_tables.py."""
    t0 = time.perf_counter()
    print("# Travelling waves of the Keller-Segel cell through the 2-D tool (petsccell/travelling.py)\n")
    print(f"`OMP_NUM_THREADS=1 .venv/bin/python runs/travelling_tables.py > runs/travelling_tables.md`, "
          f"{time.strftime('%Y-%m-%d')}, 2-core project VM (shared with other jobs), 1 rank, MUMPS LU.\n")
    which = sys.argv[1:] or ["A", "B", "C", "D"]
    if "A" in which or "C" in which:
        table_A()
    if "B" in which:
        table_B()
    if "C" in which:
        table_C(onset(32, 64, speeds=(0.02, 0.04)))
    if "D" in which:
        table_D()
    print(f"total {time.perf_counter() - t0:.0f} s")
