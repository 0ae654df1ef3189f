#!/usr/bin/env bash
# Installs rlhp with its test tools, then runs the checks and the test suite.
# Usage: scripts/test.sh [--fast] [PYTEST ARGS...]   (--fast: the fast tier, under 3 minutes)
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install.sh test
. .venv/bin/activate
export MUJOCO_GL=${MUJOCO_GL:-egl}
fast=()
if [ "${1:-}" = "--fast" ]; then
  shift
  fast=(-m "not slow")
fi
ruff check src tests benchmarks
mypy
lint-imports  # the layers' contract (pyproject.toml [tool.importlinter])
python -m pytest -q "${fast[@]}" "$@"
