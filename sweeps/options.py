"""A sweep's options and what it runs: `SweepOptions` (parsed once), `SweepSpec` of `RunSpec`s.

A sweep script adds its own flags to `base_parser`, `parse_options` reads and checks them,
and its `build(options)` turns them into a `SweepSpec`: validated TrainConfigs made by
`make_config` from a preset, each run naming the config key it sweeps (or its method).
"""

from __future__ import annotations

import argparse
import hashlib
import json
import math
from collections.abc import Callable
from dataclasses import dataclass, field, fields
from typing import Any

from gcrsl.argtypes import HelpWithDefaults
from gcrsl.compute import DEVICES, PRECISIONS
from gcrsl.config import LATER_KEYS, TrainConfig, flag_keys, with_keys
from gcrsl.labels import VAEConfig
from gcrsl.mazes import PAIR_SETS, TASKS, get_task
from sweeps.swept import SweptValue, config_key

PRESETS = ("smoke", "paper")
TRIAL_ORDERS = ("labels", "seeds")  # sweeps.plan.trial_order
SMOKE_TRANSITIONS = 100_000  # the smoke preset's dataset (the paper's: 10^6)
FINAL_EPISODES = 100  # per seed, over all test pairs (paper appendix D)


@dataclass(frozen=True)
class SweepOptions:
    """The platform's options of a sweep (base_parser's flags, by their dest) and, in
    `extra`, the sweep script's own (e.g. {"m": [0.7, 0.9]})."""

    preset: str = "paper"
    seeds: int = 5  # seeds per config
    first_seed: int = 0
    datasets: list[str] = field(default_factory=list)
    pairs: str = "test"
    storage: str | None = None
    tracking_uri: str | None = None
    experiment: str | None = None
    cpus_per_trial: int = 1
    gpus_per_trial: float = 0.0
    device: str | None = None
    precision: str | None = None
    vae_seed: int | None = None
    precompute_labels: bool = False
    trial_order: str = "labels"
    max_failures: int = 2
    address: str | None = None
    fresh: bool = False
    dry_run: bool = False
    status_dir: str | None = None  # testing only: trials write {pid, step} files here
    smoke_steps: int | None = None  # testing only: a smaller smoke preset
    fail_run: str | None = None  # testing only: NAME:STEP, that run raises there
    extra: dict[str, Any] = field(default_factory=dict)

    @classmethod
    def from_namespace(cls, args: argparse.Namespace) -> SweepOptions:
        own = {f.name for f in fields(cls)} - {"extra"}
        given = vars(args)
        return cls(
            **{k: v for k, v in given.items() if k in own},
            extra={k: v for k, v in given.items() if k not in own},
        )

    @property
    def run_seeds(self) -> range:
        """The run seeds: first_seed, then the next seeds - 1."""
        return range(self.first_seed, self.first_seed + self.seeds)


@dataclass(frozen=True)
class RunSpec:
    """One trial: its config, its series, and where its swept value comes from: the config
    key `swept_key` ("m", "vae.samples"), else its `method` label; None for a reference."""

    config: TrainConfig
    series: str  # the line it belongs to in the report, e.g. "gcreinsl-rvs"
    swept_key: str | None = None
    method: str | None = None  # the x-axis value of a sweep over methods, e.g. "rvs+sgda"
    reference: bool = False

    @property
    def value(self) -> SweptValue:
        """The swept value: the config's at `swept_key`, else the method (None: neither)."""
        if self.reference:
            return None
        if self.swept_key is None:
            return self.method
        value: Any = self.config
        for part in self.swept_key.split("."):
            value = getattr(value, part)
        return value

    @property
    def name(self) -> str:
        value = "ref" if self.reference else f"{self.value}"
        return f"{self.series}-{value}-seed{self.config.seed}"


