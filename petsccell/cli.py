"""`petsccell`: the command line.  Options in, exit codes out; the only place that prints
for the user or chooses an exit code.

  petsccell [run] [-options_file F] [-cell_* ...] [PETSc options]   time integration
  petsccell sweep -cell_sweep NAME -cell_sweep_values a,b,...         parameter sweep (MPI groups)
  petsccell solve [-cell_restart F.h5]                                 direct steady (travelling-wave) solve
  petsccell continue -cell_cont_param NAME -cell_cont_to V            branch continuation + stability
  petsccell plot FILE.h5 [-o FILE.png]                                 figure of a run
  petsccell -help                                                      every option

Exit codes: 0 success, 2 bad input (one line on stderr; also a file another petsccell is
writing), 3 the run failed (diverged solver, non-finite state), 130 / 143 stopped by SIGINT /
SIGTERM (the HDF5 file keeps what was written; also while petsccell starts).  docs/usage.md
has the details, and what mpiexec returns.
"""
from __future__ import annotations

import json
import os
import signal
import sys

import petsc4py

from . import files, params, plots2d, signals
from .models import MODELS, build, model_class
from .output import human_bytes
from .plots import plot_run, run_summary

USAGE = ("usage: petsccell [run|sweep|solve|continue|plot] [-options_file FILE] [-cell_<name> value ...] "
         "[PETSc options]")


HELP_FILES = """Files, locks and exit codes (docs/usage.md):
  Exit codes: 0 success; 2 bad input (one line on stderr, nothing computed or written), also an
  output that another petsccell is writing; 3 the run failed; 130 / 143 stopped by SIGINT / SIGTERM
  (after the current step, with a final record; a second signal ends it at once).
  One writer per file: a lock file .<name>.lock next to each output (pid, host, start, command)
  while it is written; a dead writer's lock of this host is taken over with a note.
  Run ids (the hash of everything that determines the result; a restart's source by its own run
  id and record) are in every file petsccell writes; an existing file is replaced only by the same
  run again or with -cell_overwrite.  Output files are bounded by -cell_output_max_gb.
  Under Open MPI's mpiexec a Ctrl-C or SIGTERM sent to mpiexec reaches the ranks as SIGTERM and
  mpiexec exits 1 whatever the ranks return; signal the rank processes (pkill -INT -P <mpiexec pid>)
  to get 130 / 143.  mpiexec -q leaves petsccell's one line of bad input alone on stderr."""


def _err(msg, code=2):
    print(f"petsccell: error: {msg}", file=sys.stderr)
    _quiet_options()
    return code


def _petsc():
    # PETSc starts at its first import: only after petsc4py.init(the command line) in main
    from petsc4py import PETSc
    return PETSc


def _quiet_options():
    """After an error PETSc's list of unused options is noise: switch it off (unless asked for)."""
    if "petsc4py.PETSc" in sys.modules:
        o = _petsc().Options()
        if not o.hasName("options_left"):
            o.setValue("options_left", "0")


def _default_output(argv, P):
    stem = None
    for i, a in enumerate(argv):
        if a == "-options_file" and i + 1 < len(argv):
            stem = os.path.splitext(os.path.basename(argv[i + 1]))[0]
    return os.path.join("runs", (stem or P.model) + ".h5")


def grid_problem(shape, periodic, width, size):
    """Why PETSc's DMDA cannot lay out a grid of ``shape`` (periodic dims, stencil width)
    on ``size`` ranks, or None: PETSc's own rules (DMSetUp_DA_1D/2D with PETSC_DECIDE:
    the squarish process grid, M/m + (i < M % m) points per rank, every rank at least the
    stencil width along a split or periodic dimension), evaluated on every rank alike
    before any DMDA exists (PETSc checks per rank: some ranks would fail, the others wait)."""
    if len(shape) == 1:
        procs = (size,)
    else:
        M, N = shape
        m = max(1, int(0.5 + (M * size / N) ** 0.5))
        while m > 0:
            n = size // m
            if m * n == size:
                break
            m -= 1
        if M > N and m < n:
            m, n = n, m
        procs = (m, n)
    names = ("first", "second")
    for d, (M, p) in enumerate(zip(shape, procs)):
        if M < p:
            return f"{M} cells along the {names[d]} dimension cannot be split over {p} ranks"
        smallest = M // p
        if smallest < width and (p > 1 or periodic[d]):
            return (f"{M} cells along the {names[d]} dimension over {p} ranks leave {smallest} per rank, "
                    f"fewer than the stencil width {width}")
    return None


