#!/usr/bin/env bash
# Installs rlhp with its test tools, then runs the test suite.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install.sh test
. .venv/bin/activate
export MUJOCO_GL=${MUJOCO_GL:-egl}
ruff check src tests benchmarks
mypy
python -m pytest -q "$@"
