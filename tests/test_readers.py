"""A user's D4RL hdf5 files and Minari dataset directories, in exactly those layouts, load
into the dataset schema and into training; each bad file gets its one-line error."""

import json
import subprocess
import sys

import h5py
import numpy as np
import pytest

from gcrsl.d4rl import offset
from gcrsl.datasets import DatasetError, load_dataset
from gcrsl.mazes import get_task
from gcrsl.readers import dataset_name, imported_dataset, read_dataset

RNG = np.random.default_rng(0)


def d4rl_arrays(episodes=(6, 5)) -> dict[str, np.ndarray]:
    """D4RL's flat layout: episodes end at a `timeouts` row; xy inside D4RL's umaze."""
    n = sum(episodes)
    obs = RNG.normal(size=(n, 29)).astype(np.float32)
    obs[:, :2] = RNG.uniform(0, 8, size=(n, 2))
    timeouts = np.zeros(n, dtype=bool)
    timeouts[np.cumsum(episodes) - 1] = True
    rewards = (RNG.uniform(size=n) < 0.3).astype(np.float32)
    return {
        "observations": obs,
        "actions": RNG.uniform(-1, 1, size=(n, 8)).astype(np.float32),
        "rewards": rewards,
        "terminals": rewards > 0,
        "timeouts": timeouts,
        "infos/goal": np.repeat(RNG.uniform(0, 8, size=(len(episodes), 2)), episodes, 0),
        "infos/qpos": RNG.normal(size=(n, 15)),  # D4RL's extra fields: read past
    }


def write_d4rl(path, arrays):
    with h5py.File(path, "w") as f:
        for key, value in arrays.items():
            f[key] = value
    return path


def minari_episode(t: int) -> dict[str, np.ndarray]:
    term = np.zeros(t, dtype=bool)
    term[-1] = True
    return {
        "observations/observation": RNG.normal(size=(t + 1, 27)),
        "observations/achieved_goal": RNG.uniform(-4, 4, size=(t + 1, 2)),
        "observations/desired_goal": np.repeat(RNG.uniform(-4, 4, size=(1, 2)), t + 1, 0),
        "actions": RNG.uniform(-1, 1, size=(t, 8)),
        "rewards": term.astype(np.float64),
        "terminations": term,
        "truncations": np.zeros(t, dtype=bool),
        "infos/success": term,
    }


def write_minari(root, episodes, dataset_id="D4RL/antmaze/medium-diverse-v1"):
    data = root / "data"
    data.mkdir(parents=True)
    (data / "metadata.json").write_text(json.dumps({"dataset_id": dataset_id}))
    with h5py.File(data / "main_data.hdf5", "w") as f:
        for i, episode in enumerate(episodes):
            group = f.create_group(f"episode_{i}")
            for key, value in episode.items():
                group[key] = value
    return root


def test_d4rl_file_loads_in_our_frame(tmp_path):
    arrays = d4rl_arrays()
    path = write_d4rl(tmp_path / "antmaze-umaze-v2.hdf5", arrays)
    data = read_dataset(path)
    assert data.name == "antmaze-v2-umaze"
    # each episode loses its last row, which has no next observation
    assert list(data.episode_lengths) == [5, 4] and len(data) == 9
    kept = np.r_[0:5, 6:10]
    shift = offset(get_task("antmaze-v2-umaze"))
    np.testing.assert_allclose(data.observations[:, :2], arrays["observations"][kept, :2] + shift)
    np.testing.assert_allclose(data.observations[:, 2:], arrays["observations"][kept, 2:])
    np.testing.assert_allclose(data.next_observations[:, 2:], arrays["observations"][kept + 1, 2:])
    np.testing.assert_allclose(data.desired_goals, arrays["infos/goal"][kept] + shift, rtol=1e-6)
    np.testing.assert_array_equal(data.rewards, arrays["rewards"][kept])
    assert not data.terminals.any()  # D4RL's terminals are its rewards; no episode ends there


