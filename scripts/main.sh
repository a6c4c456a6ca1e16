#!/usr/bin/env bash
# The main job: set up, collect pointmaze-medium, evaluate the oracle on its test pairs.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
VENV=${GCRSL_VENV:-.venv}
export PATH="$PWD/$VENV/bin:$PATH"
gcrsl collect pointmaze-medium --seed 0
gcrsl evaluate pointmaze-medium --policy oracle