def _check_grid(P):
    """Exit 2 (ParamError) for a grid the DMDA cannot lay out on this number of ranks, or
    too large for PETSc's 32-bit indices; before any PETSc object of the run is made."""
    from petsc4py import PETSc       # (PETSc starts at its first import: after petsc4py.init)
    cls = MODELS.get(P.model)
    if cls is None:
        return
    try:
        grid = cls(P).grid()
    except ValueError:            # a model that cannot be built says why later, in its own words
        return
    shape = tuple(grid.shape)
    size = PETSc.COMM_WORLD.getSize()
    opts = "-cell_N" if len(shape) == 1 else "-cell_Nr x -cell_Nphi"
    dof = len(cls.FIELDS)
    n = 1
    for k in shape:
        n *= k
    import numpy as np
    if n * dof + len(cls.GLOBALS) >= 2**31 - 1 and np.dtype(PETSc.IntType).itemsize == 4:
        raise params.ParamError(f"the grid {' x '.join(map(str, shape))} ({opts}) has {n * dof} unknowns, beyond "
                                f"PETSc's 32-bit indices")
    why = grid_problem(shape, tuple(grid.periodic), int(grid.stencil_width), size)
    if why:
        raise params.ParamError(f"the grid {' x '.join(map(str, shape))} ({opts}) cannot be laid out on {size} "
                                f"rank{'s' if size > 1 else ''}: {why}; use fewer ranks or more cells")


def _on_first(fn):
    """Run fn on rank 0 (file checks), give its one-line error to every rank."""
    comm = _petsc().COMM_WORLD
    msg = None
    if comm.getRank() == 0:
        try:
            fn()
        except ValueError as e:
            msg = str(e)
        _print_notes()
    if comm.getSize() > 1:
        msg = comm.tompi4py().bcast(msg, root=0)
    if msg is not None:
        raise files.OutputError(msg)


def _print_notes():
    """The file layer's notes (a stale lock taken over), one line each."""
    files = sys.modules.get("petsccell.files")
    while files is not None and files.NOTES:
        print(f"petsccell: {files.NOTES.pop(0)}", flush=True)


def main(argv=None):
    """The command line (the module text).  SIGINT (Ctrl-C) or SIGTERM while petsccell
    starts -- imports, PETSc and MPI start-up, before a run's own handlers -- is one line
    and exit 130 / 143, as later."""
    before = signals.install()
    try:
        return _main(argv)
    except KeyboardInterrupt:            # (a command's handlers raise it in some places)
        signal.signal(signal.SIGINT, signal.SIG_IGN)      # a second Ctrl-C must not print a traceback
        signal.signal(signal.SIGTERM, signal.SIG_IGN)
        run = sys.modules.get("petsccell.run")
        sig = int((run.STOP["signal"] if run is not None else 0) or signal.SIGINT)
        files = sys.modules.get("petsccell.files")
        wrote = "" if files is not None and files._HELD else "; nothing was written"
        if _first_rank():
            print(f"petsccell: interrupted by {signal.Signals(sig).name}{wrote}", file=sys.stderr, flush=True)
        try:
            _quiet_options()
        except Exception:       # noqa: BLE001 - PETSc half started: nothing to quiet
            pass
        return 128 + sig
    finally:                    # (main called in a process that goes on: tests)
        for sig, h in before.items():
            if signal.getsignal(sig) is signals.early_exit:
                signal.signal(sig, h)


def _model_of(argv):
    """The -cell_model of a command line (the last one), or None."""
    names = [v for k, v in zip(argv, argv[1:]) if k == "-cell_model"]
    return names[-1] if names else None


_first_rank = signals.first_rank


