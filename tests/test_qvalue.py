import multiprocessing as mp
import tempfile
import time

import numpy as np
import pytest
import torch

from gcrsl.datasets import load_dataset
from gcrsl.labels import (
    CEILING_MARGIN,
    LabelCache,
    VAEConfig,
    dataset_fingerprint,
    estimate,
    estimate_log_density,
    label_key,
    train_vae,
)
from gcrsl.labels import cache as label_cache

SMALL = VAEConfig(width=64, steps=1500, samples=32)


@pytest.fixture(scope="module")
def umaze(small_datasets):
    path = small_datasets["pointmaze-umaze"]
    return path, load_dataset(path)


@pytest.fixture(scope="module")
def vae(umaze):
    model, info = train_vae(umaze[1], SMALL, seed=0)
    return model, info


def test_vae_learns(vae):
    _, info = vae
    assert info["vae/recon"] < 0.5  # standardised goals have variance 1


def test_estimated_density_integrates_to_one(umaze, vae):
    """p(g | s, a) is a density over the plane: the importance-sampled estimate (unbiased for
    p) summed over a fine grid should give ~1. Checks the decoder variance and the
    log-Jacobian of the goal standardisation."""
    _, data = umaze
    model, _ = vae
    step = 0.05
    xs = np.arange(-5.0, 5.0, step)
    grid = np.stack(np.meshgrid(xs, xs), -1).reshape(-1, 2).astype(np.float32)
    gen = torch.Generator().manual_seed(0)
    for row in (0, 1000, 5000):
        cond = torch.from_numpy(np.concatenate([data.observations[row], data.actions[row]]))
        cond = cond.expand(len(grid), 6)
        log_p = model.log_prob(cond, torch.from_numpy(grid), 64, gen)
        total = float(log_p.exp().sum() * step * step)
        assert 0.85 < total < 1.15, (row, total)


def test_future_goals_score_higher_than_random_goals(umaze, vae):
    _, data = umaze
    model, _ = vae
    rng = np.random.default_rng(0)
    rows = rng.integers(len(data), size=2000)
    near = np.minimum(rows + 2, data.row_episode_end[rows] - 1)
    far = rng.integers(len(data), size=2000)
    lp_near = estimate_log_density(model, data, rows, near, 32, seed=0)
    lp_far = estimate_log_density(model, data, rows, far, 32, seed=0)
    assert np.median(lp_near) > np.median(lp_far) + 1.0


def test_more_samples_tighten_the_estimate(umaze, vae):
    _, data = umaze
    model, _ = vae
    rows = np.repeat(np.arange(5), 200)
    goals = np.minimum(rows + 5, data.row_episode_end[rows] - 1)
    spread = {}
    for samples in (2, 128):
        lp = estimate_log_density(model, data, rows, goals, samples, seed=1).reshape(5, 200)
        spread[samples] = float(lp.std(axis=1).mean())
    assert spread[128] < 0.5 * spread[2]


def test_cache_computes_once_and_keys_on_every_input(umaze, tmp_path):
    path, data = umaze
    fp = dataset_fingerprint(path)
    cfg = VAEConfig(width=16, steps=20, samples=4)
    cache = LabelCache(tmp_path)
    first = cache.get(data, fp, cfg, seed=0)
    again = cache.get(data, fp, cfg, seed=0)
    assert len(cache.computations()) == 1
    np.testing.assert_array_equal(first.labels, again.labels)
    assert first.goal_rows.shape == (1, len(data))
    assert abs(first.labels.mean()) < 1e-3 and abs(first.labels.std() - 1) < 1e-3
    keys = {
        label_key(fp, cfg, 0),
        label_key(fp, cfg, 1),
        label_key(fp, VAEConfig(width=16, steps=20, samples=5), 0),
        label_key(fp, VAEConfig(width=17, steps=20, samples=4), 0),
        label_key("0" * 64, cfg, 0),
    }
    assert len(keys) == 5


def test_failed_computation_leaves_no_entry(umaze, tmp_path, monkeypatch):
    path, data = umaze
    fp = dataset_fingerprint(path)
    cfg = VAEConfig(width=16, steps=20, samples=4)

    def boom(*args, **kwargs):
        raise RuntimeError("killed mid-way")

    monkeypatch.setattr(label_cache, "compute_labels", boom)
    cache = LabelCache(tmp_path)
    with pytest.raises(RuntimeError):
        cache.get(data, fp, cfg, seed=0)
    assert not cache.exists(label_key(fp, cfg, 0))
    monkeypatch.undo()
    cache.get(data, fp, cfg, seed=0)  # the lock was released, a retry computes
    assert len(cache.computations()) == 1


def _worker(args):
    """One process asking the cache for a set: (labels bytes, its lock path). remote: the
    cache sits on a SubTreeFileSystem over `root`, which is not a LocalFileSystem."""
    import pyarrow.fs as pafs

    root, path, delay, remote = args
    time.sleep(delay)
    data = load_dataset(path)
    cfg = VAEConfig(width=16, steps=300, samples=8)
    if remote:
        cache = LabelCache("cache", filesystem=pafs.SubTreeFileSystem(root, pafs.LocalFileSystem()))
        assert not cache.local
    else:
        cache = LabelCache(root)
    labels = cache.get(data, dataset_fingerprint(path), cfg, seed=3)
    return labels.labels.tobytes(), cache.lock_path(labels.meta["key"])


