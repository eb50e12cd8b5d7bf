"""What petsccell may write, and what it may read: the output-file policy, run identity,
and HDF5 files checked before h5py opens them.  No PETSc.

Run identity.  A run's *configuration* is everything that determines its result: the
model, every parameter value and reading (after defaults), the PETSc options that are not
only monitors or viewers, the restart source by content (its own run id and the record's
time and index: ``restart_identity``), the petsccell version.  Its hash
(``config_hash``) is the *run id*, stored in every file petsccell writes (HDF5 attribute
``run_id``, PNG text chunk ``petsccell_run_id``).  Sweep points are keyed by the run id
of their configuration (``petsccell.sweep``).

Output policy (``claim``).  An existing file is replaced only if it is a petsccell output
of the same run (same run id: the same command run again), or if -cell_overwrite is given;
the file a run restarts from is never replaced (not even with -cell_overwrite).  Every
refusal is one line (OutputError, exit 2), raised before anything is computed.

One writer per file (``lock``).  While petsccell writes a file (a run's HDF5 file and its
figures, a sweep directory, a figure of ``plot``) it holds an exclusive ``flock`` on a lock
file next to it (``.<name>.lock``, recording pid, host, start time and command line), taken
before the output policy looks at the file and held until the command ends (the kernel
drops it when the process dies).  A second writer of the same file is refused with one
line (OutputError, exit 2) and never truncates the first one's file.  A lock file left by a
dead process of this host is taken over with a note; one of another host is refused (the
message says when to delete it).  Under MPI only rank 0 writes, so only rank 0 locks.

Reading (``check_hdf5``, ``open_run``).  A run file is checked before it is opened: that it
is an HDF5 file and that it is complete (the end-of-file address in the HDF5 superblock is
not beyond the file's size).  h5py opens a truncated file in SWMR mode without complaint
and then returns garbage or hangs; the check refuses it at once.
"""
from __future__ import annotations

import atexit
import hashlib
import json
import os
import re
import socket
import struct
import sys
import time

from . import __version__
from . import params as prm
from .defaults import TS_DEFAULTS

HDF5_SIGNATURE = b"\x89HDF\r\n\x1a\n"
RUN_ID_KEY = "petsccell_run_id"

# PETSc options that change no result: monitors, viewers, logging, debugging aids
_NEUTRAL = ("monitor", "view", "log", "help", "options_left", "malloc", "info", "history", "converged_reason",
            "error_output", "on_error", "checkstack", "no_signal_handler", "fp_trap", "options_file",
            "memory", "objects_dump", "saws", "nox", "draw", "test")


class OutputError(ValueError):
    """A file petsccell must not write or cannot read: one line, exit 2."""


# ----------------------------------------------------------------- identity ----
def neutral_option(name):
    """True for a PETSc option that only reports (monitor, view, log, ...)."""
    return any(w in name for w in _NEUTRAL)


_SNAPSHOT = None


def snapshot_options():
    """Remember the options database as the user gave it (the CLI calls this right after
    PETSc starts, before petsccell puts its own defaults into the database)."""
    global _SNAPSHOT
    _SNAPSHOT = None
    _SNAPSHOT = petsc_options()


def petsc_options(opts=None):
    """The result-relevant PETSc options (name -> value), -cell_ ones excluded (they are in
    the parameter set): those of ``opts``, else of the snapshot taken at start-up, else of
    the database."""
    if opts is None and _SNAPSHOT is not None:
        return dict(_SNAPSHOT)
    if opts is None:
        from petsc4py import PETSc   # (files is used before PETSc starts: the CLI's checks)
        opts = PETSc.Options()
    return {k: ("" if v is None else str(v)) for k, v in sorted(opts.getAll().items())
            if not k.startswith("cell_") and not neutral_option(k)}


# parameters that only say where and how output is shown, never what is computed
_PRESENTATION = {"output", "plot", "progress", "overwrite", "sweep_out", "sweep_groups", "sweep_save",
                 "cont_out", "refine_out", "output_max_gb"}
# parameters added after run files existed, left out of a configuration at the value that
# computes what was computed before they existed (so a new option does not disown every
# earlier run file, restart and sweep directory); any other value is part of it
_NEUTRAL_VALUE = {"grade_r": 1.0}