def _main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    cmd = "run"
    if argv and not argv[0].startswith("-"):
        cmd = argv.pop(0)
    if cmd == "plot":
        return _plot(argv)
    if cmd not in ("run", "sweep", "solve", "continue", "convergence"):
        return _err(f"unknown command '{cmd}'; {USAGE}")
    want_help = any(a in ("-help", "--help", "-h") for a in argv)
    first_rank = os.environ.get("OMPI_COMM_WORLD_RANK", os.environ.get("PMI_RANK", "0")) == "0"
    try:                          # options files that cannot be read are refused before PETSc starts,
        petsc_argv, _ = params.split_command_line(argv)
        if not want_help:         # so are bad -cell_ values of the command line (before MPI starts)
            params.check_command_line_values(argv)
        restart = [v for k, v in zip(argv, argv[1:]) if k == "-cell_restart"]
        if restart and restart[-1]:   # and so is a truncated or foreign restart file of the command line
            files.check_hdf5(restart[-1], "restart file")
    except ValueError as e:
        return _err(str(e)) if first_rank else 2

    if want_help and first_rank:    # petsccell's own options first (PETSc prints its own at init)
        print(params.help_text(MODELS, _model_of(argv)))
        print("\n" + HELP_FILES)
        print("\nPETSc options follow (-ts_*, -snes_*, -ksp_*, -pc_*; prefixes -init_ and -output_: the "
              "consistent-initialization and output-projection Newton solves).\n", flush=True)
    # PETSc starts with the command line; the options files follow, parsed by PETSc
    # (params.insert_command_line: a bad line is one line, exit 2)
    petsc4py.init(["petsccell"] + petsc_argv)
    PETSc = _petsc()
    from .run import Simulation     # (a PETSc module: after petsc4py.init)
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)   # `petsccell ... | head` ends quietly
    rank = PETSc.COMM_WORLD.getRank()
    try:
        params.insert_command_line(argv)
    except ValueError as e:
        return _err(str(e)) if rank == 0 else _quiet(2)
    files.snapshot_options()        # the options as given, before petsccell adds its defaults

    if want_help:
        try:
            P = params.from_options()
            Simulation(P).make_ts()
        except (params.ParamError, ValueError, PETSc.Error):
            pass
        return 0

    try:                          # bad -cell_ values, an unknown model, a truncated or foreign restart file
        P = params.from_options()
        model_class(P.model)
        _check_grid(P)
        if P.restart:
            files.check_hdf5(P.restart, "restart file")
    except ValueError as e:
        return _err(str(e)) if rank == 0 else _quiet(2)
    if cmd != "run":
        return _steady_commands(cmd, P, ["petsccell", cmd] + argv, rank)
    return _run(P, argv, rank)


def _quiet(code):
    _quiet_options()
    return code


def _run(P, argv, rank):
    PETSc = _petsc()
    from .run import Interrupted, Simulation, SimulationError, install_stop_handlers, run_attributes  # (after init)
    out = P.output or _default_output(argv, P)
    cfg = files.run_config(P, "run")
    run_id = files.config_hash(cfg)
    png = os.path.splitext(out)[0] + ".png"
    sim = None

    stem = os.path.splitext(out)[0]
    extra = []                      # the 2-D run's sidecar, animation and trajectory (-cell_plot)

    def claim():
        if len(build(P).grid().shape) == 2:
            extra[:] = [(stem + ".xmf", "XDMF sidecar"), (stem + ".gif", "animation"),
                        (stem + "_trajectory.png", "figure")]
        files.claim(out, run_id, P.overwrite, protect=[P.restart], what="output")
        if P.plot:
            if files.same_file(png, out) or os.path.abspath(png) == os.path.abspath(out):
                raise files.OutputError(f"-cell_plot would write its figure over the run file '{out}': "
                                        f"give -cell_output a name ending in .h5")
            for path, what in [(png, "figure")] + extra:
                files.claim(path, run_id, P.overwrite, protect=[P.restart], what=what)

    def banner(sim, ts):
        params.check_options_used()
        if rank == 0:
            r = params.readings_for(P, type(sim.dae.model).declared_readings())
            t0 = ts.getTime()
            span = f"t = {t0:g} .. {ts.getMaxTime():g} min" if t0 > 0 else f"t_final = {ts.getMaxTime():g} min"
            print(f"petsccell {P.model}: {sim.dae.model.summary()}, {span}")
            print("  readings: " + ", ".join(f"{k}={v}" for k, v in r.items()))
            size = getattr(sim, "projected_bytes", 0)
            big = (f" (projected size {human_bytes(size)}: {sim.projected_records} records; limit "
                   f"-cell_output_max_gb {P.output_max_gb:g})") if size > 100e6 else ""
            print(f"  output: {out}{big}", flush=True)

    try:
        _on_first(claim)
        attrs = run_attributes(P, ["petsccell"] + argv)
        attrs.update(run_id=run_id, run_config=json.dumps(cfg, sort_keys=True))
        sim = Simulation(P, output=out, attrs=attrs)
        sim.before_run = banner
        install_stop_handlers()
        stats = sim.run()
    except Interrupted as e:
        print(f"petsccell: {e}{_mpiexec_note(e.signum)}; {out} holds every record up to it (/run/status "
              f"'interrupted')", file=sys.stderr) if rank == 0 else None
        return _quiet(128 + e.signum)
    except (params.ParamError, ValueError) as e:   # bad input, or e.g. R(theta) without a zero
        return _err(str(e)) if rank == 0 else _quiet(2)
    except SimulationError as e:
        if rank == 0 and P.plot:      # the figures of a failed run show how it got there
            try:
                _figures(out, png, extra, run_id)
            except Exception as fe:   # noqa: BLE001 - the run's own error is the message
                print(f"  (no figures: {fe})")
        return _err(str(e), 3) if rank == 0 else _quiet(3)
    except PETSc.Error as e:
        return _err(_petsc_message(e), 3) if rank == 0 else _quiet(3)
    except KeyboardInterrupt:
        return _err(f"interrupted; {out} holds the records written so far", 130)
    if rank == 0:
        _summary(sim, stats, out)
        if P.restart:
            print(f"  continued {P.restart} from t = {sim.t0:g} min")
        if P.plot:
            _figures(out, png, extra, run_id)
    return 0


