"""Typed, validated run configs, and the paper's per-dataset hyperparameters.

A `TrainConfig` is the one record of a run: it is written to the run directory, compared on
resume, and logged whole to MLflow as params (`to_params`). Keys left as None take the
defaults of the paper (appendix D) or of the reference implementations when the config is
resolved; keys that do not apply to the algorithm resolve to None.
"""

from __future__ import annotations

import dataclasses
import json
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from typing import Any

import numpy as np

from gcrsl.choices import ALGOS
from gcrsl.compute import check_device_name, check_precision_name, resolve_precision
from gcrsl.datasets import DEFAULT_TRANSITIONS
from gcrsl.goals import AUGMENTATIONS, TGDA_CLUSTERS, tgda_features
from gcrsl.labels.vae_config import VAEConfig
from gcrsl.mazes import PAIR_SETS, TASKS

EVAL_SCHEDULES = ("linear", "log")
SAMPLINGS = ("row", "trajectory")
Q_CONDITIONS = ("raw", "clamp", "max")  # gcrsl.algos.base.condition_q
LABEL_TRANSFORMS = ("log", "density")  # gcrsl.labels.transform_labels
Q_INPUTS = ("label", "constant", "flag")  # gcrsl.labels.q_input_labels
# Keys added after sweeps and run records were keyed by the whole config: at these values
# they are left out of identities (SweepSpec.key), so a sweep started before resumes.
LATER_KEYS = {"data": None, "condition": "goal", "target_return": None}
CONDITIONS = ("goal", "return")  # what the DT family is conditioned on (gcrsl.returns)
REINFORMER_M = 0.99  # Reinformer's expectile on the return, its paper's default
LOG_EVAL_FIRST = 100  # the first evaluation of the log schedule
DT_FAMILY = ("dt", "gcreinsl-dt")
GCREINSL = ("gcreinsl-rvs", "gcreinsl-dt")
# GCReinSL's defaults where the paper is silent, chosen on seeds and pairs outside the
# reported protocol (docs/reproduction.md, docs/algorithms.md): labelled TGDA goals (appendix D
# trains GCReinSL with the baselines' augmentation, rate 0.5, without naming one), and the
# value model's Q clamped into the training labels' range before the actor sees it.
GCREINSL_AUGMENT = "tgda"
GCREINSL_Q_CONDITION = "clamp"

# Appendix D, tables 2-4: (DT value, RvS value) per dataset. Each table has two columns:
# the left one the stitching datasets (these), the right one D4RL's antmaze-v2. Table 2's
# left column gives Antmaze-Umaze one m, 0.99, for both; the 0.9 at the top of its right
# column is D4RL's antmaze-umaze, not the stitching dataset's RvS value.
PAPER_M = {
    "pointmaze-umaze": (0.99, 0.9),
    "pointmaze-medium": (0.99, 0.99),
    "pointmaze-large": (0.99, 0.999),
    "antmaze-umaze": (0.99, 0.99),
    "antmaze-medium": (0.99, 0.99),
    "antmaze-large": (0.99, 0.99),
}
# The right columns of tables 2-4, D4RL's antmaze-v2 (gcrsl.mazes.D4RL_DATASETS). The paper
# trains only GCReinSL-DT there (Table 1), so the RvS value repeats the DT value.
PAPER_M.update({
    "antmaze-v2-umaze": (0.9, 0.9),
    "antmaze-v2-umaze-diverse": (0.99, 0.99),
    "antmaze-v2-medium-play": (0.99, 0.99),
    "antmaze-v2-medium-diverse": (0.99, 0.99),
    "antmaze-v2-large-play": (0.99, 0.99),
    "antmaze-v2-large-diverse": (0.99, 0.99),
})  # fmt: skip
PAPER_CONTEXT = {
    "pointmaze-umaze": 10,
    "pointmaze-medium": 10,
    "pointmaze-large": 5,
    "antmaze-umaze": 20,
    "antmaze-medium": 20,
    "antmaze-large": 20,
}
PAPER_CONTEXT.update({
    "antmaze-v2-umaze": 2,
    "antmaze-v2-umaze-diverse": 2,
    "antmaze-v2-medium-play": 3,
    "antmaze-v2-medium-diverse": 2,
    "antmaze-v2-large-play": 3,
    "antmaze-v2-large-diverse": 2,
})  # fmt: skip
PAPER_STEPS = {
    "pointmaze-umaze": (50_000, 18_000),
    "pointmaze-medium": (80_000, 30_000),
    "pointmaze-large": (80_000, 50_000),
    "antmaze-umaze": (50_000, 60_000),
    "antmaze-medium": (80_000, 100_000),
    "antmaze-large": (80_000, 100_000),
}
PAPER_STEPS.update({
    "antmaze-v2-umaze": (100_000, 100_000),
    "antmaze-v2-umaze-diverse": (50_000, 50_000),
    "antmaze-v2-medium-play": (100_000, 100_000),
    "antmaze-v2-medium-diverse": (100_000, 100_000),
    "antmaze-v2-large-play": (100_000, 100_000),
    "antmaze-v2-large-diverse": (100_000, 100_000),
})  # fmt: skip


