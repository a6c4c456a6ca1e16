"""Sweep planning without Ray: platform options on each config, the order trials start in,
and the wall-time estimate built from measured costs."""

import dataclasses
import json
from pathlib import Path

import pytest

from gcrsl.config import TrainConfig
from gcrsl.labels import VAEConfig
from sweeps.budget import RESULTS, Costs, MissingMeasurement, estimate_sweep
from sweeps.options import RunSpec, SweepOptions, base_parser, parse_options, platform_config
from sweeps.plan import label_identity, label_threads, label_waves, trial_order


def _args(*argv: str) -> SweepOptions:
    return parse_options(base_parser("test", ["pointmaze-medium"]), list(argv))


def _gcr(seed: int, m: float = 0.9, vae_seed: int | None = None) -> TrainConfig:
    return TrainConfig(
        algo="gcreinsl-rvs",
        dataset="pointmaze-medium",
        seed=seed,
        m=m,
        vae=VAEConfig(seed=vae_seed),
    )


def test_platform_options_become_part_of_every_config():
    cfg = platform_config(
        _gcr(1), _args("--precision", "bf16", "--vae-seed", "4", "--cpus-per-trial", "2")
    )
    assert (cfg.threads, cfg.device, cfg.precision) == (2, "cpu", "bf16")
    assert (cfg.vae.precision, cfg.vae.label_precision, cfg.vae.seed) == ("bf16", "bf16", 4)
    assert platform_config(_gcr(1), _args("--gpus-per-trial", "0.5")).device == "cuda"
    rvs = platform_config(
        TrainConfig(algo="rvs", dataset="pointmaze-medium"), _args("--precision", "bf16")
    )
    assert rvs.precision == "bf16" and rvs.resolved().vae is None


def test_a_shared_vae_seed_gives_one_label_identity():
    assert label_identity(_gcr(0)) != label_identity(_gcr(1))
    assert label_identity(_gcr(0, vae_seed=3)) == label_identity(_gcr(1, vae_seed=3))
    assert label_identity(_gcr(0, m=0.7)) == label_identity(
        _gcr(0, m=0.99)
    )  # m is not a label input
    assert label_identity(TrainConfig(algo="rvs", dataset="pointmaze-medium")) is None


def test_trials_start_with_one_run_per_label_set_then_the_runs_without_labels():
    runs = [RunSpec(_gcr(s, m), "gcreinsl-rvs", swept_key="m") for m in (0.7, 0.9) for s in (0, 1)]
    runs += [
        RunSpec(TrainConfig(algo="rvs", dataset="pointmaze-medium", seed=s), "rvs", reference=True)
        for s in (0, 1)
    ]
    # runs: 0 = (0.7, s0), 1 = (0.7, s1), 2 = (0.9, s0), 3 = (0.9, s1), 4, 5 = rvs
    assert trial_order(runs) == [0, 1, 4, 5, 2, 3]
    shared = [RunSpec(_gcr(s, vae_seed=0), "g", swept_key="m") for s in range(3)] + runs[4:]
    assert trial_order(shared) == [0, 3, 4, 1, 2]


def test_trials_can_start_seed_by_seed_so_a_stopped_sweep_leaves_whole_seeds():
    runs = [RunSpec(_gcr(s, m), "gcreinsl-rvs", swept_key="m") for m in (0.7, 0.9) for s in (0, 1)]
    runs += [
        RunSpec(TrainConfig(algo="rvs", dataset="pointmaze-medium", seed=s), "rvs", reference=True)
        for s in (0, 1)
    ]
    # seed 0: its label set's first run (0), its reference (4), the rest (2); then seed 1
    assert trial_order(runs, "seeds") == [0, 4, 2, 1, 5, 3]
    assert sorted(trial_order(runs, "seeds")) == list(range(len(runs)))
    with pytest.raises(ValueError, match="trial order must be one of labels, seeds, got 'x'"):
        trial_order(runs, "x")


def test_a_bad_trial_order_is_a_one_line_error(capsys):
    assert _args("--trial-order", "seeds").trial_order == "seeds"
    assert _args().trial_order == "labels"
    with pytest.raises(SystemExit):
        _args("--trial-order", "seed")
    assert "--trial-order: invalid choice: 'seed'" in capsys.readouterr().err