def _figures(out, png, extra, run_id):
    """-cell_plot: the run's figure, and for a 2-D run the ParaView sidecar, animation and
    trajectory (``extra``: their claimed paths)."""
    plot_run(out, png, run_id=run_id)
    print(f"  figure: {png}")
    if extra:
        plots2d.write_xdmf(out, extra[0][0])
        plots2d.animation(out, extra[1][0], run_id=run_id)
        plots2d.trajectory(out, extra[2][0], run_id=run_id)
        print("  " + ", ".join(p for p, _ in extra))


def _steady_commands(cmd, P, argv, rank):
    """`sweep`, `solve`, `continue`, `convergence`: the same error handling as `run`."""
    PETSc = _petsc()
    from .continuation import ContinuationError                       # (PETSc modules: after init)
    from .run import SimulationError, install_stop_handlers           # (after init)
    install_stop_handlers(raise_now=cmd in ("solve", "continue"))
    try:
        if cmd != "sweep":          # (a sweep sets up its first point itself, on its group)
            _dry_setup(P)
        if cmd == "sweep":
            from .sweep import run_sweep         # (PETSc modules: after init; each command its own)
            rows = run_sweep(P, argv)
            if rank == 0:
                _sweep_summary(P, rows)
        elif cmd == "convergence":
            from .convergence import run_convergence   # (after init)
            run_convergence(P, argv)
        else:
            from .branches import check_continuation, continue_branch, solve_steady   # (after init)
            from .branches2d import continue_2d, is_2d, solve_2d       # (after init)
            if is_2d(P):          # the 2-D models: steady states in the centroid frame, travelling waves
                if cmd == "continue":
                    check_continuation(P)
                (solve_2d if cmd == "solve" else continue_2d)(P, argv)
            else:
                if P.tw_mode != 1:
                    raise params.ParamError(f"-cell_tw_mode {P.tw_mode}: the branch switch at angular mode n "
                                            f"applies to the 2-D models (model '{P.model}' is 1-D)")
                (solve_steady if cmd == "solve" else continue_branch)(P, argv)
    except ValueError as e:                      # ParamError, OutputError: bad input
        return _stopped(cmd, rank) or (_err(str(e)) if rank == 0 else _quiet(2))
    except (SimulationError, ContinuationError) as e:
        return _stopped(cmd, rank) or (_err(str(e), 3) if rank == 0 else _quiet(3))
    except PETSc.Error as e:
        return _stopped(cmd, rank) or (_err(_petsc_message(e), 3) if rank == 0 else _quiet(3))
    except KeyboardInterrupt:
        return _stopped(cmd, rank) or _err("interrupted", 130)
    return _stopped(cmd, rank) or 0


def _dry_setup(P):
    """Set up the time integration's solvers once (collective) and refuse PETSc options
    that nothing read (misspelled) or bad option values: before `solve`'s transient,
    `convergence`'s first member or `continue`'s branch, and also when a restart makes the
    transient unnecessary (its -ts_* options are then read here, so a misspelling shows)."""
    from petsc4py import PETSc       # (PETSc modules: after petsc4py.init)
    from .run import Simulation, bad_input
    Q = params.with_values(P, output="", plot=False, progress=0.0)
    try:
        Simulation(Q).make_ts()
    except PETSc.Error as e:
        raise bad_input(e) from None
    params.check_options_used()


