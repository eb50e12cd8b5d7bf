"""The verification tables of docs/travelling.md: the 2-D travelling-wave tool
(petsccell/travelling.py: steady solves in the centroid frame on the DMDA core, MUMPS LU,
shift-invert Arnoldi with the neutral modes identified) on the free-boundary Keller-Segel
cell, against the closed forms of petsccell/keller_segel.py.

    OMP_NUM_THREADS=1 .venv/bin/python runs/travelling_tables.py > runs/travelling_tables.md

A. the n = 1 branch point P_c^h found by the tool (radial branch, secant on the rate) on 3
   grids against alpha_c (closed form): errors, observed order;
B. the branch type: lam - P_c^h = c2 V^2 + c4 V^4 from the first waves (V = 0.02, 0.04, the
   speed held, P free) against the closed-form P_2, linear and quadratic diffusion, 2 grids;
C. speed against the distance from the bifurcation (32 x 64, linear, gamma = 0.05) and the
   rightmost regular eigenvalue of each wave against the exchange-of-stability estimate
   -2 c2 (d rate/dP) V^2;
D. consistency with time stepping: a stable wave as the initial state of a TS run (30 time
   units), and an unstable (subcritical) wave perturbed along its unstable mode (100 time units): growth
   measured from the run against the computed eigenvalue;
E. cost: Newton iterations and seconds per wave (the table of benchmarks/bench_tw.py has
   the per-step cost).
A-C and E are steady problems (no time integration); D is values at times of TS runs.
"""
from petsccell import study

study.init()
from petsccell.studies import travelling_tables  # noqa: E402

if __name__ == "__main__":
    travelling_tables.main()
