"""The verification tables of docs/keller_segel.md: the free-boundary Keller-Segel cell
(petsccell/keller_segel.py) against its closed forms.

    OMP_NUM_THREADS=1 .venv/bin/python runs/keller_segel_tables.py > runs/keller_segel_tables.md

A. the n = 1 onset alpha_c (closed form) and the discrete onset on 3 grids (observed order);
B. growth rates of modes n = 0 (multiplier reading), 1, 2, 3 of the radial state: Bessel
   roots and the discrete relative errors on 3 grids (observed order);
C. the weakly nonlinear branch P = P_c + P_2 V^2: closed form (Chebyshev) and the discrete
   travelling waves (prototype Newton, P fitted as P_c + P_2 V^2 + P_4 V^4 on V = 0.01, 0.02,
   0.03) on 3 grids (observed order), linear and quadratic diffusion;
D. speed against the distance from the bifurcation on 32 x 64 (discrete P_c of C);
E. the quadratic-diffusion coefficient a* where the pitchfork changes type, and the sign
   of the discrete P_2 (16 x 32) on both sides of it;
F. the closed-form P_2 of linear diffusion over Z x gamma (the branch type).
All values are of the steady problems (radial states, travelling waves, linearizations):
no time integration.  About 1-2 minutes on the 2-core project VM.
"""
from petsccell.studies import keller_segel_tables

if __name__ == "__main__":
    keller_segel_tables.main()
