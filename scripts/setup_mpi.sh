#!/usr/bin/env bash
# Install what `cargo build --features mpi` needs, from Debian's packages: OpenMPI (headers,
# libmpi, mpirun/mpicc) and libclang (the mpi crate's build runs bindgen on mpi.h).
#
# Idempotent: when mpicc, mpirun and libclang are already there it does nothing (no network).
# Run as root (CI, containers) or through sudo.
set -euo pipefail

have_all() {
    command -v mpicc >/dev/null 2>&1 &&
        command -v mpirun >/dev/null 2>&1 &&
        ls /usr/lib/llvm-*/lib/libclang.so* /usr/lib/x86_64-linux-gnu/libclang*.so* >/dev/null 2>&1 &&
        dpkg -s libopenmpi-dev openmpi-bin libclang-dev >/dev/null 2>&1
}

if have_all; then
    echo "setup_mpi: OpenMPI and libclang already installed, nothing to do"
    exit 0
fi

SUDO=
if [[ $(id -u) -ne 0 ]]; then
    SUDO=sudo
fi
export DEBIAN_FRONTEND=noninteractive
$SUDO apt-get update
$SUDO apt-get install -y --no-install-recommends libopenmpi-dev openmpi-bin libclang-dev
have_all || { echo "setup_mpi: packages installed but mpicc/mpirun/libclang not found" >&2; exit 1; }
echo "setup_mpi: $(mpirun --version 2>/dev/null | head -n 1)"