def _costs() -> Costs:
    # 1 ms per update for everything, 10 s per evaluation, label sets of exactly 100 s
    update = {
        "1": {
            "algorithms": {
                a: {p: {"train_step_ms": 1.0} for p in ("fp32", "bf16")}
                for a in ("rvs", "gcreinsl-rvs")
            }
        }
    }
    labels = {
        "256_fp32": {
            "width": 256,
            "vae_precision": "fp32",
            "samples": 500,
            "vae_update_ms": 0.5,
            "labels_per_second": {"fp32": 1e4, "bf16": 2e4},
        }
    }
    return Costs(
        update, {"pointmaze-medium/rvs": 10.0, "pointmaze-medium/gcreinsl-rvs": 10.0}, labels
    )


def test_the_estimate_is_the_makespan_of_the_trial_schedule():
    costs = _costs()
    vae = VAEConfig(
        steps=20_000, samples=500, precision="fp32", label_precision="fp32"
    )  # 10 s of VAE + 10^6 / 10^4 = 100 s of labels
    cfg = lambda algo, seed: TrainConfig(  # noqa: E731
        algo=algo,
        dataset="pointmaze-medium",
        augment="none",  # one label column (the augmented case has its own test)
        seed=seed,
        steps=10_000,
        eval_every=5_000,
        transitions=1_000_000,
        threads=1,
        vae=vae,
    )
    # each run: 10 s of updates + 2 evaluations x 10 s = 30 s; each label set 110 s
    est = estimate_sweep([cfg("gcreinsl-rvs", 0), cfg("rvs", 0)], cpus=2, costs=costs)
    assert est.wall_seconds == pytest.approx(140.0)  # label set, then its run; rvs alongside
    assert (est.label_sets, est.trials) == (1, 2)
    # two runs of one label set on two slots: the second waits for the first's labels
    est = estimate_sweep(
        [
            cfg("gcreinsl-rvs", 0),
            TrainConfig(**{**cfg("gcreinsl-rvs", 0).to_dict(), "vae": vae, "m": 0.7}),
        ],
        cpus=2,
        costs=costs,
    )
    assert est.wall_seconds == pytest.approx(140.0) and est.label_sets == 1
    est = estimate_sweep([cfg("rvs", s) for s in range(4)], cpus=2, costs=costs)
    assert est.wall_seconds == pytest.approx(60.0)


def test_an_augmented_gcreinsl_run_costs_its_plain_update_and_twice_the_labels():
    costs = _costs()
    vae = VAEConfig(steps=20_000, samples=500, precision="fp32", label_precision="fp32")
    cfg = TrainConfig(
        algo="gcreinsl-rvs",
        dataset="pointmaze-medium",
        seed=0,
        steps=10_000,
        eval_every=5_000,
        transitions=1_000_000,
        threads=1,
        vae=vae,
        augment="sgda",
    )
    assert cfg.resolved().vae.goal_columns == 2
    # 10 s of VAE + 2 columns x 10^6 / 10^4 = 200 s of labels, then 30 s of training
    est = estimate_sweep([cfg], cpus=1, costs=costs)
    assert est.wall_seconds == pytest.approx(240.0)
    with pytest.raises(MissingMeasurement, match="no update time for dt\\+sgda"):
        dt = TrainConfig(algo="dt", dataset="pointmaze-medium", seed=0, augment="sgda", threads=1)
        estimate_sweep([dt], cpus=1, costs=costs)


def _l_ablation(samples: int, seed: int = 0) -> TrainConfig:
    vae = VAEConfig(steps=20_000, samples=samples, precision="fp32", label_precision="fp32")
    return TrainConfig(algo="gcreinsl-rvs", dataset="pointmaze-medium", seed=seed, steps=10_000,
                       eval_every=5_000, transitions=1_000_000, threads=1, vae=vae,
                       augment="none")  # fmt: skip


def test_sets_that_differ_only_in_L_train_one_vae_in_the_estimate():
    """The L ablation (gcrsl.labels.cache shares the VAE): 10 s of VAE once. L=500: 10 s +
    10^6 labels at 10^4/s = 110 s, then 30 s of training; L=250 (twice the rate) waits for
    that VAE (10 s), then 50 s of labels and 30 s of training."""
    est = estimate_sweep([_l_ablation(500), _l_ablation(250)], cpus=2, costs=_costs())
    assert est.label_sets == 2
    assert est.label_seconds == pytest.approx(110.0 + 50.0)
    assert est.wall_seconds == pytest.approx(140.0)
    other_seed = estimate_sweep([_l_ablation(500), _l_ablation(250, seed=1)], cpus=2,
                                costs=_costs())  # fmt: skip
    assert other_seed.label_seconds == pytest.approx(110.0 + 60.0)  # two VAEs


def test_one_label_set_per_vae_starts_before_the_sets_that_share_it():
    runs = [RunSpec(_l_ablation(n, s), "gcreinsl-rvs", swept_key="samples")
            for s in (0, 1) for n in (5, 100)]  # fmt: skip
    # 0 = (s0, L5), 1 = (s0, L100), 2 = (s1, L5), 3 = (s1, L100): the two VAEs first
    assert trial_order(runs) == [0, 2, 1, 3]


