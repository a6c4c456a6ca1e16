"""The goal-reaching ant policy: its training env, SAC training with resume, the exported
actor, and the command line. Tiny budgets: these check the machinery, not the walking (the
shipped weights' success is measured by `gcrsl ant-policy evaluate`, docs/datasets.md)."""

import json
import subprocess
import sys

import numpy as np
import pytest
import torch

pytest.importorskip("stable_baselines3")  # the [ant] extra; setup.sh installs it

from gcrsl.ant.policy import AntPolicy, policy_input, reaching_success
from gcrsl.ant.training import (
    ARENA_KEEP,
    LEARNERS,
    AntReachingVecEnv,
    AntTrainingConfig,
    export_actor,
    next_targets,
    train_ant_policy,
)

TINY = {"learning_starts": 100, "save_every": 150, "eval_trials": 2, "buffer_size": 1000,
        "hidden": 32, "sac": "sb3"}  # fmt: skip


def test_the_training_env_rewards_progress_and_resets_fallen_ants():
    env = AntReachingVecEnv(3, seed=0)
    obs = env.reset()
    assert obs.shape == (3, 29) and obs.dtype == np.float32
    np.testing.assert_allclose(  # the target vector, turned into the heading frame
        np.linalg.norm(obs[:, 27:], axis=1),
        np.linalg.norm(env.targets - env.sims.obs[:, :2], axis=1),
        rtol=1e-6,
    )
    before = env.distance.copy()
    _, reward, done, _ = env.step(np.zeros((3, 8)))
    # no torques: 10 per metre of progress, and 0.5 for still standing
    np.testing.assert_allclose(reward, 10 * (before - env.distance) + 0.5, rtol=1e-5, atol=1e-6)
    env.sims.datas[1].qpos[2] = 3.0  # the torso 3 m up: out of the healthy range
    _, _, done, infos = env.step(np.zeros((3, 8)))
    assert done[1] and not infos[1]["TimeLimit.truncated"]
    assert infos[1]["terminal_observation"].shape == (29,)
    assert env.steps[1] == 0  # started again
    env.close()


def test_the_reward_weights_are_config_keys():
    """A run's reward comes from its config (and its record); a bad weight is refused."""
    weights = {"progress_reward": 30.0, "healthy_reward": 0.1, "ctrl_cost": 0.0}
    env = AntReachingVecEnv(2, seed=0, reward=AntTrainingConfig(**weights))
    env.reset()
    before = env.distance.copy()
    _, reward, _, _ = env.step(np.full((2, 8), 0.5))
    np.testing.assert_allclose(reward, 30 * (before - env.distance) + 0.1, rtol=1e-5, atol=1e-6)
    env.close()
    with pytest.raises(ValueError, match=r"healthy_reward must be >= 0, got -1\.0"):
        AntTrainingConfig(healthy_reward=-1.0).validate()
    proc = subprocess.run(
        [sys.executable, "-m", "gcrsl.cli", "ant-policy", "train", "--out", "x",
         "--reach-bonus", "-2"],
        capture_output=True, text=True,
    )  # fmt: skip
    assert proc.returncode == 2 and "--reach-bonus: must be >= 0, got -2.0" in proc.stderr


def test_training_targets_stay_inside_the_arena():
    rng = np.random.default_rng(0)
    xy = rng.uniform(-ARENA_KEEP, ARENA_KEEP, size=(2000, 2))
    targets = next_targets(xy, rng)
    assert np.all(np.linalg.norm(targets, axis=1) <= ARENA_KEEP + 1e-9)


def test_the_exported_actor_is_sacs_deterministic_action():
    from stable_baselines3 import SAC

    env = AntReachingVecEnv(2, seed=0)
    model = SAC("MlpPolicy", env, learning_starts=0, policy_kwargs={"net_arch": [256, 256]},
                seed=0, device="cpu")  # fmt: skip
    obs = env.reset()
    expected, _ = model.predict(obs, deterministic=True)
    policy = export_actor(model)
    got = policy.act(env.sims.obs, env.targets)
    np.testing.assert_allclose(got, expected, atol=1e-5)
    env.close()


