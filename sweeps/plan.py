"""What a sweep runs, where, and in which order: paths, datasets, label sets, trial order.

Paths are absolute (Ray runs trials in other working directories): --storage (default
<project>/ray_results) holds Tune's experiments and `label_cache/`; --tracking-uri (default
sqlite:///<project>/mlruns/mlflow.db) is MLflow, written by the driver only; datasets are
in <storage>/datasets for a local storage, else $GCRSL_DATA_DIR on each node. The project
is $GCRSL_PROJECT_DIR, else this checkout; inside Ray's working-dir copy there is none.
"""

from __future__ import annotations

import dataclasses
import json
import os
from pathlib import Path

from gcrsl.collect import check_collectable, check_dataset_available
from gcrsl.config import TrainConfig
from gcrsl.datasets import default_dataset_path
from gcrsl.labels import LabelCache, dataset_fingerprint, label_key
from gcrsl.labels.identity import label_spec, vae_spec
from gcrsl.labels.identity import plain as plain_config
from sweeps.cluster import largest_node_cpus
from sweeps.options import TRIAL_ORDERS, RunSpec, SweepOptions, SweepSpec
from trainables.payload import SweepPaths

RAY_COPY_MARKERS = ("runtime_resources/working_dir_files", "_ray_pkg_")
DataKey = tuple[str, int, int]  # (dataset, dataset_seed, transitions): one collected file
LabelsDone = tuple[bool, int]  # a stopped label set's saved progress: (VAE trained, rows done)
LABEL_POLL_SECONDS = 1.0  # how often the driver looks up from a label set it waits on (signals)


def data_key(cfg: TrainConfig) -> DataKey:
    """The collected dataset a run trains on."""
    return (cfg.dataset, cfg.dataset_seed, cfg.transitions)


# -- paths and datasets -------------------------------------------------------------------
def in_ray_copy(path: Path) -> bool:
    """Whether `path` is inside the project copy that `ray job submit --working-dir` unpacks."""
    return any(marker in str(path) for marker in RAY_COPY_MARKERS)


def project_dir() -> Path | None:
    """$GCRSL_PROJECT_DIR, else the checkout holding this file (None inside Ray's copy)."""
    env = os.environ.get("GCRSL_PROJECT_DIR")
    if env:
        return Path(env).expanduser().resolve()
    here = Path(__file__).resolve().parent.parent
    return None if in_ray_copy(here) else here


def resolve_paths(options: SweepOptions) -> SweepPaths:
    """The sweep's absolute paths from the options, the project dir and the environment."""
    project = project_dir()
    if project is None and not (options.storage and options.tracking_uri):
        raise SystemExit(
            "sweep: error: this driver runs in Ray's copy of the working directory "
            f"({Path.cwd()}), so default paths would vanish with it. Start the head with "
            "scripts/ray_head.sh (it exports GCRSL_PROJECT_DIR), or pass --storage and "
            "--tracking-uri, or submit with --runtime-env-json "
            '\'{"env_vars": {"GCRSL_PROJECT_DIR": "\'$PWD\'"}}\''
        )
    storage = options.storage or str(project / "ray_results")
    if "://" not in storage:
        storage = str(Path(storage).expanduser().resolve())
        if in_ray_copy(Path(storage)):
            raise SystemExit(f"sweep: error: --storage {storage} is inside Ray's working-dir copy")
    tracking = options.tracking_uri or os.environ.get("MLFLOW_TRACKING_URI")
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
        status_dir=str(Path(options.status_dir).resolve()) if options.status_dir else "",
    )


def check_datasets(spec: SweepSpec, paths: SweepPaths) -> None:
    """Before Ray starts: every run's dataset is in the sweep's data dir or can be
    collected there (antmaze data needs the shipped ant policy). On a remote store each
    node has its own data dir, so only collectability is checked."""
    seen = set()
    for run in spec.runs:
        cfg = run.config.resolved()
        key = (*data_key(cfg), cfg.data)
        if key in seen:
            continue
        seen.add(key)
        try:
            if paths.data_dir or cfg.data:
                check_dataset_available(cfg, paths.data_dir)
            else:
                check_collectable(cfg.dataset)
        except ValueError as exc:
            raise SystemExit(f"sweep: error: {exc}") from None


