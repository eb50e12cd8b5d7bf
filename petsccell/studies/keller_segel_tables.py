"""The verification tables of docs/keller_segel.md: the free-boundary Keller-Segel cell (``runs/keller_segel_tables.py``).

The computations of runs/keller_segel_tables.py; the command line is ``main``.
"""
from __future__ import annotations

import math
import time

import numpy as np

from .. import keller_segel as ks
from ..arraycore import ArrayDAE, mode_rates
from ..ks_travelling import TravellingWave, secant_root

RELAX = 1e3


def orders(e):
    return [math.log2(abs(e[k] / e[k + 1])) for k in range(len(e) - 1)]


def fmt_orders(e):
    return ", ".join(f"{o:.2f}" for o in orders(e))


def top_rate(A, x, n):
    if n == 0:
        lam, _ = mode_rates(*ks.mode0_matrices(A, x)[:2])
        lam = lam[np.abs(lam) > 1e-9]
    else:
        lam, _ = mode_rates(*A.mode_matrices(0.0, x, n)[:2])
        if n == 1:
            lam = lam[np.abs(lam + RELAX) > 1e-6 * RELAX]
    return lam[0].real


def radial(Nr, Nphi, **kw):
    m = ks.KellerSegel(Nr, Nphi, frame_relax=RELAX, **kw)
    A = ArrayDAE(m)
    f, g = m.radial_fields()
    return m, A, A.pack(f, g)


def discrete_onset(Nr, Nphi, R, Z, gamma):
    ac = ks.critical_activity(R, Z)
    M = math.pi * R * R          # m0 = 1

    def rate(P):
        m, A, x = radial(Nr, Nphi, Z=Z, P=P, gamma=gamma, R0=R, M=M)
        return top_rate(A, x, 1)
    return secant_root(rate, 0.95 * ac, 1.05 * ac)


def table_A():
    print("## A. The n = 1 onset: critical activity alpha_c = P_c m0/Phi'(m0)\n")
    print("gamma = 0.05, m0 = 1; discrete onset = zero of the rightmost n = 1 rate (secant in P).\n")
    print("| R | Z | alpha_c (closed form) | rel. error 16x32 | 32x64 | 64x128 | observed orders |")
    print("|---|---|---|---|---|---|---|")
    for R, Z in ((1.0, 0.1), (1.0, 1.0), (1.0, 0.02)):
        ac = ks.critical_activity(R, Z)
        e = [(discrete_onset(Nr, Nphi, R, Z, 0.05) - ac) / ac for Nr, Nphi in ((16, 32), (32, 64), (64, 128))]
        print(f"| {R:g} | {Z:g} | {ac:.12f} | {e[0]:+.3e} | {e[1]:+.3e} | {e[2]:+.3e} | {fmt_orders(e)} |")
    print()


def table_B():
    R, Z, gam = 1.0, 0.1, 0.05
    ac = ks.critical_activity(R, Z)
    print("## B. Growth rates of the radial state (R = 1, Z = 0.1, gamma = 0.05, m0 = 1)\n")
    print("Rightmost rate of angular mode n (n = 1: the translation left out; n = 0: multiplier "
          "reading, the two conservation zeros left out); discrete = mode block of the exact "
          "Jacobian (`ArrayDAE.mode_matrices`, `keller_segel.mode0_matrices`).\n")
    print("| P/P_c | n | lambda (Bessel root) | rel. error 16x32 | 32x64 | 64x128 | observed orders |")
    print("|---|---|---|---|---|---|---|")
    for fac in (0.8, 1.2):
        P = fac * ac
        errs = {n: [] for n in (0, 1, 2, 3)}
        lams = {}
        for Nr, Nphi in ((16, 32), (32, 64), (64, 128)):
            m, A, x = radial(Nr, Nphi, Z=Z, P=P, gamma=gam)
            for n in errs:
                if n == 0 and Nr > 32:
                    continue          # the dense n = 0 block: 32 x 64 at most
                lam = top_rate(A, x, n)
                if n == 0:
                    ex = float(ks.radial_mode0_rates(R, Z, P, 1.0, count=1)[0])
                else:
                    ex = ks.Dispersion(n, R, Z, P, 1.0, gamma=gam).root(lam)
                lams[n] = ex
                errs[n].append((lam - ex) / abs(ex))
        for n, e in errs.items():
            cols = [f"{v:+.3e}" for v in e] + ["(dense: not run)"] * (3 - len(e))
            print(f"| {fac:g} | {n} | {lams[n]:.10f} | {' | '.join(cols)} | {fmt_orders(e)} |")
    print()


