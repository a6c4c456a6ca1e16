#!/usr/bin/env bash
# Set up (if needed) and run every check: ruff lint and format, hadolint, then the test suite.
# Extra arguments go to pytest, e.g. scripts/test.sh -k collect
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
VENV=${GCRSL_VENV:-.venv}
export PATH="$PWD/$VENV/bin:$PATH"
export RAY_AUTH_MODE=${RAY_AUTH_MODE:-token}  # the tests' clusters, as the scripts' (tests/conftest.py)
ruff check .
ruff format --check .
if [ -f docker/Dockerfile ]; then hadolint docker/Dockerfile; fi
# two workers (pytest-xdist): the Ray sweep tests one at a time on one, the rest on the other
# (tests/conftest.py); GCRSL_TEST_WORKERS=0 runs serially. The 30 slowest are printed.
python -m pytest -n "${GCRSL_TEST_WORKERS:-2}" --dist loadgroup --durations=30 "$@"
