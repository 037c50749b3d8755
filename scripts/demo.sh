#!/usr/bin/env bash
# The main job: sets up .venv if needed, then runs the loop demo.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
"$root/scripts/bootstrap.sh"
venv="${THEODOLITE_VENV:-$root/.venv}"
cd "$root"
exec "$venv/bin/theodolite-demo" "$@"
