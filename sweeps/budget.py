"""How long a sweep will take: extrapolated from the measured per-update, per-evaluation
and per-label-set costs in benchmarks/results/.

    estimate = estimate_sweep(spec.runs, cpus=2, cpus_per_trial=1)
    print(estimate.summary())

The model: a run costs `steps x ms per update` (benchmarks.update_speed, at the trial's
thread count and precision; the DT family scales with the context, measured at K = 5)
plus `evaluations x seconds per evaluation` (benchmarks.sweep_budget, an untrained policy
that runs every episode to the horizon: an upper bound). A label set costs `VAE updates x
ms per VAE update + labels / labels per second` (benchmarks.label_speed, the nearest
measured width, 1 thread; time proportional to L). Trials start in the sweep's order
(sweeps.common.trial_order) on `cpus // cpus_per_trial` slots; the first trial of a label set
computes it, a later one that finds it still being computed waits. A dataset not yet in the
data dir costs its transitions / transitions per second (benchmarks.collect_speed, one
core), paid the same way by the first trial that needs it. The makespan of that
schedule is the estimate. It is an extrapolation, not a measurement: docs/benchmarks.md
compares it with measured sweeps.
"""

from __future__ import annotations

import heapq
import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcrsl.config import TrainConfig

RESULTS = Path(__file__).resolve().parent.parent / "benchmarks" / "results"
BENCHMARK_CONTEXT = 5  # the DT family's context in benchmarks.update_speed


DataKey = tuple[str, int, int]  # (dataset, dataset_seed, transitions): one collected file


def data_key(cfg: TrainConfig) -> DataKey:
    """The collected dataset a run trains on."""
    return (cfg.dataset, cfg.dataset_seed, cfg.transitions)


class MissingMeasurement(LookupError):
    """A cost the estimate needs was never measured on this machine."""


@dataclass
class Costs:
    """Measured unit costs, read from benchmarks/results/*.json."""

    update_ms: dict[str, Any]  # update_speed.json "threads" block
    eval_seconds: dict[str, float]  # "dataset/family" -> seconds per evaluation (10 episodes)
    labels: dict[str, dict]  # "width_precision" -> label_speed_<width>_<precision>.json
    collect_rate: dict[str, float] = field(default_factory=dict)  # dataset -> transitions/s

    @classmethod
    def load(cls, results: Path = RESULTS) -> Costs:
        def read(name: str) -> dict:
            path = results / f"{name}.json"
            if not path.exists():
                raise MissingMeasurement(f"{path} is missing; run python -m benchmarks.{name}")
            return json.loads(path.read_text())

        # quiet timing runs (label_cost_*) win over the quality-curve runs (label_speed_*)
        labels = {
            p.stem.split("_", 2)[2]: json.loads(p.read_text())
            for prefix in ("label_speed", "label_cost")
            for p in sorted(results.glob(f"{prefix}_*_*.json"))
        }
        collect = results / "collect_speed.json"  # needed only when a dataset is missing
        rates = {
            name: row["median_transitions_per_s"]
            for name, row in (
                json.loads(collect.read_text())["datasets"] if collect.exists() else {}
            ).items()
        }
        return cls(read("update_speed")["threads"], read("eval_cost")["seconds"], labels, rates)

    def step_seconds(self, cfg: TrainConfig) -> float:
        threads = str(min(cfg.threads or 1, 2))
        measured = self.update_ms.get(threads, {}).get("algorithms", {})
        # an augmentation changes only how goals are drawn, so an algorithm's plain update
        # time stands in for an augmented variant that was not timed
        names = [f"{cfg.algo}+{cfg.augment}", cfg.algo] if cfg.augment != "none" else [cfg.algo]
        name = next((n for n in names if cfg.precision in measured.get(n, {})), None)
        if name is None:
            raise MissingMeasurement(
                f"no update time for {names[0]} {cfg.precision} at {threads} thread(s)"
            )
        row = measured[name][cfg.precision]
        scale = cfg.context / BENCHMARK_CONTEXT if cfg.is_dt else 1.0
        return row["train_step_ms"] / 1e3 * scale

    def evaluation_seconds(self, cfg: TrainConfig) -> float:
        key = f"{cfg.dataset}/{cfg.algo}"
        if key not in self.eval_seconds:
            raise MissingMeasurement(f"no evaluation time for {key}")
        return self.eval_seconds[key] * cfg.eval_episodes / 10

    def collect_seconds(self, cfg: TrainConfig) -> float:
        """Collecting the run's dataset, one core."""
        if cfg.dataset not in self.collect_rate:
            raise MissingMeasurement(f"no collection speed for {cfg.dataset}")
        return cfg.transitions / self.collect_rate[cfg.dataset]

    def label_set_seconds(self, cfg: TrainConfig, base_ready: bool = False) -> float:
        """VAE training plus every column's labels; with `base_ready` (the plain set of the
        same seed exists, gcrsl.qvalue.LabelCache reuses its VAE and hindsight columns),
        only the augmented columns."""
        vae = cfg.vae
        measured = [v for v in self.labels.values() if v["vae_precision"] == vae.precision]
        if not measured:
            raise MissingMeasurement(f"no label_speed case with vae.precision={vae.precision}")
        near = min(measured, key=lambda v: abs(v["width"] - vae.width))  # exact when measured
        rate = near["labels_per_second"][vae.label_precision] * near["samples"] / vae.samples
        if base_ready:
            return cfg.transitions * (vae.goal_columns - vae.goals_per_transition) / rate
        rows = cfg.transitions * vae.goal_columns
        return vae.steps * near["vae_update_ms"] / 1e3 + rows / rate


