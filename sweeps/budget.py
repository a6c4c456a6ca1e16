"""How long a sweep will take, extrapolated from the measured per-update, per-evaluation and
per-label-set costs in benchmarks/results/ (docs/benchmarks.md, *Budget per paper preset*).

    estimate = estimate_sweep(configs, cpus=2, cpus_per_trial=1)
    print(estimate.summary())

A run costs steps × ms per update plus its evaluations; a label set its VAE updates and its
labels; a missing dataset its collection. Trials start in the sweep's order on
`cpus // cpus_per_trial` slots, the first trial of a label set computes it, and the makespan
is the estimate. Costs measured on this CPU model (benchmarks/results/cpus/<cpu>/) replace
the reference machine's entry by entry, and the estimate names the CPUs its costs came from.
"""

from __future__ import annotations

import heapq
import json
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from gcrsl.compute import FORMATS, cpu_model
from gcrsl.config import TrainConfig
from gcrsl.mazes import D4RL_TASKS
from sweeps.plan import DataKey, LabelsDone, data_key, label_identity, vae_identity

RESULTS = Path(__file__).resolve().parent.parent / "benchmarks" / "results"
CPU_RESULTS = "cpus"  # RESULTS/cpus/<cpu_slug>/: the same files, measured on another CPU
BENCHMARK_CONTEXT = 5  # the DT family's context in benchmarks.update_speed


def _cpu(record: dict) -> str:
    """The CPU a benchmarks/results record was measured on ("" if it does not say)."""
    return str(record.get("machine", {}).get("cpu", ""))


def cpu_slug(cpu: str) -> str:
    """A CPU model name as a folder name: "AMD EPYC" -> "amd-epyc"."""
    return re.sub(r"[^a-z0-9]+", "-", cpu.lower()).strip("-") or "unknown"


def cpu_results_dir(cpu: str | None = None, results: Path = RESULTS) -> Path:
    """Where the costs measured on `cpu` (default: this machine's) live."""
    return results / CPU_RESULTS / cpu_slug(cpu_model() if cpu is None else cpu)


class MissingMeasurement(LookupError):
    """A cost the estimate needs was never measured on this machine."""


