#!/usr/bin/env bash
# The whole test suite: lint, then every unit and integration test.
# Sets up .venv first if needed. Extra arguments go to pytest.
#   scripts/test.sh --quick [pytest args]   the inner loop: lint and only the tests that
#                                           start no process (pytest --quick, conftest.py),
#                                           within a minute; CI runs everything
#   scripts/test.sh --hog [pytest args]     the same with both cores kept busy by two
#                                           busy-loop processes for the whole run, as a
#                                           loaded machine would (stopped by PID at the end)
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/bootstrap.sh"
venv="${THEODOLITE_VENV:-$root/.venv}"
cd "$root"
hog=0
quick=()
while [ "$#" -gt 0 ]; do
  case "$1" in
    --hog) hog=1 ;;
    --quick) quick=(--quick) ;;
    *) break ;;
  esac
  shift
done
hogs=()
if [ "$hog" = 1 ]; then
  for _ in 1 2; do
    "$venv/bin/python" -c "while True: pass" &
    hogs+=("$!")
  done
  trap 'kill "${hogs[@]}" 2>/dev/null || true' EXIT
  echo "test.sh: two busy loops hog the cores (PIDs ${hogs[*]})" >&2
fi
"$venv/bin/ruff" check .
"$venv/bin/ruff" format --check .
# THEODOLITE_TEST_WORKERS=N runs the tests on N workers (pytest-xdist), each test file
# whole on one of them (its module fixtures made once); every test has a ROS domain of
# its own (test/conftest.py), so two at once never meet. Not the default: on the 2-core
# machine, shared with other jobs, two workers took the quick set from 138 s to 361 s
# and starved lockstep loops past their 30 s bound; at load 8-10 a frozen-reader test
# (test_lockstep_backpressure) ran past its 120 s timeout and took its worker down.
workers=()
if [ "${THEODOLITE_TEST_WORKERS:-0}" -gt 1 ]; then
  workers=(-n "$THEODOLITE_TEST_WORKERS" --dist loadfile)
fi
# ROS isolation (domain id per run, localhost discovery) lives in test/conftest.py,
# so a bare `pytest` gets it too.
if [ "${#hogs[@]}" -eq 0 ]; then
  exec "$venv/bin/python" -m pytest "${workers[@]}" "${quick[@]}" "$@"
fi
"$venv/bin/python" -m pytest "${workers[@]}" "${quick[@]}" "$@"
