#!/usr/bin/env bash
# The full kill-and-resume torture test (tests/torture.rs): TRIALS trials (default 20) with the
# schedule drawn from SEED (default 1); each trial kills `mpirun -n 3` and every rank with
# SIGKILL twice at pseudo-random moments, resumes, and compares the finished file with an
# uninterrupted run. Prints the per-kill log and ends with the report line
#   trials=20 lost=0 unreadable=0 differing=0
# Exit status 0 only if no finished task was lost, every file opened and nothing differed.
set -euo pipefail
cd "$(dirname "$0")/.."
TRIALS="${1:-20}"
SEED="${2:-1}"
export OMPI_ALLOW_RUN_AS_ROOT=1 OMPI_ALLOW_RUN_AS_ROOT_CONFIRM=1 OMPI_MCA_rmaps_base_oversubscribe=1
export HDF5_USE_FILE_LOCKING=FALSE
export MEMSWEEP_TORTURE_TRIALS="$TRIALS" MEMSWEEP_TORTURE_SEED="$SEED"
log="$(mktemp)"
trap 'rm -f "$log"' EXIT
status=0
cargo test --release --test torture -- --ignored --nocapture --test-threads 1 kill_and_resume_full \
  2>&1 | tee "$log" || status=$?
line="$(grep -E '^trials=[0-9]+ lost=[0-9]+ unreadable=[0-9]+ differing=[0-9]+$' "$log" | tail -n 1 || true)"
if [ -z "$line" ]; then
  echo "torture: no report line (the test did not get to the end)" >&2
  exit 1
fi
echo "$line"
exit "$status"
