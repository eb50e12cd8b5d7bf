"""Figures, animation and the ParaView sidecar of a 2-D cell run file (h5py + matplotlib,
no PETSc).

Run-file contract of the 2-D cell (docs/architecture.md, issue "2-D cell"): ``/t`` (n,)
min; ``/fields/<name>`` (n, Nr, Nphi) cell values; ``/grid/x``, ``/grid/y`` (n, Nr+1,
Nphi+1) lab-frame coordinates [um] of the cell corners of every record (corner ring 0 is
the centroid, column Nphi repeats column 0, so the mesh is closed); ``/centroid`` (n, 2)
um; ``/globals/V`` (n, 2) um/min; ``/area`` (n,) um^2; ``/diagnostics/<name>`` (n,); further
cell datasets (n, Nr, Nphi) of a model, e.g. the 2-D full model's concentrations
``/myosin/m_f``, ``/myosin/m_b`` (its unknowns are the contents S m).

A panel is named by its dataset: a field name (``theta`` = ``/fields/theta``) or a path
(``myosin/m_b``); a model declares its snapshot panels (``Model.PANELS``: cell2d theta,
c_sa; cell2d_full theta, c_sa, myosin/m_b), which ``plot_run`` and the defaults use.

- ``snapshots(path, png, times, fields)``: pseudocolour panels (rows: fields, columns:
  times; fields None = the model's panels) in a fixed window centred on each record's centroid (the paper's Fig.
  cellFragment: theta and c_sa at 1, 5, 10 min in a 22 um window);
- ``animation(path, gif, fields)``: the whole run as a GIF (Pillow);
- ``trajectory(path, png)``: centroid path, speed, area drift and the scalar diagnostics;
- ``write_xdmf(path, xmf)``: an XDMF 3 file that references the run file's datasets
  (no copy), so ParaView opens the run on the mapped grid with one time step per record
  (every /fields dataset and every other cell dataset, e.g. /myosin/m_b).
"""
from __future__ import annotations

import os

import numpy as np

from .files import figure_metadata, h5_owner, open_run
from .models import MODELS

LABELS = {"theta": r"$\theta$ (F-actin volume fraction)", "c_sa": r"$c_{sa}$ [1/$\mu$m$^2$]",
          "c_a": r"$c_a$ [1/$\mu$m$^2$]", "c_s": r"$c_s$ [1/$\mu$m$^2$]", "c_f": r"$c_f$ [1/$\mu$m$^2$]",
          "p": "p [Pa]", "myosin/m_b": r"$m_b$ [$\mu$M] (bound myosin)", "myosin/m_f": r"$m_f$ [$\mu$M] (free myosin)",
          "psi": r"$\psi$ [Pa]"}
DEFAULT_PANELS = ("theta", "c_sa")


def dataset(name):
    """The run-file path of a panel: a field name, or a path with a '/'."""
    return name if "/" in name else "fields/" + name


def panels_of(f):
    """The snapshot panels the run file's model declares (``Model.PANELS``), present in the
    file; cell2d's theta, c_sa for files of unknown models."""
    import json
    name = f.attrs.get("param:model", "")
    name = name.decode() if isinstance(name, bytes) else str(name)
    if not name and "signature" in f.attrs:
        name = json.loads(f.attrs["signature"]).get("model", "")
    cls = MODELS.get(name)
    panels = getattr(cls, "PANELS", DEFAULT_PANELS) if cls is not None else DEFAULT_PANELS
    return tuple(p for p in panels if dataset(p) in f) or DEFAULT_PANELS


def is_2d(path):
    """True if ``path`` is a 2-D run file (it has the per-record mapped grid)."""
    with open_run(path) as f:
        return "grid/x" in f and f["grid/x"].ndim == 3


def _open(path):
    f = open_run(path)
    for k in ("t", "grid/x", "grid/y"):
        if k not in f:
            f.close()
            raise KeyError(f"'{path}' is not a 2-D petsccell run file (no /{k})")
    if len(f["t"]) == 0:
        f.close()
        raise KeyError(f"'{path}' holds no records")
    return f


def record_index(t, when):
    """Index of the record nearest to time ``when`` (min)."""
    return int(np.argmin(np.abs(np.asarray(t) - when)))


def _frame(ax, f, i, name, window, vmin, vmax, cmap="viridis"):
    x, y = f["grid/x"][i], f["grid/y"][i]
    c = f["centroid"][i] if "centroid" in f else (x[0, 0], y[0, 0])
    q = ax.pcolormesh(x, y, f[dataset(name)][i], shading="flat", cmap=cmap, vmin=vmin, vmax=vmax)
    ax.plot(x[-1], y[-1], "k-", lw=0.6)
    ax.set_xlim(c[0] - window / 2, c[0] + window / 2)
    ax.set_ylim(c[1] - window / 2, c[1] + window / 2)
    ax.set_aspect("equal")
    ax.set_xticks([])
    ax.set_yticks([])
    return q


