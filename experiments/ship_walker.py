"""Ship a finished walker: its weights and record into gcrsl/assets, with the measured figures.

    python -m experiments.ship_walker --run RUN_DIR --walker-record R.json \
        --oracle-record O.json --status "..." [--source experiments/results/...]

- RUN_DIR: a finished `gcrsl ant-policy train` run (its ant_policy.pt and ant_policy.json);
- R: the `experiments.ant_walker` record with a row at the run's final env steps, whose
  exported weights are the same bytes (its reaching figures go in the record);
- O: the `experiments.ant_oracle` record of those weights (the oracle on the test pairs at
  the lookahead chosen on the selection pairs, acting as that record says).
The random policy is measured here (`gcrsl evaluate antmaze-* --policy random`, 10 episodes
per pair). gcrsl/assets/ant_policy.json is the run's record plus `shipped`: the figures,
the lookahead and the oracle's actions, the status line and where the evidence is.
gcrsl.control.ANT_LOOKAHEAD and ANT_ORACLE_ACTIONS must be set to them by hand
(tests/test_antmaze.py checks that they agree). Both files
are written atomically.
"""

from __future__ import annotations

import argparse
import hashlib
import json
from pathlib import Path

from experiments.ant_walker import ANTMAZES
from gcrsl.ant.policy import ASSETS
from gcrsl.evaluate import evaluate, reference_policy
from gcrsl.files import atomic_write, atomic_write_json


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--run", type=Path, required=True, help="finished ant-policy run dir")
    parser.add_argument("--walker-record", type=Path, required=True, help="ant_walker record")
    parser.add_argument("--oracle-record", type=Path, required=True, help="ant_oracle record")
    parser.add_argument("--status", required=True, help="one line: what the walker meets")
    parser.add_argument("--source", default="", help="where the evidence is (repo path)")
    args = parser.parse_args()
    weights, record_path = args.run / "ant_policy.pt", args.run / "ant_policy.json"
    if not (weights.is_file() and record_path.is_file()):
        parser.error(f"--run {args.run}: no ant_policy.pt and .json; is the run finished?")
    record = json.loads(record_path.read_text())
    steps = record["config"]["steps"]
    rows = {r["env_steps"]: r for r in json.loads(args.walker_record.read_text())["rows"]}
    if steps not in rows:
        parser.error(f"--walker-record {args.walker_record}: no row at {steps} env steps")
    row = rows[steps]
    measured = args.walker_record.parent / row["weights"]
    if _sha256(measured) != _sha256(weights):
        parser.error(f"--walker-record measured {measured}, not the bytes of {weights}")
    oracle = json.loads(args.oracle_record.read_text())
    if oracle["weights"] != measured.name:
        parser.error(f"--oracle-record measured {oracle['weights']}, not {measured.name}")
    lookahead = oracle["chosen_lookahead"]
    (chosen,) = [r for r in oracle["rows"] if r["lookahead"] == lookahead]
    keep = ("success", "median_steps", "fell", "trials")
    record["shipped"] = {
        "status": args.status,
        "source": args.source,
        "lookahead": lookahead,
        "oracle_actions": oracle.get("actions", "sampled"),  # records before it: sampled
        "reach_sampled": {k: row["reach_sampled"][k] for k in keep},
        "reach_mean": {k: row["reach_mean"][k] for k in keep},
        "oracle": {name: chosen["test"][name]["success"] for name in ANTMAZES},
        "random": {
            name: evaluate(reference_policy("random", name, 0), name, 10, seed=0).success
            for name in ANTMAZES
        },
    }
    atomic_write(ASSETS / "ant_policy.pt", weights.read_bytes())
    atomic_write_json(ASSETS / "ant_policy.json", record)
    print(f"shipped {weights} ({steps} env steps, lookahead {lookahead:g} m): {record['shipped']}")


if __name__ == "__main__":
    main()
