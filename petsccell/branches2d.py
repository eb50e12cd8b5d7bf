"""`petsccell solve` and `petsccell continue` for the 2-D models (a model with a
``steady_phase``): steady states in the centroid frame (radial or travelling), their
spectra with the neutral modes, the radial branch, its n = 1 branch point and the
travelling-wave branch (petsccell.travelling; docs/travelling.md).

    petsccell solve    -options_file options/keller_segel.opts [-cell_restart F.h5] [-cell_tw_guess eig]
    petsccell continue -options_file options/keller_segel.opts -cell_cont_param ks_P -cell_cont_to 0.6

``continue`` writes <stem>.csv (one row per point: branch radial | wave), <stem>.h5 (the
same columns per branch, the wave states, the branch point and type) and <stem>.png
(speed against the parameter, stable solid, unstable dashed; shapes at three wave points).
With ``-cell_tw_mode N`` (N >= 2) the switch is at the crossing of the mode-N rate to the
stationary states of N-fold symmetry (branch ``mode<N>``, parametrized first by the
amplitude ``-cell_tw_amp``; docs/travelling.md, "The stationary states of angular mode n >= 2").
"""
from __future__ import annotations

import csv
import math
import os
import time

import h5py
import numpy as np
from petsc4py import PETSc

from . import params as prm
from .branches import STEADY_GROUPS, _claim, _write_state, claim_continuation, draw_branch
from .continuation import ContinuationError
from .dae import make
from .files import png_metadata
from .model import Model
from .models import MODELS
from .output import read_state
from .travelling import (WaveDAE, WaveSolver, branch_type, locate_crossing, mode_start, radial_guess, rotated,
                         spectrum, leading_of_mode, transfer, wave_start)


def _say(*a):
    if PETSc.COMM_WORLD.getRank() == 0:
        print(*a, flush=True)


def is_2d(P):
    """True if the model of P declares a steady mode in a moving frame (``steady_phase``)."""
    return MODELS[P.model].steady_phase is not Model.steady_phase


def _note_restart_totals(m, X):
    """A steady state keeps the conserved totals of its start: say so when the restart's
    differ from those of the model's initial state at these parameters (a parameter that
    sets a total, e.g. -cell_m_f0 for the myosin of cell2d_full, then acts only through a
    start from the initial state, or along a branch of ``continue``)."""
    if not list(m.model.conserved_quantities()):
        return
    X0 = m.createGlobalVec()
    m.initial_state(X0)
    have, init = m.conserved_totals(X), m.conserved_totals(X0)
    X0.destroy()
    for k in have:
        if abs(have[k] - init[k]) > 1e-6 * max(abs(init[k]), 1e-300):
            _say(f"note: the total {k} is the restart's, {have[k]:.6g} (the initial state at these parameters "
                 f"has {init[k]:.6g}): the steady state keeps it")


def start(P):
    """(transient DAE, X): the record of -cell_restart, else the model's initial state."""
    m = make(P, PETSc.COMM_WORLD)
    X = m.createGlobalVec()
    if P.restart:
        f, g = read_state(P.restart, m, P.restart_time)
        m.scatter(f, g, X)
        _say(f"start: the record at t = {P.restart_time:g} of {P.restart}" if P.restart_time >= 0
             else f"start: the last record of {P.restart}")
        _note_restart_totals(m, X)
    else:
        m.initial_state(X)
        _say("start: the model's initial state")
    # no time integration here: the options file's -ts_* settings are legitimately unused
    opts = PETSc.Options()
    for k in opts.getAll():
        if k.startswith("ts_"):
            opts.getString(k, "")
    return m, X


def _shifts(S, P):
    """S with the eigenvalue shifts of -cell_eig_shifts (``travelling.spectrum``)."""
    S.eig_shifts = prm.eig_shifts(P)
    return S


def _vscale(dae):
    ph = dae.model.steady_phase()
    return dae.field_scales().get(ph.frame[0], 1.0)


