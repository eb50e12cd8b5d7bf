"""Helpers shared by benchmarks/bench_core.py and benchmarks/bench_peer.py (a module, not a
script): PETSc initialisation without the command line, petsccell runs through the public
API only (``params.from_options_file``, ``run.Simulation`` and its stats), options-file
PETSc options through PETSc's own database, tables and the header lines.
"""
from __future__ import annotations

import contextlib
import datetime
import os
import sys
import time

# one thread per process for BLAS (the machine has 2 cores shared by several people; CPU
# times below are then the single-core cost)
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
if ROOT not in sys.path:
    sys.path.insert(0, ROOT)

import petsc4py  # noqa: E402

petsc4py.init(["bench"])           # the script's own arguments are not PETSc options
from petsc4py import PETSc  # noqa: E402

from petsccell import params  # noqa: E402
from petsccell.provenance import code_state, machine, write_rows  # noqa: E402,F401
from petsccell.run import Simulation  # noqa: E402

DATE_NOTE = "2-core Linux shared with other engineers: absolute times are noisy, the ratios are what counts"


def opts_path(name):
    return os.path.join(ROOT, "options", name)


@contextlib.contextmanager
def petsc_options(options_file=None, values=None):
    """The PETSc options of an options file (parsed by PETSc itself: nested -options_file,
    comments) and extra ``values`` in the global database for the duration of the block;
    the database is restored afterwards.  The file's -cell_ options are not kept (petsccell
    reads them through ``params.from_options_file``)."""
    o = PETSc.Options()
    before = o.getAll()
    if options_file:
        o.insertString(f"-options_file {options_file}")
        for k in o.getAll():
            if k.startswith(params.PREFIX) and k not in before:
                o.delValue("-" + k)
    for k, v in (values or {}).items():
        o.setValue("-" + k, str(v))
    try:
        yield
    finally:
        now = o.getAll()
        for k in now:
            if k not in before:
                o.delValue("-" + k)
            elif now[k] != before[k]:
                o.setValue("-" + k, before[k])


def final_vb(stats):
    """v_b at the end of a run from Simulation's stats (before or after the core rewrite)."""
    for key in ("final_v_b",):
        if key in stats:
            return float(stats[key])
    for key in ("final_globals", "final_observables"):
        if isinstance(stats.get(key), dict) and "v_b" in stats[key]:
            return float(stats[key]["v_b"])
    raise KeyError(f"Simulation.stats has no final v_b (keys: {', '.join(sorted(stats))})")


def run_petsccell(options_file, extra=(), output=None, petsc=None):
    """One petsccell run on COMM_SELF: ``Simulation(params.from_options_file(file, extra))``
    with the file's PETSc options and ``petsc`` (dict of PETSc options) in the database.
    ``output``: an HDF5 path (records written) or None (records kept in memory only).
    Returns the stats dict plus 'final_vb', 'cpu_time' (CPU seconds of this process in
    ``Simulation.run``: the time loop plus the TS set-up and the consistent initial state)
    and 'process_wall' (wall seconds of model construction + run)."""
    path = opts_path(options_file)
    P = params.from_options_file(path, ["-cell_progress", "0", *extra])
    with petsc_options(path, petsc):
        t0 = time.perf_counter()
        sim = Simulation(P, comm=PETSc.COMM_SELF, output=output, log=lambda *a, **k: None)
        c0 = time.process_time()
        st = dict(sim.run())
        st["cpu_time"] = time.process_time() - c0
        st["process_wall"] = time.perf_counter() - t0
    st["final_vb"] = final_vb(st)
    return st


def best_of(n, fn, key="cpu_time"):
    """The fastest of n calls of fn() (by ``key``); the counts are the same each time."""
    runs = [fn() for _ in range(max(1, n))]
    return min(runs, key=lambda r: r[key])


def load():
    try:
        return " ".join(open("/proc/loadavg").read().split()[:3])
    except OSError:
        return "?"


def header(title, cmd):
    un, npr = machine()
    v = ".".join(map(str, PETSc.Sys.getVersion()))
    return (f"# {title}\n\nCommand: `{cmd}`; date {datetime.datetime.now().astimezone():%Y-%m-%d %H:%M %Z}; "
            f"machine `{un}`, nproc = {npr}, PETSc {v}, petsc4py {petsc4py.__version__}; {code_state()}; "
            f"load average at start {load()} ({DATE_NOTE}).\n")


def md_table(hdr, rows):
    out = ["| " + " | ".join(hdr) + " |", "|" + "|".join("---" for _ in hdr) + "|"]
    out += ["| " + " | ".join(str(c) for c in r) + " |" for r in rows]
    return "\n".join(out)


def verdict(value, target, le=True):
    ok = value <= target if le else value >= target
    return "yes" if ok else "**no**"
