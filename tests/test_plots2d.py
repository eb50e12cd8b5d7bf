"""The 2-D run-file consumers (petsccell/plots2d.py) on a synthetic run file that follows
the 2-D contract: XDMF structure and hyperslabs, panels on the mapped grid centred on the
centroid, animation frames, record picking."""
import xml.etree.ElementTree as ET

import h5py
import numpy as np
import pytest

from petsccell import plots2d

NR, NP, NREC = 6, 12, 5


def synthetic(path):
    """A disk of radius 6 um translating along x at 0.5 um/min, with theta = 1 on its right
    half and 0 on its left half (in the frame of the centroid)."""
    t = np.linspace(0.0, 4.0, NREC)
    rho_f = np.linspace(0, 1, NR + 1)
    phi_f = np.linspace(0, 2 * np.pi, NP + 1)
    phi_c = 0.5 * (phi_f[1:] + phi_f[:-1])
    with h5py.File(path, "w") as f:
        f.attrs["run_id"] = "abc123"
        f["t"] = t
        X, Y, C = [], [], []
        for ti in t:
            c = np.array([0.5 * ti, 0.0])
            x, y = plots2d.corner_coordinates(rho_f, phi_f, np.full(NP + 1, 6.0), c)
            X.append(x)
            Y.append(y)
            C.append(c)
        f["grid/x"], f["grid/y"], f["centroid"] = np.array(X), np.array(Y), np.array(C)
        th = np.where(np.cos(phi_c)[None, :] > 0, 1.0, 0.0) * np.ones((NR, 1))
        f["fields/theta"] = np.repeat(th[None], NREC, axis=0)
        f["fields/theta"].attrs["unit"] = "1"
        f["fields/c_sa"] = np.arange(NREC * NR * NP, dtype=float).reshape(NREC, NR, NP)
        f["globals/V"] = np.tile([0.5, 0.0], (NREC, 1))
        f["area"] = np.full(NREC, np.pi * 36)
        f["diagnostics/force_balance"] = np.full(NREC, 1e-9)
    return t


def test_xdmf_references_every_record_and_field(tmp_path):
    h5 = tmp_path / "run.h5"
    synthetic(h5)
    xmf = plots2d.write_xdmf(str(h5))
    root = ET.parse(xmf).getroot()
    grids = root.find("Domain").find("Grid").findall("Grid")
    assert len(grids) == NREC
    with h5py.File(h5) as f:
        for i, g in enumerate(grids):
            assert float(g.find("Time").get("Value")) == pytest.approx(f["t"][i])
            assert g.find("Topology").get("Dimensions") == f"{NR + 1} {NP + 1}"
            names = {a.get("Name").split()[0]: a for a in g.findall("Attribute")}
            assert set(names) == {"theta", "c_sa"} and names["theta"].get("Center") == "Cell"
            slab = names["c_sa"].find("DataItem")
            start, stride, count = np.array(slab[0].text.split(), dtype=int).reshape(3, -1)
            ref = slab[1].text.split(":")[1]
            assert ref == "/fields/c_sa" and start[0] == i and list(count) == [1, NR, NP]
            # the hyperslab really selects record i of that dataset
            sel = f[ref][start[0]:start[0] + count[0]]
            np.testing.assert_array_equal(sel[0], f["fields/c_sa"][i])
            geo = g.find("Geometry").findall("DataItem")
            assert [d[1].text.split(":")[1] for d in geo] == ["/grid/x", "/grid/y"]


def test_panel_shows_the_field_on_the_mapped_grid(tmp_path):
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    h5 = tmp_path / "run.h5"
    t = synthetic(h5)
    with h5py.File(h5) as f:
        fig, ax = plt.subplots()
        q = plots2d._frame(ax, f, 3, "theta", 22.0, 0.0, 1.0)
        np.testing.assert_array_equal(np.asarray(q.get_array()).reshape(NR, NP), f["fields/theta"][3])
        cx = f["centroid"][3][0]
        assert ax.get_xlim() == pytest.approx((cx - 11, cx + 11))
        # the coloured cells on the right of the centroid are the theta = 1 ones
        verts = q.get_paths()
        val = np.asarray(q.get_array()).ravel()
        xm = np.array([p.vertices[:4, 0].mean() for p in verts])
        assert np.all(val[xm > cx + 0.5] == 1.0) and np.all(val[xm < cx - 0.5] == 0.0)
        plt.close(fig)
    assert plots2d.record_index(t, 2.9) == 3


