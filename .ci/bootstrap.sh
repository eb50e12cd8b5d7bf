#!/usr/bin/env bash
# Create .venv (repo root) with PETSc 3.26.1 + petsc4py 3.26.1 built by pip against
# Debian 12's MPI, HDF5 and parallel direct solvers (MUMPS + ScaLAPACK, SuperLU_dist),
# and the Python stack petsccell needs.  (Debian 12's hypre 2.26 does not compile with
# PETSc 3.26: HYPRE_INT_MAX undeclared in petschypre.h; GAMG is PETSc's own AMG.)
#
#   bash .ci/bootstrap.sh          (what `make test` / `make run` call)
#
# Idempotent: a finished venv is recognised by its stamp file.  PETSc and petsc4py are
# compiled once per machine and configuration: the wheels are kept in
#   ${PETSCCELL_WHEELS:-~/.cache/petsccell/wheels}/<hash of the configure options>/
# (pip's own wheel cache is keyed by the sdist only, so a wheel built with other configure
# options would silently be reused: it is never used here).  After installing, the script
# checks that PETSc has the external packages below and rebuilds once if not.
#
# System prerequisites (Debian 12, installed by apt-get when run as root): MPI C/C++/
# Fortran compilers, OpenBLAS, parallel HDF5, MUMPS, ScaLAPACK, SuperLU_dist.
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
PINS_RUN="mpi4py==4.1.2 h5py==3.16.0 pytest==9.2.0 pytest-xdist==3.9.0 matplotlib==3.11.2"

# ---- the PETSc configuration ---------------------------------------------------------
LIB=/usr/lib/x86_64-linux-gnu
HDF5_INC=/usr/include/hdf5/openmpi
HDF5_LIB=$LIB/hdf5/openmpi/libhdf5.so
# external packages PETSc must report (PETSc.Sys.hasExternalPackage) after installation
EXTERNAL="hdf5 mumps scalapack superlu_dist"
# --with-fortran-bindings=0: gfortran is needed by MUMPS's configure checks only; --with-cuda=0:
# a CUDA toolkit on PATH is otherwise probed (nvcc dialect checks)
CONFIGURE_ARGS=(
  --with-debugging=0 --with-fortran-bindings=0 --with-cuda=0
  --with-hdf5=1 --with-hdf5-include=$HDF5_INC --with-hdf5-lib=$HDF5_LIB
  --with-scalapack-lib=$LIB/libscalapack-openmpi.so
  --with-mumps-include=/usr/include "--with-mumps-lib=[$LIB/libdmumps.so,$LIB/libmumps_common.so,$LIB/libpord.so]"
  --with-superlu_dist-include=/usr/include/superlu-dist --with-superlu_dist-lib=$LIB/libsuperlu_dist.so
)
CONFIGURE="${CONFIGURE_ARGS[*]}"
export MPICC=mpicc MPICXX=mpicxx MPIFORT=mpifort
pyver=$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])')
key=$(printf '%s\n' "petsc=$PETSC_V petsc4py=$PETSC4PY_V python=$pyver" "$MPICC $MPICXX $MPIFORT" \
      "$CONFIGURE" "$PINS_BUILD" | sha1sum | cut -c1-16)
WHEELS="${PETSCCELL_WHEELS:-$HOME/.cache/petsccell/wheels}/$key"
want="key=$key $PINS_BUILD $PINS_RUN $(sha1sum pyproject.toml | cut -c1-12)"

has_external() {   # the installed petsc4py's PETSc has every package of $EXTERNAL
  "$VENV/bin/python" - "$EXTERNAL" <<'EOF' 2>/dev/null
import sys
import petsc4py
petsc4py.init([])
from petsc4py import PETSc
missing = [p for p in sys.argv[1].split() if not PETSc.Sys.hasExternalPackage(p)]
if missing:
    print("[bootstrap] installed PETSc lacks: " + " ".join(missing))
sys.exit(1 if missing else 0)
EOF
}

if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$want" ] && "$VENV/bin/python" -c "import petsc4py, mpi4py, h5py" 2>/dev/null; then
  exit 0
fi

log() { printf '[bootstrap] %s\n' "$*"; }
t0=$(date +%s)