def _eig_text(p):
    if p.stable is None:
        return "stability not computed"
    e = ", ".join(f"{z.real:+.4e}{z.imag:+.2e}i (n={n})" for z, n in zip(p.eigs[:3], p.parities[:3]))
    neu = ", ".join(f"{k} {z.real:+.1e}" for k, z in getattr(p, "neutral", []))
    return f"{'stable' if p.stable else 'UNSTABLE'}; rightmost eigenvalues: {e}; neutral modes: {neu or 'none'}"


def solve_2d(P, argv):
    if P.tw_mode != 1:
        raise prm.ParamError(f"-cell_tw_mode {P.tw_mode}: the branch switch at angular mode n applies to "
                             "`petsccell continue` (solve takes 1)")
    t0 = time.perf_counter()
    out = P.output or os.path.join("runs", f"steady_{P.model}.h5")
    run_id, cfg = _claim([out], P, "solve", STEADY_GROUPS)
    m, X = start(P)
    prm.check_options_used()
    speed = m.observables(X).get(m.model.headline, 0.0)
    vs = _vscale(m)
    if P.tw_guess == "eig" or speed > 1e-6 * vs:
        rad = None
        if P.tw_guess == "eig":          # the radial state, then + eps (its rightmost n = 1 mode)
            rad = WaveDAE(m.model, m.comm)
            Xr = transfer(m, X, rad)
            rad.set_targets(Xr)
            S0 = _shifts(WaveSolver(rad), P)
            p0 = S0.solve(Xr)
            tm = rad.transient()
            spec = spectrum(tm, transfer(rad, p0.X, tm))
            z, i = leading_of_mode(spec, 1)
            if z is None:
                raise ContinuationError("no n = 1 mode among the rightmost eigenvalues of the radial state")
            V = P.tw_speed or 0.02 * vs
            w = WaveDAE(m.model, m.comm, rotation=True)
            Xw = transfer(rad, p0.X, w)
            w.set_targets(Xw)
            Y = radial_guess(w, tm, Xw, spec["vectors"][i], V)
            _say(f"guess: the radial state + the n = 1 mode (rate {z.real:+.4e}) at speed {V:g}")
            # Newton from it at the given parameters may fall back to the radial state (a
            # solution too): the wave at the guess's speed first, with the parameter free,
            # then in a few natural steps back to the parameter given
            name = P.cont_param or w.phase().param
            if not name:
                raise prm.ParamError("-cell_tw_guess eig needs -cell_cont_param (the parameter to reach the wave in)")
            lam = prm.input_value(P, name)
            S = _shifts(WaveSolver(w, param=name), P)
            q = S.solve_at_speed(Y, V)
            _say(f"  the wave at speed {V:g} has {name} = {q.lam:.8g}; natural steps to {name} = {lam:g}")
            steps = list(np.linspace(q.lam, lam, 5)[1:])
            pts = S.natural(q.X, [q.lam] + steps)
            Y.destroy()
            Y = pts[-1].X.copy()
        else:
            Xr, ang = rotated(m, X)
            w = WaveDAE(m.model, m.comm, rotation=True)
            Y = transfer(m, Xr, w)
            w.set_targets(Y)
            _say(f"guess: the start state rotated by {math.degrees(ang):+.2f} deg (V along +x)")
            S = _shifts(WaveSolver(w), P)
    else:
        w = WaveDAE(m.model, m.comm)
        Y = transfer(m, X, w)
        w.set_targets(Y)
        S = _shifts(WaveSolver(w), P)
    p = S.solve(Y)
    S.classify(p)
    Xt = transfer(w, p.X, m)
    _write_state(m, Xt, out, P, argv, run_id, cfg)
    g = w.globals_of(p.X)
    kind = "travelling wave" if w.rotation else "radial steady state"
    _say(f"{kind}: {p.headline} = {p.value:+.9e} after {p.newton_its} Newton iterations"
         + "".join(f", {k} = {v:.3e}" for k, v in g.items() if k.startswith("q_") or k == "omega"))
    _say("  " + _eig_text(p))
    _say("  shape: " + ", ".join(f"{k} = {p.indicators[k]:.5g}" for k in ("R_min", "R_max", "flattening",
                                                                          "min_cos_alpha")))
    _say(f"  written: {out}  [{time.perf_counter() - t0:.1f} s]")
    return p


