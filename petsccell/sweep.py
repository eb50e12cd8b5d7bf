"""`petsccell sweep`: one parameter over a list of values, in parallel over rank groups.

    mpiexec -n 2 petsccell sweep -options_file options/simplified.opts \\
        -cell_sweep Adh0 -cell_sweep_values 0.01,0.2,1,3,5,10,20

COMM_WORLD is split into groups (one per rank by default, ``-cell_sweep_groups``); point i
is solved by group i mod G on its sub-communicator.  Each point is a transient run to the
steady criterion (defaults for sweeps: -cell_steady_tol 1e-8, -cell_t_final 20000 unless
given), optionally polished by a direct steady (travelling-wave) solve with its leading
eigenvalues (``-cell_sweep_polish``).  The group's first rank writes each
point's result atomically to <out>/points/<key>.json as soon as it is done, where key is
the hash of the point's full configuration (model, every parameter value and reading,
the result-relevant PETSc options, the petsccell version, the polish flag) and the
configuration is stored beside the row.  A rerun -- resumed after a kill, or with other
values, options or model in the same directory -- reuses exactly the points whose stored
configuration equals the new one and says how many matched; a killed sweep loses at
most the points in progress.  Rank 0 then writes <out>/sweep.csv, <out>/sweep.h5 and
<out>/sweep.png for the values of this command (points of other configurations stay in
points/).
"""
from __future__ import annotations

import csv
import json
import math
import os
import time

import numpy as np
from petsc4py import PETSc

from . import __version__, files
from . import params as prm
from .continuation import ContinuationError, SteadySolver, steady_model_from
from .files import config_hash, png_metadata
from .run import STOP, Interrupted, Simulation, SimulationError, bad_input, run_attributes

# per-point columns; "head"/"head_direct" are the model's headline observable (1-D: v_b) at the end
# of the transient run and at the direct steady solve; the model's indicators follow "t_end"
COLUMNS = ["index", "value", "status", "head", "head_direct", "steady", "t_end",
           "eig_re", "eig_im", "stable", "steps", "newton_its", "wall", "message"]


def columns(rows):
    """COLUMNS with the indicator columns of the rows inserted after t_end."""
    ind = []
    for r in rows:
        for k in r.get("indicators", {}) or {}:
            if k not in ind:
                ind.append(k)
    i = COLUMNS.index("t_end") + 1
    return COLUMNS[:i] + ind + COLUMNS[i:]


def _flat(r):
    d = {k: v for k, v in r.items() if k != "indicators"}
    d.update(r.get("indicators") or {})
    return d


def sweep_values(P):
    """The values of the swept parameter from -cell_sweep_values or -cell_sweep_range."""
    if not P.sweep:
        raise prm.ParamError("sweep needs -cell_sweep NAME (a -cell_ parameter, e.g. Adh0)")
    p = prm.PARAM_BY_NAME.get(P.sweep)
    if p is None or p.kind != "real" or p.group != "model":
        raise prm.ParamError(f"-cell_sweep {P.sweep}: not a real model parameter (see petsccell -help)")
    if bool(P.sweep_values) == bool(P.sweep_range):
        raise prm.ParamError("give exactly one of -cell_sweep_values v1,v2,... and -cell_sweep_range a:b:n[:log]")
    try:
        if P.sweep_values:
            vals = [float(x) for x in P.sweep_values.split(",") if x.strip()]
        else:
            parts = P.sweep_range.split(":")
            a, b, n = float(parts[0]), float(parts[1]), int(parts[2])
            log = len(parts) > 3 and parts[3] == "log"
            if n < 1 or (log and (a <= 0 or b <= 0)):
                raise ValueError
            vals = list(np.logspace(math.log10(a), math.log10(b), n) if log else np.linspace(a, b, n))
    except (ValueError, IndexError):
        raise prm.ParamError(f"cannot read the sweep values '{P.sweep_values or P.sweep_range}'") from None
    if not vals:
        raise prm.ParamError("the sweep has no values")
    for v in vals:                       # validate each value with the parameter's bounds
        prm.with_values(P, **{P.sweep: v})
    return vals


def _point_params(P, value):
    extra = {P.sweep: value, "progress": 0.0, "output": "", "plot": False}
    if "steady_tol" not in P.explicit:
        extra["steady_tol"] = 1e-8
    if "t_final" not in P.explicit:
        extra["t_final"] = 20000.0
    return prm.with_values(P, **extra)


