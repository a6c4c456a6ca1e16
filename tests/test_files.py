"""Atomic writes, and unreadable files set aside and rebuilt rather than failing every retry."""

import os
import pickle

import numpy as np
import pytest
import torch

from gcrsl.collect import collected_dataset
from gcrsl.config import TrainConfig
from gcrsl.files import atomic_write, atomic_write_json
from gcrsl.labels import LabelCache, VAEConfig, dataset_fingerprint
from gcrsl.train import checkpoint_step, train

SMALL = {"hidden_dim": 32, "batch_size": 32, "transitions": 3000, "eval_episodes": 1}
TINY_VAE = VAEConfig(width=16, steps=20, samples=4)


def test_atomic_write_replaces_whole_files_and_leaves_no_temp_on_failure(tmp_path):
    target = tmp_path / "sub" / "a.json"
    atomic_write_json(target, {"b": 1, "a": [1, 2]})
    assert target.read_text() == '{\n  "a": [\n    1,\n    2\n  ],\n  "b": 1\n}\n'
    assert oct(target.stat().st_mode & 0o777) == oct(0o666 & ~_umask())

    def half_then_fail(f):
        f.write(b"partial")
        raise RuntimeError("disk full")

    with pytest.raises(RuntimeError, match="disk full"):
        atomic_write(target, half_then_fail)
    assert target.read_text().startswith('{\n  "a"')  # the old file, whole
    assert sorted(p.name for p in target.parent.iterdir()) == ["a.json"]  # no temp left
    atomic_write(target, b"\x00\x01")
    assert target.read_bytes() == b"\x00\x01"


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def test_a_corrupt_dataset_is_set_aside_and_collected_again(tmp_path, capfd):
    path, data = collected_dataset("pointmaze-umaze", 2000, 0, tmp_path)
    original = path.read_bytes()
    path.write_bytes(original[: len(original) // 2])  # truncated, as by a crash or full disk
    again, reloaded = collected_dataset("pointmaze-umaze", 2000, 0, tmp_path)
    assert again == path and path.read_bytes() == original  # deterministic collection
    np.testing.assert_array_equal(reloaded.observations, data.observations)
    err = capfd.readouterr().err
    assert f"{path} is unreadable" in err and "moved it to" in err
    assert len(list(path.parent.glob("*.corrupt-*"))) == 1


def test_a_corrupt_checkpoint_is_set_aside_and_the_run_starts_over(tmp_path, capfd):
    config = TrainConfig(algo="rvs", dataset="pointmaze-umaze", steps=6, eval_every=3, **SMALL)
    reference = train(config, data_dir=tmp_path / "data")
    run = tmp_path / "run"
    run.mkdir()
    (run / "checkpoint.pt").write_bytes(b"PK\x03\x04 not a checkpoint")
    assert checkpoint_step(run) == 0
    result = train(config, run_dir=run, data_dir=tmp_path / "data")
    assert (
        result.resumed_from == 0 and result.metrics["train/loss"] == reference.metrics["train/loss"]
    )
    assert "checkpoint.pt is unreadable" in capfd.readouterr().err
    assert len(list(run.glob("checkpoint.pt.corrupt-*"))) == 1
    assert checkpoint_step(run) == 6


class _RunsCode:
    def __reduce__(self):
        return (print, ("this ran on load",))


def test_a_checkpoint_that_would_run_code_is_refused(tmp_path, capfd):
    config = TrainConfig(algo="rvs", dataset="pointmaze-umaze", steps=4, eval_every=2, **SMALL)
    run = tmp_path / "run"
    run.mkdir()
    torch.save({"version": 1, "step": 2, "payload": _RunsCode()}, run / "checkpoint.pt")
    assert pickle.loads(pickle.dumps(_RunsCode())) is None  # it does run code when unpickled
    capfd.readouterr()
    result = train(config, run_dir=run, data_dir=tmp_path / "data")
    out, err = capfd.readouterr()
    assert "this ran on load" not in out and "checkpoint.pt is unreadable" in err
    assert result.resumed_from == 0


def test_a_corrupt_label_entry_is_set_aside_and_computed_again(tmp_path):
    path, data = collected_dataset("pointmaze-umaze", 2000, 0, tmp_path / "data")
    cache = LabelCache(tmp_path / "cache")
    first = cache.get(data, dataset_fingerprint(path), TINY_VAE, seed=0)
    entry = tmp_path / "cache" / f"{first.meta['key']}.npz"
    entry.write_bytes(entry.read_bytes()[:100])
    with pytest.warns(UserWarning, match="is unreadable"):
        again = cache.get(data, dataset_fingerprint(path), TINY_VAE, seed=0)
    np.testing.assert_array_equal(again.labels, first.labels)
    assert len(cache.computations()) == 2
    assert len(list((tmp_path / "cache").glob("*.corrupt-*"))) == 1
