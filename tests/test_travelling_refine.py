"""runs/travelling/cell2d_refine.py (petsccell.studies.travelling_cell2d_refine): a wave of a
branch file interpolated to another grid keeps the area the steady solve will hold, keeps V
and the smooth fields to the interpolation error, and bad usage exits 2 with one line."""
import os
import subprocess
import sys

import h5py
import numpy as np
from petsc4py import PETSc

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from helpers import ROOT, clean_env  # noqa: E402

from petsccell import params  # noqa: E402
from petsccell.models import MODELS  # noqa: E402
from petsccell.output import read_state  # noqa: E402
from petsccell.travelling import WaveDAE  # noqa: E402

SCRIPT = os.path.join(ROOT, "runs", "travelling", "cell2d_refine.py")
OPTS = ["-options_file", os.path.join(ROOT, "options", "cell2d.opts")]


def _tm(Nr, Nphi):
    P = params.from_tokens(OPTS + ["-cell_Nr", str(Nr), "-cell_Nphi", str(Nphi), "-cell_noise_amp", "0"])
    return WaveDAE(MODELS[P.model](P), PETSc.COMM_SELF, rotation=True).transient()


def test_refine_keeps_area_and_speed(tmp_path):
    tm = _tm(8, 16)
    X = tm.createGlobalVec()
    tm.initial_state(X)
    f, g = tm.gather(X)
    phi = (np.arange(16) + 0.5) / 16 * 2 * np.pi
    f = dict(f)
    f["S"] = f["S"] * (1.05 + 0.1 * np.cos(phi))[None, :]       # another area and shape: scaled back
    g = dict(g, V_x=0.3, V_y=0.0)
    br = tmp_path / "b.h5"
    with h5py.File(br, "w") as h:
        h.attrs["param"] = "m_f0"
        h["wave/m_f0"] = np.array([30.0])
        st = h.create_group("wave/states/0")
        for k, v in f.items():
            st[f"fields/{k}"] = v
        for k, v in g.items():
            st.attrs[k] = v
    out = tmp_path / "g.h5"
    r = subprocess.run([sys.executable, SCRIPT, str(br), "0", "16", "32", str(out), "--"] + OPTS,
                       capture_output=True, text=True, env=clean_env(), cwd=ROOT, timeout=300)
    assert r.returncode == 0, r.stderr
    fine = _tm(16, 32)
    X0 = fine.createGlobalVec()
    fine.initial_state(X0)
    A0 = fine.model.observables(*fine.gather(X0))["area"]
    ff, gg = read_state(str(out), fine)
    assert abs(fine.model.observables(ff, gg)["area"] - A0) < 1e-10 * A0
    assert abs(gg["V_x"] - 0.3) < 1e-14
    # the shape's n = 1 content survives the interpolation (cos modulation of the edge row)
    s = ff["S"][-1]
    p1 = (np.arange(32) + 0.5) / 32 * 2 * np.pi
    c1 = 2 * np.mean(s * np.cos(p1)) / np.mean(s)
    assert 0.08 < c1 < 0.12


def test_refine_bad_usage_exits_2():
    r = subprocess.run([sys.executable, SCRIPT, "x"], capture_output=True, text=True, env=clean_env(), cwd=ROOT,
                       timeout=120)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and "Traceback" not in r.stderr
