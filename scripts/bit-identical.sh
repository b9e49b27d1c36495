#!/usr/bin/env bash
# Are two memsweep binaries bit-identical in their results? For refactors that must not change a
# number (README, Development): runs an AQS and an AQRD task of the small preset above yielding, a run
# from the AQS file's last snapshot (--initial), and the embedded quick sweep with each binary, and
# compares every dataset and attribute exactly (h5diff -d 0), except the wall times and the
# provenance attributes that name the time and commit (created, git_commit).
#   scripts/bit-identical.sh OLD_BINARY NEW_BINARY [WORK_DIR]      (about 4 minutes on 2 cores)
# Exit 0: identical; 1: a difference (printed).
set -euo pipefail
OLD=$(realpath "$1"); NEW=$(realpath "$2"); D=${3:-$(mktemp -d)}
mkdir -p "$D" && cd "$D"
export HDF5_USE_FILE_LOCKING=FALSE
for b in old new; do
  BIN=$OLD; [[ $b == new ]] && BIN=$NEW
  "$BIN" run --protocol aqs --amplitude 0.03 --cycles 3 --seed 1 -o $b-aqs.h5 --force -q >/dev/null
  "$BIN" run --protocol aqrd --xi 2 --amplitude 0.02 --cycles 3 --seed 2 -o $b-aqrd.h5 --force -q >/dev/null
  "$BIN" run --protocol aqs --amplitude 0.02 --cycles 2 --initial old-aqs.h5 --initial-snapshot 3 \
    -o $b-init.h5 --force -q >/dev/null
  rm -f $b-quick.h5
  "$BIN" sweep -o $b-quick.h5 >/dev/null 2>&1
done
rc=0
for f in aqs aqrd init quick; do
  # h5diff exits 1 on any difference; the provenance attributes always differ, so judge by lines.
  out=$(h5diff -d 0 --exclude-path /tasks/wall_seconds old-$f.h5 new-$f.h5 2>&1 \
    | grep -v -E '^attribute: <(created|git_commit) of </>>|^[0-9]+ differences? found$' || true)
  if [[ -n $out ]]; then
    echo "$f: DIFFERS"; echo "$out" | head -20; rc=1
  else
    echo "$f: identical (every dataset and attribute but wall time and provenance)"
  fi
done
exit $rc
