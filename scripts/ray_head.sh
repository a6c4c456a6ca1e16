#!/usr/bin/env bash
# Start a local Ray head for `ray job submit` unless one is already running.
# The head, its dashboard and job server listen on 127.0.0.1 only (dashboard: :8265), and
# every request must carry this user's Ray token (~/.ray/auth_token, made here if missing):
# loopback alone does not stop another local process, or a web page in a local browser,
# from submitting a job, and a job runs any code as this user. Ray's clients (`ray job
# submit|logs|stop|list`, `ray status`) read the same file, so they work from any new shell
# of this user with nothing to set; the dashboard asks for the token (`ray get-auth-token`).
# Extra arguments go to `ray start`. Stop it with scripts/ray_head.sh --stop.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${GCRSL_VENV:-.venv}
export PATH="$PWD/$VENV/bin:$PATH"
export RAY_AUTH_MODE=${RAY_AUTH_MODE:-token}
# Jobs run in Ray's copy of the working dir; this tells them where the project really is,
# so that mlruns/ and ray_results/ land here and not in the copy.
export GCRSL_PROJECT_DIR="$PWD"
PORT=${GCRSL_RAY_PORT:-6379}
DASHBOARD_PORT=${GCRSL_DASHBOARD_PORT:-8265}

if [ "${1:-}" = "--stop" ]; then
  ray stop
  exit 0
fi
if ray status --address "127.0.0.1:$PORT" >/dev/null 2>&1; then
  echo "ray_head: a Ray head is already running at 127.0.0.1:$PORT"
  exit 0
fi
if [ "$RAY_AUTH_MODE" = token ] && [ -z "${RAY_AUTH_TOKEN:-}${RAY_AUTH_TOKEN_PATH:-}" ]; then
  ray get-auth-token --generate >/dev/null  # keeps an existing token; never print it
fi
# The dashboard agent and the Ray client server default to fixed ports (52365, 10001) that
# any other Ray on this machine (a sweep's own local cluster) already holds; a head that
# cannot bind them never gets a job agent ("No available agent to submit job"). Free ones:
read -r AGENT_PORT CLIENT_PORT < <(python - <<'PY'
import socket
socks = [socket.socket() for _ in range(2)]
for s in socks:
    s.bind(("127.0.0.1", 0))
print(*(s.getsockname()[1] for s in socks))
PY
)
ray start --head --node-ip-address 127.0.0.1 --port "$PORT" \
  --num-cpus "${GCRSL_HEAD_CPUS:-$(nproc)}" \
  --include-dashboard true --dashboard-host 127.0.0.1 --dashboard-port "$DASHBOARD_PORT" \
  --dashboard-agent-listen-port "$AGENT_PORT" --ray-client-server-port "$CLIENT_PORT" \
  --disable-usage-stats "$@"
echo "ray_head: token auth is $RAY_AUTH_MODE; the dashboard (http://127.0.0.1:$DASHBOARD_PORT) asks for the token: ray get-auth-token"