def test_two_processes_asking_at_once_compute_once(umaze, tmp_path):
    path, _ = umaze
    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        results = pool.map(
            _worker,
            [(str(tmp_path), str(path), 0.0, False), (str(tmp_path), str(path), 0.2, False)],
        )
    assert results[0] == results[1]
    assert len(LabelCache(tmp_path).computations()) == 1


def test_cache_on_a_pyarrow_uri(umaze, tmp_path):
    path, data = umaze
    cfg = VAEConfig(width=16, steps=20, samples=4)
    cache = LabelCache(f"file://{tmp_path}/uri-cache")
    labels = cache.get(data, dataset_fingerprint(path), cfg, seed=0)
    assert (tmp_path / "uri-cache").is_dir()
    assert cache.exists(labels.meta["key"])
    assert LabelCache(tmp_path / "uri-cache").exists(labels.meta["key"])


def test_a_remote_store_locks_locally_and_computes_once(umaze, tmp_path):
    """The branch a bucket takes: locks in the local temp folder (a bucket has no locks),
    entries written as temporary objects and moved into place."""
    path, _ = umaze
    ctx = mp.get_context("spawn")
    with ctx.Pool(2) as pool:
        results = pool.map(
            _worker,
            [(str(tmp_path), str(path), 0.0, True), (str(tmp_path), str(path), 0.2, True)],
        )
    assert results[0] == results[1]
    lock = results[0][1]
    assert lock.startswith(tempfile.gettempdir()) and str(tmp_path) not in lock
    files = sorted(p.name for p in (tmp_path / "cache").iterdir())
    assert not [f for f in files if ".tmp-" in f or f.endswith(".lock")], files
    assert len(LabelCache(tmp_path / "cache").computations()) == 1


def test_label_computation_leaves_the_global_torch_rng_alone(umaze, tmp_path):
    path, data = umaze
    torch.manual_seed(123)
    expected = torch.rand(3)
    torch.manual_seed(123)
    LabelCache(tmp_path).get(
        data, dataset_fingerprint(path), VAEConfig(width=8, steps=5, samples=2), 0
    )
    assert torch.equal(torch.rand(3), expected)


def test_a_fixed_vae_seed_shares_one_label_set_across_run_seeds(umaze, tmp_path):
    path, data = umaze
    fp = dataset_fingerprint(path)
    shared = VAEConfig(width=16, steps=20, samples=4, seed=7)
    cache = LabelCache(tmp_path)
    sets = [cache.get(data, fp, shared, seed=shared.label_seed(s)) for s in (0, 1, 2)]
    assert len(cache.computations()) == 1
    np.testing.assert_array_equal(sets[0].labels, sets[2].labels)
    own = VAEConfig(width=16, steps=20, samples=4)
    assert own.label_seed(3) == 3 and shared.label_seed(3) == 7
    keys = {label_key(fp, own, own.label_seed(s)) for s in (0, 1)}
    assert len(keys) == 2  # the default: one set per run seed


def test_augmented_goals_get_their_own_labelled_columns(umaze, tmp_path):
    path, data = umaze
    fp = dataset_fingerprint(path)
    cache = LabelCache(tmp_path)
    plain = VAEConfig(width=16, steps=20, samples=4)
    sgda = VAEConfig(width=16, steps=20, samples=4, augment="sgda")
    labels = cache.get(data, fp, sgda, seed=0)
    assert labels.goal_rows.shape == (2, len(data)) and labels.labels.shape == (2, len(data))
    assert (labels.hindsight_columns, labels.augmented_columns) == (1, 1)
    # column 0 is the plain segment table, the same as the un-augmented set's
    np.testing.assert_array_equal(labels.goal_rows[0], cache.get(data, fp, plain, 0).goal_rows[0])
    # SGDA goals come from other episodes; even a 20-update VAE finds them less likely
    other = data.row_episode[labels.goal_rows[1]] != data.row_episode
    assert other.all()
    assert np.median(labels.log_density[1]) < np.median(labels.log_density[0])
    # the key covers the augmentation; asking again reuses the entry
    cache.get(data, fp, sgda, seed=0)
    tgda = VAEConfig(width=16, steps=20, samples=4, augment="tgda", tgda_clusters=8)
    keys = {label_key(fp, c, 0) for c in (plain, sgda, tgda)}
    assert len(keys) == 3 and len(cache.computations()) == 2