def solve_point(P, index, value, comm, save_path=None, run_id="", argv=None, cfg=None):
    """One point: transient to the steady criterion, then (optionally) the direct steady
    solve and its eigenvalues.  Returns the result row (a dict); never raises for a failed
    point (status 'failed' with the message).  ``save_path``: the point's run file, with the
    attributes of an ordinary run file (parameters, readings, versions, command line) and
    the point's run id and configuration ``cfg``."""
    t0 = time.perf_counter()
    row = {k: None for k in COLUMNS}
    row.update(index=index, value=value, status="ok", message="")
    try:
        Q = _point_params(P, value)
        attrs = None
        if save_path:
            attrs = run_attributes(Q, list(argv or ()))
            attrs.update(run_id=run_id, run_config=json.dumps(cfg or {}, sort_keys=True, default=str),
                         sweep_point=index)
        elif run_id:
            attrs = {"run_id": run_id}
        sim = Simulation(Q, comm=comm, output=save_path, attrs=attrs)
        st = sim.run()
        X = sim.X
        head = sim.dae.model.headline
        row.update(headline=head, head=st["final_" + head], steady=bool(sim.steady), t_end=st["final_t"],
                   steps=st["steps"], newton_its=st["newton_its"])
        row["indicators"] = sim.dae.indicators(X)
        if P.sweep_polish:
            try:
                sm, Xs = steady_model_from(sim.dae, X)
                S = SteadySolver(sm)
                pt = S.solve(Xs)
                row["head_direct"] = pt.value
                row["indicators"] = sm.indicators(pt.X)
                S.classify(pt)
                if len(pt.eigs):
                    row.update(eig_re=float(pt.eigs[0].real), eig_im=float(pt.eigs[0].imag),
                               stable=bool(pt.stable))
            except ContinuationError as e:
                row["message"] = f"direct solve failed: {e}"
    except (SimulationError, ValueError, PETSc.Error, prm.ParamError) as e:
        row.update(status="failed", message=str(e).splitlines()[0][:300] if str(e) else type(e).__name__)
    row["wall"] = time.perf_counter() - t0
    return row


def point_config(P, value):
    """(parameter set, configuration) of one sweep point: everything that determines its row
    (petsccell.files.run_config of the point's parameters, plus the polish flag)."""
    Q = _point_params(P, value)
    cfg = files.run_config(Q, "sweep-point")
    cfg["polish"] = bool(P.sweep_polish)
    return Q, cfg


def _point_file(out, key, ext=".json"):
    return os.path.join(out, "points", key + ext)


def saved_run_file(path, key):
    """True if ``path`` is a complete run file of the point with run id ``key``."""
    if not os.path.isfile(path):
        return False
    mine, rid = files.h5_owner(path)
    return mine and rid == key


def sweep_run_id(keys):
    """The run id of a sweep: the hash of its points' run ids (in order)."""
    return config_hash(list(keys))


def load_point(out, key, cfg):
    """(row, problem): the stored row of the point with this key if its stored configuration
    is this one; problem names a file that exists but cannot be used."""
    path = _point_file(out, key)
    if not os.path.exists(path):
        return None, None
    try:
        with open(path) as fh:
            d = json.load(fh)
        row = d["row"]
        stored = d["config"]
    except (OSError, ValueError, KeyError, TypeError) as e:
        return None, f"point file {path} is unreadable ({type(e).__name__}): recomputed"
    if stored != json.loads(json.dumps(cfg, default=str)):
        return None, f"point file {path} holds another configuration: recomputed"
    return row, None


def dry_setup(P, values, comm):
    """Set up the solvers of the first point once (collective over comm): bad PETSc options
    and types stop the sweep before any point is computed, and the options file's -ts_*
    settings are read even when every point is already stored."""
    Q = _point_params(P, values[0])
    sim = Simulation(Q, comm=comm)
    try:
        ts = sim.make_ts()
    except PETSc.Error as e:
        raise bad_input(e) from None
    prm.check_options_used()
    if not Q.restart and ts.getMaxTime() <= 0:      # every point would fail the same way
        raise prm.ParamError(f"the final time {ts.getMaxTime():g} min of the points is not after the start "
                             f"t = 0: nothing to integrate (-cell_t_final / -ts_max_time)")