def test_snapshots_animation_and_trajectory_files(tmp_path):
    from PIL import Image
    h5 = tmp_path / "run.h5"
    synthetic(h5)
    png = plots2d.snapshots(str(h5), str(tmp_path / "snap.png"), times=(0, 2, 4))
    w, h = Image.open(png).size
    assert w > 1.5 * h                             # 3 columns of panels by 2 rows
    gif = plots2d.animation(str(h5), str(tmp_path / "run.gif"), max_frames=3, run_id="abc123")
    assert Image.open(gif).n_frames == 3
    from petsccell import files
    xmf = plots2d.write_xdmf(str(h5))
    assert files.file_owner(gif) == (True, "abc123") and files.file_owner(xmf) == (True, "abc123")
    other = tmp_path / "other.gif"
    Image.new("RGB", (4, 4)).save(other)
    assert files.file_owner(str(other)) == (False, "")          # not ours: claim() refuses it
    plots2d.trajectory(str(h5), str(tmp_path / "traj.png"))
    with pytest.raises(KeyError):
        with h5py.File(tmp_path / "bad.h5", "w") as f:
            f["t"] = np.zeros(0)
        plots2d.snapshots(str(tmp_path / "bad.h5"), str(tmp_path / "x.png"))


def test_default_snapshot_times_are_the_papers_within_the_run():
    from petsccell.plots2d import default_times
    assert default_times([0.0, 12.0]) == (1.0, 5.0, 10.0)
    assert default_times([0.0, 9.84]) == (1.0, 5.0, 9.84)          # a run stopped before 10 min
    assert default_times([0.0, 2.0]) == pytest.approx((0.2, 1.0, 2.0))


def test_model_declared_panels_and_extra_cell_datasets(tmp_path):
    """A run file of the 2-D full model (signature model cell2d_full) with the concentration
    /myosin/m_b: the snapshots use the model's PANELS (theta, c_sa, m_b: three rows), the
    XDMF carries m_b as a cell attribute that selects record i of /myosin/m_b, and a file of
    an unknown model falls back to theta, c_sa."""
    import json

    from PIL import Image
    from petsccell.cell2d_full import Cell2DFull
    h5 = tmp_path / "full.h5"
    synthetic(h5)
    with h5py.File(h5, "a") as f:
        f.attrs["signature"] = json.dumps({"model": "cell2d_full"})
        f["myosin/m_b"] = 1.0 + np.arange(NREC * NR * NP, dtype=float).reshape(NREC, NR, NP)
        f["myosin/m_b"].attrs["unit"] = "uM"
    with h5py.File(h5) as f:
        assert plots2d.panels_of(f) == Cell2DFull.PANELS == ("theta", "c_sa", "myosin/m_b")
    png2 = plots2d.snapshots(str(h5), str(tmp_path / "two.png"), times=(0, 4), fields=("theta", "c_sa"))
    png3 = plots2d.snapshots(str(h5), str(tmp_path / "three.png"), times=(0, 4))
    (w2, h2), (w3, h3) = Image.open(png2).size, Image.open(png3).size
    assert w2 == w3 and h3 > 1.3 * h2                 # one more row of panels
    root = ET.parse(plots2d.write_xdmf(str(h5))).getroot()
    g = root.find("Domain").find("Grid").findall("Grid")[3]
    names = {a.get("Name").split()[0]: a for a in g.findall("Attribute")}
    assert set(names) == {"theta", "c_sa", "myosin/m_b"} and names["myosin/m_b"].get("Name") == "myosin/m_b [uM]"
    slab = names["myosin/m_b"].find("DataItem")
    start = np.array(slab[0].text.split(), dtype=int).reshape(3, -1)[0]
    assert slab[1].text.split(":")[1] == "/myosin/m_b" and start[0] == 3
    with h5py.File(h5, "a") as f:
        f.attrs["signature"] = json.dumps({"model": "no_such_model"})
    with h5py.File(h5) as f:
        assert plots2d.panels_of(f) == ("theta", "c_sa")
