"""`petsccell solve` and `petsccell continue`: steady (travelling-wave) states from the
command line.

    petsccell solve    -options_file options/full.opts -cell_restart runs/full/polarized.h5
    petsccell continue -options_file options/simplified.opts -cell_cont_param Adh0 -cell_cont_to 0.01 -cell_cont_log

The start state is the last record of ``-cell_restart`` or, without it, the end of a
transient run to the steady criterion (defaults -cell_steady_tol 1e-8, -cell_t_final 20000
unless given).  ``solve`` writes the steady state as a one-record run file (usable as a
restart and by ``petsccell plot``); ``continue`` writes <stem>.csv/.h5/.png with one row
per branch point (parameter, the model's headline observable, stability, leading
eigenvalue, fold flag, indicators).
"""
from __future__ import annotations

import csv
import json
import os
import time

import numpy as np
from petsc4py import PETSc

from . import files
from . import params as prm
from .continuation import SteadySolver, steady_model_from
from .dae import make
from .files import png_metadata
from .output import RunWriter, read_state
from .run import Simulation, run_attributes


def _say(*a):
    if PETSc.COMM_WORLD.getRank() == 0:
        print(*a, flush=True)


def start_state(P):
    """(transient model, X): the restart record, or a transient run to the steady criterion."""
    if P.restart:
        m = make(P, PETSc.COMM_WORLD)
        f, g = read_state(P.restart, m, P.restart_time)
        X = m.createGlobalVec()
        m.scatter(f, g, X)
        _say(f"start: the record at t = {P.restart_time:g} min of {P.restart}" if P.restart_time >= 0
             else f"start: the last record of {P.restart}")
        # no time integration from a restart: the options file's -ts_* settings are
        # legitimately unused here; mark them read so PETSc does not warn about them
        opts = PETSc.Options()
        for k in opts.getAll():
            if k.startswith("ts_"):
                opts.getString(k, "")
        return m, X
    extra = {"output": "", "plot": False}
    if "steady_tol" not in P.explicit:
        extra["steady_tol"] = 1e-8
    if "t_final" not in P.explicit:
        extra["t_final"] = 20000.0
    Q = prm.with_values(P, **extra)
    sim = Simulation(Q)
    st = sim.run()
    head = sim.dae.model.headline
    _say(f"start: transient to t = {st['final_t']:.6g} min ({'steady' if sim.steady else 'not steady'}), "
         f"{head} = {st['final_' + head]:+.6e}, {st['steps']} steps")
    return sim.dae, sim.X


def _eig_text(p):
    if p.stable is None:
        return "stability not computed"
    e = ", ".join(f"{z.real:+.3e}{z.imag:+.3e}i" for z in p.eigs[:3])
    return f"{'stable' if p.stable else 'UNSTABLE'}; leading eigenvalues [1/min]: {e}"


def _claim(paths, P, command, groups):
    """Check (rank 0, before computing) that this command may write ``paths``; returns the run id."""
    cfg = files.run_config(P, command, groups=groups)
    run_id = files.config_hash(cfg)
    msg = None
    if PETSc.COMM_WORLD.getRank() == 0:
        try:
            for q in paths:
                files.claim(q, run_id, P.overwrite, protect=[P.restart])
        except ValueError as e:
            msg = str(e)
    if PETSc.COMM_WORLD.getSize() > 1:
        msg = PETSc.COMM_WORLD.tompi4py().bcast(msg, root=0)
    if msg:
        raise files.OutputError(msg)
    return run_id, cfg


STEADY_GROUPS = {"model", "run", "protocol", "numerics"}


def solve_steady(P, argv):
    t0 = time.perf_counter()
    out = P.output or os.path.join("runs", f"steady_{P.model}.h5")
    run_id, cfg = _claim([out], P, "solve", STEADY_GROUPS)
    m, X = start_state(P)
    sm, Xs = steady_model_from(m, X)
    S = SteadySolver(sm)
    prm.check_options_used()
    p = S.solve(Xs)
    S.classify(p)
    g = sm.globals_of(p.X)
    Xt = m.createGlobalVec()
    m.copy_state_from(sm, p.X, Xt)
    _write_state(m, Xt, out, P, argv, run_id, cfg)
    _say(f"steady state: {p.headline} = {p.value:+.9e} after {p.newton_its} Newton iterations"
         + "".join(f", {k} = {v:.3e}" for k, v in g.items() if k.startswith("q_")))
    _say("  " + _eig_text(p))
    _say(f"  indicators: " + ", ".join(f"{k} = {v:.4g}" for k, v in sm.indicators(p.X).items()))
    _say(f"  written: {out}  [{time.perf_counter() - t0:.1f} s]")
    return p


