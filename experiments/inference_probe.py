"""What a trained policy does at inference, on pairs that need stitching and pairs that do not.

    python -m experiments.inference_probe CHECKPOINT [CHECKPOINT ...] [--episodes 50]

CHECKPOINT is a `checkpoint.pt` (a run dir's, a Tune trial's checkpoint folder, or a sweep
child run's `policy/checkpoint.pt` artifact). For each it rolls out the policy

- on the dataset's test pairs (they need stitching: no episode joins them), and
- on *demonstrated* pairs: the first and last cell of each navigation region, which the
  data's own episodes join (a control: a policy that fails these cannot reach goals at all,
  whatever its stitching),

and, for GCReinSL, once per inference-time Q conditioning (`q_condition` raw | clamp | max:
the same weights, only the Q the actor is given changes). It also reports v(s, g) at the
start of the episodes against the range of the training labels. Evaluation seed 1000 (not
the reported protocol's seed 0), so choices made from this probe are not tuned on it.
Results go to experiments/results/inference_probe.json, one entry per checkpoint.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
from pathlib import Path

import numpy as np

from gcrsl.evaluate import evaluate, initial_conditions
from gcrsl.files import atomic_write_json
from gcrsl.mazes import TestPair, get_task
from gcrsl.sim import make_maze_batch
from gcrsl.train import load_trained

RESULT = Path(__file__).resolve().parent / "results" / "inference_probe.json"
EVAL_SEED = 1000
Q_CONDITIONS = ("raw", "clamp", "max")


def demonstrated_pairs(dataset: str) -> list[TestPair]:
    """First -> last cell of each region (distinct cells only): pairs the data joins."""
    pairs = []
    for region in get_task(dataset).regions:
        cells = [*region.starts, *region.goals]
        if cells[0] != cells[-1]:
            pairs.append(TestPair(tuple(cells[0]), tuple(cells[-1])))
    return pairs


def probe(checkpoint: Path, episodes: int, data_dir: str | None, cache: str | None) -> dict:
    model = load_trained(checkpoint, data_dir, cache)
    config = model.config
    task = get_task(config.dataset)
    out: dict = {"checkpoint": str(checkpoint), "algo": config.algo, "config": config.to_dict()}
    modes = Q_CONDITIONS if config.algo.startswith("gcreinsl") else (config.q_condition,)
    for mode in modes:
        model.config = dataclasses.replace(config, q_condition=mode)
        row = {}
        for kind, pairs in (("test", list(task.test_pairs)), ("demonstrated", None)):
            pairs = pairs if pairs is not None else demonstrated_pairs(config.dataset)
            with model.evaluating():
                result = evaluate(
                    model.policy(), config.dataset, episodes, seed=EVAL_SEED, pairs=pairs
                )
            row[kind] = {"success": result.success, "per_pair": result.success_per_pair}
        out[f"q_condition={mode}"] = row
    model.config = config
    if hasattr(model, "predict_q"):  # v(s, g) where the test episodes start
        starts, goals, _ = initial_conditions(task, episodes, EVAL_SEED)
        obs = start_observations(task, starts)
        with model.evaluating():
            v = model.predict_q(model.as_tensor(obs), model.as_tensor(goals.astype(np.float32)))
        v = v.float().cpu().numpy()
        out["v_at_test_starts"] = {"mean": float(v.mean()), "min": float(v.min()),
                                   "max": float(v.max())}  # fmt: skip
        out["label_range"] = [float(model.label_low), float(model.label_high)]
        # per pair, at the start and goal cells' centres: is v informative where it fails?
        for kind, pairs in (("test", list(task.test_pairs)),
                            ("demonstrated", demonstrated_pairs(config.dataset))):  # fmt: skip
            out[f"v_per_pair_{kind}"] = _v_per_pair(model, task, pairs)
    return out


def start_observations(task, xy: np.ndarray) -> np.ndarray:
    """(n, D) float32: the robot at rest at xy (n, 2) metres, as an episode starts (the
    point: (x, y, 0, 0); the ant: its reset pose there)."""
    sims = make_maze_batch(task, len(xy))
    sims.reset(np.arange(len(xy)), xy)
    obs = sims.obs.astype(np.float32)
    sims.close()
    return obs


def _v_per_pair(model, task, pairs: list[TestPair]) -> dict[str, float]:
    """v(s, g) with s = the pair's start cell centre (zero velocity), g = its goal cell
    centre, one number per pair."""
    starts = task.cell_to_xy(np.array([p.start for p in pairs]))
    goals = task.cell_to_xy(np.array([p.goal for p in pairs])).astype(np.float32)
    obs = start_observations(task, starts)
    with model.evaluating():
        v = model.predict_q(model.as_tensor(obs), model.as_tensor(goals))
    return {
        p.label: round(float(x), 3) for p, x in zip(pairs, v.float().cpu().numpy(), strict=True)
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("checkpoints", nargs="+", type=Path)
    parser.add_argument("--episodes", type=int, default=50, help="episodes per pair")
    parser.add_argument("--data-dir", help="datasets (default $GCRSL_DATA_DIR)")
    parser.add_argument("--cache-dir", help="label cache (default $GCRSL_CACHE_DIR)")
    parser.add_argument("--name", action="append", help="a name per checkpoint, in order")
    args = parser.parse_args()
    names = args.name or [str(c) for c in args.checkpoints]
    previous = json.loads(RESULT.read_text()) if RESULT.exists() else {}
    for name, checkpoint in zip(names, args.checkpoints, strict=True):
        row = probe(checkpoint, args.episodes, args.data_dir, args.cache_dir)
        previous[name] = row
        summary = {k: {kind: round(v[kind]["success"], 3) for kind in v} for k, v in row.items()
                   if k.startswith("q_condition")}  # fmt: skip
        print(name, json.dumps(summary), row.get("v_at_test_starts"), row.get("label_range"))
        atomic_write_json(RESULT, previous)
    print(f"wrote {RESULT}")


if __name__ == "__main__":
    main()