def _crossing(radial, key):
    """The first pair of consecutive points of the radial branch between which the rate
    ``key`` (an indicator: eig_n1, eig_nN) changes sign, or None."""
    for a, b in zip(radial[:-1], radial[1:]):
        fa, fb = a.indicators.get(key, np.nan), b.indicators.get(key, np.nan)
        if np.isfinite(fa) and np.isfinite(fb) and np.sign(fa) != np.sign(fb):
            return a, b
    return None


def continue_2d(P, argv):
    """Radial branch from the start state to -cell_cont_to, its n = 1 branch point, the
    travelling-wave branch from there (module header)."""
    name = P.cont_param
    t0 = time.perf_counter()
    stem, run_id = claim_continuation(P)
    m, X = start(P)
    prm.check_options_used()
    lam0 = prm.input_value(P, name)
    lo, hi = min(lam0, P.cont_to), max(lam0, P.cont_to)
    if m.observables(X).get(m.model.headline, 0.0) > 1e-6 * _vscale(m):
        if P.tw_mode != 1:
            raise prm.ParamError(f"-cell_tw_mode {P.tw_mode}: the start state moves (a travelling wave); the mode-"
                                 f"{P.tw_mode} branch starts from a radial state")
        return _continue_wave(P, argv, m, X, name, lo, hi, stem, run_id, t0)
    N = P.tw_mode
    if N >= 2 and m.model.steady_phase().shape_mode is None:
        raise prm.ParamError(f"-cell_tw_mode {N}: model '{P.model}' declares no shape modes")
    if N >= 2 and 2 * N >= m.model.pg.Nphi:
        raise prm.ParamError(f"-cell_tw_mode {N}: the grid resolves the angular modes n < Nphi/2 = "
                             f"{m.model.pg.Nphi // 2} (-cell_Nphi {m.model.pg.Nphi})")
    rad = WaveDAE(m.model, m.comm)
    Xr = transfer(m, X, rad)
    rad.set_targets(Xr)
    S = _shifts(WaveSolver(rad, param=name, log=P.cont_log), P)
    if N >= 2:
        S.track_modes = (1, N)
    p0 = S.solve(Xr)
    S.classify(p0)
    _say(f"radial branch in {name} from {lam0:g} to {P.cont_to:g}: start {p0.headline} = {p0.value:+.3e}, "
         f"n = 1 rate {p0.indicators['eig_n1']:+.4e}"
         + (f", n = {N} rate {p0.indicators[f'eig_n{N}']:+.4e}" if N >= 2 else ""))

    def mon(tag):
        def f(q):
            _say(f"  [{tag}] {name} = {q.lam:12.7g}  {q.headline} = {q.value:+.5e}  Newton {q.newton_its}  "
                 + (f"{'stable' if q.stable else 'unstable'} ({q.eigs[0].real:+.3e}, n={q.parities[0]})"
                    if q.stable is not None and len(q.eigs) else "") + ("  FOLD" if q.fold else "")
                 + (f"  n = {N} rate {q.indicators.get(f'eig_n{N}', np.nan):+.3e}" if N >= 2 else ""))
        return f
    done = []

    def mon_r(q):
        done.append(q)
        mon("radial")(q)
    try:
        radial = S.arclength(p0.X, P.cont_to, ds=P.cont_ds, ds_max=P.cont_ds_max, max_points=P.cont_points,
                             stability=True, monitor=mon_r, on_stall="stop", lam_min=lo, lam_max=hi)
    except prm.ParamError as e:    # a step beyond a parameter bound ends the branch there
        radial, S.stopped = list(done), f"the next step leaves the range of -cell_{name} ({e})"
    info = {"stopped_radial": S.stopped or ""}
    if N >= 2:
        return _continue_mode(P, argv, m, S, radial, name, lo, hi, stem, run_id, t0, info)
    wave, folds = [], []
    cross = _crossing(radial, "eig_n1")
    if cross is None:
        _say(f"no n = 1 crossing on the radial branch in [{lo:g}, {hi:g}]")
    else:
        lam_c, pc, vec, slope = locate_crossing(S, *cross, log=_say)
        info.update(lam_c=lam_c, rate_slope=slope)
        _say(f"branch point: {name} = {lam_c:.10g} (the n = 1 rate crosses zero, d rate/d {name} = {slope:+.4e})")
        vs = _vscale(m)
        V1 = P.tw_speed or 0.02 * vs
        tm = S._transient_model()
        try:
            SW, first = wave_start(S.m.model, pc.X, S.m, tm, vec, lam_c, name, [V1, 2 * V1], log=_say)
            _shifts(SW, P)
            bt = branch_type(lam_c, slope, first)
            info.update(bt)
            _say(f"pitchfork: {bt['type']} ({name} - {name}_c = {bt['c2']:+.5e} V^2 {bt['c4']:+.3e} V^4, or "
                 f"{bt['c1']:+.5e} |V| {bt['c2_abs']:+.3e} V^2)")
            for q in first:
                SW.classify(q)
                mon("wave")(q)
            lam_end = hi if first[-1].lam >= first[0].lam else lo
            more = SW.arclength(first[-1].X, lam_end, ds=P.cont_ds, ds_max=P.cont_ds_max,
                                max_points=P.cont_points, stability=True, monitor=mon("wave"), on_stall="stop",
                                lam_min=lo, lam_max=hi)
            wave = first + more[1:]
            folds = SW.folds
            info["stopped_wave"] = SW.stopped or ""
            for fo in folds:
                _say(f"fold at {name} = {fo['lam']:.8g}, {first[0].headline} = {fo['obs'][first[0].headline]:+.5e}")
        except (ContinuationError, prm.ParamError) as e:
            info["stopped_wave"] = str(e)
            _say(f"travelling-wave branch stopped: {e}")
        vec.destroy()
    if PETSc.COMM_WORLD.getRank() == 0:
        write_branches(stem, name, radial, wave, folds, info, argv, run_id, m.model)
    wall = time.perf_counter() - t0
    _say(f"{len(radial)} radial + {len(wave)} wave points, {S.counters['newton']} + "
         f"{SW.counters['newton'] if wave else 0} Newton iterations, {wall:.1f} s; written {stem}.csv/.h5/.png")
    return radial, wave, info


