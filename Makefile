# petsccell: `make run` runs the main job, `make test` runs the tests.  Both set up
# .venv first (.ci/bootstrap.sh: PETSc with MUMPS/SuperLU_dist and petsc4py built once per
# machine and configuration into ~/.cache/petsccell/wheels/<hash>/, then installed from there).
VENV   := .venv
PY     := $(VENV)/bin/python
CELL   := $(VENV)/bin/petsccell

.PHONY: setup test test-fast run run-1d run-2d figures bench clean help

help:
	@echo "make setup   .venv with PETSc (MUMPS, SuperLU_dist), petsc4py, petsccell (about 30 min the first time on a machine)"
	@echo "make run     main job: simplified-model polarization -> runs/simplified.{h5,png} (= make run-1d)"
	@echo "make run-2d  the 2-D cell (Fig. cellFragment, 32 x 64, 10 min) -> runs/cell2d.{h5,png,gif,xmf}, runs/cell2d_trajectory.png"
	@echo "make test    the test suite (pytest, includes 2-rank MPI tests)"
	@echo "make figures regenerate every figure under runs/"
	@echo "make bench   benchmark tables (benchmarks/)"

setup:
	@bash .ci/bootstrap.sh

# two pytest workers (pytest-xdist): most tests wait on subprocesses and mpiexec; 281 tests
# in 120 s instead of 188 s on 2 cores (2026-12-16)
test: setup
	$(PY) -m pytest -q -n 2

# The main job stays the 1-D run until the 2-D experiment reaches the paper's migrating
# state: today it runs away and stops at t = 7.80 min (docs/results.md, docs/reproduction.md Part 3).
run: run-1d

run-1d: setup
	$(CELL) -options_file options/simplified.opts -cell_output runs/simplified.h5 -cell_plot

# exit 3 with one line when the run stops early; the figures show the records up to it
run-2d: setup
	$(CELL) -options_file options/cell2d.opts -cell_output runs/cell2d.h5 -cell_plot

figures: setup
	$(PY) runs/make_figures.py

bench: setup
	$(PY) -m pip install -q --no-build-isolation -e '.[bench]'
	$(PY) benchmarks/bench_core.py
	$(PY) benchmarks/bench_peer.py
	$(PY) benchmarks/bench_simplified.py
	$(PY) benchmarks/bench_continuation.py

clean:
	rm -rf runs/*.h5 .pytest_cache
