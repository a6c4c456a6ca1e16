"""The training loop: callbacks, determinism, checkpoints that resume exactly."""

import json
import os
import signal
import subprocess
import sys
import time

import pytest
import torch

from gcrsl.config import TrainConfig
from gcrsl.labels import VAEConfig
from gcrsl.train import train

SMALL = {
    "hidden_dim": 64,
    "embed_dim": 32,
    "batch_size": 64,
    "transitions": 20_000,
    "eval_episodes": 2,
    "threads": 1,
}
TINY_VAE = VAEConfig(width=16, steps=30, samples=4)


def small(algo, **kw):
    return TrainConfig(algo=algo, dataset="pointmaze-umaze", vae=TINY_VAE, **{**SMALL, **kw})


def _weights(run_dir):
    return torch.load(run_dir / "checkpoint.pt", weights_only=True)["algo"]["model"]


def _stable(history):
    return [{k: v for k, v in h.items() if not k.startswith("time/")} for h in history]


class Stop(Exception):
    pass


@pytest.mark.parametrize(("algo", "augment"), [("gcreinsl-dt", "none"), ("rvs", "tgda")])
def test_killed_run_resumes_to_the_same_weights_and_metrics(data_dir, tmp_path, algo, augment):
    config = small(algo, augment=augment, steps=30, eval_every=10)
    cache = tmp_path / "labels"
    whole = train(config, run_dir=tmp_path / "whole", data_dir=data_dir, cache=cache)

    def stop_after_20(step, metrics, checkpoint):
        if step == 20:
            raise Stop

    with pytest.raises(Stop):
        train(
            config, run_dir=tmp_path / "cut", data_dir=data_dir, cache=cache, callback=stop_after_20
        )
    resumed = train(config, run_dir=tmp_path / "cut", data_dir=data_dir, cache=cache)
    assert resumed.resumed_from == 20
    assert _stable(resumed.history) == _stable(whole.history)
    a, b = _weights(tmp_path / "whole"), _weights(tmp_path / "cut")
    assert a.keys() == b.keys()
    for key in a:
        assert torch.equal(a[key], b[key]), key


def test_callback_sees_every_evaluation_with_stable_metric_names(data_dir, tmp_path):
    seen = []
    result = train(
        small("gcreinsl-rvs", steps=20, eval_every=5),
        data_dir=data_dir,
        cache=tmp_path,
        callback=lambda s, m, c: seen.append((s, m, c)),
    )
    assert [s for s, _, _ in seen] == [5, 10, 15, 20]
    metrics = seen[-1][1]
    for key in (
        "eval/success",
        "eval/success/3_1-to-1_1",
        "eval/success/1_1-to-3_1",
        "train/loss",
        "train/actor/mse",
        "train/q/expectile_loss",
        "train/grad_norm",
    ):
        assert key in metrics, key
    assert seen[-1][2] is None  # no run dir, no checkpoint
    assert result.metrics == {k: v for k, v in result.history[-1].items() if k != "step"}


def test_same_seed_same_numbers_other_seed_other_numbers(data_dir, tmp_path):
    a = train(small("dt", steps=10, eval_every=10), data_dir=data_dir, cache=tmp_path)
    b = train(small("dt", steps=10, eval_every=10), data_dir=data_dir, cache=tmp_path)
    c = train(small("dt", steps=10, eval_every=10, seed=1), data_dir=data_dir, cache=tmp_path)
    assert _stable(a.history) == _stable(b.history)
    assert a.metrics["train/loss"] != c.metrics["train/loss"]


def test_finished_run_is_not_rerun_and_other_config_is_refused(data_dir, tmp_path):
    config = small("rvs", steps=10, eval_every=5)
    first = train(config, run_dir=tmp_path / "r", data_dir=data_dir)
    again = train(config, run_dir=tmp_path / "r", data_dir=data_dir)
    assert again.resumed_from == 10 and again.history == first.history
    with pytest.raises(ValueError, match=r"another config \(steps: 10 -> 20\)"):
        train(small("rvs", steps=20, eval_every=5), run_dir=tmp_path / "r", data_dir=data_dir)


def test_missing_dataset_is_collected_on_first_use(tmp_path):
    result = train(small("rvs", steps=2, eval_every=2, transitions=3000), data_dir=tmp_path)
    assert (tmp_path / "pointmaze-umaze" / "seed0-n3000.parquet").exists()
    assert "eval/success" in result.metrics


def _cli_train(run_dir, data_dir, cache):
    return [
        sys.executable,
        "-m",
        "gcrsl.cli",
        "train",
        "--algo",
        "gcreinsl-rvs",
        "--dataset",
        "pointmaze-umaze",
        "--steps",
        "400",
        "--eval-every",
        "100",
        "--eval-episodes",
        "2",
        "--transitions",
        "20000",
        "--threads",
        "1",
        "--L",
        "4",
        "--set",
        "hidden_dim=64",
        "--set",
        "vae.width=16",
        "--set",
        "vae.steps=30",
        "--run-dir",
        str(run_dir),
        "--data-dir",
        str(data_dir),
        "--cache-dir",
        str(cache),
        "--json",
    ]