def run_sweep(P, argv, log=print):
    """The sweep driver (collective over COMM_WORLD).  Returns the merged rows on rank 0.

    Each point is stored as points/<key>.json with key = the hash of its configuration
    (petsccell.files.run_config) and the configuration itself beside the row; a point is
    reused only if its stored configuration equals the current one."""
    world = PETSc.COMM_WORLD
    mpi = world.tompi4py()
    if "output" in P.explicit:
        raise prm.ParamError("sweep writes its results to -cell_sweep_out DIR (each point's run file with "
                             "-cell_sweep_save): -cell_output is not used")
    values = sweep_values(P)
    out = P.sweep_out or os.path.join("runs", f"sweep_{P.sweep}")
    msg = None
    if world.getRank() == 0:
        try:
            files.claim_dir(out, P.overwrite)
            os.makedirs(os.path.join(out, "points"), exist_ok=True)
        except ValueError as e:
            msg = str(e)
    msg = mpi.bcast(msg, root=0)
    if msg:
        raise files.OutputError(msg)
    configs = [point_config(P, v)[1] for v in values]
    keys = [files.config_hash(c) for c in configs]
    ng = P.sweep_groups or world.getSize()
    ng = max(1, min(ng, world.getSize(), len(values)))
    color = world.getRank() % ng
    sub = mpi.Split(color, world.getRank())
    comm = PETSc.Comm(sub)
    dry_setup(P, values, comm)
    todo = None
    if world.getRank() == 0:
        files.write_json_atomic(os.path.join(out, files.SWEEP_MARKER),
                                {"param": P.sweep, "values": values, "keys": keys, "run_id": sweep_run_id(keys),
                                 "command_line": " ".join(argv)})
        todo, problems, unsaved = [], [], 0
        for i, (k, c) in enumerate(zip(keys, configs)):
            row, problem = load_point(out, k, c)
            if problem:
                problems.append(problem)
            if row is not None and P.sweep_save and not saved_run_file(_point_file(out, k, ".h5"), k):
                row, unsaved = None, unsaved + 1     # stored without the run file asked for
            if row is None and k not in keys[:i]:
                todo.append(i)
        log(f"petsccell sweep {P.sweep}: {len(values)} points on {ng} group(s) of ranks; "
            f"{len(values) - len(todo)} match stored points (same configuration), {len(todo)} to compute; "
            f"results in {out}/")
        if unsaved:
            log(f"  {unsaved} of the stored points {'has' if unsaved == 1 else 'have'} no run file in {out}/points/: "
                f"recomputed to write {'it' if unsaved == 1 else 'them'} (-cell_sweep_save)")
        for p in problems:
            log("  " + p)
    todo = mpi.bcast(todo, root=0)
    mpi.Barrier()
    for n, i in enumerate(todo):
        if n % ng != color:
            continue
        if STOP["signal"]:               # SIGINT/SIGTERM: keep the stored points, start no new one
            raise Interrupted(STOP["signal"], 0.0, "sweep stopped")
        val, key = values[i], keys[i]
        save = _point_file(out, key, ".h5") if P.sweep_save else None
        row = solve_point(P, i, val, comm, save, run_id=key, argv=argv, cfg=configs[i])
        if sub.Get_rank() == 0:
            files.write_json_atomic(_point_file(out, key), {"key": key, "config": configs[i], "row": row})
            msg = (f"{row['headline']} = {row['head']:+.6e}" + (" (steady)" if row["steady"] else " (not steady)")
                   if row["status"] == "ok" else f"FAILED: {row['message']}")
            print(f"  [group {color}] point {i + 1}/{len(values)}: {P.sweep} = {val:.6g}: {msg}  "
                  f"[{row['wall']:.1f} s]", flush=True)
    mpi.Barrier()
    sub.Free()
    rows = None
    if world.getRank() == 0:
        rows = []
        for i, (k, c) in enumerate(zip(keys, configs)):
            row, problem = load_point(out, k, c)
            if row is None:
                raise files.OutputError(f"point {i + 1} ({P.sweep} = {values[i]:g}): {problem or 'not written'}")
            rows.append(dict(row, index=i, value=values[i], key=k))
        write_tables(out, P, rows, argv)
    failed = mpi.bcast(next((r for r in rows if r["status"] != "ok"), None)
                       if rows and all(r["status"] != "ok" for r in rows) else None, root=0)
    if failed is not None:               # a table of failures only is no result (exit 3)
        raise SimulationError(f"every point of the sweep failed (tables in {out}/; point {failed['index'] + 1}, "
                              f"{P.sweep} = {failed['value']:g}: {failed['message']})")
    return rows