def test_label_sets_are_precomputed_in_waves_that_never_wait_on_a_lock():
    """An augmented set builds on its plain set's VAE and hindsight columns, sets that
    differ only in L share a VAE: per VAE the cheapest plain set first, then the other
    plain sets (read by a run or built on), then the augmented sets."""

    def shape(configs):
        waves = label_waves(configs)
        return [[(c.seed, c.vae.augment, c.vae.samples) for c in wave] for wave in waves]

    def at(config, samples):
        return dataclasses.replace(config, vae=dataclasses.replace(config.vae, samples=samples))

    rvs = TrainConfig(algo="rvs", dataset="pointmaze-medium")
    tgda, sgda = _gcr(0), dataclasses.replace(_gcr(0), augment="sgda")
    plain = dataclasses.replace(_gcr(0), augment="none")
    # no run reads seed 0's plain set: it comes first all the same (tgda computes it anyway)
    assert shape([tgda, sgda, rvs]) == [[(0, "none", 500)], [(0, "tgda", 500), (0, "sgda", 500)]]
    base = label_waves([tgda])[0][0]
    assert label_identity(base) == label_identity(tgda, plain=True)
    # a plain set a run reads is the same set; another seed has its own VAE, in the same wave
    first, last = [(0, "none", 500), (1, "none", 500)], [(0, "tgda", 500), (1, "tgda", 500)]
    assert shape([tgda, plain, _gcr(1)]) == [first, last]
    # plain L=5 trains the VAE; the L=500 plain set the augmented ones build on comes
    # before them, or both would wait for it to be computed
    mixed = [at(plain, 5), tgda, sgda]
    assert shape(mixed) == [
        [(0, "none", 5)],
        [(0, "none", 500)],
        [(0, "tgda", 500), (0, "sgda", 500)],
    ]
    ls = [_l_ablation(1000), _l_ablation(5), _l_ablation(100), _l_ablation(5, seed=1)]
    assert shape(ls) == [[(0, "none", 5), (1, "none", 5)], [(0, "none", 1000), (0, "none", 100)]]
    assert label_waves([rvs]) == []

    # the real L ablation (augmented, L in the order given): L=5's plain set trains the VAE
    import sweeps.l_ablation as l_ablation

    parser = base_parser("test", l_ablation.DEFAULT_DATASETS)
    l_ablation.extend(parser)
    options = parse_options(
        parser, ["--preset", "smoke", "--seeds", "1", "--L", "1000", "5", "100"]
    )
    waves = shape([r.config for r in l_ablation.build(options).runs])
    assert waves == [
        [(0, "none", 5)],
        [(0, "none", 1000), (0, "none", 100)],
        [(0, "tgda", 1000), (0, "tgda", 5), (0, "tgda", 100)],
    ]


def test_label_tasks_share_the_cpus_out():
    assert label_threads(1, 2, 2) == [2]  # one set alone gets both CPUs
    assert label_threads(2, 2, 2) == [1, 1]
    assert label_threads(3, 2, 2) == [1, 1, 2]  # the last, partial wave takes the idle CPUs
    assert label_threads(1, 16, 4) == [4]  # no more than a node has


def _labelled_sweep(tmp_path):
    """A GCReinSL config with an SGDA set (2 columns of 10^6 labels, 10 s of VAE, 30 s of
    training at _costs()), its sweep paths under tmp_path, and a stand-in for its dataset
    file (a function that writes it and returns its path)."""
    from gcrsl.datasets import default_dataset_path
    from trainables.payload import SweepPaths

    vae = VAEConfig(steps=20_000, samples=500, precision="fp32", label_precision="fp32")
    cfg = TrainConfig(algo="gcreinsl-rvs", dataset="pointmaze-medium", seed=0, steps=10_000,
                      eval_every=5_000, transitions=1_000_000, threads=1, vae=vae,
                      augment="sgda")  # fmt: skip
    paths = SweepPaths(storage="", tracking_uri="", label_cache=str(tmp_path / "cache"),
                       data_dir=str(tmp_path / "data"))  # fmt: skip

    def write_dataset() -> Path:
        dataset = default_dataset_path("pointmaze-medium", 0, 1_000_000, tmp_path / "data")
        dataset.parent.mkdir(parents=True)
        dataset.write_bytes(b"some dataset bytes")
        return dataset

    return cfg, paths, write_dataset


