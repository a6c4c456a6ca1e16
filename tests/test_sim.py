import numpy as np

from gcrsl.mazes import get_task
from gcrsl.sim import AntMazeBatch, PointMazeBatch, make_ant_maze_env, make_point_maze_env


def test_batch_step_reproduces_gymnasium_env_exactly():
    task = get_task("pointmaze-medium")
    env = make_point_maze_env(task)
    obs, _ = env.reset(seed=3)
    batch = PointMazeBatch(task, 2)
    batch.reset(np.array([0, 1]), np.stack([obs["observation"][:2]] * 2))
    rng = np.random.default_rng(0)
    for _ in range(2000):
        action = rng.normal(size=2) * 1.5  # out-of-range actions get clipped by both
        obs, *_ = env.step(action)
        out = batch.step(np.stack([action, np.zeros(2)]), active=np.array([True, False]))
        np.testing.assert_array_equal(out[0], obs["observation"])
    assert np.array_equal(batch.obs[1, 2:], [0.0, 0.0])  # the inactive slot never moved
    env.close()
    batch.close()


def test_ant_batch_step_reproduces_gymnasium_ant_maze_exactly():
    task = get_task("antmaze-umaze")
    env = make_ant_maze_env(task)
    obs, _ = env.reset(seed=3)
    start = env.unwrapped.ant_env.data.qpos[:2].copy()
    batch = AntMazeBatch(task, 2)
    batch.reset(np.array([0, 1]), np.stack([start, start]))
    np.testing.assert_array_equal(batch.obs[0, 2:], obs["observation"])
    assert batch.obs.shape == (2, task.obs_dim)
    rng = np.random.default_rng(0)
    for _ in range(300):
        action = rng.normal(size=8) * 1.5  # beyond the ctrlrange: clamped by both
        obs, *_ = env.step(action)
        out = batch.step(np.stack([action, np.zeros(8)]), active=np.array([True, False]))
        np.testing.assert_array_equal(out[0, 2:], obs["observation"])
        np.testing.assert_array_equal(out[0, :2], obs["achieved_goal"])
    assert np.array_equal(batch.obs[1, :2], start)  # the inactive slot never moved
    env.close()
    batch.close()