def missing_datasets(configs: list[TrainConfig], paths: SweepPaths) -> set[DataKey]:
    """The (dataset, dataset_seed, transitions) of the runs whose file is not in the
    sweep's data dir (none without one: on a remote store each node has its own)."""
    if not paths.data_dir:
        return set()
    # a user's file (`data`) is imported, not collected
    wanted = {data_key(c) for c in map(TrainConfig.resolved, configs) if c.data is None}
    return {
        key
        for key in wanted
        if not default_dataset_path(*key, data_dir=Path(paths.data_dir)).exists()
    }


# -- label sets and trial order ----------------------------------------------------------
def cached_label_sets(configs: list[TrainConfig], paths: SweepPaths) -> set[str]:
    """The label identities (plain ones too) whose sets the sweep's label cache holds."""
    return label_cache_state(configs, paths)[0]


def label_cache_state(
    configs: list[TrainConfig], paths: SweepPaths
) -> tuple[set[str], dict[str, LabelsDone]]:
    """What the sweep's label cache holds of the configs' label sets: the label identities
    (plain ones too) of the whole sets, and for the sets stopped part way their saved
    progress (VAE trained, rows done; gcrsl.labels.progress). A dataset not yet in the data
    dir has no cached sets; one that cannot be read is treated the same (the estimate then
    counts its sets, an upper bound)."""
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
            base = plain_config(cfg.vae)
            note(label_key(prints[where], base, seed), label_identity(config, plain=True))
    return cached, partial


def label_identity(config: TrainConfig, plain: bool = False) -> str | None:
    """Which label set a run reads, before its dataset exists (None: it needs none): the
    dataset's name, size and seed in place of its bytes, then `gcrsl.labels.label_spec`,
    the one definition of what decides a set. Runs with equal identities read the same
    cache entry. `plain`: the set without augmentation that an augmented one builds on."""
    cfg = config.resolved()
    if not cfg.uses_labels:
        return None
    vae = plain_config(cfg.vae) if plain else cfg.vae
    spec = label_spec(vae, cfg.vae.label_seed(cfg.seed))
    return json.dumps([*_dataset_identity(cfg), spec], sort_keys=True)


def _dataset_identity(cfg: TrainConfig) -> list:
    """A resolved config's dataset before it exists: its name, size and seed (and a user's
    file), in place of its bytes."""
    return [cfg.dataset, cfg.transitions, cfg.dataset_seed] + ([cfg.data] if cfg.data else [])


def vae_identity(config: TrainConfig) -> str | None:
    """Which trained VAE a run's label set is estimated with (None: it needs none), as
    `label_identity` names a set: sets that differ only in L share one
    (`gcrsl.labels.identity.vae_spec`), and the cache trains it once."""
    cfg = config.resolved()
    if not cfg.uses_labels:
        return None
    spec = vae_spec(cfg.vae, cfg.vae.label_seed(cfg.seed))
    return json.dumps([*_dataset_identity(cfg), spec], sort_keys=True)