def test_label_sets_already_in_the_cache_cost_nothing_in_the_estimate(tmp_path):
    from gcrsl.labels import LabelCache, dataset_fingerprint, label_key
    from sweeps.plan import cached_label_sets

    cfg, paths, write_dataset = _labelled_sweep(tmp_path)
    assert cached_label_sets([cfg], paths) == set()  # no dataset yet: nothing is known cached
    dataset = write_dataset()
    assert cached_label_sets([cfg], paths) == set()
    resolved = cfg.resolved()
    plain = dataclasses.replace(resolved.vae, augment="none")
    cache = LabelCache(paths.label_cache)
    Path(cache.path(label_key(dataset_fingerprint(dataset), plain, 0))).write_bytes(b"")
    # the plain set exists: the augmented one costs only its SGDA column (10^6 / 10^4 s)
    assert cached_label_sets([cfg], paths) == {label_identity(cfg, plain=True)}
    est = estimate_sweep([cfg], cpus=1, costs=_costs(), cached=cached_label_sets([cfg], paths))
    assert est.wall_seconds == pytest.approx(100.0 + 30.0) and est.label_sets == 1
    Path(cache.path(label_key(dataset_fingerprint(dataset), resolved.vae, 0))).write_bytes(b"")
    cached = cached_label_sets([cfg], paths)
    est = estimate_sweep([cfg], cpus=1, costs=_costs(), cached=cached)
    assert est.wall_seconds == pytest.approx(30.0) and est.label_sets == 0


def test_a_label_set_stopped_part_way_costs_only_what_its_resume_has_left(tmp_path):
    import numpy as np
    import torch

    from gcrsl.labels import LabelCache, dataset_fingerprint, label_key
    from sweeps.plan import label_cache_state

    cfg, paths, write_dataset = _labelled_sweep(tmp_path)
    dataset = write_dataset()
    cache = LabelCache(paths.label_cache)
    plain = dataclasses.replace(cfg.resolved().vae, augment="none")
    saved = cache.partial(label_key(dataset_fingerprint(dataset), plain, 0))
    saved.save_vae(torch.nn.Linear(2, 2), {"vae/loss": 0.0})
    saved.column("hindsight").save(np.zeros(400_000, np.float32), torch.zeros(8, dtype=torch.uint8),
                                   rows=1_000_000, chunk=32)  # fmt: skip
    cached, partial = label_cache_state([cfg], paths)
    assert cached == set()
    assert partial == {label_identity(cfg, plain=True): (True, 400_000)}
    # no VAE training, 2 columns x 10^6 - 4 x 10^5 rows at 10^4/s, then 30 s of training
    est = estimate_sweep([cfg], cpus=1, costs=_costs(), partial=partial)
    assert est.wall_seconds == pytest.approx(160.0 + 30.0)
    assert estimate_sweep([cfg], cpus=1, costs=_costs()).wall_seconds == pytest.approx(240.0)


def test_a_dataset_not_yet_collected_costs_its_collection_once(tmp_path, capsys):
    from gcrsl.datasets import default_dataset_path
    from sweeps.driver import print_budget
    from sweeps.options import SweepSpec
    from sweeps.plan import missing_datasets
    from trainables.payload import SweepPaths

    costs = dataclasses.replace(_costs(), collect_rate={"pointmaze-medium": 1e4})
    cfg = lambda seed: TrainConfig(algo="rvs", dataset="pointmaze-medium", seed=seed,  # noqa: E731
                                   steps=10_000, eval_every=5_000, transitions=1_000_000,
                                   threads=1)  # fmt: skip
    key = ("pointmaze-medium", 0, 1_000_000)  # both seeds train on dataset seed 0
    # 10^6 / 10^4 = 100 s of collection by the first trial; the second waits for it
    est = estimate_sweep([cfg(0), cfg(1)], cpus=2, costs=costs, missing_data={key})
    assert est.wall_seconds == pytest.approx(130.0)
    assert (est.collections, est.collect_seconds) == (1, pytest.approx(100.0))
    assert "1 dataset collection(s) (2 min)" in est.summary()
    assert estimate_sweep([cfg(0), cfg(1)], cpus=2, costs=costs).wall_seconds == 30.0
    with pytest.raises(MissingMeasurement, match="no collection speed for pointmaze-medium"):
        estimate_sweep([cfg(0)], cpus=1, costs=_costs(), missing_data={key})
    # what is missing is read off the sweep's data dir; without one, nothing is known
    paths = SweepPaths(storage="", tracking_uri="", label_cache=str(tmp_path / "cache"),
                       data_dir=str(tmp_path / "data"))  # fmt: skip
    assert missing_datasets([cfg(0), cfg(1)], paths) == {key}
    assert missing_datasets([cfg(0)], dataclasses.replace(paths, data_dir="")) == set()
    # the sweep's printed estimate counts it (the committed collect_speed.json)
    spec = SweepSpec(
        "t",
        "seed",
        [RunSpec(cfg(0), "rvs", swept_key="seed"), RunSpec(cfg(1), "rvs", swept_key="seed")],
    )
    print_budget(spec, cpus=2, cpus_per_trial=1, paths=paths)
    assert "1 dataset collection(s)" in capsys.readouterr().out
    dataset = default_dataset_path(*key, data_dir=tmp_path / "data")
    dataset.parent.mkdir(parents=True)
    dataset.write_bytes(b"some dataset bytes")
    assert missing_datasets([cfg(0), cfg(1)], paths) == set()
    print_budget(spec, cpus=2, cpus_per_trial=1, paths=paths)
    assert "collection" not in capsys.readouterr().out