def _continue_mode(P, argv, m, S, radial, name, lo, hi, stem, run_id, t0, info):
    """-cell_tw_mode N >= 2: the branch point where the rightmost rate of angular mode N of
    the radial branch crosses zero, the stationary states of N-fold symmetry from there (the
    first two at the amplitudes -cell_tw_amp and twice it, the parameter free; then by
    pseudo-arclength), each classified; written as the branch 'mode<N>'."""
    N = P.tw_mode
    key = f"eig_n{N}"
    tag = f"mode{N}"
    info["tw_mode"] = N
    branch, folds, SW = [], [], None
    cross = _crossing(radial, key)
    if cross is None:
        _say(f"no n = {N} crossing on the radial branch in [{lo:g}, {hi:g}]")
    else:
        lam_c, pc, vec, slope = locate_crossing(S, *cross, log=_say, n=N)
        info.update(lam_c=lam_c, rate_slope=slope)
        _say(f"branch point: {name} = {lam_c:.10g} (the n = {N} rate crosses zero, d rate/d {name} = {slope:+.4e})")
        A1 = P.tw_amp or 0.01 * m.model.steady_phase().length
        zc = pc.indicators[key + "_c"]
        try:
            if abs(zc.imag) > 1e-9:            # (a real eigenvalue's imaginary part is 0 or round-off)
                raise ContinuationError(f"the n = {N} rate crosses zero as a complex pair ({zc.real:+.3e} "
                                        f"{zc.imag:+.3e}i: a Hopf bifurcation), where no stationary state "
                                        f"branches off")
            SW, first = mode_start(S.m.model, pc.X, S.m, S._transient_model(), vec, lam_c, name, N, [A1, 2 * A1],
                                   log=_say)
            _shifts(SW, P)
            bt = branch_type(lam_c, slope, first, key="amp")
            info.update(bt)
            _say(f"pitchfork: {bt['type']} ({name} - {name}_c = {bt['c2']:+.5e} a^2 {bt['c4']:+.3e} a^4, or "
                 f"{bt['c1']:+.5e} |a| {bt['c2_abs']:+.3e} a^2; a = the cos({N} phi) coefficient of the edge)")
            monm = _mon_mode(name, N)
            for q in first:
                SW.classify(q)
                monm(q)
            lam_end = hi if first[-1].lam >= first[0].lam else lo
            more = SW.arclength(first[-1].X, lam_end, ds=P.cont_ds, ds_max=P.cont_ds_max,
                                max_points=P.cont_points, stability=True, monitor=monm, on_stall="stop",
                                lam_min=lo, lam_max=hi)
            branch = first + more[1:]
            folds = SW.folds
            info["stopped_wave"] = SW.stopped or ""
            for fo in folds:
                _say(f"fold at {name} = {fo['lam']:.8g}, R_max - R_min = "
                     f"{fo['indicators'].get('R_max', np.nan) - fo['indicators'].get('R_min', np.nan):.5e}")
        except (ContinuationError, prm.ParamError) as e:
            info["stopped_wave"] = str(e)
            _say(f"mode-{N} branch stopped: {e}")
        vec.destroy()
    if PETSc.COMM_WORLD.getRank() == 0:
        write_branches(stem, name, radial, branch, folds, info, argv, run_id, m.model, tag=tag,
                       extra=("amp", key))
    wall = time.perf_counter() - t0
    _say(f"{len(radial)} radial + {len(branch)} mode-{N} points, {S.counters['newton']} + "
         f"{SW.counters['newton'] if SW is not None else 0} Newton iterations, {wall:.1f} s; "
         f"written {stem}.csv/.h5/.png")
    return radial, branch, info


