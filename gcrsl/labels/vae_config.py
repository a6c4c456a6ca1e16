"""The label estimator's settings (`TrainConfig.vae`): the CVAE, its training, the relabelling.

Kept apart from the estimator (gcrsl.labels.vae) so that building a config does not import it.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import TYPE_CHECKING

from gcrsl.choices import AUGMENTATIONS
from gcrsl.compute import check_precision_name, resolve_precision

if TYPE_CHECKING:
    import torch


@dataclass(frozen=True)
class VAEConfig:
    width: int = 256  # hidden units in each of the encoder's and the decoder's 2 layers
    latent_dim: int = 4  # z dimensions: 2 x the goal's 2 (SPOT)
    beta: float = 0.5  # KL weight of the mean-reduced loss (SPOT)
    steps: int = 30_000  # training updates (SPOT: 100k; 30k from the curve, docs/benchmarks.md)
    batch_size: int = 256  # transitions per update
    lr: float = 1e-3  # Adam learning rate
    samples: int = 500  # L, importance samples per label (paper: 500 on pointmaze)
    goals_per_transition: int = 1  # segment relabellings, i.e. hindsight labels per dataset row
    augment: str = "none"  # augmented goal columns: none | sgda | tgda (set from the run's augment)
    augmented_goals: int = 1  # augmented columns per dataset row, when augment is not none
    tgda_clusters: int | None = None  # k-means clusters of TGDA (set from the run's config)
    tgda_features: str = "state"  # what TGDA clusters: state (RvS family) | xy (DT family)
    goal_discount: float | None = None  # training goals: None = uniform future, else geometric
    precision: str = "auto"  # VAE training: auto | fp32 | bf16 autocast (gcrsl.compute)
    # the importance-sampled estimator's matmuls: auto | fp32 | bf16. fp32 by default: the
    # paired success check of bf16 labels is not settled (docs/benchmarks.md, Precision)
    label_precision: str = "fp32"
    seed: int | None = None  # label-set seed; None: the run's seed. Fixed: one set for all seeds

    def precision_for(self, device: torch.device | str) -> VAEConfig:
        """This config with `auto` precisions resolved for `device` (gcrsl.compute): what a
        label set records and what its cache key holds."""
        return dataclasses.replace(
            self,
            precision=resolve_precision(self.precision, device, "vae.precision"),
            label_precision=resolve_precision(self.label_precision, device, "vae.label_precision"),
        )

    def validate(self) -> None:
        checks = {
            "width": self.width >= 1,
            "latent_dim": self.latent_dim >= 1,
            "beta": self.beta > 0,
            "steps": self.steps >= 1,
            "batch_size": self.batch_size >= 1,
            "lr": self.lr > 0,
            "samples": self.samples >= 1,
            "goals_per_transition": self.goals_per_transition >= 1,
            "augmented_goals": self.augmented_goals >= 1,
        }
        rules = {"beta": "> 0", "lr": "> 0"}
        for key, ok in checks.items():
            if not ok:
                name = "vae.samples (L)" if key == "samples" else f"vae.{key}"
                raise ValueError(
                    f"{name} must be {rules.get(key, '>= 1')}, got {getattr(self, key)}"
                )
        if self.augment not in AUGMENTATIONS:
            raise ValueError(
                f"vae.augment={self.augment!r} is not one of {', '.join(AUGMENTATIONS)}"
            )
        check_precision_name(self.precision, "vae.precision")
        check_precision_name(self.label_precision, "vae.label_precision")
        if self.seed is not None and (
            isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0
        ):
            raise ValueError(f"vae.seed must be an integer >= 0 or None, got {self.seed!r}")
        if self.goal_discount is not None and not 0.0 < self.goal_discount < 1.0:
            raise ValueError(
                f"vae.goal_discount must be in (0, 1) or None, got {self.goal_discount}"
            )

    def label_seed(self, run_seed: int) -> int:
        """The seed of the label set (relabelling, VAE init and batches, IS noise): `seed`
        when set, so that the runs of a sweep share one set, else the run's own seed."""
        return self.seed if self.seed is not None else run_seed

    @property
    def goal_columns(self) -> int:
        """Columns of the label table: hindsight ones first, then augmented ones."""
        return self.goals_per_transition + (self.augmented_goals if self.augment != "none" else 0)

    @property
    def decoder_variance(self) -> float:
        return self.beta * 2 / (2 * self.latent_dim)