def discrete_P2(Nr, Nphi, Z, gamma, kw, speeds=(0.01, 0.02, 0.03)):
    D = ks.phi_derivatives(1.0, kw.get("diffusion", "linear"), kw.get("a", 0.0))
    wn = ks.pitchfork(1.0, Z, gamma, 1.0, D=D)
    m = ks.KellerSegel(Nr, Nphi, Z=Z, P=wn["P_c"], gamma=gamma, **kw)
    tw = TravellingWave(m)
    br = tw.branch(list(speeds))
    V = np.array([b["V"] for b in br[:3]])
    P = np.array([b["P"] for b in br[:3]])
    co = np.linalg.solve(np.column_stack([np.ones(3), V**2, V**4]), P)      # the first 3 speeds
    return co, wn, tw, br


def table_C():
    print("## C. The weakly nonlinear branch P = P_c + P_2 V^2 (R = 1, Z = 0.1, m0 = 1, multiplier)\n")
    print("Closed form: `keller_segel.pitchfork` (Chebyshev N = 48, converged to 1e-12). Discrete: "
          "travelling waves at V = 0.01, 0.02, 0.03 (`keller_segel.TravellingWave`), P_2 of the "
          "fit P_c + P_2 V^2 + P_4 V^4.\n")
    print("| diffusion | gamma | P_c | P_2 (closed form) | rho_22 | type | P_2 rel. error 8x16 | 16x32 | 32x64 "
          "| orders |")
    print("|---|---|---|---|---|---|---|---|---|---|")
    for label, kw, gam in (("linear", {}, 0.05), ("linear", {}, 0.5),
                           ("quadratic a = -0.5", {"diffusion": "quadratic", "a": -0.5}, 0.5),
                           ("quadratic a = +1", {"diffusion": "quadratic", "a": 1.0}, 0.05)):
        e = []
        for Nr, Nphi in ((8, 16), (16, 32), (32, 64)):
            co, wn, _, _ = discrete_P2(Nr, Nphi, 0.1, gam, kw)
            e.append((co[1] - wn["P_2"]) / abs(wn["P_2"]))
        typ = "supercritical" if wn["P_2"] > 0 else "subcritical"
        print(f"| {label} | {gam:g} | {wn['P_c']:.8f} | {wn['P_2']:+.8f} | {wn['rho_22']:+.6f} | {typ} | "
              f"{e[0]:+.3e} | {e[1]:+.3e} | {e[2]:+.3e} | {fmt_orders(e)} |")
    print()


