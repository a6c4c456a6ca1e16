"""Deprecated alias of gcrsl.labels (its vae, estimate, labelset, identity and cache
modules); kept for one release so checkpoints, caches and user imports keep working.
Pickled class paths such as `gcrsl.qvalue.ConditionalVAE` resolve to the classes there."""

from gcrsl.labels.cache import LabelCache, default_cache_dir
from gcrsl.labels.estimate import (
    LOWER_CLIP_PERCENTILE,
    ROWS_PER_PASS,
    augmented_noise_seed,
    compute_labels,
    estimate_log_density,
)
from gcrsl.labels.identity import LABEL_VERSION, dataset_fingerprint, label_key
from gcrsl.labels.labelset import (
    CEILING_MARGIN,
    DESCRIBE_PERCENTILES,
    LabelSet,
    q_input_labels,
    transform_labels,
)
from gcrsl.labels.progress import ColumnProgress, LabelProgress
from gcrsl.labels.vae import (
    FUSED_ONE_HOT_ELEMENTS,
    LOG_STD_MAX,
    LOG_STD_MIN,
    ConditionalVAE,
    train_vae,
    vae_stats,
)
from gcrsl.labels.vae_config import VAEConfig

__all__ = [
    "CEILING_MARGIN",
    "DESCRIBE_PERCENTILES",
    "FUSED_ONE_HOT_ELEMENTS",
    "LABEL_VERSION",
    "LOG_STD_MAX",
    "LOG_STD_MIN",
    "LOWER_CLIP_PERCENTILE",
    "ROWS_PER_PASS",
    "ColumnProgress",
    "ConditionalVAE",
    "LabelCache",
    "LabelProgress",
    "LabelSet",
    "VAEConfig",
    "augmented_noise_seed",
    "compute_labels",
    "dataset_fingerprint",
    "default_cache_dir",
    "estimate_log_density",
    "label_key",
    "q_input_labels",
    "train_vae",
    "transform_labels",
    "vae_stats",
]