def _write_state(m, X, path, P, argv, run_id="", cfg=None):
    data = m.gather(X)
    if m.rank == 0:
        attrs = run_attributes(P, argv)
        attrs.update(run_id=run_id, run_config=json.dumps(cfg or {}, sort_keys=True))
        w = RunWriter(path, m, attrs, ())
        f, g = data
        w.write(0.0, f, g, m.model.observables(f, g), m.model.diagnostics(f, g))
        w.finish({})
        w.close()


def check_continuation(P):
    """The continuation options of P: one clear ParamError for a bad parameter or range."""
    name = P.cont_param
    p = prm.PARAM_BY_NAME.get(name)
    if p is None or p.kind != "real" or p.group != "model":
        raise prm.ParamError(f"-cell_cont_param '{name}': not a real model parameter (see petsccell -help)")
    if "cont_to" not in P.explicit:
        raise prm.ParamError("continue needs -cell_cont_to VALUE (the end of the parameter range)")
    if P.cont_log and (P.cont_to <= 0 or prm.input_value(P, name) <= 0):
        raise prm.ParamError("-cell_cont_log needs positive parameter values")
    try:                           # the end of the range must be a valid value of the parameter
        prm.with_values(P, **{name: P.cont_to})
    except prm.ParamError as e:
        raise prm.ParamError(f"-cell_cont_to {P.cont_to:g} is outside the range of -cell_{name}: {e}") from None


def claim_continuation(P):
    """The output stem of ``continue`` (-cell_cont_out, default runs/cont_<param>) and the run id
    its .h5/.csv/.png are claimed with (``_claim``)."""
    stem = P.cont_out or os.path.join("runs", f"cont_{P.cont_param}")
    run_id, _cfg = _claim([stem + ".h5", stem + ".csv", stem + ".png"], P, "continue",
                          STEADY_GROUPS | {"continuation"})
    return stem, run_id


def continue_branch(P, argv):
    check_continuation(P)
    name = P.cont_param
    t0 = time.perf_counter()
    stem, run_id = claim_continuation(P)
    m, X = start_state(P)
    sm, Xs = steady_model_from(m, X)
    S = SteadySolver(sm, param=name, log=P.cont_log)
    prm.check_options_used()
    start = S.solve(Xs)
    stab = P.cont_stability
    _say(f"branch in {name} from {prm.input_value(P, name):g} to {P.cont_to:g}"
         f"{' (log10)' if P.cont_log else ''}: start {start.headline} = {start.value:+.6e}")

    done = []                      # the points so far, written whatever stops the branch

    def monitor(q):
        done.append(q)
        _say(f"  {name} = {q.lam:12.6g}  {q.headline} = {q.value:+.6e}  Newton {q.newton_its}"
             + (f"  {'stable' if q.stable else 'unstable'} ({q.eigs[0].real:+.2e}/min)" if q.stable is not None
                else "") + ("  FOLD" if q.fold else ""))

    try:
        pts = S.arclength(start.X, P.cont_to, ds=P.cont_ds, ds_max=P.cont_ds_max, max_points=P.cont_points,
                          stability=stab, monitor=monitor, on_stall="stop")
    except prm.ParamError as e:    # a step beyond a parameter bound ends the branch there
        pts, S.stopped = list(done), f"the next step leaves the range of -cell_{name} ({e})"
    except BaseException as e:     # a failure or Ctrl-C: write what was computed, then report
        if done and PETSc.COMM_WORLD.getRank() == 0:
            why = "interrupted" if isinstance(e, KeyboardInterrupt) else str(e).splitlines()[0] if str(e) else \
                type(e).__name__
            write_branch(stem, name, done, getattr(S, "folds", []), argv, stopped=why, run_id=run_id)
            print(f"branch failed after {len(done)} points; they are written to {stem}.csv/.h5/.png", flush=True)
        raise
    if PETSc.COMM_WORLD.getRank() == 0:
        write_branch(stem, name, pts, S.folds, argv, stopped=S.stopped, run_id=run_id)
    wall = time.perf_counter() - t0
    for f in S.folds:
        _say(f"fold at {name} = {f['lam']:.6g}, {start.headline} = {f['obs'][start.headline]:+.6e}")
    if S.stopped:
        _say(f"branch stopped before {name} = {P.cont_to:g}: {S.stopped} (the points computed are written)")
    _say(f"{len(pts)} points, {S.counters['newton']} Newton iterations, {wall:.1f} s; written {stem}.csv/.h5/.png")
    return pts, S.folds


