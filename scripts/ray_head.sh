#!/usr/bin/env bash
# Start a local Ray head for `ray job submit` unless one is already running.
# The head, its dashboard and job server listen on 127.0.0.1 only (dashboard: :8265).
# Stop it with `ray stop` (or scripts/ray_head.sh --stop).
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${GCRSL_VENV:-.venv}
export PATH="$PWD/$VENV/bin:$PATH"
# Token auth is on by default for new clusters in Ray >= 2.59; on loopback we turn it off,
# the same way for `ray start`, `ray job submit` and the tests.
export RAY_AUTH_MODE=${RAY_AUTH_MODE:-disabled}
# Jobs run in Ray's copy of the working dir; this tells them where the project really is,
# so that mlruns/ and ray_results/ land here and not in the copy.
export GCRSL_PROJECT_DIR="$PWD"
PORT=${GCRSL_RAY_PORT:-6379}

if [ "${1:-}" = "--stop" ]; then
  ray stop
  exit 0
fi
if ray status --address "127.0.0.1:$PORT" >/dev/null 2>&1; then
  echo "ray_head: a Ray head is already running at 127.0.0.1:$PORT"
  exit 0
fi
ray start --head --node-ip-address 127.0.0.1 --port "$PORT" \
  --num-cpus "${GCRSL_HEAD_CPUS:-$(nproc)}" \
  --include-dashboard true --dashboard-host 127.0.0.1 --dashboard-port 8265 \
  --disable-usage-stats
