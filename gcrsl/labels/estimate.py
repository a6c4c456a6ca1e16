"""Q labels from the CVAE: importance-sampled log-densities, clipped and standardised.

log p(g | s, a) is estimated by importance sampling with L samples (paper eq. 8):

    log p(g|s,a) ~= logsumexp_l [log p(g|s,a,z_l) + log p(z_l) - log q(z_l|s,a,g)] - log L.

The label is this log-density (metres), clipped below at its 1st percentile and standardised
over the table. Log, because densities span many orders of magnitude; the clip, because
far-away goals have a long tail that would dominate the scale; a monotone transform keeps
the in-distribution maximum the expectile loss seeks (Theorem 4.1; docs/algorithms.md).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import asdict

import numpy as np
import torch
from tqdm import tqdm

from gcrsl.datasets import Dataset
from gcrsl.goals import augmented_segment_table, segment_goal_table
from gcrsl.labels.identity import LABEL_VERSION
from gcrsl.labels.labelset import LabelSet
from gcrsl.labels.progress import ColumnProgress, LabelProgress
from gcrsl.labels.vae import ConditionalVAE, VAEConfig, train_vae, vae_stats

ROWS_PER_PASS = 16_384  # decoder rows (samples x labels) per pass: activations stay in cache
LOWER_CLIP_PERCENTILE = 1.0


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

    With `checkpoint` (gcrsl.labels.progress), it starts after the rows saved there, with the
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


def compute_labels(
    data: Dataset,
    config: VAEConfig,
    seed: int,
    progress: bool = False,
    device: torch.device | str = "cpu",
    base: tuple[LabelSet, ConditionalVAE] | None = None,
    partial: LabelProgress | None = None,
    vae: tuple[ConditionalVAE, dict[str, float], str] | None = None,
    vae_ready: Callable[[ConditionalVAE, dict[str, float]], None] | None = None,
) -> tuple[LabelSet, ConditionalVAE]:
    """Relabel (segment table), train the VAE, estimate and standardise the labels.

    `partial`: where this set's progress is saved and resumed from (gcrsl.labels.progress;
    `LabelCache.get` passes it): a saved VAE is loaded instead of trained, and each column
    continues where it stopped. The arrays are the same bytes either way.

    `base`: the plain set (no augmentation) of the same dataset, VAE config and seed, with
    its VAE, which `LabelCache.get` passes for an augmented set. Its VAE and hindsight
    columns are what this would compute anyway (the VAE never sees augmented goals), so
    they are reused and only the augmented columns are estimated; the result is the same
    bytes either way. Each augmented column draws its importance samples from its own
    stream (`augmented_noise_seed`), so it does not depend on how the others were made.

    `vae`: (model, its final loss terms, its key) of a VAE trained for another set that
    differs from this one only in the estimator's keys (`identity.vae_key`), which
    `LabelCache.get` passes: it is what training would give (training is seeded), so it is
    used instead of training one. `vae_ready(model, loss terms)` is called once this set's
    own VAE is trained (or loaded from `partial`), before any label is estimated: the cache
    keeps it there for the sets that differ only in L, which wait for it."""
    config.validate()
    config = config.precision_for(torch.device(device))
    start = time.perf_counter()
    if base is None:
        hindsight_rows = segment_goal_table(data, config.goals_per_transition, seed=seed)
        if vae is not None:
            model, vae_info, _ = vae
        else:
            model, vae_info = _trained_or_saved_vae(data, config, seed, progress, device, partial)
            if vae_ready is not None:
                vae_ready(model, vae_info)
    else:
        plain, model = base
        hindsight_rows, vae_info = plain.goal_rows, plain.meta["vae_final"]
    vae_seconds = time.perf_counter() - start
    start = time.perf_counter()
    if base is None:
        hindsight = _hindsight_log_density(
            model, data, hindsight_rows, config, seed, progress, partial
        )
    else:
        hindsight = base[0].log_density
    augmented = _augmented_columns(model, data, hindsight_rows, config, seed, progress, partial)
    goal_rows = np.concatenate([hindsight_rows, *(rows for rows, _ in augmented)])
    log_density = np.concatenate([hindsight, *(density for _, density in augmented)])
    label_seconds = time.perf_counter() - start
    labels, scale = _clipped_and_standardised(log_density)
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
            "floor": scale["floor"],
            "ceiling": _density_ceiling(model, config),
            "mean": scale["mean"],
            "std": scale["std"],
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
    elif vae is not None:
        meta["seconds"]["vae"] = 0.0  # trained for another set: no VAE training here
        meta["reused"] = {"vae": vae[2]}
    if resumed["vae"] or resumed["rows"]:
        # a stopped computation's saved state: its VAE, and per column the rows done
        meta["resumed"] = resumed
    return LabelSet(goal_rows, log_density.astype(np.float32), labels, meta), model


def _trained_or_saved_vae(
    data: Dataset,
    config: VAEConfig,
    seed: int,
    progress: bool,
    device: torch.device | str,
    partial: LabelProgress | None,
) -> tuple[ConditionalVAE, dict[str, float]]:
    """The set's VAE in eval mode and its final loss terms: loaded from `partial` where a
    stopped computation saved it, else trained (and saved there)."""
    saved = partial.load_vae() if partial is not None else None
    if saved is None:
        if partial is not None:  # columns estimated with another VAE would not continue
            partial.clear()  # this one's (training is only bitwise-repeatable per machine)
        model, vae_info = train_vae(data, config, seed, progress=progress, device=device)
        if partial is not None:
            partial.save_vae(model, vae_info)
        return model, vae_info
    state, vae_info = saved
    with torch.random.fork_rng(devices=[]):  # as train_vae: leave the global RNG be
        model = ConditionalVAE(config, vae_stats(data)).to(device)
    model.load_state_dict(state)
    model.eval()
    return model, vae_info


def _hindsight_log_density(
    model: ConditionalVAE,
    data: Dataset,
    goal_rows: np.ndarray,
    config: VAEConfig,
    seed: int,
    progress: bool,
    partial: LabelProgress | None,
) -> np.ndarray:
    """log p of the hindsight columns, goal_rows (H, N) -> (H, N) float32, all columns in
    one importance-sampled stream seeded `seed + 1`."""
    return estimate_log_density(
        model,
        data,
        np.tile(np.arange(len(data)), len(goal_rows)),
        goal_rows.reshape(-1),
        config.samples,
        seed + 1,
        progress=progress,
        checkpoint=partial.column("hindsight") if partial is not None else None,
    ).reshape(goal_rows.shape)


def _augmented_columns(
    model: ConditionalVAE,
    data: Dataset,
    hindsight_rows: np.ndarray,
    config: VAEConfig,
    seed: int,
    progress: bool,
    partial: LabelProgress | None,
) -> list[tuple[np.ndarray, np.ndarray]]:
    """Per augmented column (none without an augmentation): its goal rows (1, N) int64 and
    their log p (1, N) float32. Column c augments hindsight column c mod H's segments."""
    out = []
    for c in range(config.augmented_goals if config.augment != "none" else 0):
        column = augmented_segment_table(
            data,
            hindsight_rows[c % config.goals_per_transition],
            config.augment,
            config.tgda_clusters,
            config.tgda_features,
            seed=seed + 1000 * (c + 1),
        )
        density = estimate_log_density(
            model,
            data,
            np.arange(len(data)),
            column,
            config.samples,
            augmented_noise_seed(seed, c),
            progress=progress,
            checkpoint=partial.column(f"augmented-{c}") if partial is not None else None,
        )
        out.append((column[None], density[None]))
    return out