def _stopped(cmd, rank):
    """Exit code 128 + signal (and one line) if SIGINT/SIGTERM stopped a steady command."""
    from .run import STOP, signal_name   # (after init)
    sig = STOP["signal"]
    if not sig:
        return 0
    what = {"sweep": "the points finished so far are stored (a rerun resumes)",
            "continue": "the branch points computed so far are written"}.get(cmd, "")
    if rank == 0:
        print(f"petsccell: {cmd} stopped by {signal_name(sig)}{_mpiexec_note(sig)}" + (f"; {what}" if what else ""),
              file=sys.stderr)
    return _quiet(128 + sig)


MPIEXEC_SIGNALS = ("under mpiexec a Ctrl-C or SIGTERM sent to mpiexec reaches the ranks as SIGTERM, and "
                   "mpiexec then exits 1")


def _mpiexec_note(sig):
    """What a SIGTERM means under Open MPI's mpiexec (docs/usage.md), else ''."""
    if sig == signal.SIGTERM and ("OMPI_COMM_WORLD_SIZE" in os.environ or "PMIX_RANK" in os.environ):
        return f" ({MPIEXEC_SIGNALS})"
    return ""


def _sweep_summary(P, rows):
    head = next((r["headline"] for r in rows if r.get("headline")), "headline")
    ind = []
    for r in rows:
        ind += [k for k in (r.get("indicators") or {}) if k not in ind]
    print(f"\n{P.sweep:>12s} {head + ' (transient)':>16s} {head + ' (direct)':>14s} {'steady':>6s} {'stable':>6s} "
          + " ".join(f"{k:>10s}" for k in ind))
    for r in rows:
        if r["status"] != "ok":
            print(f"{r['value']:12.6g}  FAILED: {r['message']}")
            continue
        f = lambda x, fmt: (fmt % x) if x is not None else "-"
        print(f"{r['value']:12.6g} {r['head']:+16.6e} {f(r['head_direct'], '%+14.6e'):>14s} "
              f"{str(bool(r['steady'])):>6s} {str(r['stable']):>6s} "
              + " ".join(f"{(r.get('indicators') or {}).get(k, float('nan')):10.4g}" for k in ind))


def _petsc_message(e):
    from .run import petsc_message   # (after init)
    return petsc_message(e)


def _summary(sim, s, out):
    rec = sim.records
    head = sim.dae.model.headline
    vals = [v for _, v in rec]
    vmax = max(abs(v) for v in vals) if vals else float("nan")
    print(f"done: t = {s['final_t']:.6g} min, final {head} = {s['final_' + head]:+.6e} "
          f"(max |{head}| = {vmax:.3e})")
    print(f"  steps {s['steps']} (rejected {s['rejected_steps']}, SNES failures {s['snes_failures']}), "
          f"Newton its {s['newton_its']}, linear its {s['linear_its']}, "
          f"residuals {s['residual_evals']}, Jacobians {s['jacobian_evals']}")
    print(f"  wall time {s['wall_time']:.2f} s; {s['n_outputs']} records in {out}")
    if getattr(sim, "stop_note", None):
        print(f"  {sim.stop_note}: /run/status 'stopped'")


FIGURE_TYPES = (".png", ".pdf", ".svg")


def _plot(argv):
    """`petsccell plot FILE.h5 [-o FIGURE] [-cell_overwrite]` (no PETSc)."""
    args = list(argv)
    if not args or args[0].startswith("-"):
        return _err("plot needs an HDF5 file: petsccell plot FILE.h5 [-o FILE.png]")
    path = args.pop(0)
    png, overwrite = os.path.splitext(path)[0] + ".png", False
    while args:
        a = args.pop(0)
        if a == "-o":
            if not args:
                return _err("-o needs a file name")
            png = args.pop(0)
        elif a in ("-cell_overwrite", "-overwrite"):
            overwrite = True
        else:
            return _err(f"plot: unexpected argument '{a}'; usage: petsccell plot FILE.h5 [-o FILE.png] "
                        f"[-cell_overwrite]")
    ext = os.path.splitext(png)[1].lower()
    if ext not in FIGURE_TYPES:
        return _err(f"-o {png}: the figure type is taken from the extension: {', '.join(FIGURE_TYPES)}")
    try:
        info = run_summary(path)
        d = os.path.dirname(os.path.abspath(png))
        if not os.path.isdir(d):
            raise files.OutputError(f"-o {png}: the directory '{os.path.dirname(png) or d}' does not exist")
        files.claim(png, info["run_id"], overwrite, protect=[path], what="figure")
        _print_notes()
        plot_run(path, png, run_id=info["run_id"])
    except ValueError as e:
        return _err(str(e))
    print(png)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