def table_D():
    print("## D. Speed against the distance from the bifurcation (32 x 64)\n")
    print("Discrete travelling waves continued in V (secant predictor, steps 0.01); P_c^h = the discrete "
          "onset (fit of C); V_wnl = sqrt((P - P_c^h)/P_2) with the closed-form P_2; shape = (R(0) + R(pi) - "
          "R(pi/2) - R(3 pi/2))/(2 R) (< 0: shorter along the motion); m_max = max m.  The quadratic case "
          "stops before V = 0.2: m_max reaches 1/|a| = 2, where Phi'(m) = 1 + a m vanishes (the diffusion "
          "degenerates; no fold of the branch before).\n")
    print("| diffusion | gamma | V | P - P_c^h | V_wnl | V_wnl/V | shape | m_max |")
    print("|---|---|---|---|---|---|---|---|")
    for label, kw, gam, vmax, show in (("linear", {}, 0.05, 0.2, (0.05, 0.1, 0.15, 0.2)),
                                       ("quadratic a = -0.5", {"diffusion": "quadratic", "a": -0.5}, 0.5, 0.19,
                                        (0.05, 0.1, 0.15, 0.19))):
        speeds = [0.01, 0.02, 0.03] + [round(v, 3) for v in np.arange(0.04, vmax + 1e-9, 0.01)]
        co, wn, tw, br = discrete_P2(32, 64, 0.1, gam, kw, speeds=speeds)
        Pc = co[0]
        pg = tw.m.pg
        for b in br:
            if b["V"] not in show:
                continue
            f, g = tw.fields(b["y"])
            Rr = np.sqrt(2.0 * f["S"][-1])
            at = lambda ang: float(np.interp(ang, pg.phi, Rr, period=2 * np.pi))
            shape = (at(0.0) + at(np.pi) - at(0.5 * np.pi) - at(1.5 * np.pi)) / (2.0 * tw.m.R0)
            dP = b["P"] - Pc
            vw = math.sqrt(dP / wn["P_2"]) if dP / wn["P_2"] > 0 else float("nan")
            mmax = float((f["mS"] / f["S"]).max())
            print(f"| {label} | {gam:g} | {b['V']:g} | {dP:+.6e} | {vw:.5f} | {vw / b['V']:.4f} | "
                  f"{shape:+.5f} | {mmax:.4f} |")
    print()


def table_E():
    print("## E. Quadratic diffusion Phi = m + a m^2/2: where the pitchfork changes type (R = 1, Z = 0.1, m0 = 1)\n")
    print("a* = the zero of the closed-form P_2(a) (`keller_segel.quadratic_switch`); the discrete "
          "P_2 (16 x 32, as in C) at a* -+ 0.1.\n")
    print("| gamma | a* | P_2 closed (a* - 0.1) | discrete | P_2 closed (a* + 0.1) | discrete |")
    print("|---|---|---|---|---|---|")
    for gam in (0.05, 0.5):
        a = ks.quadratic_switch(1.0, 0.1, gam, 1.0)
        row = [f"{gam:g}", f"{a:.8f}"]
        for da in (-0.1, 0.1):
            kw = {"diffusion": "quadratic", "a": a + da}
            co, wn, _, _ = discrete_P2(16, 32, 0.1, gam, kw)
            row += [f"{wn['P_2']:+.5e}", f"{co[1]:+.5e}"]
        print("| " + " | ".join(row) + " |")
    print()


def table_F():
    print("## F. The branch type with linear diffusion over a parameter scan (closed form, R = 1, m0 = 1)\n")
    print("P_2 of `keller_segel.pitchfork` (Phi = m); > 0: supercritical.\n")
    gams = (0.005, 0.05, 0.5, 5.0)
    print("| Z \\ gamma | " + " | ".join(f"{g:g}" for g in gams) + " |")
    print("|---|" + "---|" * len(gams))
    for Zv in (0.02, 0.1, 0.5, 2.0):
        vals = [ks.pitchfork(1.0, Zv, g, 1.0)["P_2"] for g in gams]
        print(f"| {Zv:g} | " + " | ".join(f"{v:+.5e}" for v in vals) + " |")
    print()


def main():
    import sys
    only = sys.argv[1] if len(sys.argv) > 1 else "ABCDEF"
    t0 = time.time()
    from .. import study
    print(study.title("Keller-Segel verification tables (steady problems only; docs/keller_segel.md)",
                      "OMP_NUM_THREADS=1 .venv/bin/python runs/keller_segel_tables.py > runs/keller_segel_tables.md"))
    print(f"\nLoad average at start: {study.load()}.\n")
    for k in only:
        {"A": table_A, "B": table_B, "C": table_C, "D": table_D, "E": table_E, "F": table_F}[k]()
    print(f"(wall time {time.time() - t0:.0f} s)")