# ---- system prerequisites ------------------------------------------------------------
missing=()
command -v mpicc >/dev/null 2>&1 || missing+=(libopenmpi-dev)
command -v mpifort >/dev/null 2>&1 || missing+=(gfortran)
ls $LIB/libopenblas.so >/dev/null 2>&1 || missing+=(libopenblas-dev)
{ [ -f "$HDF5_INC/hdf5.h" ] && [ -f "$HDF5_LIB" ]; } || missing+=(libhdf5-openmpi-dev)
[ -f /usr/include/dmumps_c.h ] && [ -f $LIB/libdmumps.so ] || missing+=(libmumps-dev)
[ -f $LIB/libscalapack-openmpi.so ] || missing+=(libscalapack-openmpi-dev)
[ -f /usr/include/superlu-dist/superlu_ddefs.h ] || missing+=(libsuperlu-dist-dev)
command -v make >/dev/null 2>&1 || missing+=(make)
if [ ${#missing[@]} -gt 0 ]; then
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1; then
    log "installing system packages: ${missing[*]}"
    ta=$(date +%s)
    export DEBIAN_FRONTEND=noninteractive
    apt-get update -qq
    apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
    log "system packages installed in $(( $(date +%s) - ta )) s"
  else
    echo "petsccell setup: missing system packages: ${missing[*]} (install them, e.g. 'sudo apt-get install ${missing[*]}', and re-run)" >&2
    exit 1
  fi
fi

# ---- virtual environment -------------------------------------------------------------
if [ ! -x "$VENV/bin/python" ]; then
  log "creating $VENV"
  "$PY" -m venv "$VENV"
fi
PIP=("$VENV/bin/python" -m pip --disable-pip-version-check -q)
"${PIP[@]}" install $PINS_BUILD
export PATH="$VENV/bin:$PATH"   # patchelf, cython from the venv (PETSc's wheel step needs them on PATH)

# ---- PETSc and petsc4py from the keyed wheel directory -------------------------------
mkdir -p "$WHEELS"
exec 9>"$WHEELS/.lock"
flock 9                          # one build per configuration at a time on this machine

build_wheel() {   # build_wheel <pkg>==<version>: into $WHEELS (atomic), without pip's cache
  local spec=$1 tmp tb
  tmp=$(mktemp -d "$WHEELS/.build.XXXXXX")
  tb=$(date +%s)
  log "building $spec into $WHEELS (on 2 cores: PETSc 8-21 min, petsc4py 9-13 min, measured)"
  if ! PETSC_CONFIGURE_OPTIONS="$CONFIGURE" "${PIP[@]}" wheel --no-build-isolation --no-cache-dir \
        --no-deps -w "$tmp" "$spec" > "$tmp/build.log" 2>&1; then
    tail -n 40 "$tmp/build.log" >&2
    echo "petsccell setup: building $spec failed (log: $tmp/build.log)" >&2
    exit 1
  fi
  mv "$tmp"/*.whl "$WHEELS"/
  rm -rf "$tmp"
  log "built $spec in $(( $(date +%s) - tb )) s"
}

install_petsc() {   # install_petsc [--force-reinstall]
  ls "$WHEELS"/petsc-$PETSC_V-*.whl >/dev/null 2>&1 || build_wheel "petsc==$PETSC_V"
  "${PIP[@]}" install ${1:-} --no-deps --no-index --find-links "$WHEELS" "petsc==$PETSC_V"
  ls "$WHEELS"/petsc4py-$PETSC4PY_V-*.whl >/dev/null 2>&1 || build_wheel "petsc4py==$PETSC4PY_V"
  "${PIP[@]}" install ${1:-} --no-deps --no-index --find-links "$WHEELS" "petsc4py==$PETSC4PY_V"
}

if ! has_external; then
  install_petsc --force-reinstall
  if ! has_external; then
    log "the wheels in $WHEELS lack external packages: rebuilding them once"
    rm -f "$WHEELS"/petsc-*.whl "$WHEELS"/petsc4py-*.whl
    install_petsc --force-reinstall
    has_external || { echo "petsccell setup: PETSc built without: $EXTERNAL (see $WHEELS)" >&2; exit 1; }
  fi
fi
flock -u 9

"${PIP[@]}" install $PINS_RUN
"${PIP[@]}" install --no-build-isolation --no-deps -e .
"$VENV/bin/python" -c "import petsc4py; petsc4py.init([]); from petsc4py import PETSc; import mpi4py, h5py; print('[bootstrap] PETSc', '.'.join(map(str, PETSc.Sys.getVersion())), 'petsc4py', petsc4py.__version__, 'h5py', h5py.__version__, 'with', '$EXTERNAL')"
echo "$want" > "$STAMP"
log "done in $(( $(date +%s) - t0 )) s"
