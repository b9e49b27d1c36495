#!/usr/bin/env bash
# The whole test suite (what .ci/run runs): installs what is missing, then format, lint and
# rustdoc checks, then every test in release mode — physics fixtures, CLI end to end, real
# mpirun sweeps on 1/2/3 ranks, shards, kill-and-resume, bad inputs, the h5py snippet — and, as
# root, the SLURM scripts on a real single-node SLURM cluster (scripts/slurm-test.sh, about a
# minute; installs slurm-wlm and munge if missing). MEMSWEEP_SKIP_SLURM=1 skips that part.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/bootstrap.sh --test
# mpirun as root, and more ranks than cores (the MPI tests use up to 3 on 2 cores).
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
export HDF5_USE_FILE_LOCKING=FALSE
cargo fmt --all -- --check
cargo clippy --release --all-targets -- -D warnings
# The library's docs: every public item documented (missing_docs, Cargo.toml), no broken link.
RUSTDOCFLAGS="-D warnings" cargo doc --release --lib --no-deps --quiet
cargo test --release
if [[ ${MEMSWEEP_SKIP_SLURM:-0} == 1 ]]; then
  echo "memsweep: SLURM tests skipped (MEMSWEEP_SKIP_SLURM=1)"
elif [[ $(id -u) -ne 0 ]]; then
  echo "memsweep: SLURM tests skipped (they start a local SLURM cluster and need root)"
else
  scripts/slurm-test.sh
fi
echo "memsweep: all tests passed"
