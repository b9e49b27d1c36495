#!/usr/bin/env bash
# Quick start: installs what is missing, builds memsweep, runs the default sweep (the embedded
# jobs/quick.toml) under mpirun on 2 ranks into quick.h5, then writes its report into report/.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/bootstrap.sh
cargo build --release
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
mpirun -n 2 target/release/memsweep sweep -o quick.h5
target/release/memsweep status quick.h5
target/release/memsweep report quick.h5 -o report