def _limits(f, name, idx):
    a = np.concatenate([np.ravel(f[dataset(name)][i]) for i in idx])
    return float(np.min(a)), float(np.max(a))


def default_times(t):
    """The paper's 1, 5, 10 min if the run covers them; 1, 5 min and the end if it ends
    between 5 and 10 min (a run stopped early); else the end, its half and its tenth."""
    t_end = float(t[-1])
    if t_end >= 10.0 - 1e-9:
        return (1.0, 5.0, 10.0)
    if t_end > 5.0:
        return (1.0, 5.0, t_end)
    return (0.1 * t_end, 0.5 * t_end, t_end)


def plot_run(path, png, run_id=""):
    """The figure of ``petsccell plot`` for a 2-D run file: snapshots at default_times."""
    with _open(path) as f:
        times = default_times(f["t"][:])
    return snapshots(path, png, times=times, run_id=run_id)


def snapshots(path, png, times=(1.0, 5.0, 10.0), fields=None, window=22.0, run_id=""):
    """Pseudocolour panels of ``fields`` (rows; None: the model's ``PANELS``) at ``times``
    (columns, nearest records) in a ``window`` um square centred on the centroid; one colour
    scale per field."""
    import matplotlib                # (heavy: only when a figure is drawn; the Agg backend first)
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    with _open(path) as f:
        fields = panels_of(f) if fields is None else tuple(fields)
        t = f["t"][:]
        idx = [record_index(t, w) for w in times]
        fig, axes = plt.subplots(len(fields), len(idx), figsize=(3.2 * len(idx) + 0.8, 3.0 * len(fields)),
                                 squeeze=False)
        for r, name in enumerate(fields):
            lo, hi = _limits(f, name, idx)
            for c, i in enumerate(idx):
                q = _frame(axes[r, c], f, i, name, window, lo, hi)
                axes[r, c].set_title(f"({chr(97 + r * len(idx) + c)}) {name}, t = {t[i]:.3g} min", fontsize=9)
            fig.colorbar(q, ax=axes[r, :].tolist(), shrink=0.85, label=LABELS.get(name, name))
        fig.suptitle(f"{os.path.basename(path)}: width of each panel {window:g} um", fontsize=9)
        fig.savefig(png, dpi=120, metadata=figure_metadata(run_id, path, png))
        plt.close(fig)
    return png


def animation(path, gif, fields=None, window=22.0, fps=8, max_frames=300, run_id=""):
    """The run as a GIF: one frame per record (at most ``max_frames``, evenly picked; fields
    None: the model's ``PANELS``); the GIF comment names the run ('petsccell run <id>')."""
    import matplotlib                # (heavy: only when a figure is drawn; the Agg backend first)
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from PIL import Image            # (matplotlib's image library: only for the animation)
    with _open(path) as f:
        fields = panels_of(f) if fields is None else tuple(fields)
        t = f["t"][:]
        idx = np.unique(np.linspace(0, len(t) - 1, min(len(t), max_frames)).round().astype(int))
        lims = {n: _limits(f, n, idx) for n in fields}
        fig, axes = plt.subplots(1, len(fields), figsize=(3.6 * len(fields), 3.6), squeeze=False)
        axes = axes[0]
        frames = []
        for i in idx:
            for ax, name in zip(axes, fields):
                ax.clear()
                _frame(ax, f, i, name, window, *lims[name])
                ax.set_title(f"{name}, t = {t[i]:.3g} min", fontsize=9)
            fig.canvas.draw()
            rgba = np.asarray(fig.canvas.buffer_rgba())
            frames.append(Image.fromarray(rgba[..., :3].copy()).convert("P", palette=Image.ADAPTIVE))
        plt.close(fig)
    frames[0].save(gif, save_all=True, append_images=frames[1:], duration=int(1000 / fps), loop=0,
                   comment=f"petsccell run {run_id or 'file:' + os.path.realpath(path)}".encode())
    return gif


