"""The n = 1 branch point of cell2d_full's radial state in m_f0 and the first travelling
waves at several small speeds (options/cell2d_full.opts, noise off): the fits
m_f0 - m_f0_c = c1 |V| + c2 V^2 and = c2 V^2 + c4 V^4 (least squares over the speeds).
Steady states of the steady solver (MUMPS LU), 1 rank.

    OMP_NUM_THREADS=1 .venv/bin/python runs/travelling/full_onset.py NR NPHI LAM_A LAM_B [V1 V2 ...]

LAM_A < LAM_B must bracket the crossing (from `petsccell continue`, runs/travelling/*.csv)."""
from petsccell import study

study.init()
from petsccell.studies import travelling_full_onset  # noqa: E402

if __name__ == "__main__":
    travelling_full_onset.main()