def test_the_estimate_names_the_machines_its_costs_were_measured_on(tmp_path):
    vae = VAEConfig(steps=20_000, samples=500, precision="fp32", label_precision="fp32")
    cfg = lambda algo: TrainConfig(algo=algo, dataset="pointmaze-medium", seed=0,  # noqa: E731
                                   steps=10_000, eval_every=5_000, transitions=1_000_000,
                                   threads=1, vae=vae, augment="none")  # fmt: skip
    measured_on = {"update/1/rvs/fp32": "cpu A", "update/1/gcreinsl-rvs/fp32": "cpu A",
                   "eval/pointmaze-medium/rvs": "cpu A",
                   "eval/pointmaze-medium/gcreinsl-rvs": "cpu A", "labels/256_fp32": "cpu B",
                   "collect/pointmaze-medium": "cpu C"}  # fmt: skip
    costs = dataclasses.replace(_costs(), measured_on=measured_on)
    est = estimate_sweep([cfg("rvs")], cpus=1, costs=costs)
    assert est.measured_on == {"cpu A"}  # no labels and no collection: B and C are unused
    assert "measured on" not in est.summary(this_cpu="cpu A")
    assert "(measured on cpu A, not on this machine's cpu Z" in est.summary(this_cpu="cpu Z")
    est = estimate_sweep([cfg("gcreinsl-rvs")], cpus=1, costs=costs)
    assert est.measured_on == {"cpu A", "cpu B"}
    assert "(some costs measured on cpu B, not on this machine's cpu A" in est.summary("cpu A")
    assert "(measured on cpu A and cpu B, not on this machine's cpu Z" in est.summary("cpu Z")
    # the committed results: eval_cost.json names each entry's CPU, which load() reads
    costs = Costs.load(cpu="the reference alone")  # no overlay of this CPU
    machines = json.loads((RESULTS / "eval_cost.json").read_text())["machines"]
    assert set(machines) == set(costs.eval_seconds)
    assert all(costs.measured_on[f"eval/{k}"] == cpu for k, cpu in machines.items())
    # a results dir whose eval_cost.json predates `machines`: its `machine` stands for all
    for name in ("update_speed", "eval_cost"):
        record = json.loads((RESULTS / f"{name}.json").read_text())
        record.pop("machines", None)
        (tmp_path / f"{name}.json").write_text(json.dumps(record))
    old = Costs.load(tmp_path)
    cpu = json.loads((RESULTS / "eval_cost.json").read_text())["machine"]["cpu"]
    assert {old.measured_on[f"eval/{k}"] for k in old.eval_seconds} == {cpu}