@dataclass(frozen=True)
class TrainConfig:
    algo: str  # rvs | dt | gcreinsl-rvs | gcreinsl-dt
    dataset: str  # {point,ant}maze-{umaze,medium,large}, or antmaze-v2-* (D4RL, Table 1)
    augment: str | None = None  # none | sgda | tgda; None: tgda for GCReinSL (labelled), else none
    augment_rate: float = 0.5  # probability that a training goal is augmented (paper: 0.5)
    tgda_clusters: int | None = None  # k-means clusters for TGDA; None: 20/40/80 by maze size
    seed: int = 0  # seeds torch, numpy and Python; also the VAE's and relabelling's seed
    steps: int | None = None  # gradient updates; None: paper table 4 (DT / RvS column)
    batch_size: int = 256  # samples (transitions or windows) per update
    lr: float | None = None  # None: 1e-3 for the baselines (reference), 2e-4 for GCReinSL (D.3)
    weight_decay: float | None = None  # AdamW decay of DT weights; None: 1e-4 (DT), n/a (RvS)
    warmup_steps: int | None = None  # linear lr warm-up; None: 1000 (DT family), 0 (RvS)
    grad_clip: float = 0.25  # max global gradient norm
    m: float | None = None  # expectile of the Q loss, in (0, 1); None: paper table 2
    context: int | None = None  # DT context K >= 2; None: paper table 3
    hidden_dim: int | None = None  # RvS MLP width; None: 1024
    hidden_layers: int | None = None  # RvS MLP hidden layers; None: 2
    embed_dim: int | None = None  # DT width; None: 128
    n_blocks: int | None = None  # DT transformer blocks; None: 3
    n_heads: int | None = None  # DT attention heads; None: 1
    dropout: float | None = None  # DT dropout; None: 0.1
    eval_every: int | None = None  # updates between evaluations; None: steps // 10
    eval_schedule: str = "linear"  # linear: every eval_every; log: as many, log-spaced from 100
    eval_episodes: int = 10  # evaluation episodes per test pair
    final_eval_episodes: int | None = None  # per pair at the last evaluation; None: eval_episodes
    sampling: str = "row"  # batch rows: row = uniform rows; trajectory = episode, then a step
    q_condition: str | None = None  # GCReinSL inference Q: raw | clamp to labels | max; None: clamp
    label_transform: str = "log"  # GCReinSL labels: log = clipped standardised log p | density
    q_input: str | None = None  # GCReinSL Q targets: label | constant (0) | flag; None: label
    eval_seed: int = 0  # seed of the evaluation start/goal noise (same episodes every time)
    eval_pairs: str = "test"  # test: the reported tasks | validation: for choosing (mazes.py)
    condition: str = "goal"  # DT family: goal | return (r' returns-to-go, D4RL data; returns.py)
    target_return: float | None = None  # dt, condition=return: the first step's; None: data max
    transitions: int = DEFAULT_TRANSITIONS  # size of the collected dataset
    dataset_seed: int = 0  # seed of the collected dataset
    data: str | None = None  # absolute path of a user's dataset (ours, D4RL hdf5, Minari dir)
    threads: int | None = None  # torch intra-op threads; None: leave torch's setting
    flush_denormal: bool = True  # CPU: subnormal floats computed as 0 (2x faster steps here)
    device: str = "auto"  # auto | cpu | cuda (gcrsl.compute); where it runs, not what it is
    precision: str = "auto"  # policy updates and inference: auto | fp32 | bf16 (gcrsl.compute)
    vae: VAEConfig | None = field(default_factory=VAEConfig)  # Q estimator (GCReinSL only)

    def __post_init__(self) -> None:
        self.validate()

    # -- validation ---------------------------------------------------------------------
    def validate(self) -> None:
        """Raise ValueError naming the first bad key, its value, and what is allowed."""
        for key in ("weight_decay", "dropout", "m", "augment_rate", "lr", "grad_clip"):
            value = getattr(self, key)
            if value is not None and (
                isinstance(value, bool) or not isinstance(value, int | float)
            ):
                raise ValueError(f"{key} must be a number, got {value!r}")
        if not isinstance(self.flush_denormal, bool):
            raise ValueError(f"flush_denormal must be true or false, got {self.flush_denormal!r}")
        _choice("algo", self.algo, ALGOS)
        _choice("dataset", self.dataset, tuple(TASKS))
        if self.data is not None and (
            not isinstance(self.data, str) or not self.data.startswith("/")
        ):  # Ray runs trials in other working directories
            raise ValueError(f"data must be an absolute path, got {self.data!r}")
        if self.augment is not None:
            _choice("augment", self.augment, AUGMENTATIONS)
        check_device_name(self.device)
        check_precision_name(self.precision)
        _choice("eval_schedule", self.eval_schedule, EVAL_SCHEDULES)
        _choice("sampling", self.sampling, SAMPLINGS)
        _choice("eval_pairs", self.eval_pairs, PAIR_SETS)
        if self.q_condition is not None:
            _choice("q_condition", self.q_condition, Q_CONDITIONS)
        _choice("label_transform", self.label_transform, LABEL_TRANSFORMS)
        if self.q_input is not None:
            if self.algo not in GCREINSL:
                raise ValueError(
                    f"q_input applies to gcreinsl-rvs and gcreinsl-dt, not {self.algo}"
                )
            _choice("q_input", self.q_input, Q_INPUTS)
        _positive("final_eval_episodes", self.final_eval_episodes, allow_none=True)
        self._validate_condition()
        if not 0.0 <= self.augment_rate <= 1.0:
            raise ValueError(f"augment_rate must be in [0, 1], got {self.augment_rate}")
        if self.m is not None:
            if self.algo not in GCREINSL:
                raise ValueError(f"m applies to gcreinsl-rvs and gcreinsl-dt, not {self.algo}")
            if not 0.0 < self.m < 1.0:
                raise ValueError(f"m must be in (0, 1), got {self.m}")
        if self.context is not None:
            if self.algo not in DT_FAMILY:
                raise ValueError(f"context applies to dt and gcreinsl-dt, not {self.algo}")
            if self.context < 2:
                raise ValueError(f"context must be >= 2, got {self.context}")
        for key in (
            "steps",
            "eval_every",
            "hidden_dim",
            "hidden_layers",
            "embed_dim",
            "n_blocks",
            "n_heads",
            "tgda_clusters",
            "threads",
        ):
            _positive(key, getattr(self, key), allow_none=True)
        for key in ("batch_size", "eval_episodes", "transitions"):
            _positive(key, getattr(self, key))
        for key in ("lr", "grad_clip"):
            value = getattr(self, key)
            if value is not None and not value > 0:
                raise ValueError(f"{key} must be > 0, got {value}")
        if self.weight_decay is not None and self.weight_decay < 0:
            raise ValueError(f"weight_decay must be >= 0, got {self.weight_decay}")
        if self.warmup_steps is not None and self.warmup_steps < 0:
            raise ValueError(f"warmup_steps must be >= 0, got {self.warmup_steps}")
        if self.dropout is not None and not 0.0 <= self.dropout < 1.0:
            raise ValueError(f"dropout must be in [0, 1), got {self.dropout}")
        for key in ("seed", "eval_seed", "dataset_seed"):
            if getattr(self, key) < 0:
                raise ValueError(f"{key} must be >= 0, got {getattr(self, key)}")
        if self.vae is not None:
            self.vae.validate()
        if (
            self.embed_dim is not None
            and self.n_heads is not None
            and self.embed_dim % self.n_heads
        ):
            raise ValueError(
                f"embed_dim {self.embed_dim} must be divisible by n_heads {self.n_heads}"
            )

    def _validate_condition(self) -> None:
        _choice("condition", self.condition, CONDITIONS)
        if self.condition == "return":
            if self.algo not in DT_FAMILY:
                raise ValueError(f"condition=return applies to dt and gcreinsl-dt, not {self.algo}")
            if TASKS[self.dataset].protocol != "d4rl":
                raise ValueError(
                    f"condition=return needs rewards: a D4RL antmaze-v2 dataset, not {self.dataset}"
                )
            if self.augment not in (None, "none"):
                raise ValueError(f"condition=return draws no goals: augment={self.augment!r}")
        if self.target_return is not None and (self.algo != "dt" or self.condition != "return"):
            raise ValueError("target_return applies to dt with condition=return")

    # -- defaults -----------------------------------------------------------------------
    @property
    def is_dt(self) -> bool:
        return self.algo in DT_FAMILY

    @property
    def uses_labels(self) -> bool:
        """GCReinSL conditioned on goals: its Q labels come from the VAE (gcrsl.labels).
        Conditioned on the return (Reinformer), its targets are the returns-to-go."""
        return self.algo in GCREINSL and self.condition == "goal"

    def resolved(self) -> TrainConfig:
        """Fill None keys with the paper's / reference defaults; clear keys that do not apply."""
        dt, gcr, ds = self.is_dt, self.uses_labels, self.dataset
        expectile = self.algo in GCREINSL  # an expectile head: on Q labels, or on returns
        ret = self.condition == "return"
        col = 0 if dt else 1

        def pick(value, default, applies=True):
            return (default if value is None else value) if applies else None

        steps = pick(self.steps, PAPER_STEPS[ds][col])
        augment = pick(self.augment, GCREINSL_AUGMENT if gcr else "none")
        return dataclasses.replace(
            self,
            augment=augment,
            # Reinformer writes its predicted return as it is (eval.py)
            q_condition=pick(self.q_condition, "raw" if ret else GCREINSL_Q_CONDITION, expectile),
            q_input=pick(self.q_input, "label", gcr),
            precision=resolve_precision(self.precision, self.device),
            steps=steps,
            lr=pick(self.lr, 2e-4 if expectile else 1e-3),
            weight_decay=pick(self.weight_decay, 1e-4, dt),
            warmup_steps=pick(self.warmup_steps, 1000 if dt else 0),
            m=pick(self.m, REINFORMER_M if ret else PAPER_M[ds][col], expectile),
            context=pick(self.context, PAPER_CONTEXT[ds], dt),
            hidden_dim=pick(self.hidden_dim, 1024, not dt),
            hidden_layers=pick(self.hidden_layers, 2, not dt),
            embed_dim=pick(self.embed_dim, 128, dt),
            n_blocks=pick(self.n_blocks, 3, dt),
            n_heads=pick(self.n_heads, 1, dt),
            dropout=pick(self.dropout, 0.1, dt),
            tgda_clusters=pick(self.tgda_clusters, TGDA_CLUSTERS[ds], augment == "tgda"),
            eval_every=min(pick(self.eval_every, max(1, steps // 10)), steps),
            final_eval_episodes=pick(self.final_eval_episodes, self.eval_episodes),
            vae=self._label_config(augment) if gcr else None,
        )

    def _label_config(self, augment: str) -> VAEConfig:
        """The VAE config with this run's augmentation: GCReinSL's augmented goals are part
        of its label set (they get Q labels), so the label cache key covers them."""
        clusters = self.tgda_clusters or TGDA_CLUSTERS[self.dataset]
        return dataclasses.replace(
            (self.vae or VAEConfig()).precision_for(self.device),
            augment=augment,
            tgda_clusters=clusters if augment == "tgda" else None,
            tgda_features=tgda_features(self.dataset, self.is_dt),
        )

    def evaluation_steps(self) -> list[int]:
        """The updates after which a resolved config evaluates, ascending, ending at steps.

        linear: every eval_every updates. log: the same number of evaluations, log-spaced
        from LOG_EVAL_FIRST (or 1 for short runs) to steps, so the learning curve shows the
        first hundred updates as well as the end."""
        steps, every = self.steps, self.eval_every
        count = -(-steps // every)
        if self.eval_schedule == "linear":
            return sorted({*range(every, steps + 1, every), steps})
        first = min(LOG_EVAL_FIRST, steps)
        points = np.geomspace(first, steps, num=max(count, 1))
        return sorted({int(p) for p in np.rint(points)} | {steps})

    # -- serialisation ------------------------------------------------------------------
    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def to_json(self) -> str:
        return json.dumps(self.to_dict(), sort_keys=True)

    def to_params(self) -> dict[str, Any]:
        """Flat {key: value} with nested keys as 'vae.width' (MLflow params)."""
        flat: dict[str, Any] = {}
        for key, value in self.to_dict().items():
            if isinstance(value, dict):
                flat.update({f"{key}.{k}": v for k, v in value.items()})
            else:
                flat[key] = value
        return flat

    @classmethod
    def from_dict(cls, raw: dict[str, Any]) -> TrainConfig:
        """Inverse of to_dict (also accepts the flat form of to_params). Unknown keys fail."""
        raw = dict(raw)
        vae_raw = raw.pop("vae", None)
        dotted = {k[4:]: raw.pop(k) for k in list(raw) if k.startswith("vae.")}
        if dotted:
            vae_raw = {**(vae_raw or {}), **dotted}
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(raw) - known)
        if unknown:
            raise ValueError(f"unknown config keys {unknown}; known keys: {sorted(known)}")
        vae_known = {f.name for f in fields(VAEConfig)}
        if vae_raw is not None:
            bad = sorted(set(vae_raw) - vae_known)
            if bad:
                raise ValueError(f"unknown vae keys {bad}; known: {sorted(vae_known)}")
        vae = VAEConfig(**vae_raw) if vae_raw is not None else None
        return cls(**raw, vae=vae)

    def diff(self, other: TrainConfig) -> dict[str, tuple[Any, Any]]:
        """Keys whose values differ: {key: (self, other)}."""
        a, b = self.to_params(), other.to_params()
        return {k: (a.get(k), b.get(k)) for k in sorted(set(a) | set(b)) if a.get(k) != b.get(k)}


def _choice(key: str, value: Any, allowed: tuple[str, ...]) -> None:
    if value not in allowed:
        raise ValueError(f"{key}={value!r} is not one of {', '.join(allowed)}")


def _positive(key: str, value: int | None, allow_none: bool = False) -> None:
    if value is None and allow_none:
        return
    if not isinstance(value, int) or isinstance(value, bool) or value <= 0:
        raise ValueError(f"{key} must be an integer > 0, got {value!r}")


def flag_keys(*, L: int | None = None, precision: str | None = None) -> dict[str, Any]:
    """Flat config keys ('vae.x': the VAE config's x) of the command-line flags that `gcrsl
    train` and the sweeps share and that are not one config key each: --L is vae.samples
    (importance samples per Q label); --precision sets the policy updates', the VAE
    training's and the Q-label estimator's precision at once. An unset flag gives no keys."""
    keys: dict[str, Any] = {}
    if L is not None:
        keys["vae.samples"] = L
    if precision is not None:
        keys.update(dict.fromkeys(("precision", "vae.precision", "vae.label_precision"), precision))
    return keys


def with_keys(config: TrainConfig, keys: Mapping[str, Any]) -> TrainConfig:
    """`config` with flat `keys` set ('vae.x' sets its VAE config's x, from the defaults if it
    has none), validated again: a bad value raises ValueError naming it."""
    plain = {k: v for k, v in keys.items() if not k.startswith("vae.")}
    vae = {k[4:]: v for k, v in keys.items() if k.startswith("vae.")}
    if vae:
        plain["vae"] = dataclasses.replace(config.vae or VAEConfig(), **vae)
    return dataclasses.replace(config, **plain)
