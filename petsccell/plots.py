"""Figures from a run file (h5py + matplotlib, no PETSc): `petsccell plot FILE.h5`."""
from __future__ import annotations

import numpy as np


def plot_run(path, png):
    import h5py
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    with h5py.File(path, "r", swmr=True) as f:
        t, vb = f["t"][:], f["v_b"][:]
        x, xf = f["x"][:], f["x_faces"][:]
        fl = {k: f["fields"][k][-1] for k in f["fields"]}
        F = f["force/F"][-1] if "force/F" in f else None
        title = f.attrs.get("command_line", path)
        amax = float(f.attrs.get("param:a_max", 800.0))
    fig, ax = plt.subplots(2, 2, figsize=(11, 7.5))
    a = ax[0, 0]
    a.plot(t, vb, "k-")
    a.axhline(0, color="0.7", lw=0.8)
    a.set_xlabel("t [min]")
    a.set_ylabel("v_b [um/min]")
    a.set_title("migration speed")
    a = ax[0, 1]
    a.plot(x, amax * fl["theta"], label="a = a_max theta [uM]")
    for k in ("m_f", "m_b"):
        if k in fl:
            a.plot(x, fl[k], label=f"{k} [uM]")
    a.set_xlabel("y [um] (front at y = L for v_b > 0)")
    a.legend(fontsize=8)
    a.set_title(f"final profiles, t = {t[-1]:.4g} min")
    a = ax[1, 0]
    for k in ("c_sa", "c_s", "c_f", "c_a"):
        if k in fl:
            a.plot(x, fl[k], label=k)
    a.set_xlabel("y [um]")
    a.set_ylabel("integrins [1/um^2]")
    a.legend(fontsize=8)
    a = ax[1, 1]
    a.plot(xf, fl["v"], label="v~ (relative to cell) [um/min]")
    a.plot(xf, fl["v"] + vb[-1], "--", label="v = v~ + v_b [um/min]")
    a.set_xlabel("y [um]")
    if F is not None:
        b = a.twinx()
        b.plot(xf, F, "r-", lw=0.8)
        b.set_ylabel("traction F [Pa/um]", color="r")
    a.legend(fontsize=8, loc="upper left")
    fig.suptitle(str(title)[:140], fontsize=8)
    fig.tight_layout()
    fig.savefig(png, dpi=110)
    plt.close(fig)
    return png


def vb_series(path):
    import h5py
    with h5py.File(path, "r", swmr=True) as f:
        return np.asarray(f["t"][:]), np.asarray(f["v_b"][:])
