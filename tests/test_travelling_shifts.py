"""Several shifts in ``travelling.spectrum`` (-cell_eig_shifts; docs/travelling.md §2, §7):
shift-invert Arnoldi at one shift returns the eigenvalues nearest it, so an eigenvalue far
right of sigma = 0.05/min can be missed.  At cell2d's attached circle at m_f0 = 40 uM on
8 x 16 (a steady state, unstable in n = 1 ... 6) the one-shift spectrum misses the two
rightmost double eigenvalues (n = 1, 2), the spectrum at 0.05 and 6 has them; both are checked
against the dense eigenvalues of the assembled Jacobian pair (``arraycore.mode_rates``).  The
merge of the shifts' Ritz values keeps multiplicities, and bad -cell_eig_shifts exit 2."""
import os
import sys

import numpy as np
import pytest
from petsc4py import PETSc

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from helpers import ROOT, run_cli  # noqa: E402

from petsccell import params  # noqa: E402
from petsccell.arraycore import mode_rates  # noqa: E402
from petsccell.travelling import WaveDAE, WaveSolver, _merge_shifts, spectrum, transfer  # noqa: E402


def _circle(m_f0, Nr=8, Nphi=16):
    from petsccell.cell2d import Cell2D
    P = params.build({"model": "cell2d", "Nr": Nr, "Nphi": Nphi, "perturb_sym": 0.1, "m_f0": m_f0})
    w = WaveDAE(Cell2D(P), PETSc.COMM_SELF)
    X = w.createGlobalVec()
    w.initial_state(X)
    w.set_targets(X)
    p = WaveSolver(w, param="m_f0").solve(X)
    tm = w.transient()
    return tm, transfer(w, p.X, tm)


def _dense(tm, X):
    """The finite eigenvalues of lambda J_U' y = -J_U y from the assembled Jacobians (dense)."""
    Xd = X.duplicate()
    Xd.set(0.0)
    J0, J1 = tm.jacobian_duplicate(), tm.jacobian_duplicate()
    tm.eval_jacobian(0.0, X, Xd, 0.0, J0)
    tm.eval_jacobian(0.0, X, Xd, 1.0, J1)
    A = J0.convert("dense").getDenseArray().copy()
    B = J1.convert("dense").getDenseArray().copy() - A
    for o in (J0, J1, Xd):
        o.destroy()
    return mode_rates(A, B, sigma=0.05)[0]


def _regular(tm, X, shifts):
    sp = spectrum(tm, X, shifts=shifts)
    for v in sp["vectors"]:
        v.destroy()
    return sp


def test_a_second_shift_finds_the_rightmost_eigenvalues_the_first_misses():
    tm, X = _circle(40.0)
    lam = _dense(tm, X)
    top = lam[0]
    assert top.real > 1.0                     # the rightmost: +1.073/min, 20 x sigma = 0.05 away
    one = _regular(tm, X, (0.05,))
    two = _regular(tm, X, (0.05, 6.0))
    # one shift: the rightmost regular eigenvalue it reports is far left of the true one
    assert one["regular"][0].real < top.real - 0.1, (one["regular"][:3], top)
    # two shifts: the rightmost is the true one, to the Ritz accuracy
    assert abs(two["regular"][0] - top) < 1e-7 * abs(top), (two["regular"][:3], lam[:4])
    # every eigenvalue reported is a dense eigenvalue, no more often than its multiplicity
    for z in two["regular"]:
        near = np.abs(lam - z) < 1e-6 * max(1.0, abs(z))
        assert near.any(), (z, lam[:10])
        same = np.abs(two["regular"] - z) < 1e-6 * max(1.0, abs(z))
        assert same.sum() <= near.sum(), (z, two["regular"], lam[:10])
    # the two rightmost dense eigenvalues are double (n = 1: cos and sin): both found
    assert np.sum(np.abs(two["regular"] - top) < 1e-6 * abs(top)) == np.sum(np.abs(lam - top) < 1e-6 * abs(top)) == 2
    assert [s for s, _ in two["shifts"]] == [0.05, 6.0] and two["shifts"][1][1] > 0


class _V:
    """A stand-in for a Ritz Vec pair member: counts destroy()."""
    dead = 0

    def destroy(self):
        _V.dead += 1


def test_merge_of_the_shifts_keeps_multiplicity_and_the_nearer_copy():
    _V.dead = 0
    a = [(_V(), _V()) for _ in range(3)]
    b = [(_V(), _V()) for _ in range(3)]
    # shift 0.05: a double eigenvalue 1.0 and -0.5; shift 6: 1.0 twice (slightly different), +8
    runs = [(0.05, [1.0 + 1e-7, 1.0 - 1e-7, -0.5], a), (6.0, [1.0 + 2e-7, 1.0 + 3e-7, 8.0], b)]
    lam, vecs, src, merged = _merge_shifts(runs)
    assert merged == 2 and _V.dead == 4       # the two copies of 1.0 from 6 (farther) dropped
    assert len(lam) == 4 and lam[0] == 8.0 and src[0] == 6.0
    assert sorted(src[1:3]) == [0.05, 0.05] and lam[3] == -0.5
    # two values farther apart than the Ritz accuracy (1e-5 x 5.99 here) are two eigenvalues
    runs = [(0.05, [0.01], [(_V(), _V())]), (6.0, [0.0101], [(_V(), _V())])]
    lam, _, _, merged = _merge_shifts(runs)
    assert merged == 0 and len(lam) == 2
    # a far shift's copies of values near 0 (inaccurate, ~1e-6 x 30 off) are left to the shift
    # near them, unless right of all it returned
    _V.dead = 0
    runs = [(0.05, [1e-5, -0.01], [(_V(), _V()), (_V(), _V())]),
            (30.0, [1e-5 + 1e-7j, 2e-6, 0.5], [(_V(), _V()), (_V(), _V()), (_V(), _V())])]
    lam, _, src, merged = _merge_shifts(runs)
    assert lam == [0.5, 1e-5, -0.01] and src == [30.0, 0.05, 0.05] and merged == 0 and _V.dead == 4


@pytest.mark.parametrize("value, msg", [("0.05,six", "comma-separated"), ("0.05,0.05", "twice"),
                                        ("0", "0 is not a shift"), ("inf", "finite")])
def test_bad_eig_shifts_exit_2(value, msg):
    r = run_cli(["solve", "-options_file", os.path.join(ROOT, "options", "keller_segel.opts"),
                 "-cell_eig_shifts", value])
    assert r.returncode == 2, r.stdout + r.stderr
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and msg in lines[0] and "Traceback" not in r.stderr, r.stderr


def test_eig_shifts_in_help():
    r = run_cli(["-help"])
    line = [x for x in (r.stdout + r.stderr).splitlines() if "-cell_eig_shifts" in x]
    assert len(line) == 1 and "[1/min]" in line[0] and "'0.05,6'" in line[0], line