@pytest.mark.parametrize("sac", ["sb3", "gcrsl"])
def test_training_resumes_where_it_stopped_and_refuses_another_config(tmp_path, sac):
    out = tmp_path / "run"
    tiny = {**TINY, "sac": sac}
    first = train_ant_policy(out, AntTrainingConfig(steps=300, **tiny), progress=False)
    # 4 ants: env steps come in fours; a checkpoint and a curve point every 150
    assert [p["env_steps"] for p in first["curve"]] == [152, 300]
    learner = LEARNERS[sac]
    assert (out / learner.model_file).exists() and (out / learner.buffer_file).exists()
    # the actor of a run's latest checkpoint, as `gcrsl ant-policy export` writes it
    cmd = [sys.executable, "-m", "gcrsl.cli", "ant-policy", "export", "--out", str(out),
           "--to", str(tmp_path / "w{env_steps}.pt"), "--json"]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert json.loads(proc.stdout)["env_steps"] == 300
    assert json.loads(proc.stdout)["weights"] == str(tmp_path / "w300.pt")
    exported, final = AntPolicy.load(tmp_path / "w300.pt"), AntPolicy.load(out / "ant_policy.pt")
    for a, b in zip(exported.state_dict().values(), final.state_dict().values(), strict=True):
        assert torch.equal(a, b)
    cmd[cmd.index("--to") + 1] = str(out / "ant_policy.pt")
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 2 and "is inside the run dir" in proc.stderr
    cmd[cmd.index("--to") + 1] = str(tmp_path / "w.json")
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 2 and "must be a .pt file" in proc.stderr
    more = train_ant_policy(out, AntTrainingConfig(steps=450, **tiny), progress=False)
    assert [p["env_steps"] for p in more["curve"]] == [152, 300, 452]
    if sac == "gcrsl":  # the resumed run kept its buffer and its update count
        from gcrsl.ant.sac import load_checkpoint

        assert load_checkpoint(out / "replay.pt")["count"] == 452
        # 4 updates per vectorised step once past learning_starts (100): steps 104 ... 452
        assert load_checkpoint(out / "sac.pt")["sac"]["updates"] == 4 * ((452 - 104) // 4 + 1)
    assert more["curve"][:2] == first["curve"]  # resumed: the first two points kept
    walls = [p["wall_s"] for p in more["curve"]]
    assert walls == sorted(walls)  # the clock goes on across the resume
    assert set(more["curve"][-1]["training"]) == {"reached", "fell", "timed_out"}
    assert more["command"].startswith(f"gcrsl ant-policy train --out {out} --steps 450")
    policy = AntPolicy.load(out / "ant_policy.pt")
    assert isinstance(policy.net[0], torch.nn.Linear) and policy.net[0].out_features == 32
    other = "sb3" if sac == "gcrsl" else "gcrsl"
    with pytest.raises(ValueError, match=f"holds a run of sac {sac}: resume it with --sac {sac}"):
        train_ant_policy(
            out, AntTrainingConfig(steps=450, **{**tiny, "sac": other}), progress=False
        )
    with pytest.raises(ValueError, match="holds a run with another envs; use another --out"):
        train_ant_policy(out, AntTrainingConfig(steps=450, **{**tiny, "envs": 2}), progress=False)
    # flushing subnormals is a speed knob: a rerun may turn it off
    off = AntTrainingConfig(steps=450, flush_denormal=False, **tiny)
    assert train_ant_policy(out, off, progress=False)["config"]["flush_denormal"] is False


def test_a_buffer_saved_without_its_model_is_rolled_back_on_resume(tmp_path, capsys):
    """A crash between the buffer's write and the model's leaves a buffer one chunk ahead:
    the resumed run drops the transitions its model has not seen, then goes on."""
    import shutil

    from gcrsl.ant.sac import load_checkpoint

    tiny = {**TINY, "sac": "gcrsl"}
    done, crashed = tmp_path / "done", tmp_path / "crashed"
    train_ant_policy(done, AntTrainingConfig(steps=300, **tiny), progress=False)
    shutil.copytree(done, crashed)
    train_ant_policy(done, AntTrainingConfig(steps=450, **tiny), progress=False)
    shutil.copy(done / "replay.pt", crashed / "replay.pt")  # the buffer at 452, the model at 300
    assert load_checkpoint(crashed / "replay.pt")["env_steps"] == 452
    train_ant_policy(crashed, AntTrainingConfig(steps=450, **tiny), progress=True)
    printed = capsys.readouterr().out
    assert "was saved 152 env steps after sac.pt; dropped those transitions" in printed
    resumed, ahead = load_checkpoint(crashed / "replay.pt"), load_checkpoint(done / "replay.pt")
    assert resumed["count"] == resumed["env_steps"] == 452  # not 604
    for key, value in resumed["data"].items():  # the first 300 kept, the last 152 redone
        assert torch.equal(value[:300], ahead["data"][key][:300]), key


def test_a_records_command_line_parses_back_to_its_config():
    from gcrsl.ant.training import command_line
    from gcrsl.cli import build_parser

    paths = {"targets": "paths", "path_lookahead": 1.5, "init_from": "/tmp/parent"}
    for flush, extra in ((True, {}), (False, paths)):
        config = AntTrainingConfig(steps=450, flush_denormal=flush, lr=3e-4, **TINY, **extra)
        argv = command_line("/tmp/run", config).split()[1:]  # without `gcrsl`
        args = build_parser().parse_args(argv)
        parsed = {k: getattr(args, k) for k in vars(config) if hasattr(args, k)}
        assert parsed == {k: v for k, v in vars(config).items() if k != "lr"}
    with pytest.raises(ValueError, match="flush_denormal must be true or false, got 1"):
        AntTrainingConfig(flush_denormal=1).validate()


def test_cli_evaluates_weights_and_refuses_missing_ones(tmp_path):
    weights = AntPolicy().save(tmp_path / "w.pt")
    cmd = [sys.executable, "-m", "gcrsl.cli", "ant-policy", "evaluate", "--weights", str(weights),
           "--trials", "3", "--steps", "4", "--json"]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["trials"] == 3 and result["success"] == 0.0 and result["median_steps"] is None
    cmd[cmd.index("--weights") + 1] = str(tmp_path / "none.pt")
    proc = subprocess.run(cmd, capture_output=True, text=True)
    assert proc.returncode == 2
    assert proc.stderr.strip() == f"gcrsl: error: no ant policy weights at {tmp_path / 'none.pt'}"


def test_reaching_counts_a_target_reached_when_the_ant_starts_on_it():
    """A policy is judged by distance to the target: a target under the ant is reached at
    the first step, whatever the torques."""
    from gcrsl.ant.policy import ReachingTask

    result = reaching_success(AntPolicy(), 4, ReachingTask(distance=(0.1, 0.1), steps=3))
    assert result["success"] == 1.0 and result["median_steps"] == 1.0
    assert policy_input(np.zeros((1, 29)), np.ones((1, 2))).shape == (1, 29)


def test_a_reached_target_pays_the_bonus_and_is_replaced_and_time_runs_out():
    from gcrsl.ant.training import EPISODE_STEPS

    env = AntReachingVecEnv(2, seed=0)
    env.reset()
    env.targets[0] = env.sims.obs[0, :2]  # under the ant: reached at the next step
    env.distance[0] = 0.0
    old_target = env.targets[0].copy()
    _, reward, done, infos = env.step(np.zeros((2, 8)))
    assert infos[0]["reached"] and not done[0] and reward[0] > 10.0
    assert not np.array_equal(env.targets[0], old_target)
    gap = np.linalg.norm(env.targets[0] - env.sims.obs[0, :2])
    assert 1.0 - 1e-9 <= gap <= 6.0 + 1e-9 and env.distance[0] == pytest.approx(gap)
    env.steps[1] = EPISODE_STEPS - 1
    _, _, done, infos = env.step(np.zeros((2, 8)))
    assert done[1] and infos[1]["TimeLimit.truncated"] and env.steps[1] == 0
    env.close()


def test_an_ant_on_its_back_has_fallen():
    from gcrsl.ant.policy import ARENA, fallen, uprightness
    from gcrsl.sim import AntMazeBatch

    sims = AntMazeBatch(ARENA, 2)
    sims.reset(np.arange(2), np.zeros((2, 2)))
    standing = sims.obs.copy()
    assert uprightness(standing) == pytest.approx([1.0, 1.0]) and not fallen(standing).any()
    sims.datas[1].qpos[2] = 0.4
    sims.datas[1].qpos[3:7] = (0.0, 1.0, 0.0, 0.0)  # half a turn about x: upside down
    for _ in range(40):  # let it settle on its back, inside the height range
        sims.step(np.zeros((2, 8)))
    assert 0.2 < sims.obs[1, 2] < 1.0 and uprightness(sims.obs[1:])[0] < -0.9
    assert fallen(sims.obs).tolist() == [False, True]
    sims.close()


def test_the_policy_input_does_not_change_when_ant_and_target_turn_together():
    """The input is in the ant's heading frame: two ants walked with the same torques from
    headings 2 rad apart, with targets placed alike about each, see the same input."""
    from gcrsl.ant.policy import ARENA, heading
    from gcrsl.sim import AntMazeBatch

    sims = AntMazeBatch(ARENA, 2)
    sims.reset(np.arange(2), np.zeros((2, 2)), np.array([0.0, 2.0]))
    rng = np.random.default_rng(0)
    for _ in range(30):
        obs = sims.step(rng.uniform(-1, 1, size=(1, 8)).repeat(2, axis=0))
    sims.close()
    turn = np.array([[np.cos(2.0), -np.sin(2.0)], [np.sin(2.0), np.cos(2.0)]])
    targets = np.stack([obs[0, :2] + [3.0, 1.0], obs[1, :2] + turn @ [3.0, 1.0]])
    assert heading(obs)[1] - heading(obs)[0] == pytest.approx(2.0)
    assert not np.allclose(obs[0, 3:], obs[1, 3:], atol=1e-3)  # the world-frame states differ
    x = policy_input(obs, targets)
    np.testing.assert_allclose(x[0], x[1], atol=1e-5)


def test_path_targets_are_the_pursuit_point_and_pay_progress_along_it():
    """targets="paths": each ant walks to the point 1 m ahead on the cell path to a goal in
    another arena cell; the reward is the step's displacement along the direction to that
    point, and reaching the goal pays the bonus and brings a new goal."""
    from gcrsl.ant.policy import ARENA
    from gcrsl.ant.training import next_goals

    config = AntTrainingConfig(targets="paths", path_lookahead=1.0)
    env = AntReachingVecEnv(3, seed=0, reward=config)
    obs = env.reset()
    xy = env.sims.obs[:, :2]
    cells = ARENA.cell_index(ARENA.xy_to_cell(env.goals))
    assert (cells != ARENA.cell_index(ARENA.xy_to_cell(xy))).all()
    # 1 m ahead of the ant's projection onto its path: at most 1 m + the ant's offset away
    gap = np.linalg.norm(env.targets - xy, axis=1)
    assert (gap > 0).all() and (gap <= 1.0 + 2 * np.sqrt(2)).all()
    np.testing.assert_allclose(np.linalg.norm(obs[:, 27:], axis=1), gap, rtol=1e-5)
    before, targets = xy.copy(), env.targets.copy()
    _, reward, _, _ = env.step(np.zeros((3, 8)))
    aim = (targets - before) / np.linalg.norm(targets - before, axis=1, keepdims=True)
    moved = np.einsum("ij,ij->i", env.sims.obs[:, :2] - before, aim)
    np.testing.assert_allclose(reward, 10 * moved + 0.5, rtol=1e-5, atol=1e-6)
    env.goals[0] = env.sims.obs[0, :2]  # under the ant: reached at the next step
    env.planner.reset(np.array([0]), env.goals[:1])
    old_goal = env.goals[0].copy()
    _, reward, done, infos = env.step(np.zeros((3, 8)))
    assert infos[0]["reached"] and not done[0] and reward[0] > 10.0
    assert not np.array_equal(env.goals[0], old_goal)
    env.close()
    rng = np.random.default_rng(0)
    starts = ARENA.cell_to_xy(np.array(ARENA.free_cells))
    goals = next_goals(starts, rng)
    assert (
        ARENA.cell_index(ARENA.xy_to_cell(goals)) != ARENA.cell_index(ARENA.xy_to_cell(starts))
    ).all()
    assert ARENA.walls.ravel()[ARENA.cell_index(ARENA.xy_to_cell(goals))].sum() == 0
    with pytest.raises(ValueError, match="targets must be one of points, paths, got 'lines'"):
        AntTrainingConfig(targets="lines").validate()
    with pytest.raises(ValueError, match=r"path_lookahead must be > 0 metres, got 0\.0"):
        AntTrainingConfig(path_lookahead=0.0).validate()


def test_a_run_starts_from_another_runs_model_and_fills_its_buffer_first(tmp_path):
    parent = tmp_path / "parent"
    train_ant_policy(parent, AntTrainingConfig(steps=152, **TINY), progress=False)
    child = tmp_path / "child"
    # the child's own settings, not the parent's saved ones (buffer 1000, batch 256, seed 0)
    own = {"batch_size": 64, "buffer_size": 800, "lr": 1e-3, "seed": 7}
    config = AntTrainingConfig(steps=100, targets="paths", init_from=str(parent), **{**TINY, **own})
    record = train_ant_policy(child, config, progress=False)
    # its own env steps from 0; the first learning_starts of them only fill the buffer
    assert [p["env_steps"] for p in record["curve"]] == [100]
    from stable_baselines3 import SAC

    model = SAC.load(child / "sac.zip", device="cpu")
    assert (model.batch_size, model.buffer_size, model.seed) == (64, 800, 7)
    assert model.learning_rate == 1e-3 and model.learning_starts == 0  # policy, not random
    model.load_replay_buffer(child / "replay.pkl")
    assert model.replay_buffer.pos == 100 // 4  # a new buffer, filled by this run alone
    a, b = AntPolicy.load(parent / "ant_policy.pt"), AntPolicy.load(child / "ant_policy.pt")
    for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True):
        assert torch.equal(x, y)
    assert record["init_from"]["run"] == str(parent.resolve())
    assert record["init_from"]["env_steps"] == 152
    assert record["init_from"]["command"].startswith(f"gcrsl ant-policy train --out {parent}")
    assert "--init-from" in record["command"] and "--targets paths" in record["command"]
    more = train_ant_policy(
        child, AntTrainingConfig(**{**vars(config), "steps": 200}), progress=False
    )
    assert [p["env_steps"] for p in more["curve"]] == [100, 200]
    c = AntPolicy.load(child / "ant_policy.pt")
    assert any(
        not torch.equal(x, y)
        for x, y in zip(a.state_dict().values(), c.state_dict().values(), strict=True)
    )
    with pytest.raises(
        ValueError, match="its networks have 32 units per layer, this run's hidden is 64"
    ):
        train_ant_policy(
            tmp_path / "c2", AntTrainingConfig(**{**vars(config), "hidden": 64}), progress=False
        )
    with pytest.raises(ValueError, match=r"learning_starts 10: .* at least batch_size \(64\)"):
        train_ant_policy(
            tmp_path / "c4",
            AntTrainingConfig(**{**vars(config), "learning_starts": 10}),
            progress=False,
        )
    assert not (tmp_path / "c4").exists()  # refused before anything is written
    with pytest.raises(ValueError, match=r"init_from .*nowhere: no SAC model \(sac.zip\) there"):
        train_ant_policy(
            tmp_path / "c3",
            AntTrainingConfig(**{**vars(config), "init_from": str(tmp_path / "nowhere")}),
            progress=False,
        )
    # a run dir written before these keys existed resumes as a run with their defaults
    saved = json.loads((parent / "config.json").read_text())
    for key in ("targets", "path_lookahead", "init_from", "sac"):
        saved.pop(key)
    (parent / "config.json").write_text(json.dumps(saved))
    from gcrsl.ant.training import check_run_dir

    check_run_dir(parent, AntTrainingConfig(steps=152, **TINY))
    from gcrsl.ant.training import run_config

    assert run_config(parent).sac == "sb3"  # whatever the default: SB3 ran before --sac


