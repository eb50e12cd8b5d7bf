"""Linear solver choices for every KSP petsccell creates (TS Newton, consistent
initialization, steady Newton, shift-invert Arnoldi): one place.

Defaults are set here and the user's options win (each caller runs setFromOptions once
after this)."""
from __future__ import annotations

from petsc4py import PETSc


def direct(ksp, dae=None):
    """A direct solve of the whole system: LU on one rank; on several ranks sequential LU
    of the whole system on every rank (PCREDUNDANT) until a parallel direct solver is in
    the build."""
    comm = ksp.getComm()
    ksp.setType(PETSc.KSP.Type.PREONLY)
    pc = ksp.getPC()
    pc.setType(PETSc.PC.Type.LU if comm.getSize() == 1 else PETSc.PC.Type.REDUNDANT)
    return ksp
