"""Which label set: the content address (cache key) of a label set and its dataset's identity.

The one definition of it: the cache (gcrsl.labels.cache) stores and finds sets by
`label_key`, and a key must not change for the same inputs, or cached sets are lost
(tests/test_label_keys.py checks keys written by earlier code).
"""

from __future__ import annotations

import hashlib
import json
from dataclasses import asdict
from pathlib import Path
from typing import TYPE_CHECKING

from gcrsl.labels.vae_config import VAEConfig

if TYPE_CHECKING:
    import torch

LABEL_VERSION = 2  # bump when the label computation changes: it is part of the cache key


def dataset_fingerprint(path: Path | str) -> str:
    """sha256 of a dataset file's bytes: the dataset's identity in cache keys."""
    digest = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 22), b""):
            digest.update(block)
    return digest.hexdigest()


def label_key(
    fingerprint: str, config: VAEConfig, seed: int, device: torch.device | str = "cpu"
) -> str:
    """Content address of a label set: dataset bytes, relabelling, VAE config, seed, L.

    Only what decides the labels is in it: the augmentation's own keys enter when there is
    an augmentation (so adding them did not change the address of plain label sets). An
    `auto` precision enters as what it resolves to on `device` (`VAEConfig.precision_for`),
    since it means different numbers on different machines."""
    config = config.precision_for(device)
    vae = asdict(config)
    relabelling = {"scheme": "segment", "count": config.goals_per_transition, "seed": seed}
    for key in ("augment", "augmented_goals", "tgda_clusters", "tgda_features"):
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
    spec = {
        "label_version": LABEL_VERSION,
        "dataset_sha256": fingerprint,
        "relabelling": relabelling,
        "vae": vae,
        "vae_seed": seed,
        "samples": config.samples,
    }
    return hashlib.sha256(json.dumps(spec, sort_keys=True).encode()).hexdigest()[:24]