@dataclass
class Costs:
    """Measured unit costs, read from benchmarks/results/*.json."""

    update_ms: dict[str, Any]  # update_speed.json "threads" block
    eval_seconds: dict[str, float]  # "dataset/algo" -> seconds per evaluation (10 episodes)
    labels: dict[str, dict]  # "width_precision" -> label_speed_<width>_<precision>.json
    collect_rate: dict[str, float] = field(default_factory=dict)  # dataset -> transitions/s
    # the CPU each cost was measured on: "update/<threads>/<algo>/<precision>",
    # "collect/<dataset>", "labels/<width_precision>", "eval/<dataset>/<algo>" ->
    # /proc/cpuinfo's model name (empty: not recorded)
    measured_on: dict[str, str] = field(default_factory=dict)

    @classmethod
    def load(cls, results: Path = RESULTS, cpu: str | None = None) -> Costs:
        """The reference costs in `results`, overlaid with those measured on `cpu`
        (default: this machine's CPU) in `cpu_results_dir`, entry by entry. An entry that
        neither has (a dataset collected only on another CPU) comes from another CPU's
        folder, so the estimate still has it and names that CPU as its source."""
        costs = cls._read(results)
        own = cpu_results_dir(cpu, results)
        folder = results / CPU_RESULTS
        others = [d for d in folder.iterdir() if d.is_dir() and d != own] if folder.is_dir() else []
        for other in sorted(others):  # fills gaps only: `costs` wins
            costs = cls._read(other, required=False).overlaid(costs)
        return costs.overlaid(cls._read(own, required=False)) if own.is_dir() else costs

    def overlaid(self, other: Costs) -> Costs:
        """These costs with every entry `other` measured replacing this one's."""
        update: dict[str, Any] = {}
        for source in (self.update_ms, other.update_ms):  # per (threads, algo, precision)
            for threads, row in source.items():
                mine = update.setdefault(threads, {"algorithms": {}})["algorithms"]
                for algo, precisions in row.get("algorithms", {}).items():
                    mine.setdefault(algo, {}).update(precisions)
        return Costs(
            update,
            {**self.eval_seconds, **other.eval_seconds},
            {**self.labels, **other.labels},
            {**self.collect_rate, **other.collect_rate},
            {**self.measured_on, **other.measured_on},
        )

    @classmethod
    def _read(cls, results: Path, required: bool = True) -> Costs:
        """The costs recorded in one results folder; with `required`, it must hold the
        update and evaluation costs (an overlay may hold any of the files)."""

        def read(name: str) -> dict:
            path = results / f"{name}.json"
            if not path.exists():
                if not required:
                    return {}
                raise MissingMeasurement(f"{path} is missing; run python -m benchmarks.{name}")
            return json.loads(path.read_text())

        # quiet timing runs (label_cost_*) win over the quality-curve runs (label_speed_*)
        labels = {
            p.stem.split("_", 2)[2]: json.loads(p.read_text())
            for prefix in ("label_speed", "label_cost")
            for p in sorted(results.glob(f"{prefix}_*_*.json"))
        }
        collect = results / "collect_speed.json"  # needed only when a dataset is missing
        collect_record = json.loads(collect.read_text()) if collect.exists() else {}
        rates = {
            name: row["median_transitions_per_s"]
            for name, row in collect_record.get("datasets", {}).items()
        }
        update, evals = read("update_speed"), read("eval_cost")
        threads = update.get("threads", {})
        # eval_cost.json is measured a few datasets at a time, perhaps on different
        # machines: its `machines` names each entry's CPU, its `machine` the latest run's
        measured_on = {
            **{
                f"update/{t}/{algo}/{precision}": _cpu(update)
                for t, row in threads.items()
                for algo, precisions in row.get("algorithms", {}).items()
                for precision in precisions
                if precision in FORMATS  # not the fp32_over_bf16 ratio beside them
            },
            **{f"collect/{name}": _cpu(collect_record) for name in rates},
            **{f"labels/{case}": _cpu(record) for case, record in labels.items()},
            **{
                f"eval/{key}": evals.get("machines", {}).get(key, _cpu(evals))
                for key in evals.get("seconds", {})
            },
        }
        return cls(threads, evals.get("seconds", {}), labels, rates, measured_on)

    def machines(self, cfg: TrainConfig, labels: bool, collect: bool) -> set[str]:
        """The CPUs the costs of one resolved run were measured on: its updates and
        evaluations, its label set if `labels`, its dataset's collection if `collect`."""
        evals = same_maze(cfg.dataset, {k.split("/")[0] for k in self.eval_seconds})
        keys = [self._update_row(cfg)[0], f"eval/{evals}/{cfg.algo}"]
        if labels:
            keys.append(f"labels/{self._label_case(cfg)[0]}")
        if collect:
            keys.append(f"collect/{same_maze(cfg.dataset, set(self.collect_rate))}")
        return {self.measured_on[k] for k in keys if self.measured_on.get(k)}

    def _update_row(self, cfg: TrainConfig) -> tuple[str, dict]:
        """The measured update the run's cost comes from: (its measured_on key, its row)."""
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
        return f"update/{threads}/{name}/{cfg.precision}", measured[name][cfg.precision]

    def step_seconds(self, cfg: TrainConfig) -> float:
        """Seconds per update of one resolved run (the DT family scaled by its context)."""
        row = self._update_row(cfg)[1]
        scale = cfg.context / BENCHMARK_CONTEXT if cfg.is_dt else 1.0
        return row["train_step_ms"] / 1e3 * scale

    def evaluation_seconds(self, cfg: TrainConfig) -> float:
        """One evaluation of a resolved run. A return-conditioned run is costed as the
        goal-conditioned one of its algorithm (the same blocks; DT's R token adds a third to
        its sequence), a D4RL dataset by a measured one of the same maze (`same_maze`)."""
        name = same_maze(cfg.dataset, {k.split("/")[0] for k in self.eval_seconds})
        key = f"{name}/{cfg.algo}"
        if key not in self.eval_seconds:
            raise MissingMeasurement(f"no evaluation time for {cfg.dataset}/{cfg.algo}")
        return self.eval_seconds[key] * cfg.eval_episodes / 10

    def collect_seconds(self, cfg: TrainConfig) -> float:
        """Collecting the run's dataset, one core."""
        name = same_maze(cfg.dataset, set(self.collect_rate))
        if name not in self.collect_rate:
            raise MissingMeasurement(f"no collection speed for {cfg.dataset}")
        return cfg.transitions / self.collect_rate[name]

    def _label_case(self, cfg: TrainConfig) -> tuple[str, dict]:
        """The measured label_speed case nearest the run's VAE: (its name, its record)."""
        vae = cfg.vae
        measured = {k: v for k, v in self.labels.items() if v["vae_precision"] == vae.precision}
        if not measured:
            raise MissingMeasurement(f"no label_speed case with vae.precision={vae.precision}")
        # exact when the width was measured
        return min(measured.items(), key=lambda kv: abs(kv[1]["width"] - vae.width))

    def label_set_seconds(
        self, cfg: TrainConfig, base_ready: bool = False, done: LabelsDone | None = None
    ) -> float:
        """VAE training plus every column's labels; with `base_ready` (the plain set of the
        same seed exists, gcrsl.labels.LabelCache reuses its VAE and hindsight columns),
        only the augmented columns. `done`: what a stopped computation saved (its VAE, its
        rows), which a resumed one does not do again."""
        vae = cfg.vae
        near = self._label_case(cfg)[1]
        rate = near["labels_per_second"][vae.label_precision] * near["samples"] / vae.samples
        vae_trained, rows_done = done or (False, 0)
        if base_ready:
            rows = cfg.transitions * (vae.goal_columns - vae.goals_per_transition)
            return max(0, rows - rows_done) / rate
        rows = cfg.transitions * vae.goal_columns
        training = 0.0 if vae_trained else self.vae_seconds(cfg)
        return training + max(0, rows - rows_done) / rate

    def vae_seconds(self, cfg: TrainConfig) -> float:
        """The training of a label set's VAE: its updates at the measured update time."""
        return cfg.vae.steps * self._label_case(cfg)[1]["vae_update_ms"] / 1e3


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
    measured_on: set[str] = field(default_factory=set)  # the CPUs of the costs it used

    def summary(self, this_cpu: str | None = None) -> str:
        """One line; with `this_cpu` (default: this machine's), it says so when the costs
        were measured on another CPU, whose speed the estimate then assumes."""
        collecting = (
            f", {self.collections} dataset collection(s) ({self.collect_seconds / 60:.0f} min)"
            if self.collections
            else ""
        )
        line = (
            f"expected wall {self.wall_seconds / 60:.0f} min on {self.slots} trial slot(s): "
            f"{self.trials} trials ({self.trial_seconds / 3600:.1f} CPU-h) and "
            f"{self.label_sets} label sets ({self.label_seconds / 3600:.1f} CPU-h)"
            f"{collecting}, extrapolated from benchmarks/results"
        )
        this_cpu = cpu_model() if this_cpu is None else this_cpu
        elsewhere = sorted(self.measured_on - {this_cpu})
        if elsewhere:
            some = "some costs " if this_cpu in self.measured_on else ""
            line += (
                f" ({some}measured on {' and '.join(elsewhere)}, not on this machine's "
                f"{this_cpu}: its speed can differ several-fold)"
            )
        return line


