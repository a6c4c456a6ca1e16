"""The Q-function estimator: a conditional VAE of future goals, and the cached Q labels.

By Theorem 3.1 of the paper, Q(s, a, g) is the density of g under the (discounted) future
state distribution given (s, a). We fit p(g | s, a) with a CVAE (encoder q(z | s, a, g),
decoder p(g | s, a, z), prior N(0, I); SPOT's sizes and loss) and estimate log p(g | s, a)
by importance sampling with L samples (paper eq. 8):

    log p(g|s,a) ~= logsumexp_l [log p(g|s,a,z_l) + log p(z_l) - log q(z_l|s,a,g)] - log L.

The decoder is Gaussian with variance beta * d_g / (2 * d_z) in standardised goal units: the
variance that SPOT's mean-reduced loss (MSE + beta * KL) is the ELBO of. Densities are
reported in metres (the goal standardisation's log-Jacobian is added back).

The label the models see is this log-density, clipped below at its 1st percentile and
standardised over the table (zero mean, unit variance). Log, because densities span many
orders of magnitude and a regression target should not; the clip, because far-away goals
have a long tail of very negative log-densities that would dominate the scale; and a
monotone transform keeps what the expectile loss maximises (the in-distribution maximum,
Theorem 4.1) the same. See docs/algorithms.md.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import hashlib
import io
import json
import math
import os
import pickle
import tempfile
import time
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.fs as pafs
import torch
from filelock import FileLock
from torch import nn
from tqdm import tqdm

from gcrsl.compute import (
    autocast,
    check_precision_name,
    native_bf16,
    resolve_precision,
    torch_dtype,
)
from gcrsl.datasets import Dataset
from gcrsl.files import aside_name, atomic_write
from gcrsl.goals import AUGMENTATIONS, augmented_segment_table, future_rows, segment_goal_table
from gcrsl.label_progress import ColumnProgress, LabelProgress
from gcrsl.nets import Normalizer, mlp

LABEL_VERSION = 2  # bump when the label computation changes: it is part of the cache key
LOG_STD_MIN, LOG_STD_MAX = -4.0, 15.0  # SPOT's clamp of the encoder's log std
ROWS_PER_PASS = 16_384  # decoder rows (samples x labels) per pass: activations stay in cache
FUSED_ONE_HOT_ELEMENTS = 1 << 25  # bound on the fused bf16 decoder's one-hot block (64 MiB)
LOWER_CLIP_PERCENTILE = 1.0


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


class ConditionalVAE(nn.Module):
    """q(z | s, a, g) and p(g | s, a, z). Inputs in metres; standardised inside. The
    condition (s, a) is C = D + A wide (6 for the point, 37 for the ant), the goal xy 2."""

    def __init__(self, config: VAEConfig, stats: dict[str, np.ndarray]):
        super().__init__()
        self.config = config
        w, dz, c = config.width, config.latent_dim, len(stats["cond_mean"])
        self.cond_norm = Normalizer(stats["cond_mean"], stats["cond_std"])
        self.goal_norm = Normalizer(stats["goal_mean"], stats["goal_std"])
        self.encoder = nn.Sequential(mlp(c + 2, w, 2, w), nn.ReLU())
        self.enc_mean = nn.Linear(w, dz)
        self.enc_log_std = nn.Linear(w, dz)
        # The decoder's first layer is split so that its (s, a) part is computed once per
        # label rather than once per importance sample.
        self.dec_cond = nn.Linear(c, w)
        self.dec_latent = nn.Linear(dz, w, bias=False)
        self.dec_hidden = nn.Linear(w, w)
        self.dec_out = nn.Linear(w, 2)

    def encode(self, cond: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """Standardised cond (B, C), goal (B, 2) -> posterior mean and std (B, dz)."""
        h = self.encoder(torch.cat([cond, goal], dim=-1))
        # fp32 from here on, also under bf16 autocast: the KL and the importance weights
        # are sums of logs, which bf16's 8 bits of mantissa would blur.
        log_std = self.enc_log_std(h).float().clamp(LOG_STD_MIN, LOG_STD_MAX)
        return self.enc_mean(h).float(), log_std.exp()

    def decode(self, cond_features: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """cond_features (..., W) from dec_cond, z (..., dz) -> standardised goal mean (..., 2)."""
        h = torch.relu(cond_features + self.dec_latent(z))
        return self.dec_out(torch.relu(self.dec_hidden(h)))

    def _decode_in_place(
        self, cond_features: torch.Tensor, z: torch.Tensor, dtype: torch.dtype = torch.float32
    ) -> torch.Tensor:
        """`decode` for inference, without temporaries: (B, W), (L, B, dz) -> (L, B, 2) fp32.

        `dtype` is the format of the hidden activations and matmuls (float32 or bfloat16);
        the output comes back as float32. bf16 on a CPU takes `_decode_fused_bf16`."""
        if dtype == torch.bfloat16 and z.device.type == "cpu" and _FUSED_LINEAR is not None:
            return self._decode_fused_bf16(cond_features, z)
        samples, batch, dz = z.shape
        w_latent, w_hidden, w_out = (
            layer.weight.t().to(dtype) for layer in (self.dec_latent, self.dec_hidden, self.dec_out)
        )
        h = torch.mm(z.reshape(-1, dz).to(dtype), w_latent).view(samples, batch, -1)
        h += cond_features.to(dtype)
        h.relu_()
        h = torch.addmm(self.dec_hidden.bias.to(dtype), h.view(samples * batch, -1), w_hidden)
        h.relu_()
        out = torch.addmm(self.dec_out.bias.to(dtype), h, w_out)
        return out.view(samples, batch, -1).float()

    def _decode_fused_bf16(self, cond_features: torch.Tensor, z: torch.Tensor) -> torch.Tensor:
        """The bf16 decoder as two oneDNN matmuls with the ReLU fused in, (B, W), (L, B, dz)
        -> (L, B, 2) fp32.

        Once AMX does the matmuls, the element-wise passes over the (L x B x W) activations
        (the broadcast add of each label's (s, a) features, the ReLUs) cost more than the
        matmuls. So the first layer takes [z, one-hot(label)] against [W_latent, features^T]:
        the one-hot column picks the row's own (s, a) features inside the matmul, which
        accumulates in fp32 and rounds once; the ReLU runs in the matmul's epilogue.
        About 1.8x the labels/s of `_decode_in_place` at width 256, one thread
        (docs/benchmarks.md)."""
        samples, batch, dz = z.shape
        # the one-hot block is (L, B, B): labels go through in groups small enough that it
        # stays under FUSED_ONE_HOT_ELEMENTS (the estimator's passes, B = ROWS_PER_PASS / L,
        # fit in one group for every L >= 8; a direct call with many labels is split)
        group = max(1, math.isqrt(FUSED_ONE_HOT_ELEMENTS // samples))
        if batch > group:
            parts = [
                self._decode_fused_bf16(cond_features[lo : lo + group], z[:, lo : lo + group])
                for lo in range(0, batch, group)
            ]
            return torch.cat(parts, dim=1)
        onehot = _one_hot(batch, z.device).expand(samples, batch, batch)
        x = torch.cat([z.to(torch.bfloat16), onehot], dim=-1).view(samples * batch, dz + batch)
        w_first = torch.cat([self.dec_latent.weight, cond_features.t()], dim=1)  # (W, dz + B)
        h = _FUSED_LINEAR(x, w_first.to(torch.bfloat16), None, "relu", [], "")
        hidden = self.dec_hidden
        h = _FUSED_LINEAR(
            h, hidden.weight.to(torch.bfloat16), hidden.bias.to(torch.bfloat16), "relu", [], ""
        )
        out = torch.addmm(
            self.dec_out.bias.to(torch.bfloat16), h, self.dec_out.weight.t().to(torch.bfloat16)
        )
        return out.view(samples, batch, -1).float()

    def loss(self, cond: torch.Tensor, goal: torch.Tensor) -> tuple[torch.Tensor, dict]:
        """SPOT's loss: mean squared reconstruction + beta * mean KL. Inputs in metres."""
        cond, goal = self.cond_norm(cond), self.goal_norm(goal)
        mean, std = self.encode(cond, goal)
        z = mean + std * torch.randn_like(std)
        recon = self.decode(self.dec_cond(cond), z)
        recon_loss = (recon - goal).square().mean()
        kl = -0.5 * (1 + 2 * std.log() - mean.square() - std.square()).mean()
        loss = recon_loss + self.config.beta * kl
        # detached tensors, not floats: reading them every step would sync a GPU each update
        return loss, {
            "vae/loss": loss.detach(),
            "vae/recon": recon_loss.detach(),
            "vae/kl": kl.detach(),
        }

    @torch.inference_mode()
    def log_prob(
        self, cond: torch.Tensor, goal: torch.Tensor, samples: int, generator: torch.Generator
    ) -> torch.Tensor:
        """Importance-sampled log p(g | s, a) in log(1/m^2). cond (B, C), goal (B, 2) -> (B,)."""
        cond, goal = self.cond_norm(cond), self.goal_norm(goal)
        mean, std = self.encode(cond, goal)
        eps = torch.randn((samples, *mean.shape), generator=generator, device=mean.device)
        z = mean + std * eps  # (L, B, dz)
        dtype = torch_dtype(self.config.label_precision, mean.device)
        recon = self._decode_in_place(self.dec_cond(cond), z, dtype)  # (L, B, 2)
        var = self.config.decoder_variance
        log_lik = -0.5 * (goal - recon).square().sum(-1) / var - math.log(2 * math.pi * var)
        # log p(z) - log q(z | .) with z = mean + std * eps; the 2*pi terms cancel
        log_ratio = -0.5 * z.square().sum(-1) + 0.5 * eps.square().sum(-1) + std.log().sum(-1)
        log_p = torch.logsumexp(log_lik + log_ratio, dim=0) - math.log(samples)
        return log_p - self.goal_norm.std.log().sum()


# oneDNN's matmul with a fused element-wise epilogue (what inductor's CPU fusion calls);
# None where this torch has no oneDNN, or where the CPU has no native bf16 (oneDNN has no
# bf16 primitive there: "could not create a primitive descriptor"), and the plain path runs
_FUSED_LINEAR = getattr(torch.ops.mkldnn, "_linear_pointwise", None)
if not torch.backends.mkldnn.is_available() or not native_bf16(torch.device("cpu")):
    _FUSED_LINEAR = None


@functools.cache
def _one_hot(batch: int, device: torch.device) -> torch.Tensor:
    return torch.eye(batch, dtype=torch.bfloat16, device=device)


def vae_stats(data: Dataset) -> dict[str, np.ndarray]:
    cond = np.concatenate([data.observations, data.actions], axis=1)
    goals = data.next_achieved_goals
    return {
        "cond_mean": cond.mean(0),
        "cond_std": cond.std(0),
        "goal_mean": goals.mean(0),
        "goal_std": goals.std(0),
    }


def train_vae(
    data: Dataset,
    config: VAEConfig,
    seed: int,
    progress: bool = False,
    device: torch.device | str = "cpu",
    on_update: Callable[[int, ConditionalVAE], None] | None = None,
) -> tuple[ConditionalVAE, dict[str, float]]:
    """Fit the CVAE on (s, a, future goal) triples; returns the model and final loss terms.

    Uses its own torch RNG stream: the caller's global torch RNG state is left untouched.
    `on_update(step, model)`, if given, is called after every update (benchmarks use it to
    measure the model part-way through).
    """
    with torch.random.fork_rng(devices=[]):
        torch.manual_seed(seed)
        return _train_vae(data, config, seed, progress, torch.device(device), on_update)


def _train_vae(
    data: Dataset,
    config: VAEConfig,
    seed: int,
    progress: bool,
    device: torch.device,
    on_update: Callable[[int, ConditionalVAE], None] | None = None,
) -> tuple[ConditionalVAE, dict[str, float]]:
    rng = np.random.default_rng(seed)
    model = ConditionalVAE(config, vae_stats(data)).to(device)
    # fused: one kernel for all parameters instead of a loop of small ops per tensor
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, fused=True)
    cond_all = torch.from_numpy(np.concatenate([data.observations, data.actions], axis=1))
    goals_all = torch.from_numpy(np.ascontiguousarray(data.next_achieved_goals))
    cond_all, goals_all = cond_all.to(device), goals_all.to(device)
    row_end = data.row_episode_end
    recent: list[dict[str, torch.Tensor]] = []
    for step in tqdm(range(config.steps), desc="train VAE", disable=not progress, mininterval=2):
        rows = rng.integers(len(data), size=config.batch_size)
        if config.goal_discount is None:
            goal_rows = future_rows(rows, row_end, rng)
        else:
            offsets = rng.geometric(1.0 - config.goal_discount, size=len(rows)) - 1
            goal_rows = np.minimum(rows + offsets, row_end[rows] - 1)
        rows_t = torch.from_numpy(rows).to(device)
        goal_rows_t = torch.from_numpy(goal_rows).to(device)
        with autocast(device, config.precision):
            loss, info = model.loss(cond_all[rows_t], goals_all[goal_rows_t])
        optimizer.zero_grad(set_to_none=True)
        loss.backward()
        optimizer.step()
        recent = [*recent[-99:], info]
        if on_update is not None:
            on_update(step + 1, model)
    final = {k: float(torch.stack([r[k] for r in recent]).mean()) for k in recent[-1]}
    model.eval()
    return model, final


