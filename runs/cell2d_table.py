"""The values of a 2-D run that docs/reproduction.md Part 3 quotes, from its run file.

    .venv/bin/python runs/cell2d_table.py runs/cell2d.h5 [--times 0 1 5 7.5 10]

One row per requested time (the nearest record: values at a time): ring means of θ, c_sa
and c_a in the centre and edge rings, the pressure difference, the largest ring-mean inward
radial network velocity, the edge radius range about the centroid, |V|, θ and c_sa in the
edge cells of the front and rear columns along V, min cos α, the detached share of the edge
and the adhesion and F-actin centres along V relative to the centroid; then the times |V|
first passes 0.001, 0.01, 0.1 µm/min, the area drift, the largest relative ZeroForce
residual and how the run ended (petsccell.studies.cell2d_table).
"""
from petsccell.studies import cell2d_table

if __name__ == "__main__":
    cell2d_table.main()