def test_cli_run_killed_with_sigkill_resumes_exactly(data_dir, tmp_path):
    cache = tmp_path / "labels"
    whole = subprocess.run(
        _cli_train(tmp_path / "whole", data_dir, cache), capture_output=True, text=True, timeout=600
    )
    assert whole.returncode == 0, whole.stderr
    expected = json.loads(whole.stdout)

    proc = subprocess.Popen(
        _cli_train(tmp_path / "cut", data_dir, cache),
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
    )
    metrics = tmp_path / "cut" / "metrics.jsonl"
    deadline = time.time() + 300
    while time.time() < deadline and proc.poll() is None:
        if metrics.exists() and len(metrics.read_text().splitlines()) >= 2:
            break
        time.sleep(0.02)
    assert proc.poll() is None, "the run finished before it could be killed"
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before_kill = len(metrics.read_text().splitlines())
    assert 2 <= done_before_kill < 4

    rerun = subprocess.run(
        _cli_train(tmp_path / "cut", data_dir, cache), capture_output=True, text=True, timeout=600
    )
    assert rerun.returncode == 0, rerun.stderr
    got = json.loads(rerun.stdout)
    assert got["resumed_from"] == 100 * done_before_kill
    strip = lambda m: {k: v for k, v in m.items() if not k.startswith("time/")}  # noqa: E731
    assert strip(got["metrics"]) == strip(expected["metrics"])
    a, b = _weights(tmp_path / "whole"), _weights(tmp_path / "cut")
    assert all(torch.equal(a[k], b[k]) for k in a)


@pytest.mark.parametrize(("algo", "augment"), [("gcreinsl-rvs", "sgda"), ("gcreinsl-dt", "tgda")])
def test_gcreinsl_trains_on_labelled_augmented_goals(data_dir, tmp_path, algo, augment):
    from gcrsl.labels import LabelCache

    cache = LabelCache(tmp_path / "labels")
    config = small(algo, augment=augment, augment_rate=0.5, steps=30, eval_every=15)
    result = train(config, data_dir=data_dir, cache=cache)
    assert result.config.vae.augment == augment and 0.0 <= result.metrics["eval/success"] <= 1.0
    plain, entry = cache.computations()  # the plain set, then the augmented one built on it
    labels = cache.load(entry["key"])
    assert (labels.hindsight_columns, labels.augmented_columns) == (1, 1)
    assert labels.meta["reused"] == {"vae_and_hindsight_of": plain["key"]}


@pytest.mark.parametrize(
    ("algo", "options"),
    [
        ("gcreinsl-rvs", {"q_condition": "clamp", "label_transform": "density"}),
        ("gcreinsl-dt", {"q_condition": "max", "sampling": "trajectory"}),
    ],
)
def test_gcreinsl_options_train_and_bound_the_conditioning(data_dir, tmp_path, algo, options):
    from gcrsl.algos import build_algorithm
    from gcrsl.collect import ensure_dataset
    from gcrsl.datasets import load_dataset
    from gcrsl.labels import LabelCache, transform_labels
    from gcrsl.train import load_labels

    config = small(algo, steps=30, eval_every=15, **options).resolved()
    path = ensure_dataset(config.dataset, config.transitions, 0, data_dir)
    data = load_dataset(path)
    labels = load_labels(config, data, path, LabelCache(tmp_path))
    model = build_algorithm(config, data, labels)
    trained = transform_labels(labels, config.label_transform).labels
    assert float(model.label_low) == trained.min() and float(model.label_high) == trained.max()
    q = model.conditioned_q(torch.tensor([-1e3, 1e3]))
    assert q.min() >= trained.min() and q.max() <= trained.max()
    result = train(config, data_dir=data_dir, cache=tmp_path)
    assert result.config.q_condition == options["q_condition"]


def test_a_trained_gcreinsl_dt_reaches_the_goals_its_data_demonstrates(data_dir, tmp_path):
    """The eq. 12 inference path where it must succeed: the (start, goal) pairs of umaze's
    own regions, which every trajectory of them demonstrates (the test pairs need stitching
    and may fairly score 0). Loaded back from its checkpoint, as a user would."""
    from gcrsl.evaluate import evaluate
    from gcrsl.mazes import TestPair
    from gcrsl.train import load_trained

    config = TrainConfig(algo="gcreinsl-dt", dataset="pointmaze-umaze", steps=800,
                         eval_every=800, eval_episodes=1, transitions=50_000, embed_dim=64,
                         context=5, batch_size=64, threads=1,
                         vae=VAEConfig(width=64, steps=300, samples=16))  # fmt: skip
    train(config, run_dir=tmp_path / "run", data_dir=data_dir, cache=tmp_path / "cache")
    model = load_trained(tmp_path / "run" / "checkpoint.pt", data_dir, tmp_path / "cache")
    demonstrated = [TestPair((1, 1), (1, 3)), TestPair((3, 3), (3, 1)), TestPair((1, 3), (2, 3))]
    with model.evaluating():
        result = evaluate(model.policy(), "pointmaze-umaze", 10, seed=0, pairs=demonstrated)
    assert result.success >= 0.9, result.success_per_pair


def test_the_dataset_helpers_stay_importable_from_gcrsl_train():
    from gcrsl import collect, files, train

    for name in ("check_dataset_available", "collected_dataset", "ensure_dataset"):
        assert getattr(train, name) is getattr(collect, name)
    assert train.set_aside is files.set_aside