def trajectory(path, png, run_id=""):
    """Centroid path, speed |V|, relative area change and the scalar diagnostics vs time."""
    import matplotlib                # (heavy: only when a figure is drawn; the Agg backend first)
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    with _open(path) as f:
        t = f["t"][:]
        n = len(t)             # the records of /t (a file being written: the others are at least as long)
        c = f["centroid"][:n] if "centroid" in f else np.zeros((n, 2))
        V = f["globals/V"][:n] if "globals/V" in f else np.zeros((n, 2))
        area = f["area"][:n] if "area" in f else np.full(n, np.nan)
        diag = {k: f["diagnostics"][k][:n] for k in (f["diagnostics"] if "diagnostics" in f else [])
                if f["diagnostics"][k].ndim == 1}
    fig, ax = plt.subplots(2, 2, figsize=(10, 7))
    a = ax[0, 0]
    a.plot(c[:, 0], c[:, 1], "k-")
    a.plot(c[:1, 0], c[:1, 1], "go", label="start")
    a.plot(c[-1:, 0], c[-1:, 1], "rs", label="end")
    a.set_aspect("equal", adjustable="datalim")
    a.set_xlabel("x [um]")
    a.set_ylabel("y [um]")
    a.set_title("centroid path", fontsize=9)
    a.legend(fontsize=8)
    a = ax[0, 1]
    a.plot(t, np.hypot(V[:, 0], V[:, 1]), "k-")
    a.set_xlabel("t [min]")
    a.set_ylabel("speed |V| [um/min]")
    a = ax[1, 0]
    a.plot(t, area / area[0] - 1.0, "k-")
    a.set_xlabel("t [min]")
    a.set_ylabel("area/area(0) - 1")
    a = ax[1, 1]
    floor = None
    for k, v in diag.items():
        if np.all(np.isfinite(v)) and np.max(np.abs(v)) > 0:
            y = np.abs(v)
            pos = y[y > 0]
            floor = pos.min() if floor is None else min(floor, pos.min())
            a.semilogy(t, np.where(y > 0, y, np.nan), label=k)     # zeros (e.g. nothing detached) left out
    if floor is not None:
        a.set_ylim(bottom=max(0.3 * floor, 1e-18))
    a.set_xlabel("t [min]")
    a.set_title("|diagnostics|", fontsize=9)
    if diag:
        a.legend(fontsize=7)
    fig.tight_layout()
    fig.savefig(png, dpi=110, metadata=figure_metadata(run_id, path, png))
    plt.close(fig)
    return png


def write_xdmf(path, xmf=None):
    """An XDMF 3 sidecar of a 2-D run file: a temporal collection of curvilinear grids
    (2DSMesh, the cell corners of each record) with every field as a cell attribute, each
    a hyperslab of the run file's datasets.  Returns the XDMF path."""
    xmf = xmf or os.path.splitext(path)[0] + ".xmf"
    rel = os.path.relpath(os.path.abspath(path), os.path.dirname(os.path.abspath(xmf)))
    with _open(path) as f:
        t = f["t"][:]
        n, nr1, np1 = f["grid/x"].shape
        cells = []           # every cell dataset (n, Nr, Nphi): the fields, then the others (e.g. myosin/m_b)
        f.visititems(lambda k, d: cells.append(k) if getattr(d, "shape", None) == (n, nr1 - 1, np1 - 1) else None)
        fields = sorted(k for k in cells if k.startswith("fields/")) + sorted(k for k in cells if not k.startswith("fields/"))
        units = {k: f[k].attrs.get("unit", "") for k in fields}
    def slab(ds, i, dims):
        full = " ".join(str(d) for d in (n,) + dims)
        cnt = " ".join(str(d) for d in (1,) + dims)
        start = " ".join(["%d" % i] + ["0"] * len(dims))
        stride = " ".join(["1"] * (len(dims) + 1))
        return (f'<DataItem ItemType="HyperSlab" Dimensions="{" ".join(map(str, dims))}" Type="HyperSlab">'
                f'<DataItem Dimensions="3 {len(dims) + 1}" Format="XML">{start} {stride} {cnt}</DataItem>'
                f'<DataItem Dimensions="{full}" NumberType="Float" Precision="8" Format="HDF">{rel}:/{ds}</DataItem>'
                f'</DataItem>')
    rid = h5_owner(path)[1] or "file:" + os.path.realpath(path)
    out = ['<?xml version="1.0" ?>', f"<!-- petsccell run {rid} -->", '<Xdmf Version="3.0">', "<Domain>",
           '<Grid Name="cell" GridType="Collection" CollectionType="Temporal">']
    for i, ti in enumerate(t):
        out.append(f'<Grid Name="t{i}" GridType="Uniform"><Time Value="{ti:.10g}"/>')
        out.append(f'<Topology TopologyType="2DSMesh" Dimensions="{nr1} {np1}"/>')
        out.append(f'<Geometry GeometryType="X_Y">{slab("grid/x", i, (nr1, np1))}{slab("grid/y", i, (nr1, np1))}'
                   "</Geometry>")
        for k in fields:
            nm = k[len("fields/"):] if k.startswith("fields/") else k
            out.append(f'<Attribute Name="{nm}{" [" + units[k] + "]" if units[k] else ""}" AttributeType="Scalar" '
                       f'Center="Cell">{slab(k, i, (nr1 - 1, np1 - 1))}</Attribute>')
        out.append("</Grid>")
    out += ["</Grid>", "</Domain>", "</Xdmf>"]
    with open(xmf, "w") as fh:
        fh.write("\n".join(out) + "\n")
    return xmf


def corner_coordinates(rho_faces, phi_faces, R_faces, centroid):
    """Lab-frame corners x, y of shape (Nr+1, Nphi+1) of the polar map cells: rho at the
    radial faces, R interpolated at the angular faces (Nphi+1 values, the last repeating
    the first), the centroid added."""
    r = np.outer(rho_faces, R_faces)
    return centroid[0] + r * np.cos(phi_faces)[None, :], centroid[1] + r * np.sin(phi_faces)[None, :]
