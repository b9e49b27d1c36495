#!/usr/bin/env bash
# The whole test suite (what .ci/run runs): installs what is missing, then format and lint
# checks, then every test in release mode — physics fixtures, CLI end to end, real mpirun sweeps
# on 1/2/3 ranks, shards, kill-and-resume, bad inputs, the h5py snippet.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/bootstrap.sh --test
# mpirun as root, and more ranks than cores (the MPI tests use up to 3 on 2 cores).
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
export HDF5_USE_FILE_LOCKING=FALSE
cargo fmt --all -- --check
cargo clippy --release --all-targets -- -D warnings
cargo test --release
echo "memsweep: all tests passed"
