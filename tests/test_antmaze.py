"""The shipped ant policy and the antmaze data it collects, end to end on short runs.

The full-size figures (200 reaching trials, the oracle on every test pair, 10^6-transition
collections) are experiments; docs/datasets.md has them with their commands.
"""

import hashlib
import json

import numpy as np

from gcrsl.ant.policy import SHIPPED_WEIGHTS, AntPolicy, reaching_success, shipped_record
from gcrsl.collect import collect
from gcrsl.control import ANT_LOOKAHEAD, ANT_ORACLE_ACTIONS
from gcrsl.datasets import load_dataset
from gcrsl.mazes import SUCCESS_RADIUS, get_task


def _digest(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_the_shipped_weights_reach_targets_4_m_away():
    """40 fresh trials (a seed no run chose from): the 200-trial figure is 0.945."""
    result = reaching_success(AntPolicy.load(), trials=40, seed=12345)
    assert result["success"] >= 0.8, result
    assert result["fell"] <= 0.15, result


def test_the_shipped_record_has_the_command_seed_and_curve():
    record = shipped_record()
    seed = record["config"]["seed"]
    assert "gcrsl ant-policy train" in record["command"] and f"--seed {seed} " in record["command"]
    assert record["final"]["wall_s"] <= 90 * 60  # the training budget, as it ran
    curve = record["curve"]
    steps = [point["env_steps"] for point in curve]
    assert steps == sorted(steps) and steps[-1] == record["config"]["steps"]
    assert curve[-1]["success"] == record["final"]["success"]
    assert record["shipped"]["reach_sampled"]["trials"] == 200
    # the path rule and the actions the oracle's figures were measured with are the defaults
    assert record["shipped"]["lookahead"] == ANT_LOOKAHEAD
    assert record["shipped"]["oracle_actions"] == ANT_ORACLE_ACTIONS


def test_antmaze_collection_with_the_shipped_policy_is_byte_reproducible(tmp_path):
    a = collect("antmaze-umaze", 1500, seed=3, out=tmp_path / "a.parquet", progress=False)
    b = collect("antmaze-umaze", 1500, seed=3, out=tmp_path / "b.parquet", progress=False)
    assert _digest(a) == _digest(b)
    data = load_dataset(a)
    assert (data.obs_dim, data.action_dim) == (29, 8) and len(data) >= 1500
    controller = data.metadata["parameters"]["controller"]
    assert controller["ant_policy_sha256"] == _digest(SHIPPED_WEIGHTS)
    assert controller["lookahead"] == ANT_LOOKAHEAD
    # the policy walks: most episodes end at their goal (terminal), within 0.45 m of it
    task = get_task("antmaze-umaze")
    ends = data.episode_ends - 1
    reached = data.terminals[ends]
    assert reached.mean() >= 0.8
    gap = np.linalg.norm(data.next_observations[ends, :2] - data.desired_goals[ends], axis=1)
    assert (gap[reached] <= SUCCESS_RADIUS + 1e-6).all()
    assert task.robot == "ant" and json.dumps(data.metadata)  # the record is plain JSON
