"""`petsccell`: the command line.  Options in, exit codes out; the only place that prints
for the user or chooses an exit code.

  petsccell [run] [-options_file F] [-cell_* ...] [PETSc options]   time integration
  petsccell sweep -cell_sweep NAME -cell_sweep_values a,b,...         parameter sweep (MPI groups)
  petsccell solve [-cell_restart F.h5]                                 direct steady (travelling-wave) solve
  petsccell continue -cell_cont_param NAME -cell_cont_to V            branch continuation + stability
  petsccell plot FILE.h5 [-o FILE.png]                                 figure of a run
  petsccell -help                                                      every option

Exit codes: 0 success, 2 bad input (one line on stderr), 3 the run failed (diverged
solver, non-finite state), 130 interrupted (the HDF5 file keeps what was written).
"""
from __future__ import annotations

import os
import sys

USAGE = ("usage: petsccell [run|sweep|solve|continue|plot] [-options_file FILE] [-cell_<name> value ...] "
         "[PETSc options]")


def _err(msg, code=2):
    print(f"petsccell: error: {msg}", file=sys.stderr)
    return code


def _check_files(argv):
    """Options files must exist and be readable before PETSc sees them."""
    for i, a in enumerate(argv):
        if a == "-options_file":
            if i + 1 >= len(argv) or argv[i + 1].startswith("-"):
                raise ValueError("-options_file needs a file name")
            path = argv[i + 1]
            if not os.path.isfile(path) or not os.access(path, os.R_OK):
                raise ValueError(f"cannot read options file '{path}'")
            try:
                with open(path, encoding="utf-8") as fh:
                    fh.read()
            except (OSError, UnicodeDecodeError) as e:
                raise ValueError(f"cannot read options file '{path}': {e}") from None


def _default_output(argv, P):
    stem = None
    for i, a in enumerate(argv):
        if a == "-options_file" and i + 1 < len(argv):
            stem = os.path.splitext(os.path.basename(argv[i + 1]))[0]
    return os.path.join("runs", (stem or P.model) + ".h5")


def main(argv=None):
    argv = list(sys.argv[1:] if argv is None else argv)
    cmd = "run"
    if argv and not argv[0].startswith("-"):
        cmd = argv.pop(0)
    if cmd == "plot":
        return _plot(argv)
    if cmd not in ("run", "sweep", "solve", "continue"):
        return _err(f"unknown command '{cmd}'; {USAGE}")
    want_help = any(a in ("-help", "--help", "-h") for a in argv)
    try:
        _check_files(argv)
    except ValueError as e:
        return _err(str(e))

    first_rank = os.environ.get("OMPI_COMM_WORLD_RANK", os.environ.get("PMI_RANK", "0")) == "0"
    if want_help and first_rank:    # petsccell's own options first (PETSc prints its own at init)
        from . import params as _p
        print(_p.help_text())
        print("\nPETSc options follow (-ts_*, -snes_*, -ksp_*, -pc_*; prefixes -init_ and -output_: the "
              "consistent-initialization and output-projection Newton solves).\n", flush=True)
    import petsc4py
    petsc4py.init(["petsccell"] + argv)
    from petsc4py import PETSc
    import signal
    signal.signal(signal.SIGPIPE, signal.SIG_DFL)   # `petsccell ... | head` ends quietly
    from . import params
    from .run import Simulation, SimulationError, run_attributes
    rank = PETSc.COMM_WORLD.getRank()

    if want_help:
        try:
            P = params.from_options()
            Simulation(P).make_ts()
        except params.ParamError:
            pass
        return 0

    try:
        P = params.from_options()
    except params.ParamError as e:
        return _err(str(e)) if rank == 0 else 2
    if cmd != "run":
        return _steady_commands(cmd, P, ["petsccell", cmd] + argv, rank)
    out = P.output or _default_output(argv, P)
    try:
        sim = Simulation(P, output=out, attrs=run_attributes(P, ["petsccell"] + argv))
        if rank == 0:
            r = params.readings_for(P)
            print(f"petsccell {P.model}: N = {P.N}, L = {P.L:g} um, t_final = {P.t_final:g} min, "
                  f"Adh0 = {P.Adh0:g}, Arp0 = {P.Arp0:g}, perturb_amp = {P.perturb_amp:+g}")
            print("  readings: " + ", ".join(f"{k}={v}" for k, v in r.items()))
            print(f"  output: {out}")
        stats = sim.run()
    except ValueError as e:        # e.g. R(theta) without a zero for the chosen reading
        return _err(str(e)) if rank == 0 else 2
    except SimulationError as e:
        return _err(str(e), 3) if rank == 0 else 3
    except PETSc.Error as e:
        return _err(_petsc_message(e), 3) if rank == 0 else 3
    except KeyboardInterrupt:
        return _err(f"interrupted; {out} holds the records written so far", 130)
    if rank == 0:
        _summary(sim, stats, out)
        if P.plot:
            from .plots import plot_run
            png = os.path.splitext(out)[0] + ".png"
            plot_run(out, png)
            print(f"  figure: {png}")
    return 0