def test_costs_measured_on_this_cpu_replace_the_reference_ones_entry_by_entry(tmp_path):
    """benchmarks/results/cpus/<cpu>/ (a benchmark's --per-cpu) overlays the reference
    results for that CPU only, and the estimate then names the CPU of each cost it used."""
    from sweeps.budget import cpu_results_dir, cpu_slug

    for name in ("update_speed", "eval_cost", "label_cost_256_fp32"):
        (tmp_path / f"{name}.json").write_text((RESULTS / f"{name}.json").read_text())
    reference = json.loads((RESULTS / "update_speed.json").read_text())["machine"]["cpu"]
    assert cpu_slug("AMD EPYC 7B13 64-Core") == "amd-epyc-7b13-64-core"
    own = cpu_results_dir("cpu Z", tmp_path)
    own.mkdir(parents=True)
    rvs_only = {"algorithms": {"rvs": {"fp32": {"train_step_ms": 99.0}}}}
    update = {"machine": {"cpu": "cpu Z"}, "threads": {"1": rvs_only}}
    (own / "update_speed.json").write_text(json.dumps(update))
    costs = Costs.load(tmp_path, cpu="cpu Z")
    cfg = lambda algo: TrainConfig(algo=algo, dataset="pointmaze-medium", seed=0,  # noqa: E731
                                   precision="fp32", threads=1).resolved()  # fmt: skip
    assert costs.step_seconds(cfg("rvs")) == pytest.approx(0.099)  # this CPU's
    assert costs.measured_on["update/1/rvs/fp32"] == "cpu Z"
    other = Costs.load(tmp_path, cpu="cpu Y")  # another CPU: the reference costs win
    assert costs.step_seconds(cfg("gcreinsl-rvs")) == other.step_seconds(cfg("gcreinsl-rvs"))
    assert other.step_seconds(cfg("rvs")) != pytest.approx(0.099)
    assert other.measured_on["update/1/rvs/fp32"] == reference
    # what the reference lacks, another CPU's folder fills, and the estimate names that CPU
    collected = {"machine": {"cpu": "cpu Z"}, "datasets": {"antmaze-v2-umaze": {
        "median_transitions_per_s": 5000.0}}}  # fmt: skip
    (own / "collect_speed.json").write_text(json.dumps(collected))
    filled = Costs.load(tmp_path, cpu="cpu Y")
    assert filled.collect_rate["antmaze-v2-umaze"] == 5000.0
    assert filled.measured_on["collect/antmaze-v2-umaze"] == "cpu Z"
    assert filled.step_seconds(cfg("rvs")) == other.step_seconds(cfg("rvs"))
    est = estimate_sweep([cfg("rvs")], cpus=1, costs=costs)
    assert est.measured_on == {"cpu Z", reference}  # the evaluations are still the reference's
    assert f"(some costs measured on {reference}, not on this machine's cpu Z" in est.summary(
        this_cpu="cpu Z"
    )


def test_first_seed_shifts_the_seeds_of_every_config():
    assert list(_args("--seeds", "3", "--first-seed", "100").run_seeds) == [100, 101, 102]
    assert list(_args().run_seeds) == [0, 1, 2, 3, 4]


def test_custom_variants_parse_and_bad_ones_fail_in_one_line():
    from sweeps.reproduce import build, extend, parse_variant

    assert parse_variant("a:augment=sgda,m=0.99,vae.goal_discount=0.99") == (
        "a",
        {"augment": "sgda", "m": 0.99, "vae.goal_discount": 0.99},
    )
    for bad in ("nocolon", ":m=0.9", "a:m"):
        with pytest.raises(SystemExit, match="--variant"):
            parse_variant(bad)
    parser = base_parser("test", ["pointmaze-umaze"])
    extend(parser)
    args = parse_options(parser, ["--seeds", "1", "--variant", "x:augment=tgda,m=0.999"])
    runs = build(args).runs
    resolved = [r.config.resolved() for r in runs]
    assert [(r.value, c.algo, c.augment, c.m) for r, c in zip(runs, resolved, strict=True)] == [
        ("x", "gcreinsl-rvs", "tgda", 0.999),
        ("rvs", "rvs", "none", None),
    ]
    with pytest.raises(SystemExit, match="m must be in"):
        build(parse_options(parser, ["--variant", "x:m=2"]))


def test_methods_pick_the_fig4_arms_and_sit_next_to_variants():
    from sweeps.reproduce import METHODS, build, extend

    parser = base_parser("test", ["pointmaze-umaze"])
    extend(parser)
    rvs_panel = [m for m, (algo, _) in METHODS.items() if "dt" not in algo]  # the default
    assert rvs_panel == ["rvs", "rvs+sgda", "rvs+tgda", "gcreinsl-rvs", "gcreinsl-rvs+sgda"]
    assert [r.value for r in build(parse_options(parser, ["--seeds", "1"])).runs] == rvs_panel
    args = ["--seeds", "2", "--methods", "rvs+tgda", "gcreinsl-rvs", "--variant", "m:m=0.99"]
    runs = build(parse_options(parser, args)).runs
    assert [(r.value, r.config.seed) for r in runs] == [
        ("m", 0), ("m", 1), ("rvs+tgda", 0), ("rvs+tgda", 1), ("gcreinsl-rvs", 0),
        ("gcreinsl-rvs", 1),
    ]  # fmt: skip
    by = {r.value: r.config.resolved() for r in runs}
    assert (by["m"].m, by["gcreinsl-rvs"].m, by["rvs+tgda"].augment) == (0.99, 0.9, "tgda")
    # the m variant shares gcreinsl-rvs's label sets: m is not in the label key
    assert label_identity(runs[0].config) == label_identity(runs[4].config)
    with pytest.raises(SystemExit):
        parser.parse_args(["--methods", "ppo"])


