"""What every sweep shares: options, paths, Ray, label precomputation, Tune, MLflow, reports.

A sweep script builds a `SweepSpec` (the list of runs, each a validated TrainConfig with the
value of the swept parameter) from the parsed options and calls `run_sweep`. Everything a
user can get wrong is checked before Ray starts.

Where things go (all absolute, because Ray runs trials in other working directories):
- `--storage` (default <project>/ray_results): Tune's experiment folder, trial checkpoints,
  and `label_cache/`, the Q labels shared by every trial and node (a path or pyarrow URI).
- `--tracking-uri` (default sqlite:///<project>/mlruns/mlflow.db): MLflow. Only the driver
  writes to it, so concurrent trials never contend for the SQLite file.
- datasets: $GCRSL_DATA_DIR on each node (collection is deterministic, so every node makes
  the same bytes), or <storage>/datasets when the storage is a local path.
The project folder is $GCRSL_PROJECT_DIR, else the checkout holding this file. Under `ray job
submit --working-dir .` the driver runs in Ray's unpacked copy of the folder; there the
defaults would be lost with the copy, so the sweep then needs $GCRSL_PROJECT_DIR (which
scripts/ray_head.sh exports to the cluster) or explicit --storage and --tracking-uri.
"""

from __future__ import annotations

import argparse
import dataclasses
import hashlib
import json
import math
import os
import signal
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import TYPE_CHECKING, Any

from gcrsl.argtypes import HelpWithDefaults
from gcrsl.compute import DEVICES, PRECISIONS
from gcrsl.config import TrainConfig
from gcrsl.labels import VAEConfig
from gcrsl.mazes import PAIR_SETS, TASKS, get_task
from trainables.payload import SweepPaths, TrialParams, TrialRun

if TYPE_CHECKING:
    from sweeps.budget import DataKey, LabelsDone

PRESETS = ("smoke", "paper")
TRIAL_ORDERS = ("labels", "seeds")  # sweeps.common.trial_order
RAY_COPY_MARKERS = ("runtime_resources/working_dir_files", "_ray_pkg_")


@dataclass(frozen=True)
class RunSpec:
    """One trial: its config, the swept value (None for a reference run), its series."""

    config: TrainConfig
    value: Any
    series: str  # the line it belongs to in the report, e.g. "gcreinsl-rvs"
    reference: bool = False

    @property
    def name(self) -> str:
        value = "ref" if self.reference else f"{self.value}"
        return f"{self.series}-{value}-seed{self.config.seed}"


@dataclass
class SweepSpec:
    name: str  # e.g. "m_ablation"
    swept: str  # the parameter on the report's x axis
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
        """Stable short hash of everything that defines the sweep: same command, same key."""
        payload = {
            "name": self.name,
            "options": self.options,
            "runs": [[r.config.to_dict(), str(r.value), r.series, r.reference] for r in self.runs],
        }
        return hashlib.sha256(
            json.dumps(payload, sort_keys=True, default=str).encode()
        ).hexdigest()[:10]


# -- options ------------------------------------------------------------------------------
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


def check_options(args: argparse.Namespace) -> None:
    """Fail before Ray starts: seeds, datasets, CPUs, retries."""
    if args.seeds < 1:
        raise SystemExit(f"sweep: error: --seeds must be >= 1, got {args.seeds}")
    if args.first_seed < 0:
        raise SystemExit(f"sweep: error: --first-seed must be >= 0, got {args.first_seed}")
    bad = [d for d in args.datasets if d not in TASKS]
    if bad:
        raise SystemExit(
            f"sweep: error: unknown dataset {bad[0]!r}; choose from {', '.join(TASKS)}"
        )

    if args.cpus_per_trial < 1:
        raise SystemExit(f"sweep: error: --cpus-per-trial must be >= 1, got {args.cpus_per_trial}")
    if args.max_failures < 0:
        raise SystemExit(f"sweep: error: --max-failures must be >= 0, got {args.max_failures}")
    if args.gpus_per_trial < 0:
        raise SystemExit(f"sweep: error: --gpus-per-trial must be >= 0, got {args.gpus_per_trial}")
    if args.device == "cuda" and args.gpus_per_trial <= 0:
        raise SystemExit(
            "sweep: error: --device cuda needs --gpus-per-trial > 0 (Ray gives a trial a GPU "
            "only when it asks for one)"
        )
    if args.device == "cpu" and args.gpus_per_trial > 0:
        raise SystemExit(
            f"sweep: error: --gpus-per-trial {args.gpus_per_trial} with --device cpu would "
            "reserve GPUs that no trial uses"
        )
    if args.vae_seed is not None and args.vae_seed < 0:
        raise SystemExit(f"sweep: error: --vae-seed must be >= 0, got {args.vae_seed}")