def run_config(P, command="run", opts=None, groups=None):
    """The configuration of a computation (JSON-able dict): command, petsccell version, every
    parameter value and reading, the result-relevant PETSc options.  ``groups``: the
    parameter groups that matter (default: all but sweep, continuation and convergence)."""
    if groups is None:
        groups = {"model", "run", "protocol", "numerics", "output"}
    values = {}
    for p in prm.PARAMS:
        if p.group in groups and p.name not in _PRESENTATION:
            v = getattr(P, p.name)
            if p.name in _NEUTRAL_VALUE and v == _NEUTRAL_VALUE[p.name]:
                continue
            values[p.name] = v
    if P.restart and "run" in groups:
        values["restart"] = restart_identity(P.restart, P.restart_time)
    return {"command": command, "petsccell": __version__, "params": values,
            "readings": dict(sorted(P.readings.items())), "petsc": petsc_options(opts),
            "solver_defaults": dict(TS_DEFAULTS)}


def restart_identity(path, time=None):
    """What a restart starts from, by content: the source's own run id (its attribute
    'run_id'; a file without one: the SHA-256 of the record's data) and the record (its
    time and index; ``time`` None or < 0: the last record).  Not the path: a source moved
    elsewhere names the same start, a source replaced by another run names another."""
    import numpy as np
    try:
        with open_run(path, "restart file") as f:
            rid = f.attrs.get("run_id", "")
            rid = rid.decode() if isinstance(rid, bytes) else str(rid)
            t = np.asarray(f["t"][:], dtype=float) if "t" in f else np.zeros(0)
            if len(t) == 0:
                return {"run_id": rid, "records": 0}
            if time is None or time < 0:
                i = len(t) - 1
            else:
                i = int(np.argmin(np.abs(t - time)))
                if abs(t[i] - time) > 1e-9 * max(1.0, abs(time)):
                    return {"run_id": rid, "t": float(time), "index": None}    # refused when read
            out = {"run_id": rid, "t": float(t[i]), "index": i}
            if not rid:
                h = hashlib.sha256()
                for grp in ("fields", "globals"):
                    if grp in f:
                        for k in sorted(f[grp]):
                            h.update(k.encode())
                            h.update(np.ascontiguousarray(f[grp][k][i], dtype=float).tobytes())
                out["record_sha256"] = h.hexdigest()[:20]
            return out
    except (OutputError, OSError, KeyError) as e:
        return {"unreadable": str(e)}


def config_hash(cfg):
    """A short, stable hash of a configuration (sorted JSON, floats by repr)."""
    txt = json.dumps(cfg, sort_keys=True, default=str)
    return hashlib.sha256(txt.encode()).hexdigest()[:20]


# ------------------------------------------------------------------- HDF5 ----
def _superblock(head):
    """(version, flags, base address, end-of-file address) from the first bytes of an HDF5
    superblock (versions 0-3, 8-byte offsets), or None if unknown."""
    v = head[8]
    if v in (0, 1):
        so = head[13]
        if so != 8:
            return None
        flags = struct.unpack("<I", head[20:24])[0]
        at = 24 if v == 0 else 28
        base, _free, eof = struct.unpack("<3Q", head[at:at + 24])
        return v, flags, base, eof
    if v in (2, 3):
        so = head[9]
        if so != 8:
            return None
        flags = head[11]
        base, _ext, eof = struct.unpack("<3Q", head[12:36])
        return v, flags, base, eof
    return None


def check_hdf5(path, what="file"):
    """Raise OutputError (one line) unless ``path`` is a complete HDF5 file.  Returns the
    superblock's status flags (nonzero: a writer had it open, e.g. a killed run)."""
    if not os.path.exists(path):
        raise OutputError(f"{what} '{path}' does not exist")
    if os.path.isdir(path):
        raise OutputError(f"{what} '{path}' is a directory, not an HDF5 file")
    try:
        size = os.path.getsize(path)
        with open(path, "rb") as fh:
            for off in (0, 512, 1024, 2048, 4096, 8192):     # the superblock may follow a user block
                fh.seek(off)
                head = fh.read(64)
                if head[:8] == HDF5_SIGNATURE:
                    break
            else:
                raise OutputError(f"{what} '{path}' is not an HDF5 file")
    except OSError as e:
        raise OutputError(f"cannot read {what} '{path}' ({e.strerror})") from None
    sb = _superblock(head) if len(head) >= 48 else None
    if sb is None:
        raise OutputError(f"{what} '{path}': unreadable HDF5 superblock (truncated or corrupt file)")
    _v, flags, base, eof = sb
    need = base + eof
    if size < need:
        # a live writer (flags set) may be between extending the file and writing: look twice
        if flags:
            time.sleep(0.2)
            size = os.path.getsize(path)
        if size < need:
            raise OutputError(f"{what} '{path}' is truncated: {size} of its {need} bytes "
                              f"(an incomplete copy or download?)")
    return flags