def write_branch(stem, name, pts, folds, argv, stopped=None, run_id=""):
    os.makedirs(os.path.dirname(os.path.abspath(stem)), exist_ok=True)
    keys = sorted({k for q in pts for k in q.indicators})
    head = pts[0].headline if pts else "headline"
    obs = [k for k in (pts[0].obs if pts else {}) if k != head]
    cols = [name, head, "stable", "eig_re", "eig_im", "fold", "newton_its"] + obs + keys
    rows = []
    for q in pts:
        e = q.eigs[0] if len(q.eigs) else complex(np.nan, np.nan)
        rows.append([q.lam, q.value, "" if q.stable is None else int(q.stable), e.real, e.imag, int(q.fold),
                     q.newton_its] + [q.obs.get(k, np.nan) for k in obs] + [q.indicators.get(k, np.nan) for k in keys])
    with open(stem + ".csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        w.writerows(rows)
    import h5py                      # (heavy: only when a branch is written)
    with h5py.File(stem + ".h5", "w") as f:
        for j, c in enumerate(cols):
            f.create_dataset(c, data=np.array([np.nan if r[j] == "" else float(r[j]) for r in rows]))
        f.create_dataset("folds/" + name, data=np.array([fo["lam"] for fo in folds]))
        f.create_dataset("folds/" + head, data=np.array([fo["obs"][head] for fo in folds]))
        f.attrs["command_line"] = " ".join(argv)
        f.attrs["stopped"] = stopped or ""
        f.attrs["run_id"] = run_id
    plot_branch(stem + ".png", name, pts, folds, run_id=run_id)


def draw_branch(ax, lam, val, stable, color="k", label=None):
    """A branch as one line: stable parts solid, unstable (or unknown) parts dashed and
    lighter, each drawn as a continuous masked line so the dashes render on fine steps."""
    lam, val = np.asarray(lam, float), np.asarray(val, float)
    st = np.array([s is True for s in stable])
    s_line = np.where(st, val, np.nan)
    u = ~st
    nxt = np.concatenate((u, [False]))            # nxt[i + 1] = u[i + 1], nxt[n] = False
    prv = np.concatenate(([False], u))            # prv[i] = u[i - 1], prv[0] = False
    u_ext = u | nxt[1:] | prv[:u.size]            # join the segments
    u_line = np.where(u_ext, val, np.nan)
    ax.plot(lam, s_line, "-", color=color, label=label)
    ax.plot(lam, u_line, "--", color=color, alpha=0.55, label=(label + " (unstable)") if label else None)


def plot_branch(png, name, pts, folds, ax=None, label=None, color="k", run_id=""):
    import matplotlib                # (heavy: only when a figure is drawn; the Agg backend first)
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    own = ax is None
    if own:
        fig, ax = plt.subplots(figsize=(6.5, 4.2))
    lam = np.array([q.lam for q in pts])
    val = np.array([q.value for q in pts])
    head = pts[0].headline if pts else ""
    draw_branch(ax, lam, val, [q.stable for q in pts], color, label)
    for f in folds:
        ax.plot(f["lam"], f["obs"][head], "rx", ms=9)
    if lam.min() > 0 and lam.max() / lam.min() > 50:
        ax.set_xscale("log")
    ax.set_xlabel(name)
    ax.set_ylabel(head)
    ax.axhline(0, color="0.8", lw=0.7)
    if own:
        ax.set_title("steady states (solid: stable, dashed: unstable, x: fold)", fontsize=9)
        fig.tight_layout()
        fig.savefig(png, dpi=110, metadata=png_metadata(run_id, stem_of(png) + ".h5"))
        plt.close(fig)


def stem_of(path):
    return os.path.splitext(path)[0]