def column_name(k, P, head):
    """The name of column k in the tables: the swept parameter, the headline observable."""
    return {"value": P.sweep, "head": head, "head_direct": head + "_direct"}.get(k, k)


ID_COLUMNS = ["run_id", "sweep_run_id"]    # the point's run id (its key), the sweep's


def write_tables(out, P, rows, argv):
    """sweep.csv, sweep.h5 and sweep.png of the rows, each with the sweep's run id
    (``sweep_run_id``: the hash of the points' run ids) and every point's run id."""
    cols = columns(rows)
    head = next((r["headline"] for r in rows if r.get("headline")), "headline")
    flat = [_flat(r) for r in rows]
    sid = sweep_run_id([r.get("key", "") for r in rows])
    with open(os.path.join(out, "sweep.csv"), "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=[column_name(c, P, head) for c in cols] + ID_COLUMNS)
        w.writeheader()
        for r in flat:
            w.writerow(dict({column_name(k, P, head): r.get(k) for k in cols}, run_id=r.get("key", ""),
                            sweep_run_id=sid))
    import h5py                      # (heavy: only when the sweep's table is written)
    with h5py.File(os.path.join(out, "sweep.h5"), "w") as f:
        for k in cols:
            col = [r.get(k) for r in flat]
            if k in ("status", "message"):
                f.create_dataset(k, data=np.array([str(c) for c in col], dtype=h5py.string_dtype()))
            else:
                f.create_dataset(column_name(k, P, head),
                                 data=np.array([np.nan if c is None else float(c) for c in col]))
        f.create_dataset("point_run_id", data=np.array([str(r.get("key", "")) for r in flat],
                                                       dtype=h5py.string_dtype()))
        f.attrs["param"] = P.sweep
        f.attrs["run_id"] = sid
        f.attrs["petsccell_version"] = __version__
        f.attrs["command_line"] = " ".join(argv)
        for k, v in P.readings.items():
            f.attrs[f"reading:{k}"] = v
    plot_sweep(os.path.join(out, "sweep.png"), P.sweep, flat, head)


def plot_sweep(png, name, rows, head):
    import matplotlib                # (heavy: only when a figure is drawn; the Agg backend first)
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ok = [r for r in rows if r["status"] == "ok"]
    if not ok:
        return
    x = np.array([r["value"] for r in ok])
    vb = np.array([r["head_direct"] if r["head_direct"] is not None else r["head"] for r in ok])
    st = [r["stable"] for r in ok]
    fig, ax = plt.subplots(1, 2, figsize=(11, 4))
    logx = x.min() > 0 and x.max() / x.min() > 50
    a = ax[0]
    a.plot(x, np.abs(vb), "k-")
    for xi, vi, s in zip(x, np.abs(vb), st):
        a.plot(xi, vi, "o", color="k" if s is not False else "r", mfc="k" if s else "w")
    a.set_xlabel(name)
    a.set_ylabel(f"|{head}|")
    a.set_title(f"|{head}| (open/red: unstable or unknown)", fontsize=9)
    a = ax[1]
    ind = [k for k in ok[0] if k not in COLUMNS and k not in ("headline", "key")]
    for k, ls in zip(ind, ("k-", "k--", "b-", "b--", "r-", "r--", "g-", "g--")):
        a.plot(x, [r.get(k, np.nan) for r in ok], ls, label=k)
    if ind:
        a.legend(fontsize=8)
    a.set_yscale("symlog", linthresh=1e-6)
    a.set_xlabel(name)
    a.set_title("indicators", fontsize=9)
    if logx:
        ax[0].set_xscale("log")
        ax[1].set_xscale("log")
    fig.tight_layout()
    fig.savefig(png, dpi=110, metadata=png_metadata(sweep_run_id([r.get("key", "") for r in rows]), "sweep.csv"))
    plt.close(fig)
