"""Provenance helpers of the study scripts (petsccell.provenance)."""
import csv

from petsccell import provenance


def test_write_rows_takes_the_union_of_the_keys(tmp_path):
    p = tmp_path / "t.csv"
    provenance.write_rows(str(p), [{"b": 1, "a": 2.5}, {"c": "x"}])
    rows = list(csv.DictReader(open(p)))
    assert list(rows[0]) == ["a", "b", "c"]
    assert rows[0] == {"a": "2.5", "b": "1", "c": ""} and rows[1] == {"a": "", "b": "", "c": "x"}


def test_code_state_names_the_commit_and_the_edited_files(tmp_path, monkeypatch):
    """code_state must name the real HEAD commit of the repository and the petsccell files
    with uncommitted changes (the fallback 'unknown' or a missing file list fails)."""
    import subprocess
    repo = tmp_path / "repo"
    (repo / "petsccell").mkdir(parents=True)
    (repo / "petsccell" / "a.py").write_text("x = 1\n")
    git = lambda *a: subprocess.run(["git", *a], cwd=repo, capture_output=True, text=True, check=True).stdout
    git("init", "-q")
    git("-c", "user.email=t@t", "-c", "user.name=t", "add", ".")
    git("-c", "user.email=t@t", "-c", "user.name=t", "commit", "-qm", "x")
    head = git("rev-parse", "--short", "HEAD").strip()
    monkeypatch.setattr(provenance, "ROOT", str(repo))
    assert provenance.code_state() == f"petsccell at git {head}"
    (repo / "petsccell" / "a.py").write_text("x = 2\n")
    assert provenance.code_state() == f"petsccell at git {head} + uncommitted changes in petsccell/a.py"


def test_machine_names_the_cores():
    import os
    un, npr = provenance.machine()
    assert os.uname().nodename in un and int(npr) == len(os.sched_getaffinity(0))