def trial_order(runs: list[RunSpec], by: str = "labels") -> list[int]:
    """The order trials start in (indices into `runs`).

    by "labels": the first run of each distinct label set, then the runs that need no
    labels, then the rest. A trial computes its label set when it is missing, so the first
    trials compute different sets side by side and the reference runs fill the CPUs while
    they do, instead of a trial waiting on a set another one computes. Among the first, one
    per VAE comes before the sets that share it (the L ablation's), which wait for that VAE
    to be trained. It is the fastest order for a sweep that runs to its end.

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
    first, sharing, free, rest = [], [], [], []
    seen: set[str] = set()
    vaes: set[str | None] = set()
    for i, run in enumerate(runs):
        ident = label_identity(run.config)
        if ident is None:
            free.append(i)
        elif ident not in seen:
            seen.add(ident)
            vae = vae_identity(run.config)
            (sharing if vae in vaes else first).append(i)
            vaes.add(vae)
        else:
            rest.append(i)
    return first + sharing + free + rest


def label_waves(configs: list[TrainConfig]) -> list[list[TrainConfig]]:
    """The distinct label sets of `configs` in waves whose tasks do not wait on each other.

    Sets that share a VAE (`vae_identity`: an augmented set and the plain set it builds on,
    sets that differ only in L) would otherwise start side by side, and all but one would
    wait on the cache's lock while holding a CPU. So the sets run in up to three waves:
    1. per VAE, the plain set that trains it: the one of smallest L among the plain sets
       the runs read and the plain sets their augmented ones build on (computed anyway);
    2. every other plain set of either kind, each only reading that VAE;
    3. the augmented sets, each reading its plain set's VAE and hindsight columns."""
    distinct: dict[str, TrainConfig] = {}
    for config in configs:
        ident = label_identity(config)
        if ident is not None:
            distinct.setdefault(ident, config.resolved())
    plains: dict[str, TrainConfig] = {}  # every plain set, read by a run or built on
    augmented: list[TrainConfig] = []
    for ident, config in distinct.items():
        if config.vae.augment == "none":
            plains.setdefault(ident, config)
        else:
            augmented.append(config)
            # the run-level key decides the VAE's augmentation when a config is resolved
            base = dataclasses.replace(config, augment="none", tgda_clusters=None).resolved()
            plains.setdefault(label_identity(base), base)
    first: dict[str | None, str] = {}  # VAE -> the plain set that trains it
    for ident, config in plains.items():
        vae = vae_identity(config)
        if vae not in first or config.vae.samples < plains[first[vae]].vae.samples:
            first[vae] = ident
    trains = set(first.values())
    waves = [
        [plains[i] for i in plains if i in trains],
        [plains[i] for i in plains if i not in trains],
        augmented,
    ]
    return [wave for wave in waves if wave]


def label_threads(jobs: int, cpus: int, widest: int) -> list[int]:
    """The CPUs (threads) of each of `jobs` label tasks on `cpus` CPUs: one each for the
    full waves of Ray's scheduling, and the last, partial wave shares the idle CPUs out so
    none sits unused, capped at the largest node's CPUs (a task cannot span nodes; asking
    for more would never schedule)."""
    full = jobs - jobs % cpus if jobs > cpus else 0
    return [1 if i < full else min(widest, max(1, cpus // (jobs - full))) for i in range(jobs)]


def precompute_labels(spec: SweepSpec, paths: SweepPaths, gpus: float = 0.0) -> list[dict]:
    """Compute each distinct label set once, as Ray tasks, before any trial starts.

    Trials then only read the cache, whichever node they run on. The sets run in
    `label_waves` (first the ones that train a VAE, then those that reuse it), each wave's
    tasks on the cluster's CPUs as `label_threads` shares them out."""
    import ray  # deferred: planning (a dry run, the estimate) runs without Ray

    from trainables.gcrsl_trainable import compute_labels  # imports ray

    waves = label_waves([run.config for run in spec.runs])
    if not waves:
        return []
    cpus = max(1, int(ray.cluster_resources().get("CPU", 1)))
    widest = largest_node_cpus()
    total = sum(len(w) for w in waves)
    print(
        f"sweep: computing {total} label set(s) on {cpus} CPU(s), in {len(waves)} wave(s): "
        "first those that train a VAE, then the other plain sets, then the augmented ones",
        flush=True,
    )
    results: list[dict] = []
    refs: list = []
    try:
        for wave in waves:
            threads = label_threads(len(wave), cpus, widest)
            refs = []  # filled one by one: a stop while submitting cancels what was sent
            for job, n in zip(wave, threads, strict=True):
                task = compute_labels.options(num_cpus=n, num_gpus=gpus)
                refs.append(task.remote(job.to_dict(), paths.to_dict(), n))
            for ref in refs:  # in order; each line says how far it got
                # a bare ray.get blocks in Ray's C++ core, where Ctrl-C and `ray job stop`
                # are never seen until the set is done (tens of minutes): wait a second at
                # a time
                while not ray.wait([ref], timeout=LABEL_POLL_SECONDS)[0]:
                    pass
                results.append(ray.get(ref))
                print(f"sweep: label set {len(results)} of {total} ready", flush=True)
    except BaseException:
        # stopped (or a set failed): end the others now; each keeps its saved progress
        # (gcrsl.labels.progress), which the next start resumes
        for ref in refs:
            ray.cancel(ref, force=True)
        raise
    return results
