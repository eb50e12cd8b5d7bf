# petsccell: `make run` runs the main job, `make test` runs the tests.  Both set up
# .venv first (.ci/bootstrap.sh: PETSc with MUMPS/SuperLU_dist and petsc4py built once per
# machine and configuration into ~/.cache/petsccell/wheels/<hash>/, then installed from there).
VENV   := .venv
PY     := $(VENV)/bin/python
CELL   := $(VENV)/bin/petsccell

.PHONY: setup test test-fast run figures bench clean help

help:
	@echo "make setup   .venv with PETSc (MUMPS, SuperLU_dist), petsc4py, petsccell (about 30 min the first time on a machine)"
	@echo "make run     main job: simplified-model polarization -> runs/simplified.{h5,png}"
	@echo "make test    the test suite (pytest, includes 2-rank MPI tests)"
	@echo "make figures regenerate every figure under runs/"
	@echo "make bench   benchmark tables (benchmarks/)"

setup:
	@bash .ci/bootstrap.sh

test: setup
	$(PY) -m pytest -q

run: setup
	$(CELL) -options_file options/simplified.opts -cell_output runs/simplified.h5 -cell_plot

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
