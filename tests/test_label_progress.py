"""Resumable label sets (gcrsl.labels.progress): a label computation stopped partway saves
its VAE and each column's progress in the label cache, and the next `LabelCache.get` of the
same set continues from there to the arrays of an uninterrupted computation."""

import numpy as np
import pytest
import torch

from gcrsl.datasets import load_dataset
from gcrsl.labels import (
    ConditionalVAE,
    LabelCache,
    VAEConfig,
    dataset_fingerprint,
    estimate,
    label_key,
    progress,
)

PLAIN = VAEConfig(width=16, steps=20, samples=4)  # 4,096 rows per estimator pass
SGDA = VAEConfig(width=16, steps=20, samples=4, augment="sgda")
FIELDS = ("goal_rows", "log_density", "labels")


@pytest.fixture(scope="module")
def umaze(small_datasets):
    path = small_datasets["pointmaze-umaze"]
    return path, load_dataset(path), dataset_fingerprint(path)


@pytest.fixture
def save_every_pass(monkeypatch):
    monkeypatch.setattr(progress, "PARTIAL_EVERY_SECONDS", 0.0)


def _stop_at_pass(monkeypatch, stop: int) -> None:
    """Make the estimator's `stop`-th pass (1-based) raise, as a kill would stop it."""
    log_prob = ConditionalVAE.log_prob
    calls = {"n": 0}

    def counted(self, *args, **kwargs):
        calls["n"] += 1
        if calls["n"] == stop:
            raise KeyboardInterrupt("stopped mid-column")
        return log_prob(self, *args, **kwargs)

    monkeypatch.setattr(ConditionalVAE, "log_prob", counted)


def _stopped_set(cache, data, fp, monkeypatch, seed: int, stop: int, config=PLAIN) -> None:
    """Compute a label set and stop it at the estimator's `stop`-th pass, as a kill would."""
    with monkeypatch.context() as m:
        _stop_at_pass(m, stop)
        with pytest.raises(KeyboardInterrupt):
            cache.get(data, fp, config, seed=seed)


def _no_vae_training(*args, **kwargs):
    raise AssertionError("a resumed set must load its saved VAE, not train one")


def test_a_stopped_plain_set_resumes_to_the_arrays_of_an_uninterrupted_one(
    umaze, tmp_path, monkeypatch, save_every_pass
):
    _, data, fp = umaze
    cache = LabelCache(tmp_path / "cache")
    key = label_key(fp, PLAIN, 0)
    _stopped_set(cache, data, fp, monkeypatch, seed=0, stop=3, config=PLAIN)
    assert not cache.exists(key)
    partial = tmp_path / "cache" / f"{key}.partial"
    assert sorted(p.name for p in partial.iterdir()) == ["hindsight.npz", "vae.pt"]
    with monkeypatch.context() as m:
        m.setattr(estimate, "train_vae", _no_vae_training)
        resumed = cache.get(data, fp, PLAIN, seed=0)
    assert resumed.meta["resumed"] == {"vae": True, "rows": {"hindsight": 2 * 4096}}
    assert resumed.meta["labels_estimated"] == len(data) - 2 * 4096
    assert not partial.exists()  # deleted once the set is committed
    scratch = LabelCache(tmp_path / "scratch").get(data, fp, PLAIN, seed=0)
    assert "resumed" not in scratch.meta
    for field in FIELDS:
        np.testing.assert_array_equal(getattr(resumed, field), getattr(scratch, field))
    (logged,) = cache.computations()
    assert logged["resumed"] == resumed.meta["resumed"]


def test_a_stopped_augmented_column_resumes_on_the_plain_sets_vae(
    umaze, tmp_path, monkeypatch, save_every_pass
):
    _, data, fp = umaze
    cache = LabelCache(tmp_path / "cache")
    cache.get(data, fp, PLAIN, seed=1)  # the plain set is whole: the augmented one reuses it
    _stopped_set(cache, data, fp, monkeypatch, seed=1, stop=4, config=SGDA)
    resumed = cache.get(data, fp, SGDA, seed=1)
    assert resumed.meta["resumed"] == {"vae": False, "rows": {"augmented-0": 3 * 4096}}
    assert resumed.meta["labels_estimated"] == len(data) - 3 * 4096
    scratch, _ = estimate.compute_labels(data, SGDA, seed=1)
    for field in FIELDS:
        np.testing.assert_array_equal(getattr(resumed, field), getattr(scratch, field))