def open_run(path, what="run file"):
    """An h5py File of a checked, complete run file, read-only.  SWMR mode, so that the file
    of a run that is still going or was killed (-9) opens too.  Raises OutputError."""
    import h5py                      # (heavy for the command line: only where a file is opened)
    check_hdf5(path, what)
    try:
        return h5py.File(path, "r", swmr=True)
    except OSError as e:
        msg = str(e).split("(")[0].strip() or type(e).__name__
        raise OutputError(f"cannot open {what} '{path}' ({msg})") from None


def h5_owner(path):
    """(written by petsccell?, its run id or '') of an HDF5 file; (False, '') for any other file."""
    try:
        check_hdf5(path)
        import h5py                  # (heavy for the command line: only where a file is opened)
        with h5py.File(path, "r", swmr=True) as f:
            v = f.attrs.get("run_id", "")
            mine = "run_id" in f.attrs or "petsccell_version" in f.attrs
            return mine, (v.decode() if isinstance(v, bytes) else str(v))
    except (OutputError, OSError, KeyError):
        return False, ""


# -------------------------------------------------------------------- PNG ----
def png_text(path):
    """The tEXt chunks of a PNG file (dict), {} if it is not a PNG."""
    out = {}
    try:
        with open(path, "rb") as fh:
            if fh.read(8) != b"\x89PNG\r\n\x1a\n":
                return {}
            while True:
                h = fh.read(8)
                if len(h) < 8:
                    break
                n, typ = struct.unpack(">I4s", h)
                if typ == b"IDAT" or typ == b"IEND":
                    break
                data = fh.read(n)
                fh.read(4)
                if typ == b"tEXt" and b"\0" in data:
                    k, v = data.split(b"\0", 1)
                    out[k.decode("latin-1")] = v.decode("latin-1")
    except OSError:
        return {}
    return out


def png_metadata(run_id, source=""):
    """Metadata for matplotlib's savefig (PNG text chunks): who wrote it, of which run."""
    return {"Software": f"petsccell {__version__}", RUN_ID_KEY: run_id, "Source": source}


RUN_MARKER = "petsccell run "      # '<marker><run id>' in the GIF, XDMF, PDF and SVG files


def figure_metadata(run_id, source, figure):
    """Metadata for matplotlib's savefig of ``figure`` by its type: PNG text chunks, PDF
    info ('Subject': 'petsccell run <id>'), SVG Dublin Core ('Description'); None for
    another type."""
    ext = os.path.splitext(str(figure))[1].lower()
    if ext == ".png":
        return png_metadata(run_id, source)
    if ext == ".pdf":
        return {"Creator": f"petsccell {__version__}", "Subject": RUN_MARKER + run_id, "Keywords": str(source)}
    if ext == ".svg":
        return {"Creator": f"petsccell {__version__}", "Description": RUN_MARKER + run_id, "Source": str(source)}
    return None


def _marker_text(path, ext):
    """The text that may hold '<RUN_MARKER><id>' in a GIF, XDMF, PDF or SVG file."""
    try:
        if ext == ".gif":
            from PIL import Image
            with Image.open(path) as im:
                return (im.info.get("comment") or b"").decode("utf-8", "replace")
        if ext == ".pdf":                # the info dictionary: near the end, uncompressed
            with open(path, "rb") as fh:
                head = fh.read(8)
                if head[:5] != b"%PDF-":
                    return ""
                fh.seek(0, os.SEEK_END)
                fh.seek(max(0, fh.tell() - 65536))
                return fh.read().decode("latin-1")
        with open(path, encoding="utf-8", errors="replace") as fh:
            return fh.read(8192)
    except Exception:
        return ""