def same_maze(dataset: str, measured: set[str]) -> str:
    """`dataset`, or where it was not measured and is one of D4RL's antmaze-v2, a measured
    one of the same maze: their episodes run in the same maze from the same start at the
    same horizon (and collect at the same pace), only the goal rules differ."""
    if dataset in measured or dataset not in D4RL_TASKS:
        return dataset
    maze = dataset.split("-")[2]
    return next((d for d in sorted(measured) if d.startswith(f"antmaze-v2-{maze}")), dataset)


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
    partial: dict[str, LabelsDone] | None = None,
) -> Estimate:
    """Makespan of the sweep's runs (in the order trials start) on `cpus` CPUs. `cached`:
    the label identities (sweeps.plan.label_identity) whose sets already exist; they cost
    nothing and are not counted. `missing_data`: the (dataset, dataset_seed, transitions)
    not yet collected; the first trial that needs one collects it, the rest wait.
    `partial`: label identity -> the saved progress of a set stopped part way, which its
    resumed computation does not repeat (gcrsl.labels.progress)."""
    partial = partial or {}
    costs = costs or Costs.load()
    slots = max(1, cpus // cpus_per_trial)
    free = [0.0] * slots  # a heap of the times at which each slot is free
    ready: dict[str, float] = dict.fromkeys(cached, 0.0)  # label identity -> when its set exists
    collected: dict[DataKey, float] = {}  # a missing dataset -> when it exists
    trained: dict[str | None, float] = {}  # a VAE (plan.vae_identity) -> when it is trained
    trial_total = label_total = collect_total = 0.0
    machines: set[str] = set()
    for config in configs:
        cfg = config.resolved()
        start = heapq.heappop(free)
        work = run_seconds(cfg, costs)
        trial_total += work
        data = data_key(cfg)
        ident = label_identity(config)
        machines |= costs.machines(
            cfg,
            labels=ident is not None and ident not in ready,
            collect=data in missing_data and data not in collected,
        )
        if data in missing_data:
            if data not in collected:
                seconds = costs.collect_seconds(cfg)
                collect_total += seconds
                collected[data] = start + seconds
            start = max(start, collected[data])
        if ident is not None:
            if ident not in ready:
                # an augmented set reuses the VAE and hindsight labels of its seed's plain set
                base = label_identity(config, plain=True) if cfg.vae.augment != "none" else None
                # before its base exists, an augmented set's progress is its base's (the
                # plain set's VAE and hindsight columns are computed first, under their key)
                done = partial.get(ident if base in ready else base or ident)
                after = ready.get(base, start)
                if base not in ready:  # it trains its VAE, unless a set of another L did
                    vae = vae_identity(config)
                    if vae in trained:
                        done = (True, done[1] if done else 0)
                        after = max(after, trained[vae])  # it waits for that training
                    else:
                        trained[vae] = max(start, after) + costs.vae_seconds(cfg)
                label = costs.label_set_seconds(cfg, base_ready=base in ready, done=done)
                label_total += label
                ready[ident] = max(start, after) + label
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
        measured_on=machines,
    )
