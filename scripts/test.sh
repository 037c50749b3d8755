#!/usr/bin/env bash
# The whole test suite: lint, then every unit and integration test.
# Sets up .venv first if needed. Extra arguments go to pytest.
#   scripts/test.sh --hog [pytest args]   the same with both cores kept busy by two
#                                         busy-loop processes for the whole run, as a
#                                         loaded machine would (stopped by PID at the end)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/bootstrap.sh"
venv="${THEODOLITE_VENV:-$root/.venv}"
cd "$root"
hogs=()
if [ "${1:-}" = "--hog" ]; then
  shift
  for _ in 1 2; do
    "$venv/bin/python" -c "while True: pass" &
    hogs+=("$!")
  done
  trap 'kill "${hogs[@]}" 2>/dev/null || true' EXIT
  echo "test.sh: two busy loops hog the cores (PIDs ${hogs[*]})" >&2
fi
"$venv/bin/ruff" check .
"$venv/bin/ruff" format --check .
# ROS isolation (domain id per run, localhost discovery) lives in test/conftest.py,
# so a bare `pytest` gets it too.
if [ "${#hogs[@]}" -eq 0 ]; then
  exec "$venv/bin/python" -m pytest "$@"
fi
"$venv/bin/python" -m pytest "$@"