# ----------------------------------------------------------------- policy ----
def file_owner(path):
    """(written by petsccell?, run id) of an existing output file: HDF5 by its attributes, PNG
    by its text chunks, CSV by the HDF5 file of the same stem (the two are written together)."""
    ext = os.path.splitext(path)[1].lower()
    if ext == ".png":
        t = png_text(path)
        return t.get("Software", "").startswith("petsccell"), t.get(RUN_ID_KEY, "")
    if ext in (".xmf", ".gif", ".pdf", ".svg"):   # 'petsccell run <id>' in a comment or the metadata
        m = re.search(re.escape(RUN_MARKER) + r"""([^\s<>()"']+)""", _marker_text(path, ext))
        return (True, m.group(1)) if m else (False, "")
    if ext == ".csv":
        try:                             # '# petsccell <command> run <id>: ...' on the first line
            with open(path, encoding="utf-8", errors="replace") as fh:
                first = fh.readline()
                second = fh.readline()
        except OSError:
            first = second = ""
        if first.startswith("# petsccell") and " run " in first:
            return True, first.split(" run ", 1)[1].split(":", 1)[0].strip()
        head = first.rstrip("\r\n").split(",")
        if "sweep_run_id" in head and second:    # a sweep table: the column of the sweep's run id
            import csv
            vals = next(csv.reader([second]), [])
            if len(vals) == len(head):
                return True, vals[head.index("sweep_run_id")]
        h5 = os.path.splitext(path)[0] + ".h5"
        return h5_owner(h5) if os.path.isfile(h5) else (False, "")
    return h5_owner(path)


def _writable_dir(d, path):
    """Make sure directory d exists (created if need be) and files can be created in it."""
    probe = d
    while probe and not os.path.exists(probe):
        probe = os.path.dirname(probe)
    if probe and not os.path.isdir(probe):
        raise OutputError(f"cannot write '{path}': '{probe}' is a file, not a directory")
    try:
        os.makedirs(d, exist_ok=True)
    except OSError as e:
        raise OutputError(f"cannot create the directory '{d}' for '{path}' ({e.strerror})") from None
    tmp = os.path.join(d, f".petsccell-probe-{os.getpid()}")
    try:
        with open(tmp, "w"):
            pass
        os.remove(tmp)
    except OSError as e:
        raise OutputError(f"cannot write '{path}': cannot create files in '{d}' ({e.strerror})") from None


def same_file(a, b):
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.realpath(a) == os.path.realpath(b)


# ------------------------------------------------------------------ locks ----
_HELD = {}          # lock file -> (fd, the output it guards) of the locks this process holds
NOTES = []          # one-line notes for the user (a stale lock taken over), printed by the CLI


def lock_path(path):
    """The lock file of an output (a file or a directory): ``.<name>.lock`` next to it (next
    to the file a symbolic link points to: one lock whatever name the file is written by)."""
    d, b = os.path.split(os.path.realpath(path).rstrip(os.sep) or os.sep)
    return os.path.join(d, f".{b}.lock")


def _pid_alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except (OverflowError, ValueError):
        return False
    try:                                  # a reused pid of another program is not the writer
        with open(f"/proc/{pid}/cmdline", "rb") as fh:
            return b"petsccell" in fh.read()
    except OSError:
        return True


def _lock_record(lp):
    """The JSON record of a lock file ({} if unreadable)."""
    try:
        with open(lp, encoding="utf-8", errors="replace") as fh:
            d = json.loads(fh.read() or "{}")
        return d if isinstance(d, dict) else {}
    except (OSError, ValueError):
        return {}


def _holder(rec):
    cmd = str(rec.get("command", ""))
    cmd = cmd if len(cmd) <= 120 else cmd[:117] + "..."
    return (f"pid {rec.get('pid', '?')} on {rec.get('host', '?')}, since {rec.get('start', '?')}"
            + (f": {cmd}" if cmd else ""))


def lock(path, what="output"):
    """Take the one-writer lock of ``path`` for this process (held until ``release`` or the
    process ends; taking it again is a no-op).  Raises OutputError (one line) while another
    live process holds it.  Returns the lock file."""
    import fcntl
    lp = lock_path(path)
    if lp in _HELD:
        return lp
    me = socket.gethostname()
    for _attempt in range(20):
        try:
            fd = os.open(lp, os.O_RDWR | os.O_CREAT, 0o644)
        except OSError as e:
            raise OutputError(f"cannot create the lock file '{lp}' of {what} '{path}' ({e.strerror})") from None
        try:
            fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
        except BlockingIOError:
            os.close(fd)
            rec = _lock_record(lp)
            raise OutputError(f"{what} '{path}' is being written by another petsccell ({_holder(rec)}): "
                              f"wait for it to end, or give another file name") from None
        except OSError:                   # no flock on this file system: the record decides
            pass
        try:                              # the file we locked may have been removed meanwhile
            same = os.fstat(fd).st_ino == os.stat(lp).st_ino
        except OSError:
            same = False
        if not same:
            os.close(fd)
            continue
        rec = _lock_record(lp)
        pid = rec.get("pid")
        if rec and pid != os.getpid():
            if rec.get("host") not in (None, me):
                os.close(fd)
                raise OutputError(f"{what} '{path}' has a lock of a petsccell on another host ({_holder(rec)}): "
                                  f"if that run is no longer running, delete '{lp}'")
            if isinstance(pid, int) and _pid_alive(pid):
                os.close(fd)
                raise OutputError(f"{what} '{path}' is being written by another petsccell ({_holder(rec)}): "
                                  f"wait for it to end, or give another file name")
            NOTES.append(f"note: took over the lock of {what} '{path}' left by pid {pid} (no longer running)")
        info = {"pid": os.getpid(), "host": me, "start": time.strftime("%Y-%m-%dT%H:%M:%S%z"),
                "command": " ".join(sys.argv), "what": what, "path": os.path.abspath(path)}
        os.ftruncate(fd, 0)
        os.write(fd, json.dumps(info).encode())
        os.fsync(fd)
        _HELD[lp] = (fd, path)
        return lp
    raise OutputError(f"cannot lock {what} '{path}': its lock file '{lp}' keeps changing")


