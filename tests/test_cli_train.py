"""Every algorithm (and both augmentations) trains and evaluates from the CLI on every
pointmaze dataset — tiny runs, real subprocesses."""

import json
import os
import subprocess
import sys

import pytest

from gcrsl.config import ALGOS
from gcrsl.datasets import COLLECTABLE

CASES = [(a, "none", d) for a in ALGOS for d in COLLECTABLE]
CASES += [(a, g, "pointmaze-medium") for a in ("rvs", "dt") for g in ("sgda", "tgda")]


@pytest.mark.parametrize(("algo", "augment", "dataset"), CASES)
def test_train_from_the_cli(algo, augment, dataset, data_dir, tmp_path):
    args = [sys.executable, "-m", "gcrsl.cli", "train", "--algo", algo, "--augment", augment,
            "--dataset", dataset, "--steps", "4", "--eval-every", "2", "--eval-episodes", "1",
            "--transitions", "5000", "--threads", "1", "--set", "hidden_dim=32" if "rvs" in algo
            else "embed_dim=16", "--set", "batch_size=32", "--L", "2", "--set", "vae.steps=5",
            "--set", "vae.width=8", "--data-dir", str(data_dir), "--cache-dir", str(tmp_path),
            "--json"]  # fmt: skip
    proc = subprocess.run(args, capture_output=True, text=True, timeout=600, env=os.environ)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout)
    assert out["config"]["algo"] == algo and out["config"]["augment"] == augment
    metrics = out["metrics"]
    pairs = [v for k, v in metrics.items() if k.startswith("eval/success/")]
    assert (
        len(pairs) == {"pointmaze-umaze": 2, "pointmaze-medium": 6, "pointmaze-large": 7}[dataset]
    )
    # one episode per pair: each pair scores 0 or 1, and the success is their mean
    assert set(pairs) <= {0.0, 1.0}
    assert metrics["eval/success"] == pytest.approx(sum(pairs) / len(pairs))
    assert (
        metrics["eval/episodes_per_pair"] == 1 and metrics["train/loss"] == metrics["train/loss"]
    )  # a number, not NaN
    assert out["config"]["steps"] == 4 and out["resumed_from"] == 0


def test_train_rejects_bad_values_in_one_line():
    for args, message in [
        (["--algo", "gcreinsl-rvs", "--m", "1.0"], "m must be in (0, 1), got 1.0"),
        (["--algo", "dt", "--context", "1"], "context must be >= 2, got 1"),
        (["--algo", "gcreinsl-dt", "--L", "0"], "vae.samples (L) must be >= 1, got 0"),
        (["--algo", "rvs", "--set", "nope=1"], "unknown config keys ['nope']"),
        (["--algo", "ppo"], "invalid choice: 'ppo'"),
    ]:
        proc = subprocess.run([sys.executable, "-m", "gcrsl.cli", "train", "--dataset",
                               "pointmaze-umaze", *args], capture_output=True, text=True,
                              timeout=120)  # fmt: skip
        assert proc.returncode == 2
        assert proc.stderr.count("\n") == 1 and message in proc.stderr, proc.stderr


def _train_cmd(run_dir, data_dir, cache, steps="4"):
    return [sys.executable, "-m", "gcrsl.cli", "train", "--algo", "rvs", "--dataset",
            "pointmaze-umaze", "--steps", steps, "--eval-every", "2", "--eval-episodes", "1",
            "--transitions", "3000", "--threads", "1", "--set", "hidden_dim=16", "--set",
            "batch_size=16", "--run-dir", str(run_dir), "--data-dir", str(data_dir),
            "--cache-dir", str(cache)]  # fmt: skip


def test_a_failure_after_compute_began_shows_its_traceback(tmp_path):
    run_dir, data_dir = tmp_path / "run", tmp_path / "data"
    (run_dir / "metrics.jsonl").mkdir(parents=True)  # the first checkpoint cannot write it
    proc = subprocess.run(_train_cmd(run_dir, data_dir, tmp_path / "cache"),
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 1, proc.stderr[-2000:]
    assert "Traceback (most recent call last)" in proc.stderr
    assert "IsADirectoryError" in proc.stderr and "gcrsl: error:" not in proc.stderr


def test_a_run_dir_of_another_config_is_refused_before_any_compute(tmp_path):
    run_dir, data_dir = tmp_path / "run", tmp_path / "data"
    first = subprocess.run(_train_cmd(run_dir, data_dir, tmp_path / "cache"),
                           capture_output=True, text=True, timeout=300)  # fmt: skip
    assert first.returncode == 0, first.stderr[-2000:]
    other_data = tmp_path / "other-data"
    proc = subprocess.run(_train_cmd(run_dir, other_data, tmp_path / "cache", steps="6"),
                          capture_output=True, text=True, timeout=300)  # fmt: skip
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "holds a run with another config (steps: 4 -> 6)" in proc.stderr
    assert not other_data.exists()  # nothing was collected
