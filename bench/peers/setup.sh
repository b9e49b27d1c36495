#!/usr/bin/env bash
# bench/peers/setup.sh — the peer's environment: a virtual environment bench/peers/.venv with the
# PyPI `lammps` wheel (pinned) and numpy. Idempotent: a venv whose `lammps` imports at the pinned
# version is left as it is.
#
#   bench/peers/setup.sh            # create or check .venv
#   PYTHON=python3.12 bench/peers/setup.sh
#
# LAMMPS_PIP overrides the requirement (default "lammps==2025.7.22.4.0"). The plain wheel is
# tried first; if its liblammps cannot load because libmpi is missing, the [mpi] extra (which
# brings mpich into the venv) is installed on top.
set -euo pipefail
here=$(cd "$(dirname "$0")" && pwd)
venv=$here/.venv
py=${PYTHON:-python3}
pin=${LAMMPS_PIP:-lammps==2025.7.22.4.0}
want=${pin#*==}

check() {
  # prints the LAMMPS version number (e.g. 20250722) if the module loads and opens a LAMMPS
  LD_LIBRARY_PATH="$venv/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}" "$venv/bin/python" - <<'PY' 2>/dev/null
from importlib.metadata import version
import lammps
l = lammps.lammps(cmdargs=["-screen", "none", "-log", "none", "-nocite"])
print(version("lammps"), l.version())
l.close()
PY
}

if [ -x "$venv/bin/python" ] && out=$(check) && [ "${out%% *}" = "$want" ]; then
  echo "setup.sh: $venv ready (lammps $out)"
  exit 0
fi
[ -x "$venv/bin/python" ] || "$py" -m venv "$venv"
"$venv/bin/python" -m pip install --quiet --upgrade pip
"$venv/bin/python" -m pip install --quiet "$pin" numpy
if ! out=$(check); then
  echo "setup.sh: the plain wheel does not load; installing the [mpi] extra" >&2
  name=${pin%%==*}
  "$venv/bin/python" -m pip install --quiet "$name[mpi]==$want"
  out=$(check) || { echo "setup.sh: lammps still does not load from $venv" >&2; exit 1; }
fi
echo "setup.sh: $venv ready (lammps $out)"