def release(path=None):
    """Give up the lock of ``path`` (None: every lock of this process) and remove its file."""
    keys = list(_HELD) if path is None else [lock_path(path)]
    for lp in keys:
        held = _HELD.pop(lp, None)
        if held is None:
            continue
        try:
            os.remove(lp)                 # removed while still locked: no other writer has it
        except OSError:
            pass
        os.close(held[0])


def holds_lock(path):
    return lock_path(path) in _HELD


atexit.register(release)     # the locks end with the process in any case; their files too


def claim(path, run_id, overwrite=False, protect=(), what="output", lock_it=True):
    """May this run write ``path``?  Creates missing directories; raises OutputError (one
    line) if the path cannot be written, is a directory, is a protected file (the restart
    source), is being written by another process (``lock``: taken here and held, unless
    ``lock_it`` is false), or is an existing file that is not a petsccell output of this run
    (unless ``overwrite``).  Returns True if an existing file will be replaced."""
    if not path:
        raise OutputError(f"empty {what} file name")
    for q in protect:
        if q and os.path.exists(q) and same_file(path, q):
            raise OutputError(f"{what} '{path}' is the file this run restarts from: a restart never writes over "
                              f"its source; give another -cell_output")
    if os.path.isdir(path):
        raise OutputError(f"{what} '{path}' is a directory")
    d = os.path.dirname(os.path.abspath(path))
    _writable_dir(d, path)
    new_lock = lock_it and not holds_lock(path)
    if lock_it:
        lock(path, what)
    try:
        return _policy(path, run_id, overwrite, what)
    except OutputError:
        if new_lock:
            release(path)
        raise


def _policy(path, run_id, overwrite, what):
    """The output policy for an existing file (``claim``)."""
    if not os.path.lexists(path):
        return False
    if not os.path.isfile(path):
        raise OutputError(f"{what} '{path}' exists and is not a regular file")
    if overwrite:
        return True
    mine, rid = file_owner(path)
    if mine and rid and rid == run_id:
        return True
    why = ("an output of another petsccell run" if rid else
           "a petsccell output without a run id (an earlier version)" if mine else "not a petsccell output")
    raise OutputError(f"{what} '{path}' exists and is {why}: give -cell_overwrite to replace it, "
                      f"or another file name")


SWEEP_MARKER = "sweep.json"


def claim_dir(path, overwrite=False, marker=SWEEP_MARKER, what="-cell_sweep_out"):
    """A results directory (sweeps): a new or empty directory, or one that holds ``marker``
    (petsccell's own); anything else only with ``overwrite``.  Locks it (``lock``: one sweep
    writes a directory at a time).  Raises OutputError."""
    if os.path.lexists(path) and not os.path.isdir(path):
        raise OutputError(f"{what} '{path}' is a file, not a directory")
    if os.path.isdir(path) and os.listdir(path) and not os.path.exists(os.path.join(path, marker)) \
            and not overwrite:
        raise OutputError(f"{what} '{path}' is a directory that petsccell did not make (no {marker}): "
                          f"give another directory, or -cell_overwrite")
    _writable_dir(os.path.abspath(path), path)
    lock(path, f"{what} directory")


def write_json_atomic(path, obj):
    """Write JSON through a temporary file and a rename: a killed process leaves the old file
    or the new one, never half of one."""
    tmp = f"{path}.part{os.getpid()}"
    with open(tmp, "w") as fh:
        json.dump(obj, fh, indent=None, default=str)
    os.replace(tmp, path)
