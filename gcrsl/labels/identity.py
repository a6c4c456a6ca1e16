"""Which label set: the content address (cache key) of a label set and its dataset's identity.

The one definition of it: the cache (gcrsl.labels.cache) stores and finds sets by
`label_key`, and a key must not change for the same inputs, or cached sets are lost
(tests/test_label_keys.py checks keys written by earlier code).
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcrsl.labels.vae_config import VAEConfig

if TYPE_CHECKING:
    import torch

LABEL_VERSION = 2  # bump when the label computation changes: it is part of the cache key
# the VAE config's keys that describe the augmentation, not the VAE: in the relabelling
AUGMENTATION_KEYS = ("augment", "augmented_goals", "tgda_clusters", "tgda_features")


def dataset_fingerprint(path: Path | str) -> str:
    """sha256 of a dataset file's bytes: the dataset's identity in cache keys."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            digest.update(block)
    return digest.hexdigest()


def plain(config: VAEConfig) -> VAEConfig:
    """The set without augmentation that an augmented set builds on: the same VAE and
    hindsight labels, which the cache computes once and shares (gcrsl.labels.cache)."""
    return dataclasses.replace(config, augment="none")


def label_spec(config: VAEConfig, seed: int) -> dict[str, Any]:
    """What decides a label set apart from its dataset: the relabelling (and augmentation,
    with its own keys only when there is one, so adding those keys did not change the
    address of plain sets), the VAE config, its seed and the sample count L."""
    vae = asdict(config)
    relabelling = {"scheme": "segment", "count": config.goals_per_transition, "seed": seed}
    for key in AUGMENTATION_KEYS:
        vae.pop(key)
    if config.augment != "none":
        relabelling["augment"] = {
            "kind": config.augment,
            "columns": config.augmented_goals,
            **(
                {"clusters": config.tgda_clusters, "features": config.tgda_features}
                if config.augment == "tgda"
                else {}
            ),
        }
    return {"relabelling": relabelling, "vae": vae, "vae_seed": seed, "samples": config.samples}


def label_key(
    fingerprint: str, config: VAEConfig, seed: int, device: torch.device | str = "cpu"
) -> str:
    """Content address of a label set: `label_spec` on the dataset's bytes, hashed.

    An `auto` precision enters as what it resolves to on `device` (`VAEConfig.precision_for`),
    since it means different numbers on different machines."""
    spec = {
        "label_version": LABEL_VERSION,
        "dataset_sha256": fingerprint,
        **label_spec(config.precision_for(device), seed),
    }
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:24]


ESTIMATOR_KEYS = ("samples", "label_precision")  # the estimate's, not the VAE's


def vae_spec(config: VAEConfig, seed: int) -> dict[str, Any]:
    """What decides a trained VAE: what `train_vae` reads, the VAE config but for the
    estimator's keys (L, the estimate's precision) and the augmentation (the VAE never sees
    augmented goals), and its seed. Label sets with equal specs share one VAE."""
    vae = asdict(config)
    for key in (*AUGMENTATION_KEYS, *ESTIMATOR_KEYS):
        vae.pop(key)
    return {"vae": vae, "vae_seed": seed}


def vae_key(
    fingerprint: str, config: VAEConfig, seed: int, device: torch.device | str = "cpu"
) -> str:
    """Content address of a trained VAE: `vae_spec` on the dataset's bytes, hashed. Label
    sets that differ only in the estimator (the L ablation's) share one VAE
    (gcrsl.labels.cache)."""
    spec = {
        "label_version": LABEL_VERSION,
        "dataset_sha256": fingerprint,
        **vae_spec(config.precision_for(device), seed),
    }
    return "vae-" + hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:24]