def test_augmented_sets_of_a_seed_share_the_plain_sets_vae_and_hindsight_labels(umaze, tmp_path):
    """The TGDA and SGDA sets of one seed train one VAE and estimate the hindsight column once
    (the plain set's), and come out byte-equal to a computation from scratch."""
    path, data = umaze
    fp = dataset_fingerprint(path)
    cache = LabelCache(tmp_path)
    tgda = VAEConfig(width=16, steps=20, samples=4, augment="tgda", tgda_clusters=8)
    sgda = VAEConfig(width=16, steps=20, samples=4, augment="sgda")
    sets = {c.augment: cache.get(data, fp, c, seed=3) for c in (tgda, sgda)}
    done = cache.computations()
    assert len(done) == 3  # the plain set, then each augmented set's own column
    plain_key = label_key(fp, VAEConfig(width=16, steps=20, samples=4), 3)
    assert done[0]["key"] == plain_key
    for labels in sets.values():
        assert labels.meta["reused"] == {"vae_and_hindsight_of": plain_key}
        assert labels.meta["labels_estimated"] == len(data)  # only the augmented column
    plain = cache.load(plain_key)
    np.testing.assert_array_equal(sets["tgda"].log_density[0], plain.log_density[0])
    np.testing.assert_array_equal(sets["sgda"].log_density[0], plain.log_density[0])
    scratch, _ = estimate.compute_labels(data, tgda, seed=3)
    for field in ("goal_rows", "log_density", "labels"):
        np.testing.assert_array_equal(getattr(scratch, field), getattr(sets["tgda"], field))


def test_an_unreadable_plain_vae_falls_back_to_a_full_computation(umaze, tmp_path):
    path, data = umaze
    fp = dataset_fingerprint(path)
    cache = LabelCache(tmp_path)
    plain = VAEConfig(width=16, steps=20, samples=4)
    cache.get(data, fp, plain, seed=0)
    (tmp_path / f"{label_key(fp, plain, 0)}.vae.pt").write_bytes(b"not a torch file")
    sgda = VAEConfig(width=16, steps=20, samples=4, augment="sgda")
    with pytest.warns(UserWarning, match="unreadable"):
        labels = cache.get(data, fp, sgda, seed=0)
    assert "reused" not in labels.meta and labels.meta["labels_estimated"] == 2 * len(data)
    scratch, _ = estimate.compute_labels(data, sgda, seed=0)
    np.testing.assert_array_equal(scratch.labels, labels.labels)


def test_gcrsl_labels_lists_a_cache_and_describes_a_set_by_key_prefix(umaze, tmp_path):
    """`gcrsl labels`, as a user runs it: the list, a description that agrees with the
    stored arrays, and one-line errors for a prefix that matches none or several."""
    import json
    import subprocess
    import sys

    path, data = umaze
    cache = LabelCache(tmp_path)
    sgda = VAEConfig(width=16, steps=20, samples=4, augment="sgda")
    labels = cache.get(data, dataset_fingerprint(path), sgda, seed=0)  # and its plain set

    def gcrsl(*args):
        cmd = [sys.executable, "-m", "gcrsl.cli", "labels", "--cache-dir", str(tmp_path), *args]
        # a guard against a hang, not a time limit: each call takes about 5 s, but one on a
        # loaded CI host (2026-12-17) was still running after 120 s, its error already printed
        return subprocess.run(cmd, capture_output=True, text=True, timeout=600)

    listed = json.loads(gcrsl("--json").stdout)
    assert sorted((r["augment"], r["columns"]) for r in listed) == [("none", 1), ("sgda", 2)]
    key = labels.meta["key"]
    proc = gcrsl(key[:10], "--json")
    assert proc.returncode == 0, proc.stderr
    (described,) = json.loads(proc.stdout)
    assert (described["key"], described["augment"]) == (key, "sgda")
    # its cost, as the cache recorded it (the augmented set's own labels, its VAE reused)
    assert described["seconds"] == labels.meta["seconds"] and described["seconds"]["labels"] > 0
    assert (described["threads"], described["device"]) == (torch.get_num_threads(), "cpu")
    floor = labels.meta["log_density"]["floor"]
    for kind, column in (("hindsight", 0), ("augmented", 1)):
        log_p = labels.log_density[column].astype(np.float64)
        got = described[kind]
        assert got["labels"] == len(data)
        assert got["log_density_percentiles"]["50"] == pytest.approx(np.median(log_p))
        assert got["share_at_floor"] == pytest.approx((log_p <= floor).mean())
    assert described["label_min"] == pytest.approx(labels.labels.min())
    # the decoder's peak density: its fixed variance in standardised units, back in metres
    std = data.next_achieved_goals.std(0).astype(np.float64)
    var = sgda.decoder_variance
    ceiling = -np.log(2 * np.pi * var) - np.log(std).sum()
    assert described["log_density_ceiling"] == pytest.approx(ceiling, abs=1e-4)
    for kind, column in (("hindsight", 0), ("augmented", 1)):
        near = (labels.log_density[column] >= ceiling - CEILING_MARGIN).mean()
        assert described[kind]["share_near_ceiling"] == pytest.approx(near, abs=1e-5)
    text = gcrsl(key[:10])
    assert text.returncode == 0 and "augmented: " in text.stdout and "p50 " in text.stdout
    for prefix, says in (("zz", "no label set"), ("", "2 label sets")):
        bad = gcrsl(prefix)
        assert bad.returncode == 2 and says in bad.stderr and len(bad.stderr.splitlines()) == 1