@dataclass
class Estimate:
    wall_seconds: float
    trial_seconds: float  # the work of all trials, labels excluded
    label_seconds: float  # the work of all label sets
    slots: int
    trials: int
    label_sets: int
    notes: list[str] = field(default_factory=list)
    collect_seconds: float = 0.0  # the work of collecting the missing datasets
    collections: int = 0

    def summary(self) -> str:
        collecting = (
            f", {self.collections} dataset collection(s) ({self.collect_seconds / 60:.0f} min)"
            if self.collections
            else ""
        )
        return (
            f"expected wall {self.wall_seconds / 60:.0f} min on {self.slots} trial slot(s): "
            f"{self.trials} trials ({self.trial_seconds / 3600:.1f} CPU-h) and "
            f"{self.label_sets} label sets ({self.label_seconds / 3600:.1f} CPU-h)"
            f"{collecting}, extrapolated from benchmarks/results"
        )


def run_seconds(cfg: TrainConfig, costs: Costs) -> float:
    """Training plus evaluations of one resolved config: every evaluation at eval_episodes
    per pair but the last, at final_eval_episodes."""
    training = cfg.steps * costs.step_seconds(cfg)
    each = costs.evaluation_seconds(cfg)
    final = each * cfg.final_eval_episodes / cfg.eval_episodes
    return training + (len(cfg.evaluation_steps()) - 1) * each + final


def estimate_sweep(
    configs: list[TrainConfig],
    cpus: int,
    cpus_per_trial: int = 1,
    costs: Costs | None = None,
    cached: frozenset[str] | set[str] = frozenset(),
    missing_data: frozenset[DataKey] | set[DataKey] = frozenset(),
) -> Estimate:
    """Makespan of the sweep's runs (in the order trials start) on `cpus` CPUs. `cached`:
    the label identities (sweeps.common.label_identity) whose sets already exist; they cost
    nothing and are not counted. `missing_data`: the (dataset, dataset_seed, transitions)
    not yet collected; the first trial that needs one collects it, the rest wait."""
    from sweeps.common import label_identity

    costs = costs or Costs.load()
    slots = max(1, cpus // cpus_per_trial)
    free = [0.0] * slots  # a heap of the times at which each slot is free
    ready: dict[str, float] = dict.fromkeys(cached, 0.0)  # label identity -> when its set exists
    collected: dict[DataKey, float] = {}  # a missing dataset -> when it exists
    trial_total = label_total = collect_total = 0.0
    for config in configs:
        cfg = config.resolved()
        start = heapq.heappop(free)
        work = run_seconds(cfg, costs)
        trial_total += work
        data = data_key(cfg)
        if data in missing_data:
            if data not in collected:
                seconds = costs.collect_seconds(cfg)
                collect_total += seconds
                collected[data] = start + seconds
            start = max(start, collected[data])
        ident = label_identity(config)
        if ident is not None:
            if ident not in ready:
                # an augmented set reuses the VAE and hindsight labels of its seed's plain set
                base = label_identity(config, plain=True) if cfg.vae.augment != "none" else None
                label = costs.label_set_seconds(cfg, base_ready=base in ready)
                label_total += label
                ready[ident] = max(start, ready.get(base, start)) + label
                if base is not None:
                    ready.setdefault(base, ready[ident])
            start = max(start, ready[ident])
        heapq.heappush(free, start + work)
    return Estimate(
        wall_seconds=max(free),
        trial_seconds=trial_total,
        label_seconds=label_total,
        slots=slots,
        trials=len(configs),
        label_sets=len(set(ready) - set(cached)),
        collect_seconds=collect_total,
        collections=len(collected),
    )
