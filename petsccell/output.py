"""HDF5 output written as the run goes (rank 0, h5py in SWMR mode).

Contract (later issues and users rely on it):
  /t (n,) min
  /globals/<name> (n,) every global unknown (1-D: v_b; 2-D: V_x, V_y), and the alias a
      global declares (1-D: /v_b)
  /observables/<name> (n,) every observable the model declares
  /fields/<name> (n,) + the shape of the field's location (1-D: N cells or N+1 faces)
  the model's static coordinates (1-D: /x (N,) cell centres, /x_faces (N+1,), um)
  the model's diagnostics (1-D: /force/F (n, N+1) Pa/um, /force/F_c (n, N) Pa um,
      /diagnostics/<name> (n,) scalars such as force_balance, actin_mass)
  /run/finished (0/1), /run/stats (k,) with names in its attribute 'names'
  root attributes: every parameter value, the readings, units, versions, command line.
Records are written and flushed at least once a second of wall time (and every 256
records); the file is in SWMR mode, so a killed run leaves a readable file holding every
record flushed before the kill (at most the last second of records is lost).
"""
from __future__ import annotations

import json
import os
import time

import numpy as np


class RunWriter:
    def __init__(self, path, model, attrs, stats_names=(), flush_s=1.0):
        import h5py
        self.path = path
        d = os.path.dirname(os.path.abspath(path))
        os.makedirs(d, exist_ok=True)
        f = h5py.File(path, "w", libver="latest")
        for k, v in attrs.items():
            f.attrs[k] = v if not isinstance(v, (dict, list, tuple)) else json.dumps(v)
        mdl = model.model
        for name, (arr, unit, meaning) in mdl.coordinates().items():
            f.create_dataset(name, data=arr)
            f[name].attrs["unit"] = unit
            f[name].attrs["meaning"] = meaning
        f.attrs["signature"] = json.dumps(model.signature())
        self.f = f
        self.ds = {}
        self._mk("t", (), "min")
        self.globals = list(mdl.GLOBALS)
        for g in self.globals:
            self._mk("globals/" + g.name, (), g.unit, g.meaning)
            if g.alias:
                self._mk(g.alias, (), g.unit, g.meaning)
        self.obs_names = [o.name for o in mdl.OBSERVABLES]
        for o in mdl.OBSERVABLES:
            self._mk("observables/" + o.name, (), o.unit, o.meaning)
        for fl in model.fields:
            self._mk("fields/" + fl.name, tuple(model.grid.location_shape(fl.loc)), fl.unit, fl.meaning)
        for name, (shape, unit) in mdl.diagnostic_layout().items():
            self._mk(name, shape, unit)
        self.diag_names = list(mdl.diagnostic_layout())
        self.f.create_dataset("run/finished", data=np.int64(0))
        self.stats_names = list(stats_names)
        st = self.f.create_dataset("run/stats", data=np.full(len(self.stats_names), np.nan))
        st.attrs["names"] = json.dumps(self.stats_names)
        self.f.swmr_mode = True
        self.n = 0
        self.model = model
        self.buf, self.flush_s, self.flush_n = [], flush_s, 256
        self._last = time.perf_counter()

    def _mk(self, name, shape, unit, meaning=""):
        ds = self.f.create_dataset(name, shape=(0,) + shape, maxshape=(None,) + shape,
                                   chunks=(64,) + shape, dtype="f8")
        ds.attrs["unit"] = unit
        if meaning:
            ds.attrs["meaning"] = meaning
        self.ds[name] = ds

    def write(self, t, fields, globals_, obs, diag):
        """Queue one record; records reach the file (and are flushed) at least every
        ``flush_s`` seconds of wall time and every ``flush_n`` records."""
        rec = {"t": t}
        for g in self.globals:
            rec["globals/" + g.name] = globals_[g.name]
            if g.alias:
                rec[g.alias] = globals_[g.name]
        for name in self.obs_names:
            rec["observables/" + name] = obs[name]
        for fl in self.model.fields:
            rec["fields/" + fl.name] = fields[fl.name]
        for name in self.diag_names:
            rec[name] = diag[name]
        self.buf.append(rec)
        now = time.perf_counter()
        if len(self.buf) >= self.flush_n or now - self._last >= self.flush_s:
            self.flush()

    def flush(self):
        if not self.buf:
            return
        k = len(self.buf)
        for name, ds in self.ds.items():
            ds.resize(self.n + k, axis=0)
            ds[self.n:self.n + k] = np.array([r[name] for r in self.buf])
        self.n += k
        self.buf = []
        self.f.flush()
        self._last = time.perf_counter()

    def finish(self, stats):
        self.flush()
        self.f["run/stats"][...] = np.array([stats.get(k, np.nan) for k in self.stats_names], dtype=float)
        self.f["run/finished"][()] = 1
        self.f.flush()

    def close(self):
        if self.f is not None:
            self.flush()
            self.f.close()
            self.f = None


def read_state(path, model, index=-1):
    """Fields and globals of record ``index`` of a run file, as natural-order arrays in
    each field's location shape.  Raises ValueError (one line) if the file does not fit
    the model (a DAE)."""
    import h5py
    try:
        f = h5py.File(path, "r", swmr=True)
    except OSError as e:
        raise ValueError(f"cannot read restart file '{path}' ({e.strerror or e})") from None
    with f:
        if "fields" not in f or len(f["t"]) == 0:
            raise ValueError(f"restart file '{path}' holds no records")
        out = {}
        for fl in model.fields:
            key = "fields/" + fl.name
            if key not in f:
                raise ValueError(f"restart file '{path}' has no field '{fl.name}' (model {model.P.model}?)")
            a = np.asarray(f[key][index], dtype=float)
            n = tuple(model.grid.location_shape(fl.loc))
            if a.shape != n:
                raise ValueError(f"restart file '{path}': field '{fl.name}' has shape {a.shape}, "
                                 f"the model needs {n} (same grid?)")
            out[fl.name] = a
        g = {}
        for gl in model.model.GLOBALS:
            key = "globals/" + gl.name
            if key not in f and gl.alias and gl.alias in f:
                key = gl.alias
            if key not in f:
                raise ValueError(f"restart file '{path}' has no global unknown '{gl.name}'")
            g[gl.name] = float(f[key][index])
    return out, g