def estimate_log_density(
    model: ConditionalVAE,
    data: Dataset,
    rows: np.ndarray,
    goal_rows: np.ndarray,
    samples: int,
    seed: int,
    progress: bool = False,
    checkpoint: ColumnProgress | None = None,
) -> np.ndarray:
    """log p(g | s, a) for (row, goal row) pairs (n,) -> (n,) float32, batched, on the
    model's device, with the model's `label_precision`.

    With `checkpoint` (gcrsl.label_progress), it starts after the rows saved there, with the
    generator state saved after them, and saves its progress every `every_seconds`: the
    result has the same bytes with or without stops."""
    device = next(model.parameters()).device
    generator = torch.Generator(device=device).manual_seed(seed)
    cond_all = np.concatenate([data.observations, data.actions], axis=1)
    goals_all = data.next_achieved_goals
    chunk = max(1, ROWS_PER_PASS // samples)
    out = np.empty(len(rows), dtype=np.float32)
    start = 0
    saved = checkpoint.load(len(rows), chunk) if checkpoint is not None else None
    if saved is not None:
        done, state = saved
        start = len(done)
        out[:start] = done
        generator.set_state(state)
    for lo in tqdm(
        range(start, len(rows), chunk),
        desc=f"Q labels (L={samples})",
        disable=not progress,
        mininterval=2,
    ):
        hi = min(lo + chunk, len(rows))
        cond = torch.from_numpy(cond_all[rows[lo:hi]]).to(device)
        goal = torch.from_numpy(goals_all[goal_rows[lo:hi]]).to(device)
        out[lo:hi] = model.log_prob(cond, goal, samples, generator).cpu().numpy()
        if checkpoint is not None and hi < len(rows) and checkpoint.due():
            checkpoint.save(out[:hi], generator.get_state(), len(rows), chunk)
    return out


DESCRIBE_PERCENTILES = (1, 5, 25, 50, 75, 95, 99)  # of log p in LabelSet.describe
CEILING_MARGIN = 0.1  # nats: a label this close to the decoder's peak density is "at the ceiling"


@dataclass
class LabelSet:
    """Fixed goals and their Q labels for every dataset row. G = goal columns: the
    `hindsight_columns` segment relabellings first, then the augmented ones."""

    goal_rows: np.ndarray  # (G, N) int64: row j whose next xy is the goal
    log_density: np.ndarray  # (G, N) float32: log p(g | s, a), metres
    labels: np.ndarray  # (G, N) float32: clipped and standardised log density
    meta: dict[str, Any] = field(default_factory=dict)

    @property
    def hindsight_columns(self) -> int:
        return int(self.meta.get("vae", {}).get("goals_per_transition", len(self.goal_rows)))

    @property
    def augmented_columns(self) -> int:
        return len(self.goal_rows) - self.hindsight_columns

    def describe(self) -> dict[str, Any]:
        """What the labels look like, per goal kind ("hindsight": the segment relabellings;
        "augmented": the SGDA/TGDA columns, if any): the count, percentiles of log p(g | s, a)
        (DESCRIBE_PERCENTILES, metres), the share at or below the clip floor, the share
        within CEILING_MARGIN of the decoder's peak density (sets that record it), and the
        range of the training labels (the clamp bounds of `q_condition: clamp`)."""
        floor = float(self.meta.get("log_density", {}).get("floor", self.log_density.min()))
        ceiling = self.meta.get("log_density", {}).get("ceiling")
        kinds = {"hindsight": slice(0, self.hindsight_columns)}
        if self.augmented_columns:
            kinds["augmented"] = slice(self.hindsight_columns, None)
        out: dict[str, Any] = {}
        for kind, columns in kinds.items():
            log_p = self.log_density[columns].astype(np.float64).ravel()
            labels = self.labels[columns].ravel()
            out[kind] = {
                "labels": int(log_p.size),
                "log_density_percentiles": {
                    str(q): float(v)
                    for q, v in zip(
                        DESCRIBE_PERCENTILES,
                        np.percentile(log_p, DESCRIBE_PERCENTILES),
                        strict=True,
                    )
                },
                "share_at_floor": float((log_p <= floor).mean()),
                **(
                    {"share_near_ceiling": float((log_p >= ceiling - CEILING_MARGIN).mean())}
                    if ceiling is not None
                    else {}
                ),
                "label_min": float(labels.min()),
                "label_max": float(labels.max()),
            }
        return {
            "key": self.meta.get("key"),
            "dataset": self.meta.get("dataset"),
            "seed": self.meta.get("seed"),
            "augment": self.meta.get("vae", {}).get("augment"),
            "log_density_floor": floor,
            "log_density_ceiling": ceiling,
            "label_min": float(self.labels.min()),
            "label_max": float(self.labels.max()),
            **out,
        }


def compute_labels(
    data: Dataset,
    config: VAEConfig,
    seed: int,
    progress: bool = False,
    device: torch.device | str = "cpu",
    base: tuple[LabelSet, ConditionalVAE] | None = None,
    partial: LabelProgress | None = None,
) -> tuple[LabelSet, ConditionalVAE]:
    """Relabel (segment table), train the VAE, estimate and standardise the labels.

    `partial`: where this set's progress is saved and resumed from (gcrsl.label_progress;
    `LabelCache.get` passes it): a saved VAE is loaded instead of trained, and each column
    continues where it stopped. The arrays are the same bytes either way.

    `base`: the plain set (no augmentation) of the same dataset, VAE config and seed, with
    its VAE, which `LabelCache.get` passes for an augmented set. Its VAE and hindsight
    columns are what this would compute anyway (the VAE never sees augmented goals), so
    they are reused and only the augmented columns are estimated; the result is the same
    bytes either way. Each augmented column draws its importance samples from its own
    stream (`augmented_noise_seed`), so it does not depend on how the others were made."""
    config.validate()
    config = config.precision_for(torch.device(device))
    start = time.perf_counter()
    if base is None:
        goal_rows = segment_goal_table(data, config.goals_per_transition, seed=seed)
        saved = partial.load_vae() if partial is not None else None
        if saved is None:
            if partial is not None:  # columns estimated with another VAE would not continue
                partial.clear()  # this one's (training is only bitwise-repeatable per machine)
            model, vae_info = train_vae(data, config, seed, progress=progress, device=device)
            if partial is not None:
                partial.save_vae(model, vae_info)
        else:
            state, vae_info = saved
            with torch.random.fork_rng(devices=[]):  # as train_vae: leave the global RNG be
                model = ConditionalVAE(config, vae_stats(data)).to(device)
            model.load_state_dict(state)
            model.eval()
    else:
        plain, model = base
        goal_rows, vae_info = plain.goal_rows, plain.meta["vae_final"]
    vae_seconds = time.perf_counter() - start
    start = time.perf_counter()
    if base is None:
        hindsight = estimate_log_density(
            model,
            data,
            np.tile(np.arange(len(data)), len(goal_rows)),
            goal_rows.reshape(-1),
            config.samples,
            seed + 1,
            progress=progress,
            checkpoint=partial.column("hindsight") if partial is not None else None,
        ).reshape(goal_rows.shape)
    else:
        hindsight = base[0].log_density
    columns, densities = [goal_rows], [hindsight]
    for c in range(config.augmented_goals if config.augment != "none" else 0):
        # each augmented column augments a hindsight column's segments (cycling through them)
        column = augmented_segment_table(
            data,
            goal_rows[c % config.goals_per_transition],
            config.augment,
            config.tgda_clusters,
            config.tgda_features,
            seed=seed + 1000 * (c + 1),
        )
        columns.append(column[None])
        densities.append(
            estimate_log_density(
                model,
                data,
                np.arange(len(data)),
                column,
                config.samples,
                augmented_noise_seed(seed, c),
                progress=progress,
                checkpoint=partial.column(f"augmented-{c}") if partial is not None else None,
            )[None]
        )
    goal_rows, log_density = np.concatenate(columns), np.concatenate(densities)
    label_seconds = time.perf_counter() - start
    floor = float(np.percentile(log_density, LOWER_CLIP_PERCENTILE))
    clipped = np.maximum(log_density, floor)
    mean, std = float(clipped.mean()), float(clipped.std())
    labels = ((clipped - mean) / max(std, 1e-6)).astype(np.float32)
    resumed = partial.resumed if partial is not None else {"vae": False, "rows": {}}
    estimated = (
        log_density.size
        - (hindsight.size if base is not None else 0)
        - sum(resumed["rows"].values())
    )
    meta = {
        "label_version": LABEL_VERSION,
        "vae": asdict(config),
        "seed": seed,
        "dataset": data.name,
        "rows": len(data),
        "log_density": {
            "floor": floor,
            # the decoder's peak density, -log(2 pi var) - log|goal std|: its variance is
            # fixed, so no exact log p exceeds this (labels crowding under it lose
            # resolution); an importance-sampled estimate can land a little above it
            "ceiling": float(
                -math.log(2 * math.pi * config.decoder_variance) - model.goal_norm.std.log().sum()
            ),
            "mean": mean,
            "std": std,
            "min": float(log_density.min()),
            "max": float(log_density.max()),
        },
        "vae_final": vae_info,
        # the work done here: with a base, no VAE training and only the augmented labels
        "seconds": {"vae": vae_seconds, "labels": label_seconds},
        "labels_estimated": estimated,
        "labels_per_second": estimated / max(label_seconds, 1e-9),
        "device": str(device),
        "threads": torch.get_num_threads(),
    }
    if base is not None:
        meta["reused"] = {"vae_and_hindsight_of": base[0].meta.get("key")}
    if resumed["vae"] or resumed["rows"]:
        # a stopped computation's saved state: its VAE, and per column the rows done
        meta["resumed"] = resumed
    return LabelSet(goal_rows, log_density.astype(np.float32), labels, meta), model


def augmented_noise_seed(seed: int, column: int) -> int:
    """The importance-sampling seed of augmented column `column` (0-based) of a label set
    with seed `seed`: its own stream, apart from the hindsight columns' `seed + 1`."""
    return int(np.random.SeedSequence([seed, column, 1]).generate_state(1)[0])


def transform_labels(labels: LabelSet, kind: str) -> LabelSet:
    """The label set with the training targets of `label_transform` `kind`:

    - "log": the cached labels, log p clipped below at its 1st percentile and standardised;
    - "density": p = exp(log p) divided by its 99th percentile and clipped to [0, 1], a
      bounded density (the paper's Q is a density, Theorem 3.1); the top 1 % share the
      label 1, so a few sharp peaks do not squeeze every other label towards 0.
    Both are monotone in log p, so the arg-max the expectile loss seeks is the same."""
    if kind == "log":
        return labels
    if kind != "density":
        raise ValueError(f"label_transform={kind!r} is not one of log, density")
    density = np.exp(labels.log_density.astype(np.float64))
    scale = float(np.percentile(density, 99))
    values = np.clip(density / max(scale, 1e-300), 0.0, 1.0).astype(np.float32)
    meta = {**labels.meta, "label_transform": {"kind": kind, "p99_density": scale}}
    return LabelSet(labels.goal_rows, labels.log_density, values, meta)


def q_input_labels(labels: LabelSet, kind: str) -> LabelSet:
    """The label set with the Q targets of `q_input` `kind`, on the same goal table:

    - "label": the labels as they are (GCReinSL);
    - "constant": 0 everywhere, so the actor is RvS/DT on GCReinSL's fixed goal table with
      no information in its Q input (the "same goals, no Q" control);
    - "flag": 1 for a hindsight goal, 0 for an augmented one: a switch with the order that
      hindsight and augmented labels mostly have, and no value in it (the "switch, not
      value" control). The value model fits it with the same expectile loss."""
    if kind == "label":
        return labels
    if kind == "constant":
        values = np.zeros_like(labels.labels)
    elif kind == "flag":
        values = np.zeros_like(labels.labels)
        values[: labels.hindsight_columns] = 1.0
    else:
        raise ValueError(f"q_input={kind!r} is not one of label, constant, flag")
    return LabelSet(labels.goal_rows, labels.log_density, values, {**labels.meta, "q_input": kind})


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


class LabelCache:
    """Content-addressed store of label sets on a local path or a pyarrow.fs URI.

    `get` returns the stored set for a key, or computes it once: a file lock next to the
    entry (local storage) or in the local temp folder (remote storage) lets one process
    compute while the others wait and then read. Entries are written to a temporary name and
    moved into place, so a reader sees a whole entry or none. Each computation appends a
    line to `computations.log`. A computation keeps its progress in `<key>.partial/`, and
    one that was stopped resumes from it (gcrsl.label_progress).
    """

    def __init__(self, root: str | Path | None = None, filesystem: pafs.FileSystem | None = None):
        """`root`: a local path or a pyarrow.fs URI (s3://..., gs://...); or, with
        `filesystem`, a path inside that filesystem (any pyarrow FileSystem)."""
        root = str(root or default_cache_dir())
        if filesystem is not None:
            self.fs, self.root = filesystem, root
        elif "://" in root:
            self.fs, self.root = pafs.FileSystem.from_uri(root)
        else:
            self.fs, self.root = pafs.LocalFileSystem(), str(Path(root).expanduser().resolve())
        self.uri = root
        self.local = isinstance(self.fs, pafs.LocalFileSystem)
        self.fs.create_dir(self.root, recursive=True)

    def path(self, key: str, suffix: str = ".npz") -> str:
        return f"{self.root}/{key}{suffix}"

    def exists(self, key: str) -> bool:
        return self.fs.get_file_info(self.path(key)).type == pafs.FileType.File

    def lock_path(self, key: str) -> str:
        if self.local:
            return self.path(key, ".lock")
        return os.path.join(tempfile.gettempdir(), f"gcrsl-labels-{key}.lock")

    def get(
        self,
        data: Dataset,
        fingerprint: str,
        config: VAEConfig,
        seed: int,
        progress: bool = False,
        device: torch.device | str = "cpu",
    ) -> LabelSet:
        """The label set of (dataset, config, seed), computed on `device` if absent. The
        device is not part of the key: a set computed on a GPU serves CPU runs too (the
        precisions are, with `auto` resolved for `device`)."""
        config = config.precision_for(torch.device(device))
        key = label_key(fingerprint, config, seed, device)
        if self.exists(key):
            stored = self._load_or_set_aside(key)
            if stored is not None:
                self.partial(key).clear()  # left by a process stopped after the commit
                return stored
        with FileLock(self.lock_path(key)):
            if self.exists(key):  # computed by another process while we waited
                stored = self._load_or_set_aside(key)
                if stored is not None:
                    return stored
            base = None
            if config.augment != "none":
                base = self._plain_base(data, fingerprint, config, seed, progress, device)
            partial = self.partial(key, device)
            labels, model = compute_labels(
                data, config, seed, progress=progress, device=device, base=base, partial=partial
            )
            labels.meta.update({"key": key, "dataset_sha256": fingerprint})
            state = {k: v.cpu() for k, v in model.state_dict().items()}
            self._write_bytes(self.path(key, ".vae.pt"), _torch_bytes(state))
            self._write_bytes(self.path(key, ".json"), json.dumps(labels.meta, indent=2).encode())
            self._write_bytes(self.path(key), _npz_bytes(labels))  # the commit point
            partial.clear()
            self._log_computation(key, labels.meta)
            return labels

    def partial(self, key: str, device: torch.device | str = "cpu") -> LabelProgress:
        """The saved progress of the computation of `key` (gcrsl.label_progress)."""
        return LabelProgress(self.fs, self.path(key, ".partial"), self._write_bytes, device)

    def _plain_base(
        self,
        data: Dataset,
        fingerprint: str,
        config: VAEConfig,
        seed: int,
        progress: bool,
        device: torch.device | str,
    ) -> tuple[LabelSet, ConditionalVAE] | None:
        """The plain set (augment none) of an augmented config, computed if absent, with its
        VAE: an augmented set shares its VAE and hindsight columns, so the TGDA and SGDA
        sets of one seed train one VAE. None if the stored VAE cannot be read (then the
        augmented set is computed from scratch, with the same result)."""
        plain_config = dataclasses.replace(config, augment="none")
        plain = self.get(data, fingerprint, plain_config, seed, progress, device)
        key = plain.meta["key"]
        try:
            with self.fs.open_input_file(self.path(key, ".vae.pt")) as f:
                state = torch.load(io.BytesIO(f.read()), map_location=device, weights_only=True)
            model = ConditionalVAE(plain_config, vae_stats(data)).to(device)
            model.load_state_dict(state)
        except (OSError, RuntimeError, EOFError, pickle.UnpicklingError) as exc:
            warnings.warn(
                f"label cache: the VAE of {key} is unreadable ({exc}); computing the "
                "augmented set from scratch",
                stacklevel=3,
            )
            return None
        return plain, model.eval()

    def load(self, key: str) -> LabelSet:
        with self.fs.open_input_file(self.path(key)) as f:
            payload = np.load(io.BytesIO(f.read()))
            return LabelSet(
                goal_rows=payload["goal_rows"],
                log_density=payload["log_density"],
                labels=payload["labels"],
                meta=json.loads(str(payload["meta"])),
            )

    def _load_or_set_aside(self, key: str) -> LabelSet | None:
        """The stored set, or None after moving an unreadable entry aside (it is rebuilt)."""
        try:
            return self.load(key)
        except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError) as exc:
            aside = aside_name(self.path(key))
            with contextlib.suppress(OSError):  # another process moved it first
                self.fs.move(self.path(key), aside)
            warnings.warn(
                f"label cache entry {self.path(key)} is unreadable ({exc}); moved it to "
                f"{aside} and computing it again",
                stacklevel=3,
            )
            return None

    def entries(self) -> list[dict[str, Any]]:
        """The metadata of every whole label set in the cache (its .npz present), by key."""
        selector = pafs.FileSelector(self.root, allow_not_found=True)
        names = {info.base_name for info in self.fs.get_file_info(selector)}
        metas = []
        for name in sorted(names):
            key = name.removesuffix(".npz")
            if key == name or f"{key}.json" not in names:
                continue
            with self.fs.open_input_stream(self.path(key, ".json")) as f:
                metas.append(json.loads(f.read().decode()))
        return metas

    def in_progress(self) -> list[dict[str, Any]]:
        """The label sets whose computation has saved progress and no whole entry yet:
        [{"key", "vae", "columns"}] (LabelProgress.summary), by key."""
        selector = pafs.FileSelector(self.root, allow_not_found=True)
        keys = sorted(
            info.base_name.removesuffix(".partial")
            for info in self.fs.get_file_info(selector)
            if info.type == pafs.FileType.Directory and info.base_name.endswith(".partial")
        )
        return [{"key": k, **self.partial(k).summary()} for k in keys if not self.exists(k)]

    def resolve_key(self, prefix: str) -> str:
        """The key of the one whole entry that starts with `prefix`; ValueError otherwise."""
        keys = [m["key"] for m in self.entries() if m.get("key", "").startswith(prefix)]
        if len(keys) != 1:
            found = "no label set" if not keys else f"{len(keys)} label sets"
            raise ValueError(
                f"{found} in {self.uri} with a key starting {prefix!r}; `gcrsl labels "
                f"--cache-dir {self.uri}` lists them"
            )
        return keys[0]

    def computations(self) -> list[dict[str, Any]]:
        """One record per label computation ever done in this cache."""
        path = self.path("computations", ".log")
        if self.fs.get_file_info(path).type != pafs.FileType.File:
            return []
        with self.fs.open_input_stream(path) as f:
            return [json.loads(line) for line in f.read().decode().splitlines() if line]

    def _write_bytes(self, path: str, payload: bytes) -> None:
        if self.local:
            atomic_write(path, payload)
            return
        # a remote store: write a temporary object, then move it into place (a rename where
        # the filesystem has one); the temporary object never outlives a failure
        tmp = f"{path}.tmp-{os.getpid()}-{time.monotonic_ns()}"
        try:
            with self.fs.open_output_stream(tmp) as f:
                f.write(payload)
            self.fs.move(tmp, path)
        except BaseException:
            with contextlib.suppress(OSError):
                self.fs.delete_file(tmp)
            raise

    def _log_computation(self, key: str, meta: dict[str, Any]) -> None:
        record = {
            "key": key,
            "pid": os.getpid(),
            "time": time.time(),
            "seed": meta["seed"],
            "dataset": meta["dataset"],
            "samples": meta["vae"]["samples"],
            "seconds": meta["seconds"],
        }
        if "resumed" in meta:
            record["resumed"] = meta["resumed"]
        path = self.path("computations", ".log")
        with FileLock(self.lock_path("computations")):
            old = b""
            if self.fs.get_file_info(path).type == pafs.FileType.File:
                with self.fs.open_input_stream(path) as f:
                    old = f.read()
            self._write_bytes(path, old + (json.dumps(record) + "\n").encode())


def default_cache_dir() -> Path:
    """$GCRSL_CACHE_DIR, else ~/.cache/gcrsl/labels."""
    env = os.environ.get("GCRSL_CACHE_DIR")
    base = Path(env) if env else Path.home() / ".cache" / "gcrsl" / "labels"
    return base.expanduser().resolve()


def _npz_bytes(labels: LabelSet) -> bytes:
    buf = io.BytesIO()
    np.savez(
        buf,
        goal_rows=labels.goal_rows,
        log_density=labels.log_density,
        labels=labels.labels,
        meta=np.array(json.dumps(labels.meta)),
    )
    return buf.getvalue()


def _torch_bytes(state: dict) -> bytes:
    buf = io.BytesIO()
    torch.save(state, buf)
    return buf.getvalue()
