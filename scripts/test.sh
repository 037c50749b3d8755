#!/usr/bin/env bash
# The whole test suite: lint, then every unit and integration test.
# Sets up .venv first if needed. Extra arguments go to pytest.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/bootstrap.sh"
venv="${THEODOLITE_VENV:-$root/.venv}"
cd "$root"
"$venv/bin/ruff" check .
"$venv/bin/ruff" format --check .
# ROS isolation (domain id per run, localhost discovery) lives in test/conftest.py,
# so a bare `pytest` gets it too.
exec "$venv/bin/python" -m pytest "$@"
