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
  /run/finished (1 only for a run that reached its end), /run/status 'running' | 'finished' |
      'failed' | 'interrupted' | 'stopped' (-ts_max_steps before the final time), /run/reason
      (one line: why it ended), /run/t_end (min),
      /run/stats (k,) with names in its attribute 'names'
  root attributes: every parameter value, the readings, units, versions, command line,
      run_id and run_config (petsccell.files).
The projected size of a file (``record_bytes`` x records) is bounded by -cell_output_max_gb.
Records are written and flushed at least once a second of wall time (and every 256
records); the file is in SWMR mode, so a killed run leaves a readable file holding every
record flushed before the kill (at most the last second of records is lost).
"""
from __future__ import annotations

import json
import os
import time

import numpy as np

from .files import open_run

STATUS_LEN, REASON_LEN = 16, 600


def run_status(f):
    """(status, reason, t_end) of an open run file; files of earlier versions say only
    'finished' or 'unknown'."""
    if "run/status" in f:
        dec = lambda k: bytes(f[k][()]).decode("utf-8", "replace").strip()
        return dec("run/status"), dec("run/reason"), float(f["run/t_end"][()])
    fin = int(f["run/finished"][()]) if "run/finished" in f else 0
    return ("finished" if fin else "unknown"), "", float("nan")


def vector_groups(globals_):
    """{vector name: [its component globals in declaration order]} (``Global.vector``)."""
    out = {}
    for g in globals_:
        if g.vector:
            out.setdefault(g.vector, []).append(g)
    return out


def record_bytes(model):
    """Bytes of one output record of the DAE ``model`` (8-byte floats): time and step,
    every global (and its alias), observable, field and diagnostic, as ``RunWriter``
    writes them."""
    mdl = model.model
    n = 2                                           # /t, /ts/dt
    for g in mdl.GLOBALS:
        n += (0 if g.vector else 1) + (1 if g.alias else 0)
    n += sum(len(c) for c in vector_groups(mdl.GLOBALS).values())
    n += len(mdl.OBSERVABLES)
    n += sum(int(np.prod(model.grid.location_shape(fl.loc))) for fl in model.fields)
    n += sum(int(np.prod(shape)) for shape, _unit in mdl.diagnostic_layout().values())
    return 8 * n


def static_bytes(model):
    """Bytes written once per file (coordinates), without HDF5's own overhead."""
    return sum(np.asarray(arr).nbytes for arr, _u, _m in model.model.coordinates().values())


