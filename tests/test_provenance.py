"""Provenance helpers of the study scripts (petsccell.provenance)."""
import csv

from petsccell import provenance


def test_write_rows_takes_the_union_of_the_keys(tmp_path):
    p = tmp_path / "t.csv"
    provenance.write_rows(str(p), [{"b": 1, "a": 2.5}, {"c": "x"}])
    rows = list(csv.DictReader(open(p)))
    assert list(rows[0]) == ["a", "b", "c"]
    assert rows[0] == {"a": "2.5", "b": "1", "c": ""} and rows[1] == {"a": "", "b": "", "c": "x"}


def test_code_state_and_machine_name_something():
    assert provenance.code_state().startswith("petsccell at git ")
    un, npr = provenance.machine()
    assert un and int(npr) >= 1
