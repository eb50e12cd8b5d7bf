"""The values docs/reproduction.md Part 3 quotes of a 2-D run, read from its run file
(``runs/cell2d_table.py``).

The computations of ``runs/cell2d_table.py`` (its docstring: the command line and what each
column is); ``main`` is that command line.  Every value is a value at a time (the record
nearest each requested time) of the run file, except the crossing times (log-linear between
records) and the drifts (over the whole run).
"""
from __future__ import annotations

import argparse

import numpy as np

from ..provenance import code_state
from .cell2d_full import crossing_times


def _ring(a):
    """Ring means of a (Nr, Nphi) field: centre (first ring) and edge (last ring)."""
    return float(a[0].mean()), float(a[-1].mean())


def record(f, k):
    """The quoted values of record k of an open run file."""
    F = f["fields"]
    phi = f["grid/phi"][:]
    th, csa, ca, p = (F[n][k] for n in ("theta", "c_sa", "c_a", "p"))
    vr = F["v_x"][k] * np.cos(phi) + F["v_y"][k] * np.sin(phi)
    V = f["globals/V"][k]
    cen = f["centroid"][k]
    R = np.hypot(*(f["edge"][k] - cen).T)
    out = {"t": float(f["t"][k]), "speed": float(np.hypot(*V))}
    out["theta"] = _ring(th)
    out["c_sa"] = _ring(csa)
    out["c_a"] = _ring(ca)
    pc, pe = _ring(p)
    out["dp"] = pc - pe
    out["inward_vr"] = float(max(0.0, -vr.mean(axis=1).min()))
    out["R"] = (float(R.min()), float(R.max()))
    if out["speed"] > 0.0:             # the edge cells of the front and rear columns along V
        ang = np.arctan2(V[1], V[0])
        jf = int(np.argmin(np.abs(np.angle(np.exp(1j * (phi - ang))))))
        jr = int(np.argmin(np.abs(np.angle(np.exp(1j * (phi - ang - np.pi))))))
        out["front_rear_theta"] = (float(th[-1, jf]), float(th[-1, jr]))
        out["front_rear_csa"] = (float(csa[-1, jf]), float(csa[-1, jr]))
    for n in ("min_cos_alpha", "detached_fraction", "adhesion_offset", "actin_offset", "force_balance_rel"):
        if "diagnostics/" + n in f:
            out[n] = float(f["diagnostics/" + n][k])
    if "myosin/m_b" in f:
        out["m_b"] = _ring(f["myosin/m_b"][k])
    return out


def table(h5, times):
    """Markdown: one row per requested time, then the run's crossing times, drifts and end."""
    import h5py
    with h5py.File(h5, "r", swmr=True, locking=False) as f:
        t = f["t"][:]
        ks = sorted({int(np.argmin(np.abs(t - T))) for T in times})
        rows = [record(f, k) for k in ks]
        sp = f["observables/speed"][:]
        area = f["observables/area"][:]
        fb = f["diagnostics/force_balance_rel"][:]
        status = f["run/status"][()].decode().strip() if "run/status" in f else "?"
        reason = f["run/reason"][()].decode().strip() if "run/reason" in f else ""
        t_end = float(f["run/t_end"][()]) if "run/t_end" in f else float(t[-1])
    cols = ["t [min]", "θ centre / edge (ratio)", "c_sa centre / edge", "c_a centre / edge", "p centre − edge [Pa]",
            "largest ring-mean inward v_r", "R range [µm]", "\\|V\\| [µm/min]", "front / rear edge θ",
            "front / rear edge c_sa", "min cos α", "detached", "adhesion / F-actin offset along V [µm]"]
    lines = ["| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for r in rows:
        th, cs, ca = r["theta"], r["c_sa"], r["c_a"]
        fr = r.get("front_rear_theta")
        fc = r.get("front_rear_csa")
        lines.append("| " + " | ".join([
            f"{r['t']:.3f}", f"{th[0]:.4f} / {th[1]:.4f} ({th[0] / th[1]:.3f})", f"{cs[0]:.0f} / {cs[1]:.0f}",
            f"{ca[0]:.1f} / {ca[1]:.1f}", f"{r['dp']:+.3f}", f"{r['inward_vr']:.3f}",
            f"{r['R'][0]:.4f}–{r['R'][1]:.4f}", f"{r['speed']:.3e}",
            f"{fr[0]:.4f} / {fr[1]:.4f}" if fr else "–", f"{fc[0]:.0f} / {fc[1]:.0f}" if fc else "–",
            f"{r.get('min_cos_alpha', float('nan')):.3f}", f"{r.get('detached_fraction', float('nan')):.3f}",
            f"{r.get('adhesion_offset', float('nan')):+.3f} / {r.get('actin_offset', float('nan')):+.3f}"]) + " |")
    c = crossing_times(t, sp)
    lines.append("")
    lines.append(f"\\|V\\| first above 0.001 / 0.01 / 0.1 µm/min at t = {c[0]:.3f} / {c[1]:.3f} / {c[2]:.3f} min; "
                 f"area drift {np.abs(area / area[0] - 1).max():.1e} (relative, whole run); largest "
                 f"force_balance_rel {np.nanmax(fb):.1e}; {len(t)} records to t = {t[-1]:.3f} min; run status "
                 f"{status} at t = {t_end:.3f} min{': ' + reason if reason else ''}")
    return "\n".join(lines)


def main(argv=None):
    """The command line of runs/cell2d_table.py."""
    ap = argparse.ArgumentParser(description="values at times of a 2-D run file")
    ap.add_argument("h5")
    ap.add_argument("--times", type=float, nargs="+", default=[0.0, 1.0, 5.0, 7.5, 10.0])
    a = ap.parse_args(argv)
    print(f"`python runs/cell2d_table.py {a.h5} --times {' '.join(f'{x:g}' for x in a.times)}` "
          f"({code_state()}): values at times of the run file\n")
    print(table(a.h5, a.times))