def test_minari_dir_loads_as_its_maze(tmp_path):
    episodes = [minari_episode(4), minari_episode(3)]
    root = write_minari(tmp_path / "medium-diverse-v1", episodes)
    data = read_dataset(root)
    assert data.name == "antmaze-medium" and list(data.episode_lengths) == [4, 3]
    first = episodes[0]
    full = np.concatenate(
        [first["observations/achieved_goal"], first["observations/observation"]], 1
    )
    np.testing.assert_allclose(data.observations[:4], full[:4], rtol=1e-6)
    np.testing.assert_allclose(data.next_observations[:4], full[1:], rtol=1e-6)
    assert list(data.terminals) == [False, False, False, True, False, False, True]


def test_imported_file_is_written_once_and_loads_like_ours(tmp_path):
    path = write_d4rl(tmp_path / "antmaze-large-diverse-v2.hdf5", d4rl_arrays())
    out, data = imported_dataset(path, "antmaze-v2-large-diverse", tmp_path / "data")
    assert out.parent == tmp_path / "data" / "imported" and out.suffix == ".parquet"
    again, _ = imported_dataset(path, "antmaze-v2-large-diverse", tmp_path / "data")
    assert again == out and load_dataset(out).name == "antmaze-v2-large-diverse"
    np.testing.assert_array_equal(data.rewards, read_dataset(path).rewards)


def _without(arrays, key):
    return {k: v for k, v in arrays.items() if k != key}


D4RL_BAD = [
    ("missing", lambda a: _without(a, "timeouts"), r"missing field 'timeouts'"),
    ("no goals", lambda a: _without(a, "infos/goal"), r"missing field 'infos/goal'"),
    (
        "narrow",
        lambda a: {**a, "observations": a["observations"][:, :27]},
        r"observations is \(11, 27\), expected \(N, 29\)",
    ),
    (
        "short",
        lambda a: {**a, "actions": a["actions"][:-1]},
        r"actions has 10 rows, observations has 11",
    ),
    (
        "2-d rewards",
        lambda a: {**a, "rewards": a["rewards"][:, None]},
        r"rewards is \(11, 1\), expected \(N,\)",
    ),
]


@pytest.mark.parametrize("case", D4RL_BAD, ids=[c[0] for c in D4RL_BAD])
def test_bad_d4rl_files_name_the_field(tmp_path, case):
    _, change, message = case
    path = write_d4rl(tmp_path / "antmaze-umaze-v2.hdf5", change(d4rl_arrays()))
    with pytest.raises(DatasetError, match=message):
        read_dataset(path)


def test_d4rl_name_must_say_the_dataset(tmp_path):
    path = write_d4rl(tmp_path / "data.hdf5", d4rl_arrays())
    with pytest.raises(DatasetError, match="cannot tell which antmaze-v2 dataset"):
        read_dataset(path)
    assert dataset_name(path) is None
    assert read_dataset(path, "antmaze-v2-medium-play").name == "antmaze-v2-medium-play"
    with pytest.raises(DatasetError, match="loads as one of antmaze-v2-umaze"):
        read_dataset(path, "antmaze-medium")
    not_hdf5 = tmp_path / "antmaze-umaze-v2.h5"
    not_hdf5.write_text("no")
    with pytest.raises(DatasetError, match="not a readable hdf5 file"):
        read_dataset(not_hdf5)


MINARI_BAD = [
    (
        "no achieved goal",
        lambda e: _without(e, "observations/achieved_goal"),
        r"episode_0: missing field 'observations/achieved_goal'",
    ),
    (
        "wide",
        lambda e: {**e, "observations/observation": np.zeros((5, 29))},
        r"observations/observation is \(5, 29\), expected \(N, 27\)",
    ),
    (
        "T + 1",
        lambda e: {**e, "observations/achieved_goal": e["observations/achieved_goal"][:-1]},
        r"observations/achieved_goal has 4 rows, expected T \+ 1 = 5",
    ),
    (
        "early end",
        lambda e: {**e, "terminations": np.array([True, False, False, True])},
        r"terminations is True before the episode's last step",
    ),
]


