#!/usr/bin/env bash
# Install everything hpcfdem needs on a Debian 12 machine, as root. Idempotent: a second
# run checks, finds nothing missing and prints one line.
#   - Debian packages: Open MPI, parallel HDF5, the libraries the gmsh wheel loads, SLURM+munge
#   - a venv at .venv with the pinned stack (constraints.txt), akantu included: the
#     reference step of `hpcfdem bench fdem`, a manylinux wheel that needs only numpy and
#     scipy (already in the stack) and glibc/libstdc++
#   - mpi4py from its PyPI wheel (loads Debian's Open MPI at run time)
#   - h5py built from source against Debian's parallel HDF5, without build isolation
#     (the isolated build compiles mpi4py 4.0.0 from source: >20 GB, 30 min, then fails here)
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
VENV="$ROOT/.venv"
PY=${PYTHON:-python3}
log=$(mktemp -t hpcfdem-install.XXXXXX.log)
did=()

fail() { echo "install: $1 (log: $log)" >&2; tail -n 30 "$log" >&2; exit 1; }

APT_PKGS=(libopenmpi-dev openmpi-bin libhdf5-openmpi-dev pkg-config
          libglu1-mesa libgl1 libxrender1 libxcursor1 libxft2 libxinerama1 libxfixes3 libxext6
          slurmctld slurmd slurm-client munge libpmix2)
missing=()
for p in "${APT_PKGS[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  [ "$(id -u)" = 0 ] || fail "need root to apt-get install: ${missing[*]}"
  echo "install: Debian packages: ${missing[*]}"
  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "${missing[@]}"; } >>"$log" 2>&1 \
    || fail "apt-get install failed"
  did+=("apt")
fi

if [ ! -x "$VENV/bin/python" ]; then
  echo "install: creating venv at .venv"
  "$PY" -m venv "$VENV" >>"$log" 2>&1 || fail "venv creation failed"
  did+=("venv")
fi
PIP=("$VENV/bin/python" -m pip --disable-pip-version-check -q)

stamp="$VENV/.hpcfdem-deps"
want=$(cat constraints.txt pyproject.toml tools/install.sh | sha256sum | cut -c1-16)
if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ]; then
  echo "install: Python packages (pinned in constraints.txt)"
  "${PIP[@]}" install -c constraints.txt "setuptools>=77" wheel >>"$log" 2>&1 || fail "pip bootstrap failed"
  # Everything but h5py, from wheels; mpi4py is a wheel (no compile).
  reqs=$(grep -v -i -E '^(h5py|setuptools|wheel)==' constraints.txt)
  # shellcheck disable=SC2086
  "${PIP[@]}" install -c constraints.txt $reqs >>"$log" 2>&1 || fail "pip install failed"
  did+=("pip")
fi

if ! "$VENV/bin/python" -c "import h5py,sys; sys.exit(0 if h5py.get_config().mpi else 1)" >/dev/null 2>&1; then
  echo "install: building h5py against parallel HDF5 (about 2 minutes)"
  cfg=$(mktemp -t h5py-build.XXXXXX.cfg)
  printf '[build_ext]\nparallel = 2\n' >"$cfg"
  h5v=$(grep -i '^h5py==' constraints.txt)
  CC=mpicc HDF5_MPI=ON HDF5_PKGCONFIG_NAME=hdf5-openmpi H5PY_SETUP_REQUIRES=0 DIST_EXTRA_CONFIG="$cfg" \
    "${PIP[@]}" install --no-build-isolation --no-binary=h5py --no-cache-dir --force-reinstall --no-deps "$h5v" >>"$log" 2>&1 \
    || fail "h5py parallel build failed"
  "$VENV/bin/python" -c "import h5py,sys; sys.exit(0 if h5py.get_config().mpi else 1)" || fail "h5py built without MPI"
  did+=("h5py")
fi

if [ "$(cat "$stamp" 2>/dev/null)" != "$want" ] || ! "$VENV/bin/python" -c "import hpcfdem" >/dev/null 2>&1; then
  "${PIP[@]}" install --no-deps --no-build-isolation -e . >>"$log" 2>&1 || fail "installing hpcfdem failed"
  echo "$want" >"$stamp"
  did+=("hpcfdem")
fi

if [ ${#did[@]} -eq 0 ]; then
  echo "install: up to date (.venv)"
else
  echo "install: done (${did[*]})"
fi
rm -f "$log"