@dataclass
class SweepSpec:
    name: str  # e.g. "m_ablation"
    swept: str  # the parameter on the report's x axis (sweeps.swept)
    runs: list[RunSpec]
    options: dict[str, Any] = field(default_factory=dict)  # what identifies the sweep
    search: Any = None  # a Tune search algorithm (Optuna) instead of the explicit runs
    space: dict[str, Any] = field(default_factory=dict)  # what it samples, merged into runs[0]
    scheduler: Any = None
    num_samples: int = 1
    metric: str = "eval/success"
    max_concurrent: int = 0  # trials at once (0: as many as the cluster fits)
    caption: str = ""  # what the report must say first (a smoke run says it is one)

    def key(self) -> str:
        """Stable short hash of everything that defines the sweep: same command, same key.
        A resumed sweep finds its Tune experiment by it: the payload must not change."""
        payload = {
            "name": self.name,
            "options": self.options,
            "runs": [[_keyed(r.config), str(r.value), r.series, r.reference] for r in self.runs],
        }
        return hashlib.sha256(
            json.dumps(payload, sort_keys=True, default=str).encode()
        ).hexdigest()[:10]


def _keyed(config: TrainConfig) -> dict:
    """The config as the sweep key hashes it: keys added later left out at their defaults."""
    return {
        k: v for k, v in config.to_dict().items() if not (k in LATER_KEYS and v == LATER_KEYS[k])
    }


Build = Callable[[SweepOptions], SweepSpec]  # a sweep script's build


# -- the command line ---------------------------------------------------------------------
def base_parser(description: str, default_datasets: list[str]) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(description=description, formatter_class=HelpWithDefaults)
    p.add_argument(
        "--preset",
        choices=PRESETS,
        default="paper",
        help="smoke: a whole sweep in minutes on 2 CPUs; paper: the paper's settings",
    )
    p.add_argument("--seeds", type=int, default=5, help="seeds per config (default 5)")
    p.add_argument(
        "--first-seed",
        type=int,
        default=0,
        help="seeds are first-seed .. first-seed + seeds - 1 (default 0); choose variants on "
        "seeds outside the reported ones (docs/reproduction.md)",
    )
    p.add_argument(
        "--datasets",
        nargs="+",
        default=default_datasets,
        metavar="DATASET",
        help=f"from {', '.join(TASKS)} (antmaze needs the shipped ant policy)",
    )
    p.add_argument(
        "--pairs",
        choices=PAIR_SETS,
        default="test",
        help="the pairs every run is scored on: test (the reported numbers) or validation "
        "(disjoint stitching tasks, for choosing variants, defaults and hyperparameters)",
    )
    p.add_argument("--storage", help="Tune storage: path or URI (default <project>/ray_results)")
    p.add_argument(
        "--tracking-uri", help="MLflow URI (default sqlite:///<project>/mlruns/mlflow.db)"
    )
    p.add_argument(
        "--experiment",
        help="MLflow experiment (default: the sweep's name, e.g. m_ablation, so each sweep "
        "has its own runs table)",
    )
    p.add_argument("--cpus-per-trial", type=int, default=1)
    p.add_argument(
        "--gpus-per-trial",
        type=float,
        default=0.0,
        help="GPUs per trial (default 0; a fraction packs several trials on one GPU)",
    )
    p.add_argument(
        "--device",
        choices=DEVICES,
        help="torch device of every trial (default: cuda with --gpus-per-trial > 0, else cpu)",
    )
    p.add_argument(
        "--precision",
        choices=PRECISIONS,
        help="auto, fp32 or bf16 for the policy updates, VAE training and Q-label estimator of "
        "every trial (default: each config's own: auto for the updates and the VAE, bf16 where "
        "the trials' device has native bf16 matmuls; fp32 for the estimator; docs/benchmarks.md)",
    )
    p.add_argument(
        "--vae-seed",
        type=int,
        help="one label set for all seeds (vae.seed); default: one per seed (docs/sweeps.md)",
    )
    p.add_argument(
        "--precompute-labels",
        action="store_true",
        help="compute every label set, on all CPUs, before any trial starts (default: each "
        "trial computes its own set when it is missing, so trials start as soon as theirs "
        "exists)",
    )
    p.add_argument(
        "--trial-order",
        choices=TRIAL_ORDERS,
        default="labels",
        help="labels: one run of each label set first, then the references, then the rest "
        "(fastest to the end); seeds: whole seeds in turn, so a sweep stopped part way "
        "leaves complete seeds (docs/sweeps.md)",
    )
    p.add_argument("--max-failures", type=int, default=2, help="retries of a failed trial")
    p.add_argument("--address", help="Ray cluster address (default: RAY_ADDRESS, else local)")
    p.add_argument("--fresh", action="store_true", help="start over instead of resuming")
    p.add_argument(
        "--dry-run",
        action="store_true",
        help="check the options, print the trials in the order they would start and the "
        "expected wall time, then exit: no Tune, no MLflow, nothing trained (the CPUs are "
        "this machine's, or the cluster's with --address / RAY_ADDRESS)",
    )
    add_testing_options(p)
    return p


