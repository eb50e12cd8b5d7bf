"""The 2-D full model (options/cell2d_full.opts): rest state, angular modes, runs.

    .venv/bin/python runs/cell2d_full_study.py rest SET [SET ...] [--grids 16x32,32x64] [--ns 0-8]
    .venv/bin/python runs/cell2d_full_study.py homog SET [--grids ...]
    .venv/bin/python runs/cell2d_full_study.py bulk SET
    .venv/bin/python runs/cell2d_full_study.py integrins
    .venv/bin/python runs/cell2d_full_study.py onset {cell2d,cell2d_full} [--grids ...] [--t_final T]
    .venv/bin/python runs/cell2d_full_study.py run NAME [-cell_... tokens]
    .venv/bin/python runs/cell2d_full_study.py refine SET [--grids 16x16,32x16] [--extra=-cell_grade_r,64]
        [--mode 2] [--bracket A,B]

rest: the rotation-invariant steady state of the unpolarized circle (rest2d.rest_on_grid:
pseudo-transient continuation from the experiment's initial state, noise off) and the
rightmost eigenvalue of each angular mode n there (rest2d.angular_rates): a steady
state.  homog: the same rates at the consistent homogeneous circle (not a steady state of the
full model: its edge polymerizes; frozen-time rates, as first measured).  bulk: the
continuum plane-wave rates of the homogeneous state (Cell2DFull.bulk_rate).  integrins: the
integrins behind an edge protruding at speed V over fresh substrate (cell2d_full.
edge_integrin_layer, a steady state in the edge frame) for parameter variants: the c_sa
reached 1 um behind the edge and far behind it, relative to the resting c_sa*, and the
largest c_sa relative to the far value (> 1: a layer of increased c_sa).  onset: the same seeded
run (options/cell2d.opts or options/cell2d_full.opts, the smooth-mode noise) on several grids,
into runs/cell2d_full/onset_<model>_<grid>.h5: the time at which |V| first exceeds 0.001, 0.01
and 0.1 um/min (log-linear between records), values at a time.  run: one CLI run of
options/cell2d_full.opts with the given tokens into runs/cell2d_full/NAME.h5 (reused if it
holds the same configuration), then its summary (``summary``).  SET names a change of the options file (SETS); key=value tokens
after the sets are added to every set.  Rows are appended to runs/cell2d_full/<what>.csv and
the markdown tables rewritten from it.
"""
from petsccell.studies import cell2d_full

if __name__ == "__main__":
    cell2d_full.main()