def test_a_stop_during_vae_training_starts_the_set_again(
    umaze, tmp_path, monkeypatch, save_every_pass
):
    _, data, fp = umaze
    cache = LabelCache(tmp_path / "cache")

    def killed(*args, **kwargs):
        raise KeyboardInterrupt("stopped while training the VAE")

    with monkeypatch.context() as m:
        m.setattr(estimate, "train_vae", killed)
        with pytest.raises(KeyboardInterrupt):
            cache.get(data, fp, PLAIN, seed=2)
    assert not (tmp_path / "cache" / f"{label_key(fp, PLAIN, 2)}.partial").exists()
    labels = cache.get(data, fp, PLAIN, seed=2)
    assert "resumed" not in labels.meta and labels.meta["labels_estimated"] == len(data)


def test_a_partial_state_from_another_torch_is_computed_again(
    umaze, tmp_path, monkeypatch, save_every_pass
):
    _, data, fp = umaze
    cache = LabelCache(tmp_path / "cache")
    with monkeypatch.context() as m:
        m.setattr(torch, "__version__", "0.0.0-another")
        _stop_at_pass(m, 2)
        with pytest.raises(KeyboardInterrupt):
            cache.get(data, fp, PLAIN, seed=0)
    with pytest.warns(UserWarning, match="0.0.0-another.*computing that part again"):
        labels = cache.get(data, fp, PLAIN, seed=0)
    assert "resumed" not in labels.meta
    scratch, _ = estimate.compute_labels(data, PLAIN, seed=0)
    np.testing.assert_array_equal(labels.log_density, scratch.log_density)


def test_a_partial_state_from_another_cpu_is_left_out_and_computed_again(
    umaze, tmp_path, monkeypatch, save_every_pass
):
    """Another CPU model runs other kernels: resuming there would give neither machine's set."""
    _, data, fp = umaze
    cache = LabelCache(tmp_path / "cache")
    key = label_key(fp, PLAIN, 0)
    with monkeypatch.context() as m:
        m.setattr(progress, "cpu_model", lambda: "Another CPU")
        _stop_at_pass(m, 3)
        with pytest.raises(KeyboardInterrupt):
            cache.get(data, fp, PLAIN, seed=0)
        assert cache.partial(key).summary()["columns"]["hindsight"]["done"] == 2 * 4096
    # on this CPU nothing there is usable, so neither the listing nor the estimate counts it
    assert cache.partial(key).summary() == {"vae": False, "columns": {}}
    with pytest.warns(UserWarning, match="Another CPU.*computing that part again"):
        labels = cache.get(data, fp, PLAIN, seed=0)
    assert "resumed" not in labels.meta


def test_a_failed_save_of_progress_warns_and_the_set_is_still_computed(
    umaze, tmp_path, monkeypatch, save_every_pass
):
    _, data, fp = umaze
    cache = LabelCache(tmp_path / "cache")
    write = cache._write_bytes

    def disk_full_for_progress(path: str, payload: bytes) -> None:
        if ".partial/" in path:
            raise OSError(28, "No space left on device")
        write(path, payload)

    monkeypatch.setattr(cache, "_write_bytes", disk_full_for_progress)
    with pytest.warns(UserWarning, match="could not save the partial state.*No space left"):
        labels = cache.get(data, fp, PLAIN, seed=0)
    assert cache.exists(label_key(fp, PLAIN, 0))
    scratch, _ = estimate.compute_labels(data, PLAIN, seed=0)
    np.testing.assert_array_equal(labels.log_density, scratch.log_density)


def test_a_partial_state_left_after_the_commit_is_removed_on_the_next_get(umaze, tmp_path):
    _, data, fp = umaze
    cache = LabelCache(tmp_path)
    first = cache.get(data, fp, PLAIN, seed=0)
    stale = tmp_path / f"{label_key(fp, PLAIN, 0)}.partial"
    stale.mkdir()
    (stale / "hindsight.npz").write_bytes(b"left by a process killed after the commit")
    again = cache.get(data, fp, PLAIN, seed=0)
    np.testing.assert_array_equal(again.log_density, first.log_density)
    assert not stale.exists() and cache.in_progress() == []