def _clipped_and_standardised(log_density: np.ndarray) -> tuple[np.ndarray, dict[str, float]]:
    """The training labels of log p (G, N): clipped below at its LOWER_CLIP_PERCENTILE-th
    percentile, then zero mean and unit variance over the table, float32; and the floor,
    mean and std used."""
    floor = float(np.percentile(log_density, LOWER_CLIP_PERCENTILE))
    clipped = np.maximum(log_density, floor)
    mean, std = float(clipped.mean()), float(clipped.std())
    labels = ((clipped - mean) / max(std, 1e-6)).astype(np.float32)
    return labels, {"floor": floor, "mean": mean, "std": std}


def _density_ceiling(model: ConditionalVAE, config: VAEConfig) -> float:
    """The decoder's peak density, -log(2 pi var) - log|goal std| (metres): its variance is
    fixed, so no exact log p exceeds this (labels crowding under it lose resolution); an
    importance-sampled estimate can land a little above it."""
    return float(-math.log(2 * math.pi * config.decoder_variance) - model.goal_norm.std.log().sum())


def augmented_noise_seed(seed: int, column: int) -> int:
    """The importance-sampling seed of augmented column `column` (0-based) of a label set
    with seed `seed`: its own stream, apart from the hindsight columns' `seed + 1`."""
    return int(np.random.SeedSequence([seed, column, 1]).generate_state(1)[0])
