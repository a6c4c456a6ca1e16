"""Label sets written by earlier code are found by this code: same inputs, same label keys.

tests/goldens/label-keys/ holds a tiny dataset (its bytes decide its fingerprint), the
label keys of a few VAE configs and seeds on it, and two cache entries (a plain and an SGDA
set), all written by gcrsl at commit ed11aa2 (tests/goldens/README.md). A key that
changes for the same inputs loses every cached label set, so a failure here is a break, not
a golden to refresh. When a change means to give sets new addresses (it bumps
LABEL_VERSION), refresh on purpose and commit the folder with it:

    GCRSL_UPDATE_LABEL_KEYS=1 python -m pytest tests/test_label_keys.py
"""

import json
import os
import pickle
import shutil
from dataclasses import asdict
from pathlib import Path

import numpy as np
import pytest

from gcrsl.datasets import load_dataset
from gcrsl.labels import (
    ConditionalVAE,
    LabelCache,
    LabelSet,
    VAEConfig,
    dataset_fingerprint,
    label_key,
)
from gcrsl.labels import cache as label_cache

GOLDEN = Path(__file__).parent / "goldens" / "label-keys"
UPDATE = os.environ.get("GCRSL_UPDATE_LABEL_KEYS") == "1"
FIELDS = ("goal_rows", "log_density", "labels")
TINY = {"width": 16, "steps": 20, "samples": 4, "precision": "fp32", "label_precision": "fp32"}
# (config, seed, whether its set is stored): explicit precisions, since `auto` keys depend
# on the machine; the augmented, discounted, multi-column and fixed-seed branches of the key
CASES = [
    (VAEConfig(**TINY), 0, True),
    (VAEConfig(**TINY, augment="sgda"), 0, True),
    (
        VAEConfig(**TINY, augment="tgda", tgda_clusters=8, tgda_features="xy", goal_discount=0.99),
        7,
        False,
    ),
    (VAEConfig(precision="fp32"), 3, False),
    (VAEConfig(precision="bf16", label_precision="bf16", goals_per_transition=2, seed=5), 5, False),
]


def write_golden(dest: Path) -> None:
    """Collect the tiny dataset into `dest` and write its label keys and stored sets."""
    from gcrsl.collect import collect

    shutil.rmtree(dest, ignore_errors=True)
    dest.mkdir(parents=True)
    path = collect("pointmaze-umaze", 60, seed=0, out=dest / "dataset.parquet", progress=False)
    data = load_dataset(path)
    fingerprint = dataset_fingerprint(path)
    cache = LabelCache(dest / "cache")
    sets = []
    for config, seed, cached in CASES:
        key = label_key(fingerprint, config, seed)
        if cached:
            assert cache.get(data, fingerprint, config, seed).meta["key"] == key
        sets.append({"vae": asdict(config), "seed": seed, "key": key, "cached": cached})
    for file in (dest / "cache").iterdir():  # the VAE weights and the log are not needed
        if file.suffix not in (".npz", ".json"):
            file.unlink()
    record = {
        "dataset": "pointmaze-umaze",
        "transitions": len(data),
        "dataset_sha256": fingerprint,
        "sets": sets,
    }
    (dest / "keys.json").write_text(json.dumps(record, indent=2, sort_keys=True) + "\n")


@pytest.fixture(scope="module")
def record() -> dict:
    if UPDATE:
        write_golden(GOLDEN)
    return json.loads((GOLDEN / "keys.json").read_text())


def test_the_stored_datasets_fingerprint_is_its_bytes_sha256(record):
    assert dataset_fingerprint(GOLDEN / "dataset.parquet") == record["dataset_sha256"]


def test_label_keys_are_the_keys_earlier_code_wrote(record):
    assert len(record["sets"]) == len(CASES)
    for stored, (config, seed, _) in zip(record["sets"], CASES, strict=True):
        assert VAEConfig(**stored["vae"]) == config and stored["seed"] == seed
        assert label_key(record["dataset_sha256"], config, seed) == stored["key"]


def test_the_cache_finds_and_loads_the_sets_earlier_code_wrote(record, tmp_path, monkeypatch):
    def refuse(*args, **kwargs):
        raise AssertionError("a stored label set was not found: it would be computed again")

    monkeypatch.setattr(label_cache, "compute_labels", refuse)
    shutil.copytree(GOLDEN / "cache", tmp_path / "cache")
    cache = LabelCache(tmp_path / "cache")
    data = load_dataset(GOLDEN / "dataset.parquet")
    cached = [s for s in record["sets"] if s["cached"]]
    assert sorted(m["key"] for m in cache.entries()) == sorted(s["key"] for s in cached)
    for stored in cached:
        labels = cache.get(
            data, record["dataset_sha256"], VAEConfig(**stored["vae"]), stored["seed"]
        )
        assert labels.meta["key"] == stored["key"] and labels.meta["rows"] == len(data)
        with np.load(GOLDEN / "cache" / f"{stored['key']}.npz") as arrays:
            for field in FIELDS:
                np.testing.assert_array_equal(getattr(labels, field), arrays[field])


def test_pickled_class_paths_of_the_old_module_names_resolve():
    """torch.load of an old checkpoint, or a pickle, names classes by their old modules."""
    for old, name, cls in [
        ("gcrsl.qvalue", "ConditionalVAE", ConditionalVAE),
        ("gcrsl.qvalue", "VAEConfig", VAEConfig),
        ("gcrsl.qvalue", "LabelSet", LabelSet),
        ("gcrsl.qvalue", "LabelCache", LabelCache),
    ]:
        assert pickle.loads(f"c{old}\n{name}\n.".encode()) is cls
