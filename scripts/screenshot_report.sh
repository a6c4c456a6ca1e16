#!/usr/bin/env bash
# Screenshot the newest sweep's report figure as the MLflow UI shows it, with headless
# Chromium (Debian: apt-get install chromium). Checks what a user sees in a browser.
#   scripts/screenshot_report.sh [STORE_DB] [OUT_PNG] [SWEEP_NAME]
#   defaults: mlruns/mlflow.db, /tmp/gcrsl-report.png, m_ablation
set -euo pipefail
cd "$(dirname "$0")/.."
db=$(realpath "${1:-mlruns/mlflow.db}")
out=${2:-/tmp/gcrsl-report.png}
sweep=${3:-m_ablation}
VENV=${GCRSL_VENV:-.venv}
port=$("$VENV/bin/python" -c "import socket; s=socket.socket(); s.bind(('127.0.0.1', 0)); print(s.getsockname()[1])")
# the experiment and parent run of the newest sweep of that name
read -r exp run < <("$VENV/bin/python" - "$db" "$sweep" <<'PY'
import sys
from mlflow import MlflowClient
from sweeps.tracking import find_sweep
run = find_sweep(MlflowClient(f"sqlite:///{sys.argv[1]}"), sys.argv[2])
print(run.info.experiment_id, run.info.run_id)
PY
)
"$VENV/bin/mlflow" ui --backend-store-uri "sqlite:///$db" --host 127.0.0.1 --port "$port" \
  >/tmp/gcrsl-mlflow-ui.log 2>&1 &
ui=$!
trap 'kill $ui 2>/dev/null || true' EXIT
for _ in $(seq 60); do
  curl -sf "http://127.0.0.1:$port/health" >/dev/null && break
  sleep 1
done
# workflowType: the UI opens in its GenAI view unless told (or toggled by hand) otherwise
url="http://127.0.0.1:$port/#/experiments/$exp/runs/$run/artifacts/report/ablation.png?workflowType=machine_learning"
chromium --headless=new --no-sandbox --disable-gpu --hide-scrollbars --window-size=1400,1000 \
  --virtual-time-budget=60000 --screenshot="$out" "$url" 2>/dev/null
echo "screenshot of $url -> $out"
