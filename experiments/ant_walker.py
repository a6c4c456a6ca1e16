"""A walker run's actor against the bars of issue 11: reaching at 4 m and the antmaze oracle.

    python -m experiments.ant_walker --run RUN_DIR --record R.json [--weights-dir D]

Exports the run's latest actor (`gcrsl ant-policy export`, also while the run trains) to
D/ant_policy_<env steps>.pt and measures it as the docs report a walker:
- reaching: 200 trials at 4 m (300 steps), the sampled actions collection uses, and the
  mean action (`gcrsl ant-policy evaluate --trials 200 [--actions mean]`);
- the oracle (planner plus this walker) on the test pairs of antmaze-umaze, -medium and
  -large, 10 episodes per pair at the paper's horizons, with the reference's waypoints and
  sampled actions, as every row of its records was measured (`gcrsl evaluate antmaze-*
  --policy oracle --ant-lookahead 0 --ant-actions sampled --ant-policy W`), with the mean
  episode length per pair. The path rule that ships is chosen by experiments.ant_oracle.

Each call adds one row (keyed by env steps; a rerun at the same steps replaces its row) to
the record R, written atomically: so repeated calls during a run give success against
training steps. The bar: reaching ≥ 0.9 and the oracle ≥ 0.9 on every antmaze.
"""

from __future__ import annotations

import argparse
import json
import os
import statistics
from pathlib import Path

from gcrsl.ant.learners import LEARNERS
from gcrsl.ant.policy import AntPolicy, ReachingTask, reaching_success
from gcrsl.ant.run_dir import export_run_actor, run_config
from gcrsl.evaluate import evaluate, reference_policy
from gcrsl.files import atomic_write_json

ANTMAZES = ("antmaze-umaze", "antmaze-medium", "antmaze-large")
REACH_TRIALS = 200


def measure(weights: Path) -> dict:
    """Reaching (sampled and mean action) and the oracle per antmaze, for `weights`."""
    policy = AntPolicy.load(weights)
    task = ReachingTask(distance=(4.0, 4.0), steps=300)
    row: dict = {
        "reach_sampled": reaching_success(policy, REACH_TRIALS, task, seed=0),
        "reach_mean": reaching_success(policy, REACH_TRIALS, task, seed=0, actions="mean"),
        "oracle": {},
    }
    for name in ANTMAZES:
        policy = reference_policy(
            "oracle", name, 0, weights, ant_lookahead=0.0, ant_actions="sampled"
        )
        result = evaluate(policy, name, 10, seed=0)
        row["oracle"][name] = {
            "success": result.success,
            "success_per_pair": result.success_per_pair,
            "mean_length_per_pair": result.mean_length_per_pair,
            "horizon": result.horizon,
        }
    return row


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, required=True, help="the `ant-policy train` run dir")
    parser.add_argument("--record", type=Path, required=True, help="JSON record to add a row to")
    parser.add_argument(
        "--weights-dir", type=Path, help="where the exported weights go (default: beside R)"
    )
    args = parser.parse_args()
    run = args.run.resolve()
    if not (run / "config.json").exists():
        parser.error(f"--run {run} has no config.json: not an `ant-policy train` run dir")
    model_file = LEARNERS[run_config(run).sac].model_file
    if not (run / model_file).exists():
        parser.error(f"--run {run} has no {model_file}: not an `ant-policy train` run dir")
    config = json.loads((run / "config.json").read_text())
    record_path = args.record.resolve()
    rows = []
    if record_path.exists():
        before = json.loads(record_path.read_text())
        if before.get("run_config") != config:
            parser.error(f"--record {record_path} holds another run's rows; use another record")
        rows = before["rows"]
    out_dir = (args.weights_dir or record_path.parent).resolve()
    if out_dir == run:
        parser.error(f"--weights-dir {out_dir} is the run dir; write the weights elsewhere")
    exported = export_run_actor(run, out_dir / "ant_policy_{env_steps}.pt")
    steps, weights = exported["env_steps"], Path(exported["weights"])
    # where the weights are from the record's folder (ship_walker finds them that way)
    where = os.path.relpath(weights, record_path.parent)
    row = {"env_steps": steps, "weights": where, **measure(weights)}
    rows = [r for r in rows if r["env_steps"] != steps] + [row]
    rows.sort(key=lambda r: r["env_steps"])
    atomic_write_json(
        record_path,
        {
            "about": "a walker run's actors against issue 11's bars",
            "command": f"python -m experiments.ant_walker --run {run} --record R",
            "run_config": config,
            "rows": rows,
        },
    )
    oracle = {k.removeprefix("antmaze-"): v["success"] for k, v in row["oracle"].items()}
    lengths = statistics.median(row["oracle"]["antmaze-umaze"]["mean_length_per_pair"].values())
    print(
        f"{steps} env steps: reach {row['reach_sampled']['success']:.3f} sampled "
        f"(median {row['reach_sampled']['median_steps']} steps), "
        f"{row['reach_mean']['success']:.3f} mean action; oracle "
        + ", ".join(f"{k} {v:.2f}" for k, v in oracle.items())
        + f" (umaze median episode {lengths:.0f} steps)"
    )


if __name__ == "__main__":
    main()
