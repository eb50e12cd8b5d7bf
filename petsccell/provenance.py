"""Provenance and tables for the study and benchmark scripts (runs/, benchmarks/): the
code state (git HEAD and uncommitted edits of petsccell/), the machine, and CSV tables of
result rows.  Pure Python; no PETSc."""
from __future__ import annotations

import csv
import os
import subprocess

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def _run(cmd, **kw):
    try:
        return subprocess.run(cmd, capture_output=True, text=True, cwd=ROOT, **kw).stdout
    except OSError:
        return ""


def code_state() -> str:
    """'petsccell at git <head>' plus the petsccell files modified in the working tree."""
    head = _run(["git", "rev-parse", "--short", "HEAD"]).strip() or "unknown"
    dirty = [ln[3:] for ln in _run(["git", "status", "--short", "--", "petsccell"]).split("\n") if ln.strip()]
    return f"petsccell at git {head}" + (f" + uncommitted changes in {', '.join(dirty)}" if dirty else "")


def machine() -> tuple[str, str]:
    """(uname -a, nproc); nproc without OMP_NUM_THREADS, which it would honour."""
    env = {k: v for k, v in os.environ.items() if k != "OMP_NUM_THREADS"}
    return _run(["uname", "-a"]).strip(), _run(["nproc"], env=env).strip()


def write_rows(path: str, rows: list[dict]) -> None:
    """A CSV table of dict rows, one column per key that occurs in any row (sorted)."""
    with open(path, "w", newline="") as fh:
        w = csv.DictWriter(fh, fieldnames=sorted({k for r in rows for k in r}))
        w.writeheader()
        w.writerows(rows)