def add_testing_options(p: argparse.ArgumentParser) -> None:
    """Options for the platform's own tests and benchmarks, hidden from --help. A user
    never needs them; they shrink or instrument a sweep so a test can watch it fail."""
    p.add_argument("--status-dir", help=argparse.SUPPRESS)  # trials write {pid, step} files
    p.add_argument("--smoke-steps", type=int, help=argparse.SUPPRESS)  # a smaller smoke preset
    p.add_argument("--fail-run", help=argparse.SUPPRESS)  # NAME:STEP: that run raises there


def check_options(options: SweepOptions) -> None:
    """Fail before Ray starts: seeds, datasets, CPUs, retries."""
    if options.seeds < 1:
        raise SystemExit(f"sweep: error: --seeds must be >= 1, got {options.seeds}")
    if options.first_seed < 0:
        raise SystemExit(f"sweep: error: --first-seed must be >= 0, got {options.first_seed}")
    bad = [d for d in options.datasets if d not in TASKS]
    if bad:
        raise SystemExit(
            f"sweep: error: unknown dataset {bad[0]!r}; choose from {', '.join(TASKS)}"
        )

    if options.cpus_per_trial < 1:
        raise SystemExit(
            f"sweep: error: --cpus-per-trial must be >= 1, got {options.cpus_per_trial}"
        )
    if options.max_failures < 0:
        raise SystemExit(f"sweep: error: --max-failures must be >= 0, got {options.max_failures}")
    if options.gpus_per_trial < 0:
        raise SystemExit(
            f"sweep: error: --gpus-per-trial must be >= 0, got {options.gpus_per_trial}"
        )
    if options.device == "cuda" and options.gpus_per_trial <= 0:
        raise SystemExit(
            "sweep: error: --device cuda needs --gpus-per-trial > 0 (Ray gives a trial a GPU "
            "only when it asks for one)"
        )
    if options.device == "cpu" and options.gpus_per_trial > 0:
        raise SystemExit(
            f"sweep: error: --gpus-per-trial {options.gpus_per_trial} with --device cpu would "
            "reserve GPUs that no trial uses"
        )
    if options.vae_seed is not None and options.vae_seed < 0:
        raise SystemExit(f"sweep: error: --vae-seed must be >= 0, got {options.vae_seed}")


def parse_options(parser: argparse.ArgumentParser, argv: list[str] | None = None) -> SweepOptions:
    """The options of `argv` (default sys.argv), checked: the one place a sweep parses."""
    options = SweepOptions.from_namespace(parser.parse_args(argv))
    check_options(options)
    return options


def check_unit_interval(name: str, values: list[float]) -> None:
    for v in values:
        if not 0.0 < v < 1.0:
            raise SystemExit(f"sweep: error: {name} must be in (0, 1), got {v}")


# -- presets and configs ------------------------------------------------------------------
def smoke_steps_of(algo: str) -> int:
    """Updates of a smoke run (the paper's are 18k-100k)."""
    return 600 if algo in ("dt", "gcreinsl-dt") else 1000