def check_unit_interval(name: str, values: list[float]) -> None:
    for v in values:
        if not 0.0 < v < 1.0:
            raise SystemExit(f"sweep: error: {name} must be in (0, 1), got {v}")


SMOKE_TRANSITIONS = 100_000  # the smoke preset's dataset (the paper's: 10^6)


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


FINAL_EPISODES = 100  # per seed, over all test pairs (paper appendix D)


def evaluation_keys(dataset: str, preset: str, pairs: str = "test") -> dict[str, Any]:
    """Paper preset: every seed's final score over >= 100 episodes (ceil(100 / pairs) per
    pair of the `pairs` set, as the paper scores a seed) and log-spaced evaluations from 100
    updates, so each run's curve shows when it solved and lost the pairs. Smoke: the
    preset's own."""
    if preset != "paper":
        return {}
    count = len(get_task(dataset).pairs(pairs))
    return {"final_eval_episodes": math.ceil(FINAL_EPISODES / count), "eval_schedule": "log"}


def seeds(args: argparse.Namespace) -> range:
    """The run seeds of a sweep: --first-seed, then the next --seeds - 1."""
    return range(args.first_seed, args.first_seed + args.seeds)


def make_config(
    algo: str, dataset: str, seed: int, preset: str, smoke_steps: int | None = None, **keys: Any
) -> TrainConfig:
    """A validated TrainConfig; a bad value raises SystemExit naming it (before Ray)."""
    overrides = {**preset_overrides(preset, algo, smoke_steps), **evaluation_keys(dataset, preset)}
    if "vae_samples" in keys:
        vae = overrides.get("vae") or VAEConfig()
        overrides["vae"] = dataclasses.replace(vae, samples=keys.pop("vae_samples"))
    try:
        return TrainConfig(algo=algo, dataset=dataset, seed=seed, **{**overrides, **keys})
    except ValueError as exc:
        raise SystemExit(f"sweep: error: {exc}") from None


def ablation_runs(
    args: argparse.Namespace, algo: str, values: list, keys_for, reference: str
) -> list[RunSpec]:
    """Per dataset: `algo` at every swept value and seed (`keys_for(value)` gives its config
    keys), then the `reference` algorithm at every seed."""
    several = len(args.datasets) > 1
    runs = []
    for dataset in args.datasets:
        tag = f"@{dataset}" if several else ""
        for value in values:
            for seed in seeds(args):
                config = make_config(
                    algo, dataset, seed, args.preset, args.smoke_steps, **keys_for(value)
                )
                runs.append(RunSpec(config, value=value, series=f"{algo}{tag}"))
        for seed in seeds(args):
            config = make_config(reference, dataset, seed, args.preset, args.smoke_steps)
            runs.append(RunSpec(config, value=None, series=f"{reference}{tag}", reference=True))
    return runs


# -- paths --------------------------------------------------------------------------------
def in_ray_copy(path: Path) -> bool:
    return any(marker in str(path) for marker in RAY_COPY_MARKERS)


def project_dir() -> Path | None:
    env = os.environ.get("GCRSL_PROJECT_DIR")
    if env:
        return Path(env).expanduser().resolve()
    here = Path(__file__).resolve().parent.parent
    return None if in_ray_copy(here) else here


def check_datasets(spec: SweepSpec, paths: SweepPaths) -> None:
    """Before Ray starts: every run's dataset is in the sweep's data dir or can be
    collected there (antmaze data needs the shipped ant policy). On a remote store each
    node has its own data dir, so only collectability is checked."""
    from gcrsl.collect import check_collectable
    from gcrsl.datasets import check_dataset_available
    from sweeps.budget import data_key

    seen = set()
    for run in spec.runs:
        cfg = run.config.resolved()
        key = data_key(cfg)
        if key in seen:
            continue
        seen.add(key)
        try:
            if paths.data_dir:
                check_dataset_available(cfg, paths.data_dir)
            else:
                check_collectable(cfg.dataset)
        except ValueError as exc:
            raise SystemExit(f"sweep: error: {exc}") from None