@pytest.mark.parametrize("case", MINARI_BAD, ids=[c[0] for c in MINARI_BAD])
def test_bad_minari_dirs_name_the_field(tmp_path, case):
    _, change, message = case
    root = write_minari(tmp_path / "umaze-v1", [change(minari_episode(4))])
    with pytest.raises(DatasetError, match=message):
        read_dataset(root)


def test_minari_dir_needs_its_files_and_episodes(tmp_path):
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match=r"missing data/metadata.json"):
        read_dataset(tmp_path / "empty")
    root = write_minari(tmp_path / "umaze-v1", [])
    with pytest.raises(DatasetError, match="no episode_i groups"):
        read_dataset(root)
    other = write_minari(tmp_path / "x", [minari_episode(3)], dataset_id="D4RL/pen/human-v2")
    with pytest.raises(DatasetError, match="names no antmaze"):
        read_dataset(other)


def _gcrsl(*args, cwd):
    return subprocess.run(
        [sys.executable, "-m", "gcrsl.cli", *args], capture_output=True, text=True, cwd=cwd
    )


def test_cli_info_reads_d4rl_and_minari_and_errors_in_one_line(tmp_path):
    d4rl = write_d4rl(tmp_path / "antmaze-medium-play-v2.hdf5", d4rl_arrays())
    out = _gcrsl("info", str(d4rl), "--json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    info = json.loads(out.stdout)
    assert (info["format"], info["dataset"]) == ("d4rl", "antmaze-v2-medium-play")
    assert info["transitions"] == 9
    minari = write_minari(tmp_path / "large-v1", [minari_episode(4)], "D4RL/antmaze/large-v1")
    info = json.loads(_gcrsl("info", str(minari), "--json", cwd=tmp_path).stdout)
    assert (info["format"], info["dataset"]) == ("minari", "antmaze-large")
    bad = write_d4rl(tmp_path / "antmaze-umaze-v2.hdf5", _without(d4rl_arrays(), "actions"))
    out = _gcrsl("info", str(bad), cwd=tmp_path)
    assert out.returncode != 0
    lines = out.stderr.strip().splitlines()
    assert len(lines) == 1 and "missing field 'actions'" in lines[0], out.stderr


def test_cli_trains_on_a_d4rl_file(tmp_path):
    path = write_d4rl(tmp_path / "antmaze-umaze-v2.hdf5", d4rl_arrays((40, 30)))
    args = ["train", "--algo", "rvs", "--data", path.name, "--steps", "4", "--eval-every", "4"]
    args += ["--eval-episodes", "1"]
    out = _gcrsl(*args, "--data-dir", str(tmp_path / "data"), "--json", cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    config = json.loads(out.stdout)["config"]
    assert config["data"] == str(path) and config["dataset"] == "antmaze-v2-umaze"
    assert len(list((tmp_path / "data" / "imported").glob("*.parquet"))) == 1
    wrong = _gcrsl(*args, "--dataset", "antmaze-umaze", cwd=tmp_path)
    assert wrong.returncode != 0
    assert "holds antmaze-v2-umaze, not the run's dataset antmaze-umaze" in wrong.stderr


def test_cli_trains_on_a_minari_dir(tmp_path):
    root = write_minari(tmp_path / "umaze-v1", [minari_episode(30), minari_episode(25)],
                        dataset_id="D4RL/antmaze/umaze-v1")  # fmt: skip
    args = ["train", "--algo", "rvs", "--data", str(root), "--steps", "4", "--eval-every", "4"]
    out = _gcrsl(*args, "--eval-episodes", "1", "--data-dir", str(tmp_path / "d"), "--json",
                 cwd=tmp_path)  # fmt: skip
    assert out.returncode == 0, out.stderr
    config = json.loads(out.stdout)["config"]
    assert config["data"] == str(root) and config["dataset"] == "antmaze-umaze"
