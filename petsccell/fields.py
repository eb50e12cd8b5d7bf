"""Field declarations: one place for names, units, grids and roles.

A model declares its grid fields (``Field``) and global unknowns (``Global``) once; the
declarations drive the DMDA field names, the HDF5 datasets, the per-field tolerances and
row scales, and the fieldsplit groups (``split``).
"""
from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class Field:
    name: str
    unit: str
    meaning: str
    loc: str = "cell"             # a location of the model's grid: 1-D "cell" (N) | "face" (N+1); 2-D "cell"
    kind: str = "differential"    # "differential" (has d/dt) | "algebraic"
    split: str = ""               # fieldsplit group (defaults to the field name)
    vector: str = ""              # Cartesian component (x, then y) of this vector field (2-D: v): it
    #                               rotates with the grid (angular modes, rotations of a state)

    @property
    def group(self) -> str:
        return self.split or self.name


@dataclass(frozen=True)
class Observable:
    """A scalar a model computes from a state (``Model.observables``): what drivers,
    output, sweeps and continuation report."""
    name: str
    unit: str
    meaning: str


@dataclass(frozen=True)
class Global:
    name: str
    unit: str
    meaning: str
    split: str = ""
    alias: str = ""               # also written as this root dataset of the run file (1-D: /v_b)
    kind: str = "algebraic"       # "algebraic" (its row is a constraint) | "differential" (has d/dt)
    vector: str = ""              # component of this vector dataset /globals/<vector> (2-D: V)

    @property
    def group(self) -> str:
        return self.split or self.name


def split_groups(fields, globals_):
    """Ordered fieldsplit groups: name -> (field indices, global indices)."""
    groups = {}
    for i, f in enumerate(fields):
        groups.setdefault(f.group, ([], []))[0].append(i)
    for k, g in enumerate(globals_):
        groups.setdefault(g.group, ([], []))[1].append(k)
    return groups


@dataclass(frozen=True)
class Conserved:
    """A quantity the dynamics conserve exactly (the integral of ``fields``).  A steady
    state F(U, 0) = 0 is then determined only up to its value: steady solves append a
    multiplier q (a global unknown) with the row int sum(fields) = target and the source
    -q in the rows of ``source``; at a steady state q = 0."""
    name: str
    fields: tuple
    source: str
    unit: str
