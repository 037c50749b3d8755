#!/usr/bin/env bash
# Create or refresh the project's virtual environment (.venv) on a machine with
# nothing but Python 3.11: the pinned wheels of requirements.txt, then the
# workspace packages in editable mode. Does nothing when .venv is up to date.
# Usage: scripts/bootstrap.sh        (sourced by demo.sh and test.sh)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
venv="${THEODOLITE_VENV:-$root/.venv}"
python="${PYTHON:-python3.11}"
command -v "$python" >/dev/null 2>&1 || python=python3

stamp="$venv/.bootstrap-stamp"
# Editable installs copy data_files (package.xml, ros2_run/ wrappers) at install time.
want="$(cat "$root/requirements.txt" "$root"/src/*/setup.py "$root"/src/*/package.xml "$root"/src/*/ros2_run/* | sha256sum | cut -d' ' -f1)"
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && [ -x "$venv/bin/python" ]; then
  exit 0
fi

echo "bootstrap: setting up $venv (log: $venv/bootstrap.log)" >&2
[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
log="$venv/bootstrap.log"
run() { "$@" >>"$log" 2>&1 || { tail -n 40 "$log" >&2; echo "bootstrap: failed: $*" >&2; exit 1; }; }
: >"$log"
run "$venv/bin/python" -m pip install --upgrade pip
run "$venv/bin/python" -m pip install -r "$root/requirements.txt"
# --no-build-isolation: build with the pinned setuptools above, offline.
pkgs=()
for p in theodolite_common theodolite_plant adrc_controller theodolite_bag pso_tuner theodolite_report theodolite_foxglove; do pkgs+=(-e "$root/src/$p"); done
run "$venv/bin/python" -m pip install --no-deps --no-build-isolation "${pkgs[@]}"
echo "$want" > "$stamp"
echo "bootstrap: done" >&2