def test_gcrsl_sac_runs_repeat_and_start_from_another_gcrsl_run(tmp_path):
    tiny = {**TINY, "sac": "gcrsl", "batch_size": 64}
    runs = [tmp_path / "a", tmp_path / "b"]
    for run in runs:
        train_ant_policy(run, AntTrainingConfig(steps=152, **tiny), progress=False)
    a, b = (AntPolicy.load(run / "ant_policy.pt") for run in runs)
    for x, y in zip(a.state_dict().values(), b.state_dict().values(), strict=True):
        assert torch.equal(x, y)  # the same seed, the same weights
    child = tmp_path / "child"
    config = AntTrainingConfig(steps=100, init_from=str(runs[0]), **{**tiny, "seed": 7})
    record = train_ant_policy(child, config, progress=False)
    assert record["init_from"]["env_steps"] == 152
    c = AntPolicy.load(child / "ant_policy.pt")
    for x, y in zip(a.state_dict().values(), c.state_dict().values(), strict=True):
        assert torch.equal(x, y)  # 100 env steps of filling: no update yet
    from gcrsl.ant.sac import load_checkpoint

    assert load_checkpoint(child / "replay.pt")["count"] == 100  # its own buffer
    assert load_checkpoint(child / "sac.pt")["sac"]["updates"] == 0
    sb3 = tmp_path / "sb3"
    train_ant_policy(sb3, AntTrainingConfig(steps=152, **TINY), progress=False)
    with pytest.raises(ValueError, match="trained by sac sb3, this run's sac is gcrsl"):
        train_ant_policy(
            tmp_path / "c2", AntTrainingConfig(**{**vars(config), "init_from": str(sb3)}),
            progress=False,
        )  # fmt: skip


