#!/usr/bin/env bash
# Installs rlhp into ./.venv: Debian packages for headless rendering and the browser test, the CPU
# build of PyTorch (a plain `pip install torch` would fetch a multi-GB CUDA build), then rlhp.
# Usage: scripts/install.sh [test]   ("test" adds the test tools)
set -euo pipefail
cd "$(dirname "$0")/.."
want=${1:-}

if command -v apt-get >/dev/null 2>&1 && [ -f .ci/apt-packages.txt ]; then
  sudo=""
  [ "$(id -u)" -eq 0 ] || sudo="sudo"
  missing=$(grep -v '^\s*#' .ci/apt-packages.txt | xargs -r -n1 sh -c 'dpkg -s "$0" >/dev/null 2>&1 || echo "$0"')
  if [ -n "$missing" ]; then
    $sudo apt-get update -qq
    DEBIAN_FRONTEND=noninteractive $sudo apt-get install -y -qq --no-install-recommends $missing >/dev/null
  fi
fi

[ -x .venv/bin/python ] || python3 -m venv .venv
. .venv/bin/activate
pip install -q --upgrade pip
pip install -q "torch==2.13.0"
if [ "$want" = "test" ]; then
  pip install -q -e ".[test]"
  if [ -f .ci/pip-test-extras.txt ]; then
    grep -v '^\s*#' .ci/pip-test-extras.txt | xargs -r pip install -q
  fi
else
  pip install -q -e .
fi
# MinAtar's games (rlhp.envs.pixels): its game logic only, not its plotting dependencies.
pip install -q --no-deps "minatar==1.0.15"
if [ "$want" = "test" ]; then
  # Meta-World for the suites' tests, on the MuJoCo installed above (its own pin is mujoco==3.3.0).
  pip install -q --no-deps "metaworld==3.1.2" "etils>=1.5"
fi
