import itertools

import numpy as np
import pytest

from gcrsl.datasets import COLLECTABLE
from gcrsl.evaluate import evaluate, reference_policy
from gcrsl.mazes import get_task


@pytest.mark.parametrize("name", COLLECTABLE)
def test_oracle_solves_every_dataset(name):
    result = evaluate(reference_policy("oracle", name), name, episodes_per_pair=10, seed=0)
    assert result.success >= 0.95, result.success_per_pair
    assert set(result.success_per_pair) == {p.label for p in get_task(name).test_pairs}
    assert max(result.episode_lengths) <= get_task(name).horizon


@pytest.mark.parametrize("name", COLLECTABLE)
def test_random_policy_scores_about_zero(name):
    result = evaluate(reference_policy("random", name, seed=0), name, episodes_per_pair=10)
    assert result.success <= 0.1, result.success_per_pair


def test_same_seed_same_result_and_noise_depends_on_seed():
    a = evaluate(reference_policy("oracle", "pointmaze-umaze"), "pointmaze-umaze", 4, seed=1)
    b = evaluate(reference_policy("oracle", "pointmaze-umaze"), "pointmaze-umaze", 4, seed=1)
    c = evaluate(reference_policy("oracle", "pointmaze-umaze"), "pointmaze-umaze", 4, seed=2)
    assert a.episode_lengths == b.episode_lengths
    assert a.episode_lengths != c.episode_lengths


class CountingPolicy:
    def __init__(self):
        self.calls = []
        self.resets = []

    def reset(self, n):
        self.resets.append(n)

    def __call__(self, observations, goals):
        self.calls.append((observations.shape, goals.shape))
        return np.zeros((len(observations), 2))


def test_policy_is_called_once_per_step_for_the_whole_batch():
    policy = CountingPolicy()
    result = evaluate(policy, "pointmaze-medium", episodes_per_pair=3, horizon=50)
    n = 6 * 3
    assert policy.resets == [n]
    assert policy.calls == [((n, 4), (n, 2))] * 50
    assert result.success == 0.0 and result.episode_lengths == [50] * n


def test_start_and_goal_noise_stays_in_the_pair_cells():
    from gcrsl.evaluate import initial_conditions

    task = get_task("pointmaze-large")
    starts, goals, pairs = initial_conditions(task, 10, seed=0)
    for s, g, p in zip(starts, goals, pairs, strict=True):
        assert tuple(task.xy_to_cell(s)) == task.test_pairs[p].start
        assert tuple(task.xy_to_cell(g)) == task.test_pairs[p].goal


def test_bad_arguments_are_rejected():
    with pytest.raises(ValueError, match="episodes per pair must be > 0"):
        evaluate(CountingPolicy(), "pointmaze-umaze", episodes_per_pair=0)
    with pytest.raises(ValueError, match="cannot evaluate on 'pointmaze-huge'"):
        evaluate(CountingPolicy(), "pointmaze-huge")
    with pytest.raises(ValueError, match="unknown policy 'greedy'; choose one of oracle, random"):
        reference_policy("greedy", "pointmaze-umaze")


def test_ant_evaluation_runs_its_horizon_with_8_torques():
    result = evaluate(reference_policy("random", "antmaze-umaze"), "antmaze-umaze", 1)
    assert result.horizon == 700 and result.success == 0.0
    assert set(result.episode_lengths) == {700}
    with pytest.raises(ValueError, match=r"need \(2, 8\)"):
        evaluate(reference_policy("random", "pointmaze-umaze"), "antmaze-umaze", 1)


def test_the_ant_oracle_acts_with_its_mean_action_unless_told_to_sample():
    """The oracle is the collection controller without noise: the ant's mean action, so the
    policy's seed changes nothing; sampled actions (as when collecting) follow the seed."""
    assert reference_policy("oracle", "antmaze-umaze").ant_actions == "mean"
    first_action = {}
    for actions, seed in itertools.product(("mean", "sampled"), (0, 1)):
        policy = reference_policy("oracle", "antmaze-umaze", seed, ant_actions=actions)
        obs = np.zeros((1, 29))
        obs[0, 2], obs[0, 3] = 0.55, 1.0  # standing, upright, at the origin
        first_action[(actions, seed)] = policy(obs, np.array([[4.0, 0.0]]))
    assert np.array_equal(first_action[("mean", 0)], first_action[("mean", 1)])
    assert not np.array_equal(first_action[("sampled", 0)], first_action[("sampled", 1)])
    assert not np.array_equal(first_action[("mean", 0)], first_action[("sampled", 0)])
    with pytest.raises(ValueError, match="ant_actions must be one of sampled, mean, got 'best'"):
        reference_policy("oracle", "antmaze-umaze", ant_actions="best")