def _mon_mode(name, N):
    def f(q):
        ind = q.indicators
        _say(f"  [mode{N}] {name} = {q.lam:12.7g}  amp = {ind.get('amp', np.nan):+.5e}  R_max - R_min = "
             f"{ind.get('R_max', np.nan) - ind.get('R_min', np.nan):.5e}  {q.headline} = {q.value:.1e}  "
             f"Newton {q.newton_its}  "
             + (f"{'stable' if q.stable else 'unstable'} ({q.eigs[0].real:+.3e}, n={q.parities[0]})"
                if q.stable is not None and len(q.eigs) else "") + ("  FOLD" if q.fold else ""))
    return f


def _continue_wave(P, argv, m, X, name, lo, hi, stem, run_id, t0):
    """`continue` from a moving start state (a wave from a run or branch file): the wave
    branch from it, rotation on, towards -cell_cont_to."""
    Xr, ang = rotated(m, X)
    w = WaveDAE(m.model, m.comm, rotation=True)
    Y = transfer(m, Xr, w)
    w.set_targets(Y)
    SW = _shifts(WaveSolver(w, param=name, log=P.cont_log), P)
    q = SW.solve(Y)
    _say(f"wave branch in {name} from {prm.input_value(P, name):g} to {P.cont_to:g}: start speed = {q.value:+.5e} "
         f"(the start state rotated by {ang * 180 / math.pi:+.2f} deg)")

    def mon(q):
        _say(f"  [wave] {name} = {q.lam:12.7g}  {q.headline} = {q.value:+.5e}  Newton {q.newton_its}  "
             + (f"{'stable' if q.stable else 'unstable'} ({q.eigs[0].real:+.3e}, n={q.parities[0]})"
                if q.stable is not None and len(q.eigs) else "") + ("  FOLD" if q.fold else ""))
    try:
        wave = SW.arclength(q.X, P.cont_to, ds=P.cont_ds, ds_max=P.cont_ds_max, max_points=P.cont_points,
                            stability=True, monitor=mon, on_stall="stop", lam_min=lo, lam_max=hi)
    except prm.ParamError as e:
        wave, SW.stopped = [], str(e)
    info = {"stopped_wave": SW.stopped or ""}
    for fo in SW.folds:
        _say(f"fold at {name} = {fo['lam']:.8g}, {q.headline} = {fo['obs'][q.headline]:+.5e}")
    if PETSc.COMM_WORLD.getRank() == 0:
        write_branches(stem, name, [], wave, SW.folds, info, argv, run_id, m.model)
    _say(f"{len(wave)} wave points, {SW.counters['newton']} Newton iterations, {time.perf_counter() - t0:.1f} s; "
         f"written {stem}.csv/.h5/.png")
    return [], wave, info