def resolve_paths(args: argparse.Namespace) -> SweepPaths:
    """The sweep's absolute paths from the options, the project dir and the environment."""
    project = project_dir()
    if project is None and not (args.storage and args.tracking_uri):
        raise SystemExit(
            "sweep: error: this driver runs in Ray's copy of the working directory "
            f"({Path.cwd()}), so default paths would vanish with it. Start the head with "
            "scripts/ray_head.sh (it exports GCRSL_PROJECT_DIR), or pass --storage and "
            "--tracking-uri, or submit with --runtime-env-json "
            '\'{"env_vars": {"GCRSL_PROJECT_DIR": "\'$PWD\'"}}\''
        )
    storage = args.storage or str(project / "ray_results")
    if "://" not in storage:
        storage = str(Path(storage).expanduser().resolve())
        if in_ray_copy(Path(storage)):
            raise SystemExit(f"sweep: error: --storage {storage} is inside Ray's working-dir copy")
    tracking = args.tracking_uri or os.environ.get("MLFLOW_TRACKING_URI")
    if not tracking:
        tracking = f"sqlite:///{project / 'mlruns' / 'mlflow.db'}"
    if tracking.startswith("sqlite:///") and in_ray_copy(Path(tracking[10:])):
        raise SystemExit(
            f"sweep: error: --tracking-uri {tracking} is inside Ray's working-dir copy"
        )
    local = "://" not in storage
    return SweepPaths(
        storage=storage,
        tracking_uri=tracking,
        label_cache=f"{storage.rstrip('/')}/label_cache",
        data_dir=str(Path(storage) / "datasets") if local else "",
        status_dir=str(Path(args.status_dir).resolve()) if args.status_dir else "",
    )


# -- running ------------------------------------------------------------------------------
# how long a named cluster may take to answer before the sweep gives up (seconds)
CONNECT_TIMEOUT_S = float(os.environ.get("GCRSL_RAY_CONNECT_TIMEOUT_S", "15"))


def init_ray(address: str | None) -> None:
    """Connect to the cluster at `address` (else $RAY_ADDRESS), or start a local instance.

    Without an address the sweep starts its own local Ray: plain `ray.init()` would attach
    to whatever cluster Ray's current-cluster file names, and when that head died without
    `ray stop` it retries the dead address forever. With an address, a head that does not
    answer within CONNECT_TIMEOUT_S is a one-line error naming it."""
    import ray

    # Tune warns when saving its experiment state takes long; on a loaded 2-CPU box it does.
    os.environ.setdefault("TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S", "0")
    address = address or os.environ.get("RAY_ADDRESS")
    if not address or address == "local":
        ray.init(address="local", log_to_driver=False, include_dashboard=False)
        return
    check_reachable(address)
    ray.init(address=address, log_to_driver=True)


