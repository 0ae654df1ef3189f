#!/usr/bin/env bash
# Installs rlhp, then runs the default job: HalfCheetah-v5 taught by 700 synthetic judgements.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/install.sh
. .venv/bin/activate
export MUJOCO_GL=${MUJOCO_GL:-egl}
rlhp train "$@"
