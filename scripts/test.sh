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
# Bytecode caches (Python's default) even where the environment turns them off
# (PYTHONDONTWRITEBYTECODE=1 on these machines): the suite starts some 250 Python
# processes, and each compiled every workspace module it imported from source again
# (pytest's collection of the whole suite: 7.0 s of CPU without, 4.1 s with).
unset PYTHONDONTWRITEBYTECODE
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
# The tests run on two workers (pytest-xdist; THEODOLITE_TEST_WORKERS=N for N, 1 for
# one process), each test file whole on one of them (its module fixtures made once), in
# the order conftest.py gives (the longest file first, then the files that start
# processes, the quick ones last to fill in). Every test has a ROS domain of its own
# (test/conftest.py), so two at once never meet. Two workers on the 2-core machine keep
# both cores busy where one leaves one idle while processes wait; numba's kernels run
# on one thread per worker then (NUMBA_NUM_THREADS), where each worker's two threads
# would spin against the other's.
workers=()
n_workers="${THEODOLITE_TEST_WORKERS:-2}"
if [ "$n_workers" -gt 1 ]; then
  workers=(-n "$n_workers" --dist loadfile --no-loadscope-reorder)
  export NUMBA_NUM_THREADS="${NUMBA_NUM_THREADS:-1}"
fi
# The whole suite: make the scratch venv test_colcon.py builds with (cached per
# machine; set-up, like .venv), and compile the numba kernels once (test/warm_jit.py:
# a fresh clone's first tests would each compile them at once), before the tests start.
if [ "$#" -eq 0 ] && [ "${#quick[@]}" -eq 0 ]; then
  "$venv/bin/python" test/colcon_env.py >/dev/null
  "$venv/bin/python" test/warm_jit.py
fi
# ROS isolation (domain id per run, localhost discovery) lives in test/conftest.py,
# so a bare `pytest` gets it too.
if [ "${#hogs[@]}" -eq 0 ]; then
  exec "$venv/bin/python" -m pytest "${workers[@]}" "${quick[@]}" "$@"
fi
"$venv/bin/python" -m pytest "${workers[@]}" "${quick[@]}" "$@"