def test_steps_trains_every_run_that_long_with_ten_log_spaced_evaluations():
    from sweeps.reproduce import build, extend

    parser = base_parser("test", ["pointmaze-medium"])
    extend(parser)
    args = ["--seeds", "1", "--steps", "200000", "--methods", "rvs", "rvs+tgda"]
    resolved = [r.config.resolved() for r in build(parse_options(parser, args)).runs]
    assert [(c.steps, c.augment) for c in resolved] == [(200_000, "none"), (200_000, "tgda")]
    points = resolved[0].evaluation_steps()
    assert (len(points), points[0], points[-1]) == (10, 100, 200_000)
    assert resolved[0].final_eval_episodes == 17  # the paper preset's 100 per seed stays
    default = build(parse_options(parser, ["--seeds", "1", "--methods", "rvs"])).runs[0]
    assert default.config.resolved().steps == 30_000  # Table 4's medium steps
    with pytest.raises(SystemExit, match="--steps must be >= 1, got 0"):
        build(parse_options(parser, ["--steps", "0"]))


def test_the_variants_table_builds_every_variant_with_its_keys():
    from sweeps.reproduce import VARIANTS, build, extend

    parser = base_parser("test", ["pointmaze-umaze"])
    extend(parser)
    runs = build(parse_options(parser, ["--seeds", "1", "--variants"])).runs
    assert [r.value for r in runs] == [*VARIANTS, "rvs"]
    by = {r.value: r.config.resolved() for r in runs}
    assert (by["gcreinsl-rvs"].augment, by["gcreinsl-rvs"].q_condition) == ("tgda", "clamp")
    assert by["no_augment"].augment == "none" and by["sgda"].augment == "sgda"
    assert by["q_max"].q_condition == "max" and by["q_raw"].q_condition == "raw"
    assert by["m_0.99"].m == 0.99 and by["gcreinsl-rvs"].m == 0.9
    assert by["vae_goals_discounted"].vae.goal_discount == 0.99
    assert by["sampling_trajectory"].sampling == "trajectory"
    assert by["labels_density"].label_transform == "density"
    # four label sets: TGDA (shared by the inference and m variants), none, SGDA, discounted
    assert len({label_identity(r.config) for r in runs} - {None}) == 4


def test_optuna_search_builds_without_a_project_dir_and_fresh_starts_a_new_study(
    tmp_path, monkeypatch
):
    """Under `ray job submit` without GCRSL_PROJECT_DIR there is no project dir: the study
    then lives next to a local --storage (it raised a TypeError before), and --fresh names
    a new study as it makes a new Tune experiment."""
    import sweeps.optuna_search as search

    monkeypatch.setattr("sweeps.plan.project_dir", lambda: None)
    parser = base_parser("test", ["pointmaze-medium"])
    search.extend(parser)
    argv = ["--preset", "smoke", "--trials", "2", "--storage", str(tmp_path / "store"),
            "--tracking-uri", f"sqlite:///{tmp_path / 'm.db'}"]  # fmt: skip
    spec = search.build(parse_options(parser, argv))
    assert spec.options["optuna_storage"] == f"sqlite:///{tmp_path / 'store' / 'optuna.db'}"
    assert (
        spec.max_concurrent == 4 and spec.options["study"] == "gcreinsl-dt-pointmaze-medium-smoke"
    )
    fresh = search.build(parse_options(parser, [*argv, "--fresh", "--max-concurrent", "2"]))
    assert fresh.options["study"].startswith("gcreinsl-dt-pointmaze-medium-smoke-")
    assert fresh.options["study"] != spec.options["study"] and fresh.max_concurrent == 2
    with pytest.raises(SystemExit, match="runs in Ray's copy"):
        search.build(parse_options(parser, ["--preset", "smoke", "--trials", "2"]))
    with pytest.raises(SystemExit, match="--max-concurrent must be >= 1, got 0"):
        search.build(parse_options(parser, [*argv, "--max-concurrent", "0"]))