@pytest.mark.parametrize(
    ("name", "resumed"),
    [("hindsight.npz", {"vae": True, "rows": {}}), ("vae.pt", None)],
)
def test_an_unreadable_partial_state_is_computed_again(
    name, resumed, umaze, tmp_path, monkeypatch, save_every_pass
):
    _, data, fp = umaze
    cache = LabelCache(tmp_path / "cache")
    _stopped_set(cache, data, fp, monkeypatch, seed=0, stop=3, config=PLAIN)
    partial = tmp_path / "cache" / f"{label_key(fp, PLAIN, 0)}.partial"
    (partial / name).write_bytes(b"truncated")
    for shared in (tmp_path / "cache").glob("vae-*.pt"):  # else the VAE kept for other Ls
        shared.unlink()  # would serve (test_sets_that_differ_only_in_L_train_one_vae)
    with pytest.warns(UserWarning, match=f"{name} is unreadable"):
        labels = cache.get(data, fp, PLAIN, seed=0)
    # a good VAE is kept; one trained again drops the columns saved with the old one
    assert labels.meta.get("resumed") == resumed
    scratch, _ = estimate.compute_labels(data, PLAIN, seed=0)
    np.testing.assert_array_equal(labels.log_density, scratch.log_density)


def test_gcrsl_labels_lists_a_set_stopped_part_way(umaze, tmp_path, monkeypatch, save_every_pass):
    """`gcrsl labels`, as a user runs it, shows what a stopped set's next computation resumes."""
    import json
    import subprocess
    import sys

    _, data, fp = umaze
    cache = LabelCache(tmp_path)
    cache.get(data, fp, PLAIN, seed=5)  # one whole set beside the partial one
    _stopped_set(cache, data, fp, monkeypatch, seed=6, stop=3, config=PLAIN)
    key = label_key(fp, PLAIN, 6)
    cmd = [sys.executable, "-m", "gcrsl.cli", "labels", "--cache-dir", str(tmp_path)]
    # a guard against a hang, not a time limit
    listed = json.loads(subprocess.run([*cmd, "--json"], capture_output=True, text=True,
                                       timeout=600, check=True).stdout)  # fmt: skip
    assert [r["status"] for r in listed] == ["whole", "partial"]
    partial = listed[1]
    assert partial["key"] == key and partial["vae_trained"] is True
    assert partial["columns_done"] == {"hindsight": {"done": 2 * 4096, "rows": len(data)}}
    text = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=True).stdout
    assert f"key {key}  partial: VAE trained; hindsight 8,192 of {len(data):,} rows" in text
    cache.get(data, fp, PLAIN, seed=6)
    assert cache.in_progress() == []
    empty = tmp_path / "empty"
    empty.mkdir()
    cmd[-1] = str(empty)
    text = subprocess.run(cmd, capture_output=True, text=True, timeout=600, check=True).stdout
    assert text == f"no label sets in {empty}\n"


def test_sets_that_differ_only_in_L_train_one_vae(umaze, tmp_path, monkeypatch):
    """The L ablation: one VAE per seed serves every L. The second set loads the first's VAE
    (no training) and its arrays are those it would compute from scratch."""
    _path, data, fp = umaze
    cache = LabelCache(tmp_path / "cache")
    first = cache.get(data, fp, PLAIN, seed=3)
    assert "reused" not in first.meta
    more = VAEConfig(width=16, steps=20, samples=8)
    with monkeypatch.context() as m:
        m.setattr(estimate, "train_vae", _no_vae_training)
        second = cache.get(data, fp, more, seed=3)
    assert second.meta["reused"]["vae"].startswith("vae-")
    assert second.meta["seconds"]["vae"] == 0.0
    scratch = LabelCache(tmp_path / "scratch").get(data, fp, more, seed=3)
    for field in FIELDS:
        np.testing.assert_array_equal(getattr(second, field), getattr(scratch, field))
    # a different VAE (another width or seed) is not shared
    other = LabelCache(tmp_path / "cache").get(data, fp, VAEConfig(width=8, steps=20), seed=3)
    assert "reused" not in other.meta