COLS = ("stable", "eig_re", "eig_im", "mode_n", "eig_n1", "omega", "R_min", "R_max", "flattening", "min_cos_alpha",
        "fold", "newton_its")


def _row(q, extra=()):
    e = q.eigs[0] if len(q.eigs) else complex(np.nan, np.nan)
    if extra:
        return dict(_row(q), **{k: q.indicators.get(k, np.nan) for k in extra})
    return {"stable": np.nan if q.stable is None else float(q.stable), "eig_re": e.real, "eig_im": e.imag,
            "mode_n": float(q.parities[0]) if q.parities else np.nan, "eig_n1": q.indicators.get("eig_n1", np.nan),
            "omega": q.indicators.get("omega", 0.0), "R_min": q.indicators.get("R_min", np.nan),
            "R_max": q.indicators.get("R_max", np.nan), "flattening": q.indicators.get("flattening", np.nan),
            "min_cos_alpha": q.indicators.get("min_cos_alpha", np.nan), "fold": float(q.fold),
            "newton_its": float(q.newton_its)}


def read_wave(path, i, tag="wave"):
    """Wave state i of a branch file of ``write_branches`` (``tag``: the branch, 'mode<N>'
    for the stationary states of -cell_tw_mode N): (parameter name, its value, fields,
    globals)."""
    with h5py.File(path, "r") as f:
        name = f.attrs["param"]
        name = name.decode() if isinstance(name, bytes) else str(name)
        lam = float(f[f"{tag}/{name}"][i])
        st = f[f"{tag}/states/{i}"]
        fn = {k: st["fields"][k][()] for k in st["fields"]}
        gn = dict(st.attrs)
    return name, lam, fn, gn


def wave_on_grid(path, i, tokens, comm=None, tag="wave"):
    """Wave i of a branch file with the options ``tokens`` that built the branch (the noise
    off): (P, WaveDAE with rotation, its transient DAE, the state X of the transient DAE).
    ``tag`` 'mode<N>': state i of the stationary branch of -cell_tw_mode N (the WaveDAE with
    the mode-N pin row)."""
    name, lam, fn, gn = read_wave(path, i, tag)
    P = prm.from_tokens(list(tokens) + [f"-cell_{name}", repr(lam), "-cell_noise_amp", "0"])
    pin = int(tag[4:]) if tag.startswith("mode") else None
    w = WaveDAE(MODELS[P.model](P), comm or PETSc.COMM_SELF, rotation=True, pin_mode=pin)
    tm = w.transient()
    X = tm.createGlobalVec()
    tm.scatter(fn, gn, X)
    return P, w, tm, X


def write_branches(stem, name, radial, wave, folds, info, argv, run_id, model, tag="wave", extra=()):
    """``tag``: the name of the second branch ('wave'; 'mode<N>' for -cell_tw_mode N, whose
    ``extra`` indicator columns, the amplitude and the mode-N rate, follow the others)."""
    os.makedirs(os.path.dirname(os.path.abspath(stem)), exist_ok=True)
    head = (radial or wave)[0].headline
    obs = sorted({k for q in radial + wave for k in q.obs if k != head})
    cols_ = list(COLS) + list(extra)
    cols = ["branch", name, head] + cols_ + obs
    with open(stem + ".csv", "w", newline="") as fh:
        w = csv.writer(fh)
        w.writerow(cols)
        for tag_, pts in (("radial", radial), (tag, wave)):
            for q in pts:
                r = _row(q, extra)
                w.writerow([tag_, f"{q.lam:.12g}", f"{q.value:.10g}"] + [f"{r[c]:.8g}" for c in cols_]
                           + [f"{q.obs.get(k, np.nan):.10g}" for k in obs])
    import h5py
    with h5py.File(stem + ".h5", "w") as f:
        for tag_, pts in (("radial", radial), (tag, wave)):
            g = f.create_group(tag_)
            g.create_dataset(name, data=np.array([q.lam for q in pts]))
            g.create_dataset(head, data=np.array([q.value for q in pts]))
            for c in cols_:
                g.create_dataset(c, data=np.array([_row(q, extra)[c] for q in pts]))
            for k in obs:
                g.create_dataset("observables/" + k, data=np.array([q.obs.get(k, np.nan) for q in pts]))
            for i, q in enumerate(pts):
                st = getattr(q, "natural", None) if tag_ == tag else None
                if st is not None:
                    for k, a in st[0].items():
                        g.create_dataset(f"states/{i}/fields/{k}", data=a)
                    for k, v in st[1].items():
                        g[f"states/{i}"].attrs[k] = v
        f.create_dataset("folds/" + name, data=np.array([fo["lam"] for fo in folds]))
        f.create_dataset("folds/" + head, data=np.array([fo["obs"][head] for fo in folds]))
        for k, v in info.items():
            f.attrs[k] = v
        f.attrs["command_line"] = " ".join(argv)
        f.attrs["run_id"] = run_id
        f.attrs["param"] = name
    plot_branches(stem + ".png", name, radial, wave, folds, info, model, run_id, tag)