def test_an_antmaze_sweep_needs_its_data_or_the_ant_policy_before_ray_starts(tmp_path, monkeypatch):
    import gcrsl.collect
    from gcrsl.datasets import default_dataset_path
    from sweeps.m_ablation import build, extend
    from sweeps.plan import check_datasets
    from trainables.payload import SweepPaths

    monkeypatch.setattr(gcrsl.collect, "SHIPPED_WEIGHTS", tmp_path / "none.pt")
    parser = base_parser("test", ["antmaze-umaze"])
    extend(parser)
    spec = build(parse_options(parser, ["--seeds", "1", "--preset", "smoke"]))
    paths = SweepPaths(storage=str(tmp_path), tracking_uri="", label_cache="",
                       data_dir=str(tmp_path / "datasets"))  # fmt: skip
    with pytest.raises(SystemExit, match="cannot collect 'antmaze-umaze': no ant policy"):
        check_datasets(spec, paths)
    cfg = spec.runs[0].config.resolved()
    path = default_dataset_path("antmaze-umaze", cfg.dataset_seed, cfg.transitions,
                                tmp_path / "datasets")  # fmt: skip
    path.parent.mkdir(parents=True)
    path.write_bytes(b"a user's own file")
    check_datasets(spec, paths)  # on disk: no weights needed
    with pytest.raises(SystemExit, match="no ant policy"):  # a remote store: each node collects
        check_datasets(spec, dataclasses.replace(paths, data_dir=""))


@pytest.mark.parametrize(
    "module", ["m_ablation", "k_ablation", "l_ablation", "main_comparison", "reproduce"]
)
def test_every_paper_preset_scores_a_seed_on_100_episodes_with_log_spaced_evaluations(module):
    import importlib

    from gcrsl.mazes import get_task

    sweep = importlib.import_module(f"sweeps.{module}")
    parser = base_parser("test", ["pointmaze-medium"])
    if hasattr(sweep, "extend"):
        sweep.extend(parser)
    for preset in ("paper", "smoke"):
        for run in sweep.build(parse_options(parser, ["--preset", preset, "--seeds", "1"])).runs:
            cfg = run.config.resolved()
            episodes = cfg.final_eval_episodes * len(get_task(cfg.dataset).test_pairs)
            if preset == "paper":
                assert episodes >= 100 and cfg.eval_schedule == "log", (run.series, run.value)
            else:  # the smoke preset keeps its few cheap evaluations
                assert episodes < 100


@pytest.mark.parametrize("preset", ["smoke", "paper"])
@pytest.mark.parametrize(
    "script", ["m_ablation", "l_ablation", "k_ablation", "main_comparison", "reproduce"]
)
def test_the_sweeps_label_sets_are_the_caches_on_every_preset(script, preset):
    """Runs that the sweep plan says share a label set (sweeps.plan.label_identity) are
    exactly the runs whose cache keys (gcrsl.labels.label_key) are equal, on every sweep
    and preset; and so for the plain sets an augmented one builds on."""
    import importlib

    from gcrsl.labels import label_key
    from gcrsl.labels.identity import plain
    from sweeps.plan import data_key

    module = importlib.import_module(f"sweeps.{script}")
    parser = base_parser("test", module.DEFAULT_DATASETS)
    module.extend(parser)
    extra = {"reproduce": ["--controls"], "main_comparison": ["--families", "rvs", "dt"]}
    options = parse_options(parser, ["--preset", preset, *extra.get(script, [])])
    configs = [platform_config(r.config, options).resolved() for r in module.build(options).runs]
    configs = [c for c in configs if c.uses_labels]
    assert configs
    for use_plain in (False, True):
        by_identity, by_key = {}, {}
        for i, cfg in enumerate(configs):
            vae = plain(cfg.vae) if use_plain else cfg.vae
            fingerprint = "sha-of-" + "-".join(map(str, data_key(cfg)))  # one per dataset file
            key = label_key(fingerprint, vae, cfg.vae.label_seed(cfg.seed), cfg.device)
            by_identity.setdefault(label_identity(cfg, plain=use_plain), set()).add(i)
            by_key.setdefault(key, set()).add(i)
        assert sorted(map(sorted, by_identity.values())) == sorted(map(sorted, by_key.values()))


@pytest.mark.parametrize(
    "module",
    ["m_ablation", "k_ablation", "l_ablation", "main_comparison", "reproduce", "table1"],
)
def test_every_paper_preset_has_a_time_estimate_from_the_committed_costs(module):
    """`--dry-run` prints an estimate for every sweep's paper preset on its default
    datasets: each (dataset, algorithm) it trains has a measured update and evaluation cost
    in benchmarks/results/ (a re-measurement that dropped some entries once left Table 1's
    dry run with none)."""
    import importlib

    sweep = importlib.import_module(f"sweeps.{module}")
    parser = base_parser("test", sweep.DEFAULT_DATASETS)
    if hasattr(sweep, "extend"):
        sweep.extend(parser)
    options = parse_options(parser, ["--preset", "paper", "--seeds", "1"])
    configs = [platform_config(r.config, options) for r in sweep.build(options).runs]
    est = estimate_sweep(configs, cpus=2)
    assert est.wall_seconds > 0 and est.trials == len(configs)
