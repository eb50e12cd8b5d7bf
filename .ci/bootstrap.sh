#!/usr/bin/env bash
# Create .venv (repo root) with PETSc 3.26.1 + petsc4py 3.26.1 built by pip, and the
# Python stack petsccell needs.  Idempotent: a finished venv is recognised by its stamp
# file; pip's wheel cache means PETSc is compiled once per machine, not once per clone.
#
#   bash .ci/bootstrap.sh          (what `make test` / `make run` call)
#
# System prerequisites (Debian 12): an MPI C compiler, BLAS/LAPACK, HDF5 (parallel) headers.
set -euo pipefail
top=$(cd "$(dirname "$0")/.." && pwd)
cd "$top"
VENV="$top/.venv"
STAMP="$VENV/.petsccell-stamp"
PY=${PYTHON:-python3}

# pins: keep in one place (pyproject.toml repeats the runtime ones)
PETSC_V=3.26.1
PETSC4PY_V=3.26.1
PINS_BUILD="numpy==2.4.6 cython==3.3.2 setuptools==84.2.1 wheel patchelf==0.19.3.0"
PINS_RUN="mpi4py==4.1.2 h5py==3.16.0 pytest==9.2.0 matplotlib==3.11.2"
want="petsc=$PETSC_V petsc4py=$PETSC4PY_V $PINS_BUILD $PINS_RUN $(sha1sum pyproject.toml | cut -c1-12)"

if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ] && "$VENV/bin/python" -c "import petsc4py, mpi4py, h5py" 2>/dev/null; then
  exit 0
fi

log() { printf '[bootstrap] %s\n' "$*"; }
t0=$(date +%s)

# ---- system prerequisites ------------------------------------------------------------
HDF5_INC=/usr/include/hdf5/openmpi
HDF5_LIB=/usr/lib/x86_64-linux-gnu/hdf5/openmpi/libhdf5.so
[ -f "$HDF5_LIB" ] || HDF5_LIB=$(ls /usr/lib/*/hdf5/openmpi/libhdf5.so 2>/dev/null | head -n1 || true)
missing=()
command -v mpicc >/dev/null 2>&1 || missing+=(libopenmpi-dev)
ls /usr/lib/*/libopenblas.so >/dev/null 2>&1 || ls /usr/lib/*/openblas*/libopenblas.so >/dev/null 2>&1 || missing+=(libopenblas-dev)
{ [ -f "$HDF5_INC/hdf5.h" ] && [ -n "$HDF5_LIB" ] && [ -f "$HDF5_LIB" ]; } || missing+=(libhdf5-openmpi-dev)
command -v make >/dev/null 2>&1 || missing+=(make)
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    log "installing system packages: ${missing[*]}"
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq "${missing[@]}" >/dev/null
  else
    echo "petsccell setup: missing system packages: ${missing[*]} (install them, e.g. 'sudo apt-get install ${missing[*]}', and re-run)" >&2
    exit 1
  fi
  HDF5_LIB=/usr/lib/x86_64-linux-gnu/hdf5/openmpi/libhdf5.so
  [ -f "$HDF5_LIB" ] || HDF5_LIB=$(ls /usr/lib/*/hdf5/openmpi/libhdf5.so | head -n1)
fi

# ---- virtual environment -------------------------------------------------------------
if [ ! -x "$VENV/bin/python" ]; then
  log "creating $VENV"
  "$PY" -m venv "$VENV"
fi
PIP=("$VENV/bin/python" -m pip --disable-pip-version-check -q)
"${PIP[@]}" install $PINS_BUILD

export PATH="$VENV/bin:$PATH"   # patchelf, cython from the venv
export MPICC=mpicc
export PETSC_CONFIGURE_OPTIONS="--with-fc=0 --with-cxx=0 --with-debugging=0 --with-hdf5=1 --with-hdf5-include=$HDF5_INC --with-hdf5-lib=$HDF5_LIB"
if ! "$VENV/bin/python" -c "import petsc, sys; sys.exit(petsc.__version__ != '$PETSC_V')" 2>/dev/null; then
  log "installing petsc==$PETSC_V (from pip's wheel cache when built before on this machine, else compiled: ~4 min on 2 cores)"
  "${PIP[@]}" install --no-build-isolation "petsc==$PETSC_V"
fi
if ! "$VENV/bin/python" -c "import petsc4py, sys; sys.exit(petsc4py.__version__ != '$PETSC4PY_V')" 2>/dev/null; then
  log "installing petsc4py==$PETSC4PY_V (from the wheel cache, else compiled: ~3-5 min)"
  "${PIP[@]}" install --no-build-isolation "petsc4py==$PETSC4PY_V"
fi
"${PIP[@]}" install $PINS_RUN
"${PIP[@]}" install --no-build-isolation --no-deps -e .
"$VENV/bin/python" -c "import petsc4py; petsc4py.init([]); from petsc4py import PETSc; import mpi4py, h5py; print('[bootstrap] PETSc', '.'.join(map(str, PETSc.Sys.getVersion())), 'petsc4py', petsc4py.__version__, 'h5py', h5py.__version__)"
echo "$want" > "$STAMP"
log "done in $(( $(date +%s) - t0 )) s"