def test_the_gcrsl_learner_stores_falls_as_terminal_and_timeouts_as_bootstrapped(tmp_path):
    """TorchLearner's loop, as SB3's off-policy loop: random actions before learning_starts,
    the terminal observation as an ended episode's next_obs, `terminated` only for a fall,
    updates once past learning_starts."""
    from gcrsl.ant.policy import ACTION_DIM, INPUT_DIM

    class Scripted:  # 2 ants; ant 0 falls on step 2, ant 1 times out on step 3
        num_envs = 2

        def __init__(self):
            self.t = 0

        def reset(self):
            return np.zeros((2, INPUT_DIM), np.float32)

        def step(self, actions):
            self.t += 1
            obs = np.full((2, INPUT_DIM), self.t, np.float32)  # after a done: the new start
            done = np.array([self.t == 2, self.t == 3])
            infos = [{}, {}]
            for i in np.flatnonzero(done):
                infos[i] = {"terminal_observation": np.full(INPUT_DIM, -self.t, np.float32),
                            "TimeLimit.truncated": bool(i == 1)}  # fmt: skip
            return obs, np.array([self.t, 10 * self.t], np.float32), done, infos

    config = AntTrainingConfig(sac="gcrsl", envs=2, hidden=8, learning_starts=4, batch_size=2,
                               gradient_steps=1, buffer_size=16)  # fmt: skip
    learner = LEARNERS["gcrsl"](Scripted(), config, tmp_path)
    learner.learn(8, update=True)
    data = {k: v[:8] for k, v in learner.buffer.data.items()}
    assert learner.buffer.count == 8 and learner.env_steps == 8
    assert data["obs"][:, 0].tolist() == [0, 0, 1, 1, 2, 2, 3, 3]
    assert data["rewards"].tolist() == [1, 10, 2, 20, 3, 30, 4, 40]
    assert data["next_obs"][:, 0].tolist() == [1, 1, -2, 2, 3, -3, 4, 4]
    assert data["terminated"].tolist() == [0, 0, 1, 0, 0, 0, 0, 0]  # the fall, not the timeout
    random = np.random.default_rng([2, config.seed]).uniform(-1, 1, size=(4, ACTION_DIM))
    np.testing.assert_allclose(data["actions"][:4].numpy(), random, atol=1e-7)  # steps 1-2
    assert learner.sac.updates == 2  # after env steps 6 and 8, past learning_starts 4


def test_the_old_module_names_are_the_moved_modules():
    """gcrsl.ant_policy, gcrsl.ant_training and gcrsl.sac stay importable for one release,
    as the very modules of gcrsl.ant (so a pickled `gcrsl.ant_policy.AntPolicy` resolves)."""
    import pickle

    import gcrsl.ant.policy
    import gcrsl.ant.sac
    import gcrsl.ant.training
    import gcrsl.ant_policy
    import gcrsl.ant_training
    import gcrsl.sac

    assert gcrsl.ant_policy is gcrsl.ant.policy and gcrsl.sac is gcrsl.ant.sac
    assert gcrsl.ant_training is gcrsl.ant.training
    assert pickle.loads(b"cgcrsl.ant_policy\nAntPolicy\n.") is AntPolicy