def plot_branches(png, name, radial, wave, folds, info, model, run_id="", tag="wave"):
    """Speed against the parameter (the 'mode<N>' branch: the amplitude a of its cos(N phi)
    edge coefficient, the radial branch at a = 0), and the fields at three points."""
    import matplotlib
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    ph = model.steady_phase()
    show = [s for s in ph.show][:2]
    chosen = [q for q in (wave[:1] + wave[len(wave) // 2: len(wave) // 2 + 1] + wave[-1:])
              if getattr(q, "natural", None) is not None]
    ncol = max(1, len(chosen))
    fig = plt.figure(figsize=(4.0 + 2.6 * ncol, 5.6))
    gs = fig.add_gridspec(len(show) or 1, 1 + ncol, width_ratios=[1.6] + [1.0] * ncol)
    ax = fig.add_subplot(gs[:, 0])
    head = (radial or wave)[0].headline
    mode = tag != "wave"
    yv = (lambda q: q.indicators.get("amp", 0.0)) if mode else (lambda q: q.value)
    if radial:
        draw_branch(ax, [q.lam for q in radial], [0.0 if mode else q.value for q in radial],
                    [q.stable for q in radial], "0.3", "radial")
    if wave:
        draw_branch(ax, [q.lam for q in wave], [yv(q) for q in wave], [q.stable for q in wave], "C0",
                    f"stationary, {tag}" if mode else "travelling wave")
    if "lam_c" in info:
        ax.plot(info["lam_c"], 0.0, "ko", ms=5, label=f"branch point ({info.get('type', '?')})")
    for fo in folds:
        ax.plot(fo["lam"], fo["indicators"].get("amp", np.nan) if mode else fo["obs"][head], "rx", ms=9)
    ax.set_xlabel(name)
    ax.set_ylabel(f"amplitude a of cos({tag[4:]} phi) of the edge" if mode else head)
    ax.legend(fontsize=7)
    ax.set_title("steady states in the centroid frame\n(solid: stable, dashed: unstable, x: fold)", fontsize=8)
    pg = model.pg
    for c, q in enumerate(chosen):
        fnat, g = q.natural
        x, y = pg.corners(np.asarray(fnat["S"])[-1])
        for r, s in enumerate(show):
            a = fig.add_subplot(gs[r, 1 + c])
            m = a.pcolormesh(x, y, fnat[s], shading="flat", cmap="viridis")
            a.set_aspect("equal")
            a.set_xticks([])
            a.set_yticks([])
            fig.colorbar(m, ax=a, fraction=0.046, pad=0.02)
            sub = f"a = {q.indicators.get('amp', np.nan):.3g}" if mode else f"{head} = {q.value:.3g}"
            a.set_title(f"{s}: {name} = {q.lam:.5g}\n{sub}" if r == 0 else s, fontsize=7)
            if not mode:
                a.annotate("", xy=(0.95, 0.05), xytext=(0.75, 0.05), xycoords="axes fraction",
                           arrowprops=dict(arrowstyle="->"))
    fig.tight_layout()
    fig.savefig(png, dpi=110, metadata=png_metadata(run_id, os.path.splitext(png)[0] + ".h5"))
    plt.close(fig)