def human_bytes(b):
    for unit, f in (("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if b >= f:
            return f"{b / f:.3g} {unit}"
    return f"{int(b)} B"


class RunWriter:
    def __init__(self, path, model, attrs, stats_names=(), flush_s=1.0):
        import h5py                  # (heavy for the command line: only when a run writes)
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
        self._mk("ts/dt", (), "min", "time step of the integrator when the record was written (restarts use it)")
        self.globals = list(mdl.GLOBALS)
        self.vectors = vector_groups(self.globals)
        for g in self.globals:
            if not g.vector:
                self._mk("globals/" + g.name, (), g.unit, g.meaning)
            if g.alias:
                self._mk(g.alias, (), g.unit, g.meaning)
        for vec, comps in self.vectors.items():
            self._mk("globals/" + vec, (len(comps),), comps[0].unit,
                     f"{vec} = ({', '.join(c.name for c in comps)})")
        self.obs_names = [o.name for o in mdl.OBSERVABLES]
        for o in mdl.OBSERVABLES:
            self._mk("observables/" + o.name, (), o.unit, o.meaning)
        for fl in model.fields:
            self._mk("fields/" + fl.name, tuple(model.grid.location_shape(fl.loc)), fl.unit, fl.meaning)
        for name, (shape, unit) in mdl.diagnostic_layout().items():
            self._mk(name, shape, unit)
        self.diag_names = list(mdl.diagnostic_layout())
        self.f.create_dataset("run/finished", data=np.int64(0))
        # how the run ended (SWMR allows no new objects later: made now, filled by finish)
        self.f.create_dataset("run/status", data=np.bytes_("running".ljust(STATUS_LEN)), dtype=f"S{STATUS_LEN}")
        self.f.create_dataset("run/reason", data=np.bytes_("".ljust(REASON_LEN)), dtype=f"S{REASON_LEN}")
        self.f.create_dataset("run/t_end", data=np.float64(np.nan))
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

    def write(self, t, fields, globals_, obs, diag, dt=float("nan")):
        """Queue one record; records reach the file (and are flushed) at least every
        ``flush_s`` seconds of wall time and every ``flush_n`` records."""
        rec = {"t": t, "ts/dt": dt}
        for g in self.globals:
            if not g.vector:
                rec["globals/" + g.name] = globals_[g.name]
            if g.alias:
                rec[g.alias] = globals_[g.name]
        for vec, comps in self.vectors.items():
            rec["globals/" + vec] = np.array([globals_[c.name] for c in comps])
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
        # /t last: a reader of the live file (SWMR) that takes len(/t) as the number of
        # records finds every other record dataset at least that long and those rows written
        for name, ds in sorted(self.ds.items(), key=lambda kv: kv[0] == "t"):
            ds.resize(self.n + k, axis=0)
            ds[self.n:self.n + k] = np.array([r[name] for r in self.buf])
        self.n += k
        self.buf = []
        self.f.flush()
        self._last = time.perf_counter()

    def finish(self, stats, status="finished", reason="", t=np.nan):
        """Flush, then say how the run ended: /run/status 'finished' (with /run/finished = 1),
        'failed' or 'interrupted', /run/reason one line, /run/t_end the model time."""
        self.flush()
        self.f["run/stats"][...] = np.array([stats.get(k, np.nan) for k in self.stats_names], dtype=float)
        self.f["run/status"][()] = np.bytes_(status.encode()[:STATUS_LEN])
        self.f["run/reason"][()] = np.bytes_(reason.encode("utf-8", "replace")[:REASON_LEN])
        self.f["run/t_end"][()] = float(t)
        self.f["run/finished"][()] = 1 if status == "finished" else 0
        self.f.flush()

    def close(self):
        if self.f is not None:
            self.flush()
            self.f.close()
            self.f = None


def _signature_error(path, f, model):
    """The one-line reason why the states of run file f do not fit the system ``model``, or None."""
    mine = model.signature()
    raw = f.attrs.get("signature")
    if raw is not None:
        theirs = json.loads(raw)
    else:                                # files of earlier versions: the model name and the shapes
        m = f.attrs.get("param:model", "")
        theirs = {"model": m.decode() if isinstance(m, bytes) else str(m)}
    parts = []
    for k in ("model", "grid", "fields", "globals"):
        if k in theirs and theirs[k] != mine[k]:
            parts.append((k, theirs[k], mine[k]))
    if not parts:
        return None
    say = lambda v: ", ".join(map(str, v)) if isinstance(v, list) else str(v)
    items = []
    for k, a, b in parts:
        if k == "grid" and "param:N" in f.attrs:         # in the user's terms
            items.append(f"-cell_N {int(f.attrs['param:N'])} in the file, {model.P.N} here")
        else:
            items.append(f"{k} {say(a)} in the file, {say(b)} here")
    diff = "; ".join(items)
    return (f"restart file '{path}' is a state of another system ({diff}): use the same -cell_model and "
            f"grid (-cell_N); a restart does not convert states")


def find_record(f, path, time=None):
    """Index of the record at model time ``time`` (None or < 0: the last record)."""
    t = np.asarray(f["t"][:], dtype=float)
    if len(t) == 0:
        raise ValueError(f"restart file '{path}' holds no records")
    if time is None or time < 0:
        return len(t) - 1
    i = int(np.argmin(np.abs(t - time)))
    if abs(t[i] - time) > 1e-9 * max(1.0, abs(time)):
        raise ValueError(f"restart file '{path}' has no record at t = {time:g} min (its {len(t)} records run "
                         f"from t = {t[0]:g} to {t[-1]:g} min): -cell_restart_time must be one of its output times")
    return i


def read_record(path, model, time=None):
    """The record at model time ``time`` (default: the last) of a run file: {'fields',
    'globals', 't', 'dt'} with natural-order arrays in each field's location shape and every
    global unknown.  Raises ValueError (one line) if the file is incomplete or a state of
    another model or grid (``DAE.signature``)."""
    with open_run(path, "restart file") as f:
        if "fields" not in f or "t" not in f:
            raise ValueError(f"restart file '{path}' is not a petsccell run file")
        why = _signature_error(path, f, model)
        if why:
            raise ValueError(why)
        index = find_record(f, path, time)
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
        vecs = vector_groups(model.model.GLOBALS)
        for gl in model.model.GLOBALS:
            if gl.vector:
                key = "globals/" + gl.vector
                if key not in f:
                    raise ValueError(f"restart file '{path}' has no global vector '{gl.vector}'")
                g[gl.name] = float(f[key][index][vecs[gl.vector].index(gl)])
                continue
            key = "globals/" + gl.name
            if key not in f and gl.alias and gl.alias in f:
                key = gl.alias
            if key not in f:
                raise ValueError(f"restart file '{path}' has no global unknown '{gl.name}'")
            g[gl.name] = float(f[key][index])
        t = float(f["t"][index])
        dt = float(f["ts/dt"][index]) if "ts/dt" in f else float("nan")
    return {"fields": out, "globals": g, "t": t, "dt": dt, "index": index}


def read_state(path, model, time=None):
    """(fields, globals) of the record at ``time`` (default: the last) of a run file."""
    rec = read_record(path, model, time)
    return rec["fields"], rec["globals"]