def _steady_commands(cmd, P, argv, rank):
    """`sweep`, `solve`, `continue`: the same error handling as `run`."""
    from petsc4py import PETSc
    from . import params
    from .continuation import ContinuationError
    from .run import SimulationError
    try:
        if cmd == "sweep":
            from .sweep import run_sweep
            rows = run_sweep(P, argv)
            if rank == 0:
                _sweep_summary(P, rows)
        else:
            from .branches import continue_branch, solve_steady
            (solve_steady if cmd == "solve" else continue_branch)(P, argv)
    except params.ParamError as e:
        return _err(str(e)) if rank == 0 else 2
    except ValueError as e:
        return _err(str(e)) if rank == 0 else 2
    except (SimulationError, ContinuationError) as e:
        return _err(str(e), 3) if rank == 0 else 3
    except PETSc.Error as e:
        return _err(_petsc_message(e), 3) if rank == 0 else 3
    except KeyboardInterrupt:
        return _err("interrupted", 130)
    return 0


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
    """One line from a PETSc error: its code and the innermost message."""
    lines = [l.split("] ", 1)[-1].strip() for l in str(e).splitlines()]
    msgs = [l for l in lines if l and "() at " not in l and not l.startswith("See ")
            and not l.startswith("error code")]
    msg = msgs[-1].rstrip(").") if msgs else "unknown"
    return f"PETSc error {getattr(e, 'ierr', '?')}: {msg}"


def _summary(sim, s, out):
    rec = sim.records
    head = sim.model.model.headline
    vals = [v for _, v in rec]
    vmax = max(abs(v) for v in vals) if vals else float("nan")
    print(f"done: t = {s['final_t']:.6g} min, final {head} = {s['final_' + head]:+.6e} "
          f"(max |{head}| = {vmax:.3e})")
    print(f"  steps {s['steps']} (rejected {s['rejected_steps']}, SNES failures {s['snes_failures']}), "
          f"Newton its {s['newton_its']}, linear its {s['linear_its']}, "
          f"residuals {s['residual_evals']}, Jacobians {s['jacobian_evals']}")
    print(f"  wall time {s['wall_time']:.2f} s; {s['n_outputs']} records in {out}")


def _plot(argv):
    if not argv or argv[0].startswith("-"):
        return _err("plot needs an HDF5 file: petsccell plot FILE.h5 [-o FILE.png]")
    path = argv[0]
    png = os.path.splitext(path)[0] + ".png"
    if "-o" in argv:
        i = argv.index("-o")
        if i + 1 >= len(argv):
            return _err("-o needs a file name")
        png = argv[i + 1]
    if not os.path.isfile(path):
        return _err(f"cannot read '{path}'")
    from .plots import plot_run
    try:
        plot_run(path, png)
    except (OSError, KeyError) as e:
        return _err(f"'{path}' is not a petsccell run file ({e})")
    print(png)
    return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
