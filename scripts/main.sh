#!/usr/bin/env bash
# The main job: set up, start a local Ray head if none runs, and submit the m-ablation sweep
# at the smoke preset with `ray job submit`. Results go to mlruns/ (MLflow) and
# ray_results/ (Tune) in this folder. Extra arguments go to the sweep, e.g. --seeds 3.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
VENV=${GCRSL_VENV:-.venv}
export PATH="$PWD/$VENV/bin:$PATH"
export RAY_AUTH_MODE=${RAY_AUTH_MODE:-token}  # the head and its clients use this user's Ray token
bash scripts/ray_head.sh
# RAY_JOB_STOP_WAIT_TIME_S: `ray job stop` sends SIGTERM and waits this long before SIGKILL, so
# the sweep has time to end its MLflow runs KILLED
runtime_env=$(printf '{"env_vars": {"GCRSL_PROJECT_DIR": "%s", "RAY_JOB_STOP_WAIT_TIME_S": "60"}, "excludes": [".git", ".venv", "mlruns", "ray_results", "runs", "data"]}' "$PWD")
log=$(mktemp)
trap 'rm -f "$log"' EXIT
for attempt in $(seq 1 40); do
  # a new head's job agent can take a minute to come up; until then the job server answers
  # "No available agent" before it creates the job, so submitting again is safe
  set +e
  ray job submit --address http://127.0.0.1:8265 --working-dir . \
    --runtime-env-json "$runtime_env" \
    -- python sweeps/m_ablation.py --preset smoke "$@" 2>&1 | tee "$log"
  status=${PIPESTATUS[0]}
  set -e
  if [ "$status" -eq 0 ] || ! grep -q "No available agent" "$log"; then break; fi
  echo "main: the head's job agent is not up yet (try $attempt of 40); submitting again in 3 s"
  sleep 3
done
[ "$status" -eq 0 ] || exit "$status"
cat <<MSG

The sweep is in MLflow. Open it with
  mlflow ui --backend-store-uri sqlite:///$PWD/mlruns/mlflow.db --default-artifact-root $PWD/mlruns/artifacts --host 127.0.0.1
and browse to http://127.0.0.1:5000: the m_ablation parent run holds the figure and tables.
Ray's dashboard is at http://127.0.0.1:8265 (it asks for the token: ray get-auth-token);
stop the local head with: scripts/ray_head.sh --stop
MSG
