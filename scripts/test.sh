#!/usr/bin/env bash
# Set up (if needed) and run every check: ruff lint and format, hadolint, then the test suite.
# Extra arguments go to pytest, e.g. scripts/test.sh -k collect
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
VENV=${GCRSL_VENV:-.venv}
export PATH="$PWD/$VENV/bin:$PATH"
export RAY_AUTH_MODE=${RAY_AUTH_MODE:-disabled}
ruff check .
ruff format --check .
if [ -f docker/Dockerfile ]; then hadolint docker/Dockerfile; fi
python -m pytest --durations=30 "$@"  # the slowest 30, to keep the suite under 20 min
