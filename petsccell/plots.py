"""Figures from a run file (h5py + matplotlib, no PETSc): `petsccell plot FILE.h5`.

Panels as in the paper's Figs. TauSym/TauPol: (a) F-actin a = a_max theta, m_f, m_b with
the traction F and the cortical velocity v_c; (b) the four integrin states; (c) v_b(t)
(and the tip velocities V in the full model); (d) the network velocity relative to the
cell and, in the full model, the pressure p.
"""
from __future__ import annotations

import json
import os

import numpy as np

from . import plots2d
from .files import OutputError, figure_metadata, open_run
from .models import MODELS


def run_summary(path):
    """{'run_id', 'n'} of a run file; OutputError (one line) if it is not a complete petsccell
    run file with at least one record."""
    with open_run(path) as f:
        if "t" not in f or "fields" not in f:
            raise OutputError(f"'{path}' is not a petsccell run file (no /t or /fields)")
        n = len(f["t"])
        if n == 0:
            raise OutputError(f"'{path}' holds no records (the run stopped before its first output)")
        rid = f.attrs.get("run_id", "")
        rid = rid.decode() if isinstance(rid, bytes) else str(rid)
        if not rid:        # a file of an earlier version: its figures belong to the file
            rid = "file:" + os.path.realpath(path)
        return {"run_id": rid, "n": n}


def headline_name(f):
    """The name of the headline observable of the model of an open run file (the model from
    the file's parameters; the registry declares its headline)."""
    name = f.attrs.get("param:model", "")
    name = name.decode() if isinstance(name, bytes) else str(name)
    if not name and "signature" in f.attrs:
        name = json.loads(f.attrs["signature"]).get("model", "")
    cls = MODELS.get(name or "simplified")
    if cls is None:
        raise OutputError(f"run file of an unknown model '{name}' (one of {', '.join(MODELS)})")
    return cls.headline


def headline_series(f):
    """(name, records) of the headline observable of an open run file: /observables/<name>,
    else (files of earlier versions) /globals/<name> or the root alias /<name>."""
    head = headline_name(f)
    for key in ("observables/" + head, "globals/" + head, head):
        if key in f:
            return head, np.asarray(f[key][:])
    raise OutputError(f"run file has no records of the headline observable '{head}'")


def _load(path, index=-1):
    with open_run(path) as f:
        # the records are those of /t (a file being written has its other record datasets
        # at least as long: output.RunWriter.flush writes /t last)
        t = f["t"][:]
        n = len(t)
        if not -n <= index < n:
            raise OutputError(f"'{path}' has {n} records: no record {index}")
        index = index % n
        head, series = headline_series(f)
        d = {"t": t, "head": series[:n], "headline": head, "x": f["x"][:], "x_faces": f["x_faces"][:],
             "fields": {k: f["fields"][k][index] for k in f["fields"]},
             "F": f["force/F"][index] if "force/F" in f else None,
             "tips": {k: f["tips"][k][:n] for k in f["tips"]} if "tips" in f else {},
             "title": str(f.attrs.get("command_line", path)),
             "a_max": float(f.attrs.get("param:a_max", 800.0)),
             "kappa": float(f.attrs.get("param:kappa", 1.0))}
    d["t_index"] = d["t"][index]
    return d


def plot_run(path, png, index=-1, run_id=""):
    """The figure of a run file: the 1-D panels below, or the 2-D snapshots (plots2d)."""
    if plots2d.is_2d(path):
        return plots2d.plot_run(path, png, run_id=run_id)
    import matplotlib                # (heavy: only when a figure is drawn; the Agg backend first)
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    d = _load(path, index)
    fl, x, xf = d["fields"], d["x"], d["x_faces"]
    vb = d["head"][index]                          # the 1-D headline: v_b, the frame velocity
    vc = d["kappa"] * fl["v"] + vb                 # cortical velocity on the faces
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))

    a = ax[0, 0]
    a.plot(x, d["a_max"] * fl["theta"], "k-", label="a [uM]")
    for k, st in (("m_f", "b--"), ("m_b", "b-")):
        if k in fl:
            a.plot(x, fl[k], st, label=f"{k} [uM]")
    a.set_xlabel("y [um] (front at y = L when v_b > 0)")
    a.set_ylabel("concentrations [uM]")
    b = a.twinx()
    if d["F"] is not None:
        b.plot(xf, d["F"], "r-", lw=0.9, label="F [Pa/um]")
    b.plot(xf, vc, "g-", lw=0.9, label="v_c [um/min]")
    b.axhline(0, color="0.8", lw=0.6)
    b.set_ylabel("F [Pa/um], v_c [um/min]")
    h1, l1 = a.get_legend_handles_labels()
    h2, l2 = b.get_legend_handles_labels()
    a.legend(h1 + h2, l1 + l2, fontsize=7, loc="upper center")
    a.set_title(f"(a) profiles at t = {d['t_index']:.4g} min, {d['headline']} = {vb:+.4g} um/min", fontsize=9)

    a = ax[0, 1]
    for k in ("c_sa", "c_s", "c_f", "c_a"):
        if k in fl:
            a.plot(x, fl[k], label=k)
    a.set_xlabel("y [um]")
    a.set_ylabel("integrins [1/um^2]")
    a.set_yscale("log")
    a.legend(fontsize=8)
    a.set_title("(b) integrin states", fontsize=9)

    a = ax[1, 0]
    a.plot(d["t"], d["head"], "k-", label=d["headline"])
    for side, st in (("left", "b-"), ("right", "r-")):
        k = f"V_{side}"
        if k in d["tips"]:
            a.plot(d["t"], d["tips"][k], st, lw=0.8, label=f"V {side} tip")
    a.axhline(0, color="0.7", lw=0.8)
    a.axvline(d["t_index"], color="0.85", lw=0.8)
    a.set_xlabel("t [min]")
    a.set_ylabel("[um/min]")
    a.legend(fontsize=8)
    a.set_title("(c) migration speed" + (" and tip polymerization" if d["tips"] else ""), fontsize=9)

    a = ax[1, 1]
    a.plot(xf, fl["v"], "k-", label="v~ = v - v_b [um/min]")
    a.axhline(0, color="0.8", lw=0.6)
    a.set_xlabel("y [um]")
    a.set_ylabel("network velocity relative to the cell")
    if "p" in fl:
        b = a.twinx()
        b.plot(x, fl["p"], "m-", lw=0.9)
        b.set_ylabel("p [Pa]", color="m")
    a.legend(fontsize=8, loc="upper left")
    a.set_title("(d) flow" + (" and pressure" if "p" in fl else ""), fontsize=9)

    fig.suptitle(d["title"][:150], fontsize=7)
    fig.tight_layout()
    meta = figure_metadata(run_id, path, png)
    fig.savefig(png, dpi=110, metadata=meta)
    plt.close(fig)
    return png


def vb_series(path):
    """(t, headline records) of a run file (1-D: v_b)."""
    with open_run(path) as f:
        t = np.asarray(f["t"][:])
        return t, headline_series(f)[1][:len(t)]