def check_reachable(address: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """Raise SystemExit (one line) unless something listens at a Ray address's host:port.

    Takes the forms `ray.init` takes: host:port (the GCS), ray://host:port (Ray Client);
    "auto" reads Ray's current-cluster file."""
    import socket
    from urllib.parse import urlsplit

    target = address
    if address == "auto":
        from ray._common.utils import get_ray_address_file

        path = Path(get_ray_address_file(None))
        if not path.exists():
            raise SystemExit(
                f"sweep: error: --address auto, but no Ray cluster was started here "
                f"({path} is missing)"
            )
        target = path.read_text().strip()
    parts = urlsplit(target if "://" in target else f"gcs://{target}")
    if parts.hostname is None or parts.port is None:
        raise SystemExit(
            f"sweep: error: Ray address {address!r} is not host:port or ray://host:port"
        )
    deadline = time.monotonic() + timeout
    while True:
        try:
            with socket.create_connection((parts.hostname, parts.port), timeout=min(timeout, 5.0)):
                return
        except OSError as exc:
            if time.monotonic() >= deadline:
                raise SystemExit(
                    f"sweep: error: no Ray cluster answers at {address} ({exc.strerror or exc} "
                    f"for {timeout:.0f} s); start one (ray start --head) or leave out "
                    "--address and RAY_ADDRESS to run on a local instance"
                ) from None
            time.sleep(1.0)


def largest_node_cpus() -> int:
    """CPUs of the cluster's largest live node: what one task or trial can get at most."""
    import ray

    nodes = [n for n in ray.nodes() if n.get("Alive")]
    return max([int(n["Resources"].get("CPU", 0)) for n in nodes] or [1])


def precompute_labels(spec: SweepSpec, paths: SweepPaths, gpus: float = 0.0) -> list[dict]:
    """Compute each distinct label set once, as Ray tasks, before any trial starts.

    Trials then only read the cache, whichever node they run on. Tasks get one CPU each,
    and the last, partial wave shares the idle CPUs out so none sits unused, capped at the
    largest node's CPUs (a task cannot span nodes; asking for more would never schedule)."""
    import ray

    from trainables.gcrsl_trainable import compute_labels

    distinct: dict[str, dict] = {}
    for run in spec.runs:
        ident = label_identity(run.config)
        if ident is not None:
            distinct.setdefault(ident, run.config.resolved().to_dict())
    if not distinct:
        return []
    cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
    widest = largest_node_cpus()
    jobs = list(distinct.values())
    full = len(jobs) - len(jobs) % cpus if len(jobs) > cpus else 0
    refs = []
    for i, job in enumerate(jobs):
        threads = 1 if i < full else min(widest, max(1, cpus // (len(jobs) - full)))
        refs.append(
            compute_labels.options(num_cpus=threads, num_gpus=gpus).remote(
                job, paths.to_dict(), threads
            )
        )
    print(f"sweep: computing {len(jobs)} label set(s) on {cpus} CPU(s)", flush=True)
    results = []
    for done, ref in enumerate(refs, start=1):  # in order; each line says how far it got
        results.append(ray.get(ref))
        print(f"sweep: label set {done} of {len(refs)} ready", flush=True)
    return results


@dataclass(frozen=True)
class Cluster:
    cpus: int  # all CPUs of the cluster
    gpus: float


def connect(args: argparse.Namespace) -> Cluster:
    """Start or join Ray, and check the per-trial resources fit one node."""
    init_ray(args.address)
    import ray

    resources = ray.cluster_resources()
    cluster = Cluster(cpus=int(resources.get("CPU", 1)), gpus=float(resources.get("GPU", 0)))
    widest = largest_node_cpus()
    if args.cpus_per_trial > widest:
        raise SystemExit(
            f"sweep: error: --cpus-per-trial {args.cpus_per_trial} exceeds the "
            f"{widest} CPUs of the cluster's largest node"
        )
    if args.gpus_per_trial > cluster.gpus:
        raise SystemExit(
            f"sweep: error: --gpus-per-trial {args.gpus_per_trial} exceeds the "
            f"cluster's {cluster.gpus:g} GPUs"
        )
    return cluster


def open_parent_run(spec: SweepSpec, args, paths: SweepPaths, experiment_path: str):
    """The sweep's MLflow parent run (found again on a resume), with its options as params."""
    from sweeps.tracking import TAG_CAPTION, SweepTracker

    tracker = SweepTracker(
        paths.tracking_uri,
        args.experiment or spec.name,
        sweep_key=experiment_path,
        sweep_name=spec.name,
        swept=spec.swept,
        params={
            **spec.options,
            "preset": args.preset,
            "seeds": args.seeds,
            "first_seed": args.first_seed,
            "storage": paths.storage,
            "trials": len(spec.runs),
        },
        tags={
            "gcrsl.experiment_path": experiment_path,
            **(
                {TAG_CAPTION: spec.caption, "mlflow.note.content": spec.caption}
                if spec.caption
                else {}
            ),
        },
    )
    print(
        f"sweep: {spec.name} ({spec.num_samples if spec.search else len(spec.runs)} runs) -> "
        f"{experiment_path}\n"
        f"sweep: MLflow parent run {tracker.parent_id} at {paths.tracking_uri}",
        flush=True,
    )
    return tracker


def trial_param_space(spec: SweepSpec, args, paths: SweepPaths) -> dict[str, Any]:
    """Tune's param_space: a grid over the runs (as TrialRun dicts, in trial order), or
    the one base run and the space a searcher samples."""
    from ray import tune

    space: dict[str, Any] = {"paths": paths.to_dict()}
    if spec.search is not None:
        space["run"] = trial_run(spec.runs[0], 0).to_dict()
        space["space"] = spec.space
        return space
    fail_name, fail_step = args.fail_run.rsplit(":", 1) if args.fail_run else (None, None)
    runs = []
    for i in trial_order(spec.runs, args.trial_order):
        run = trial_run(spec.runs[i], i)
        if run.name == fail_name:
            run = dataclasses.replace(run, fail_at_step=int(fail_step))
        runs.append(run.to_dict())
    space["run"] = tune.grid_search(runs)
    return space


def trial_run(run: RunSpec, order: int) -> TrialRun:
    return TrialRun(
        train=run.config.to_dict(),
        name=run.name,
        series=run.series,
        value=run.value,
        reference=run.reference,
        order=order,
    )


def make_tuner(spec: SweepSpec, args, paths: SweepPaths, name: str, path: str, callback):
    """A new Tuner, or the restored one when this sweep's Tune state exists (a resume)."""
    from ray import tune

    from trainables.gcrsl_trainable import train_gcrsl

    trainable = tune.with_resources(
        train_gcrsl, {"cpu": args.cpus_per_trial, "gpu": args.gpus_per_trial}
    )
    space = trial_param_space(spec, args, paths)
    if tune.Tuner.can_restore(path):
        print("sweep: resuming the earlier run of this sweep", flush=True)
        # the callback Tune calls after this is the pickled one; it rebinds to `callback`
        return tune.Tuner.restore(path, trainable, resume_errored=True, param_space=space)
    searched = spec.search is not None or spec.scheduler is not None
    tune_config = tune.TuneConfig(
        reuse_actors=True,
        trial_name_creator=_trial_name,
        trial_dirname_creator=lambda t: f"{_trial_name(t)}-{t.trial_id}",
        search_alg=spec.search,
        scheduler=spec.scheduler,
        num_samples=spec.num_samples,
        metric=spec.metric if searched else None,
        mode="max" if searched else None,
        max_concurrent_trials=spec.max_concurrent or None,
    )
    run_config = tune.RunConfig(
        name=name,
        storage_path=paths.storage,
        failure_config=tune.FailureConfig(max_failures=args.max_failures),
        checkpoint_config=tune.CheckpointConfig(num_to_keep=1),
        callbacks=[callback],
        verbose=0,  # the callback prints one line per evaluation instead
    )
    return tune.Tuner(trainable, param_space=space, tune_config=tune_config, run_config=run_config)


def close_sweep(
    spec: SweepSpec, tracker, callback, results, label_jobs, started: float, cluster: Cluster
) -> int:
    """End every child run by its trial's final state, attach the report and the sweep's
    totals to the parent run, end it. Returns the number of trials that failed for good."""
    failed = callback.reconcile(results)
    report = tracker.publish_report()
    wall = time.time() - started
    summary = {
        "sweep/wall_seconds": wall,
        "sweep/trials": len(results),
        "sweep/failed_trials": failed,
        "sweep/label_cpu_seconds": sum(j["cpu_seconds"] for j in label_jobs),
        # label work done inside trials is part of the trials' CPU seconds
        "sweep/label_sets": len({label_identity(r.config) for r in spec.runs} - {None}),
        "sweep/trial_cpu_seconds": callback.trial_cpu_seconds(),
        "sweep/cluster_cpus": cluster.cpus,
    }
    summary["sweep/cpu_busy_fraction"] = (
        summary["sweep/trial_cpu_seconds"] + summary["sweep/label_cpu_seconds"]
    ) / (cluster.cpus * wall)
    tracker.log_metrics(tracker.parent_id, summary, step=0)
    tracker.end(
        tracker.parent_id,
        "FAILED" if failed else "FINISHED",
        error=f"{failed} trial(s) failed" if failed else None,
    )
    if report is not None:
        print(report.markdown(), flush=True)
    page = f"#/experiments/{tracker.experiment_id}/runs/{tracker.parent_id}"
    print(
        f"sweep: done in {wall:.0f} s; {failed} failed. Open the results with\n"
        f"  mlflow ui --backend-store-uri {tracker.tracking_uri}\n"
        f"and the sweep's run at http://127.0.0.1:5000/{page}?workflowType=machine_learning",
        flush=True,
    )
    return failed


def run_sweep(spec: SweepSpec, args: argparse.Namespace) -> int:
    """Run (or resume) the sweep, log it to MLflow, attach the report. Returns the number
    of trials that failed for good.

    In order: paths and platform options (checked before Ray starts), the cluster, the
    expected wall time, the MLflow parent run and the signal handlers, label sets (only with
    --precompute-labels), Tune (new or restored), and the books closed at the end."""
    from sweeps.mlflow_callback import MLflowSweepCallback

    paths = resolve_paths(args)
    spec.runs = [dataclasses.replace(r, config=platform_config(r.config, args)) for r in spec.runs]
    check_datasets(spec, paths)
    if spec.search is not None and args.trial_order != "labels":
        raise SystemExit(
            f"sweep: error: --trial-order {args.trial_order} needs a grid of runs; a "
            "searcher's trials are not known in advance"
        )
    name = f"{spec.name}-{args.preset}-{spec.key()}"
    if args.trial_order != "labels":  # another grid order is another Tune experiment to resume
        name += f"-by-{args.trial_order}"
    started = time.time()
    if args.fresh:
        name += f"-{int(started)}"
    experiment_path = f"{paths.storage.rstrip('/')}/{name}"
    if args.dry_run:
        return dry_run(spec, args, paths, experiment_path)
    cluster = connect(args)
    print_budget(spec, cluster.cpus, args.cpus_per_trial, args.trial_order, paths)
    tracker = open_parent_run(spec, args, paths, experiment_path)
    _end_on_signals(tracker)
    try:
        label_jobs = []
        if args.precompute_labels:
            label_jobs = precompute_labels(spec, paths, args.gpus_per_trial)
        callback = MLflowSweepCallback(tracker, spec)
        tuner = make_tuner(spec, args, paths, name, experiment_path, callback)
        results = tuner.fit()
        if _STOPPED:  # Tune swallowed the stop: the runs are already KILLED
            raise SweepStopped(128 + _STOPPED[0])
        return close_sweep(spec, tracker, callback, results, label_jobs, started, cluster)
    except BaseException as exc:
        if _STOPPED:  # whatever the stop turned into on its way out, the runs stay KILLED
            raise SweepStopped(128 + _STOPPED[0]) from exc
        tracker.end_open_children("FAILED", f"sweep driver stopped: {exc!r}")
        tracker.end(tracker.parent_id, "FAILED", error=repr(exc))
        raise


def smoke_caption(spec: SweepSpec, build, args: argparse.Namespace) -> str:
    """What a smoke sweep's report says first: what the smoke preset shrank, that it cannot
    show the method's effect, and the paper preset's command with its expected wall time
    on this machine's CPUs (sweeps.budget)."""
    from sweeps.budget import MissingMeasurement, estimate_sweep

    cfgs = [r.config.resolved() for r in spec.runs]
    steps = sorted({c.steps for c in cfgs})
    transitions = sorted({c.transitions for c in cfgs})
    paper_args = argparse.Namespace(**{**vars(args), "preset": "paper"})
    paper = build(paper_args)
    configs = [platform_config(r.config, paper_args) for r in paper.runs]
    command = f"python sweeps/{Path(sys.argv[0]).name} --preset paper"
    try:
        cpus = os.cpu_count() or 1
        hours = estimate_sweep(configs, cpus, args.cpus_per_trial).wall_seconds / 3600
        cost = f"about {hours:.0f} h on {cpus} CPUs here"
    except MissingMeasurement as exc:
        cost = f"no estimate: {exc}"
    return (
        f"SMOKE RUN: {'/'.join(map(str, steps))} updates per run on "
        f"{'/'.join(f'{t:,}' for t in transitions)}-transition datasets, small networks and "
        "one small label set per dataset. It shows the platform working end to end; it "
        "cannot show the method's effect, so read nothing into these numbers. The paper's "
        f"settings: `{command}` ({cost})."
    )


def dry_run(
    spec: SweepSpec, args: argparse.Namespace, paths: SweepPaths, experiment_path: str
) -> int:
    """What `run_sweep` would start, printed; starts nothing. Returns 0 (no trial failed)."""
    address = args.address or os.environ.get("RAY_ADDRESS")
    cpus = connect(args).cpus if address and address != "local" else os.cpu_count() or 1
    if spec.search is not None:
        print(
            f"sweep: {spec.name}: {spec.num_samples} trials drawn by {type(spec.search).__name__}"
        )
    else:
        order = trial_order(spec.runs, args.trial_order)
        print(f"sweep: {spec.name}: {len(order)} trials, in the order they would start:")
        for k, i in enumerate(order, 1):
            cfg = spec.runs[i].config.resolved()
            print(f"  {k:3d}. {spec.runs[i].name}  {cfg.dataset}, {cfg.steps} updates")
    state = "a new one" if args.fresh else "resumed if it exists"
    print(f"sweep: Tune experiment {experiment_path} ({state})")
    print(f"sweep: datasets in {paths.data_dir or '$GCRSL_DATA_DIR on each node'}")
    print_budget(spec, cpus, args.cpus_per_trial, args.trial_order, paths)
    if spec.caption:
        print(f"sweep: {spec.caption}")
    print("sweep: dry run, nothing started", flush=True)
    return 0


def print_budget(
    spec: SweepSpec,
    cpus: int,
    cpus_per_trial: int,
    order: str = "labels",
    paths: SweepPaths | None = None,
) -> None:
    """Print the expected wall time (sweeps.budget), or why there is none; label sets
    already in the sweep's label cache cost nothing, datasets not yet in its local data
    dir cost their collection."""
    from sweeps.budget import MissingMeasurement, estimate_sweep

    if spec.search is not None:
        return  # a searcher's trials are not known in advance
    configs = [spec.runs[i].config for i in trial_order(spec.runs, order)]
    cached: set[str] = set()
    partial: dict[str, LabelsDone] = {}
    if paths is not None:
        try:
            cached, partial = label_cache_state(configs, paths)
        except Exception as exc:  # an estimate must never stop a sweep (e.g. remote storage)
            print(f"sweep: the estimate counts every label set (cache unreadable: {exc})")
    missing = missing_datasets(configs, paths) if paths is not None else set()
    try:
        estimate = estimate_sweep(
            configs, cpus, cpus_per_trial, cached=cached, missing_data=missing, partial=partial
        )
    except MissingMeasurement as exc:
        print(f"sweep: no time estimate ({exc})", flush=True)
        return
    print(f"sweep: {estimate.summary()}", flush=True)


def platform_config(config: TrainConfig, args: argparse.Namespace) -> TrainConfig:
    """A run's config with the sweep's platform options: a trial's torch threads are its
    CPUs, its device follows its GPUs, it scores the `--pairs` set, and the config (the
    run's record) says so."""
    device = args.device or ("cuda" if args.gpus_per_trial > 0 else "cpu")
    keys: dict[str, Any] = {"threads": args.cpus_per_trial, "device": device}
    if args.pairs != "test":  # choosing on the validation pairs: score those instead
        keys.update(evaluation_keys(config.dataset, args.preset, args.pairs))
        keys["eval_pairs"] = args.pairs
    vae = config.vae
    if args.precision:
        keys["precision"] = args.precision
        if vae is not None:
            vae = dataclasses.replace(vae, precision=args.precision, label_precision=args.precision)
    if args.vae_seed is not None and vae is not None:
        vae = dataclasses.replace(vae, seed=args.vae_seed)
    return dataclasses.replace(config, vae=vae, **keys)


def missing_datasets(configs: list[TrainConfig], paths: SweepPaths) -> set[DataKey]:
    """The (dataset, dataset_seed, transitions) of the runs whose file is not in the
    sweep's data dir (none without one: on a remote store each node has its own)."""
    from gcrsl.datasets import default_dataset_path
    from sweeps.budget import data_key

    if not paths.data_dir:
        return set()
    wanted = {data_key(config.resolved()) for config in configs}
    return {
        key
        for key in wanted
        if not default_dataset_path(*key, data_dir=Path(paths.data_dir)).exists()
    }


def cached_label_sets(configs: list[TrainConfig], paths: SweepPaths) -> set[str]:
    """The label identities (plain ones too) whose sets the sweep's label cache holds."""
    return label_cache_state(configs, paths)[0]


def label_cache_state(
    configs: list[TrainConfig], paths: SweepPaths
) -> tuple[set[str], dict[str, LabelsDone]]:
    """What the sweep's label cache holds of the configs' label sets: the label identities
    (plain ones too) of the whole sets, and for the sets stopped part way their saved
    progress (VAE trained, rows done; gcrsl.label_progress). A dataset not yet in the data
    dir has no cached sets; one that cannot be read is treated the same (the estimate then
    counts its sets, an upper bound)."""
    from gcrsl.datasets import default_dataset_path
    from gcrsl.labels import LabelCache, dataset_fingerprint, label_key
    from sweeps.budget import data_key

    partial: dict[str, LabelsDone] = {}
    if "://" not in paths.label_cache and not Path(paths.label_cache).exists():
        return set(), partial  # nothing cached yet (and LabelCache would create the dir)
    cache, prints, cached = LabelCache(paths.label_cache), {}, set()

    def note(key: str, ident: str | None) -> None:
        if cache.exists(key):
            cached.add(ident)
            return
        saved = cache.partial(key).summary()
        rows = sum(c["done"] for c in saved["columns"].values())
        if saved["vae"] or rows:
            partial[ident] = (saved["vae"], rows)

    for config in configs:
        cfg = config.resolved()
        if not cfg.uses_labels:
            continue
        where = data_key(cfg)
        if where not in prints:
            data_dir = Path(paths.data_dir) if paths.data_dir else None
            path = default_dataset_path(*where, data_dir=data_dir)
            try:
                prints[where] = dataset_fingerprint(path) if path.exists() else None
            except OSError:
                prints[where] = None
        if prints[where] is None:
            continue
        seed = cfg.vae.label_seed(cfg.seed)
        note(label_key(prints[where], cfg.vae, seed), label_identity(config))
        if cfg.vae.augment != "none":
            plain = dataclasses.replace(cfg.vae, augment="none")
            note(label_key(prints[where], plain, seed), label_identity(config, plain=True))
    return cached, partial


PLAIN_IGNORES = ("augment", "augmented_goals", "tgda_clusters", "tgda_features")


def label_identity(config: TrainConfig, plain: bool = False) -> str | None:
    """What decides a run's label set (None: it needs none). Runs with equal identities
    read the same cache entry. `plain`: the identity of the set without augmentation that
    an augmented one reuses the VAE and hindsight labels of (gcrsl.qvalue.LabelCache)."""
    cfg = config.resolved()
    if not cfg.uses_labels:
        return None
    vae = dataclasses.asdict(cfg.vae)
    if plain:  # as in gcrsl.qvalue.label_key: the augmentation's keys do not decide it
        vae = {k: v for k, v in vae.items() if k not in PLAIN_IGNORES}
    return json.dumps(
        [
            cfg.dataset,
            cfg.transitions,
            cfg.dataset_seed,
            cfg.vae.label_seed(cfg.seed),
            vae,
        ],
        sort_keys=True,
    )


def trial_order(runs: list[RunSpec], by: str = "labels") -> list[int]:
    """The order trials start in (indices into `runs`).

    by "labels": the first run of each distinct label set, then the runs that need no
    labels, then the rest. A trial computes its label set when it is missing, so the first
    trials compute different sets side by side and the reference runs fill the CPUs while
    they do, instead of a trial waiting on a set another one computes. It is the fastest
    order for a sweep that runs to its end.

    by "seeds": every run of the lowest seed first, then the next seed, each seed in the
    "labels" order. A sweep stopped part way (a session that ends) then leaves whole seeds
    finished, every method of each, which a report over seeds can use; the "labels" order
    would leave the references of every seed unrun."""
    if by not in TRIAL_ORDERS:
        raise ValueError(f"trial order must be one of {', '.join(TRIAL_ORDERS)}, got {by!r}")
    if by == "seeds":
        order: list[int] = []
        for seed in sorted({run.config.seed for run in runs}):
            members = [i for i, run in enumerate(runs) if run.config.seed == seed]
            order += [members[j] for j in _labels_first([runs[i] for i in members])]
        return order
    return _labels_first(runs)


def _labels_first(runs: list[RunSpec]) -> list[int]:
    first, free, rest, seen = [], [], [], set()
    for i, run in enumerate(runs):
        ident = label_identity(run.config)
        if ident is None:
            free.append(i)
        elif ident not in seen:
            seen.add(ident)
            first.append(i)
        else:
            rest.append(i)
    return first + free + rest


def _trial_name(trial) -> str:
    params = TrialParams.from_tune(trial.config)
    if params.space:
        values = "-".join(
            f"{k}{v:.3g}" if isinstance(v, float) else f"{k}{v}"
            for k, v in sorted(params.space.items())
        )
        return f"{params.run.series}-{values}"
    return params.run.name


class SweepStopped(SystemExit):
    """Raised in the driver on SIGTERM (ray job stop) after the open runs were marked KILLED."""


_STOPPED: list[int] = []  # signals received; once set, nothing may mark the runs otherwise


def _end_on_signals(tracker) -> None:
    """SIGTERM (`ray job stop`) and SIGINT (Ctrl-C) alike: mark the open runs KILLED, then
    leave through SystemExit so that Ray's own shutdown still runs. Tune's own SIGINT
    handler is switched off: it stops the trials and lets `fit` return normally, after
    which interrupted trials would look finished, with a mid-training score as "final"."""
    os.environ["TUNE_DISABLE_SIGINT_HANDLER"] = "1"

    def handler(signum, frame):
        signal.signal(signum, signal.SIG_DFL)  # a second signal ends the process at once
        _STOPPED.append(signum)
        tracker.close("KILLED", f"sweep driver got signal {signal.Signals(signum).name}")
        raise SweepStopped(128 + signum)

    signal.signal(signal.SIGTERM, handler)
    signal.signal(signal.SIGINT, handler)


def main_guard(build, description: str, default_datasets: list[str], extend=None) -> None:
    """Parse, check, build the spec, run it. `extend(parser)` adds sweep-specific options."""
    parser = base_parser(description, default_datasets)
    if extend:
        extend(parser)
    args = parser.parse_args()
    check_options(args)
    spec = build(args)
    if args.preset == "smoke":
        spec.caption = smoke_caption(spec, build, args)
    failed = run_sweep(spec, args)
    sys.stdout.flush()
    if failed:
        raise SystemExit(f"sweep: {failed} trial(s) failed; their MLflow runs hold the errors")