def preset_overrides(preset: str, algo: str, smoke_steps: int | None = None) -> dict[str, Any]:
    """TrainConfig keys of a preset. paper: the paper's (None = its defaults); smoke: a
    whole sweep in minutes, which shows the platform working end to end and cannot show
    the method's effect: few updates, small networks, a 10^5-transition dataset, and one
    small label set (vae.seed 0) that every seed of a dataset shares."""
    if preset == "paper":
        return {}
    dt = algo in ("dt", "gcreinsl-dt")
    steps = smoke_steps or smoke_steps_of(algo)
    return {
        "steps": steps,
        "eval_every": max(1, steps // 2),
        "eval_episodes": 3,
        "transitions": SMOKE_TRANSITIONS,
        "hidden_dim": None if dt else 256,
        "embed_dim": 64 if dt else None,
        "vae": VAEConfig(width=128, steps=500, samples=20, seed=0),
    }


def evaluation_keys(dataset: str, preset: str, pairs: str = "test") -> dict[str, Any]:
    """Paper preset: every seed's final score over >= 100 episodes (ceil(100 / pairs) per
    pair of the `pairs` set, as the paper scores a seed) and log-spaced evaluations from 100
    updates, so each run's curve shows when it solved and lost the pairs. Smoke: the
    preset's own."""
    if preset != "paper":
        return {}
    count = len(get_task(dataset).pairs(pairs))
    return {"final_eval_episodes": math.ceil(FINAL_EPISODES / count), "eval_schedule": "log"}


def make_config(
    options: SweepOptions, algo: str, dataset: str, seed: int, keys: dict[str, Any] | None = None
) -> TrainConfig:
    """A validated TrainConfig of the options' preset with flat `keys` ('vae.x' for the VAE
    config's, gcrsl.config.with_keys); a bad value raises SystemExit naming it (before Ray)."""
    preset = {
        **preset_overrides(options.preset, algo, options.smoke_steps),
        **evaluation_keys(dataset, options.preset),
    }
    try:
        config = TrainConfig(algo=algo, dataset=dataset, seed=seed, **preset)
        return with_keys(config, keys or {})
    except ValueError as exc:
        raise SystemExit(f"sweep: error: {exc}") from None


def ablation_runs(
    options: SweepOptions, algo: str, swept: str, values: list, reference: str
) -> list[RunSpec]:
    """Per dataset: `algo` at every value of the swept parameter (sweeps.swept: its config
    key) and seed, then the `reference` algorithm at every seed."""
    key = config_key(swept)
    several = len(options.datasets) > 1
    runs = []
    for dataset in options.datasets:
        tag = f"@{dataset}" if several else ""
        for value in values:
            for seed in options.run_seeds:
                config = make_config(options, algo, dataset, seed, {key: value})
                runs.append(RunSpec(config, series=f"{algo}{tag}", swept_key=key))
        for seed in options.run_seeds:
            config = make_config(options, reference, dataset, seed)
            runs.append(RunSpec(config, series=f"{reference}{tag}", reference=True))
    return runs


def platform_config(config: TrainConfig, options: SweepOptions) -> TrainConfig:
    """A run's config with the sweep's platform options: a trial's torch threads are its
    CPUs, its device follows its GPUs, it scores the `--pairs` set, and the config (the
    run's record) says so."""
    device = options.device or ("cuda" if options.gpus_per_trial > 0 else "cpu")
    keys: dict[str, Any] = {"threads": options.cpus_per_trial, "device": device}
    if options.pairs != "test":  # choosing on the validation pairs: score those instead
        keys.update(evaluation_keys(config.dataset, options.preset, options.pairs))
        keys["eval_pairs"] = options.pairs
    keys.update(flag_keys(precision=options.precision))
    if options.vae_seed is not None:
        keys["vae.seed"] = options.vae_seed
    return with_keys(config, keys)
