"""Reproduction of the paper's Fig. 4 RvS panel, and the fidelity variants, through the platform.

rvs, rvs + SGDA, rvs + TGDA and gcreinsl-rvs (its default: labelled TGDA goals, clamped Q;
and with labelled SGDA goals, which the selection could not rule out) on pointmaze-umaze
and pointmaze-medium, five seeds each, at the paper's steps. The paper
preset scores each seed's final evaluation on at least 100 episodes (the paper's 100
evaluation trajectories per seed) and evaluates on a log-spaced schedule, so the report's
learning curves show the early policy as well as the end. `--datasets` adds
pointmaze-large. `--steps` trains every run longer (or shorter) than the preset: the
reference implementations train RvS for 10^6 updates, so `--steps 200000` on the baselines
shows whether the paper-step OCBC rows are undertrained. `--variants` instead runs the
GCReinSL choices side by side on each dataset (augmentation, inference-time Q, m, label
transform, discounted VAE goals, trajectory-first sampling), with rvs as the reference.
`--controls` runs the fidelity controls (`CONTROLS`): arms that each differ from GCReinSL
or a baseline in one thing (learning rate, Q input, label form), so that a gain can be
attributed. `--pairs validation` scores every run on the validation pairs, for choosing.

    python sweeps/reproduce.py --preset paper
    python sweeps/reproduce.py --preset paper --variants --datasets pointmaze-medium
    python sweeps/reproduce.py --variant sgda_m0.99:augment=sgda,m=0.99 --variant ...
    python sweeps/reproduce.py --preset paper --methods rvs gcreinsl-rvs --variant m0.99:m=0.99
    python sweeps/reproduce.py --steps 200000 --methods rvs rvs+sgda rvs+tgda --seeds 1
    python sweeps/reproduce.py --controls --first-seed 10 --trial-order seeds
    python sweeps/reproduce.py --variants --pairs validation --first-seed 100 --seeds 2
    ray job submit --working-dir . -- python sweeps/reproduce.py --preset paper
"""

from __future__ import annotations

import argparse
import json

from gcrsl.config import ALGOS, TrainConfig
from gcrsl.config import with_keys as config_with_keys
from sweeps.driver import main_guard
from sweeps.options import RunSpec, SweepOptions, SweepSpec, make_config

METHODS = {  # label -> (algo, config keys)
    "rvs": ("rvs", {}),
    "rvs+sgda": ("rvs", {"augment": "sgda"}),
    "rvs+tgda": ("rvs", {"augment": "tgda"}),
    "gcreinsl-rvs": ("gcreinsl-rvs", {}),  # its default: labelled TGDA goals, clamped Q
    # the selection split between the augmentations (docs/algorithms.md): report both
    "gcreinsl-rvs+sgda": ("gcreinsl-rvs", {"augment": "sgda"}),
    # Fig. 4's DT panel (sweeps/figures.py fig4-dt): the same augmentations on DT
    "dt": ("dt", {}),
    "dt+sgda": ("dt", {"augment": "sgda"}),
    "dt+tgda": ("dt", {"augment": "tgda"}),
    "gcreinsl-dt": ("gcreinsl-dt", {}),
}
VARIANTS = {  # label -> gcreinsl-rvs config keys ("vae.*" keys go to the VAE config)
    "gcreinsl-rvs": {},  # the default: labelled TGDA goals, Q clamped to the label range
    "no_augment": {"augment": "none"},  # only its own trajectory's goals (the old default)
    "sgda": {"augment": "sgda"},  # labelled SGDA goals instead
    "q_raw": {"q_condition": "raw"},  # the value model's Q as predicted
    "q_max": {"q_condition": "max"},  # the largest training label
    "m_0.99": {"m": 0.99},  # the expectile above Table 2's umaze value
    "labels_density": {"label_transform": "density"},
    "vae_goals_discounted": {"vae.goal_discount": 0.99},  # Theorem 3.1's occupancy
    "sampling_trajectory": {"sampling": "trajectory"},
}

# The fidelity controls (docs/reproduction.md, "Where the gain comes from"): each differs
# from GCReinSL, or from a baseline, in one thing, so a gap between two arms has one cause.
CONTROLS = {  # label -> (algo, config keys)
    "gcreinsl-rvs": ("gcreinsl-rvs", {}),  # the default: lr 2e-4, labelled TGDA goals, clamp
    "rvs": ("rvs", {}),  # lr 1e-3, fresh hindsight goals
    "rvs+sgda": ("rvs", {"augment": "sgda"}),
    "rvs+tgda": ("rvs", {"augment": "tgda"}),
    "rvs+tgda@lr2e-4": ("rvs", {"augment": "tgda", "lr": 2e-4}),  # GCReinSL's step size
    "rvs+sgda@lr2e-4": ("rvs", {"augment": "sgda", "lr": 2e-4}),
    "gcreinsl-rvs@lr1e-3": ("gcreinsl-rvs", {"lr": 1e-3}),  # the baselines' step size
    "goal-table-no-q": ("gcreinsl-rvs", {"q_input": "constant"}),  # same goals, no Q
    "goal-table-flag": ("gcreinsl-rvs", {"q_input": "flag"}),  # a switch, not a value
    # the paper as written: Q a density (Theorem 3.1), the value model's Q as predicted
    "gcreinsl-rvs-paper": ("gcreinsl-rvs", {"label_transform": "density", "q_condition": "raw"}),
}


def with_keys(config: TrainConfig, keys: dict) -> TrainConfig:
    """The config with `keys`; 'vae.x' keys change its VAE config. Validated again."""
    try:
        return config_with_keys(config, keys)
    except ValueError as exc:
        raise SystemExit(f"sweep: error: {exc}") from None


def parse_variant(text: str) -> tuple[str, dict]:
    """'NAME:KEY=VALUE,KEY=VALUE' -> (NAME, keys); values as JSON, else strings. An 'algo'
    key picks the algorithm (default gcreinsl-rvs)."""
    name, sep, body = text.partition(":")
    if not sep or not name:
        raise SystemExit(f"sweep: error: --variant {text!r} is not NAME:KEY=VALUE[,KEY=VALUE]")
    keys = {}
    for item in filter(None, body.split(",")):
        key, eq, raw = item.partition("=")
        if not eq:
            raise SystemExit(f"sweep: error: --variant {text!r}: {item!r} is not KEY=VALUE")
        try:
            keys[key.strip()] = json.loads(raw)
        except json.JSONDecodeError:
            keys[key.strip()] = raw
    return name, keys


def variant_arm(keys: dict) -> tuple[str, dict]:
    """(algo, config keys) of a --variant: its 'algo' key, else gcreinsl-rvs."""
    keys = dict(keys)
    algo = keys.pop("algo", "gcreinsl-rvs")
    if algo not in ALGOS:
        raise SystemExit(f"sweep: error: --variant algo={algo!r} is not one of {', '.join(ALGOS)}")
    return algo, keys


DEFAULT_DATASETS = ["pointmaze-umaze", "pointmaze-medium"]  # --datasets when none are given


def build(options: SweepOptions) -> SweepSpec:
    own = options.extra
    controls, variant, arms_wanted = own["controls"], own["variant"], own["arms"]
    if controls and (own["variants"] or variant):
        raise SystemExit("sweep: error: --controls runs its own arms; drop --variants/--variant")
    variants = own["variants"] or bool(variant)  # a --variant of one's own is a variants run
    if variant:
        table = dict(parse_variant(v) for v in variant)
    else:
        table = VARIANTS if variants else METHODS
    # Fig. 4's methods to run: all by default; next to variants, rvs as the reference
    default = [m for m, (algo, _) in METHODS.items() if "dt" not in algo]  # the RvS panel
    methods = own["methods"] or (["rvs"] if variants else [] if controls else default)
    arms = [(label, METHODS[label]) for label in methods]
    if variants:
        arms = [(label, variant_arm(keys)) for label, keys in table.items()] + arms
    if controls:
        wanted = arms_wanted or list(CONTROLS)
        arms = [(label, CONTROLS[label]) for label in wanted] + arms
    steps_given = own["steps"]
    if steps_given is not None and steps_given < 1:
        raise SystemExit(f"sweep: error: --steps must be >= 1, got {steps_given}")
    steps = {} if steps_given is None else {"steps": steps_given, "eval_every": None}
    runs = []
    for dataset in options.datasets:
        for label, (algo, keys) in arms:
            for seed in options.run_seeds:
                base = make_config(options, algo, dataset, seed)
                config = with_keys(base, {**keys, **steps})
                runs.append(RunSpec(config, series=dataset, method=label))
    name = "reproduce_controls" if controls else ("reproduce_variants" if variants else "reproduce")
    identity = {"datasets": options.datasets, "variants": variants, "methods": methods}
    if controls:
        identity["controls"] = arms_wanted or list(CONTROLS)
    if variant:
        identity["variant"] = variant
    if steps_given is not None:
        identity["steps"] = steps_given
    return SweepSpec(name=name, swept="method", runs=runs, options=identity)


def extend(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--steps",
        type=int,
        help="updates of every run instead of the preset's (the paper's per-method steps), "
        "e.g. 200000 for the baselines at a reference implementation's length; ten "
        "evaluations over the run (log-spaced in the paper preset)",
    )
    parser.add_argument(
        "--variants",
        action="store_true",
        help="run the GCReinSL fidelity variants side by side instead of Fig. 4's methods",
    )
    parser.add_argument(
        "--methods",
        nargs="+",
        choices=list(METHODS),
        metavar="METHOD",
        help=f"the Fig. 4 methods to run, of {', '.join(METHODS)} (default: the RvS "
        "panel, all but the dt ones; with --variants or --variant: rvs, the reference)",
    )
    parser.add_argument(
        "--controls",
        action="store_true",
        help="run the fidelity controls (lr-matched baselines, GCReinSL at the baselines' lr, "
        "its goal table with no Q or a flag, the paper's density labels) beside GCReinSL",
    )
    parser.add_argument(
        "--arms",
        nargs="+",
        choices=list(CONTROLS),
        metavar="ARM",
        help=f"with --controls, these arms only, in this order, of {', '.join(CONTROLS)}",
    )
    parser.add_argument(
        "--variant",
        action="append",
        metavar="NAME:KEY=VALUE,...",
        help="a variant of your own (repeatable; replaces the --variants table), e.g. "
        "sgda_m0.99:augment=sgda,m=0.99 or tgda_slow:algo=rvs,augment=tgda,lr=2e-4 "
        "(algo: default gcreinsl-rvs); 'vae.x' keys go to the VAE config",
    )


if __name__ == "__main__":
    main_guard(build, __doc__.splitlines()[0], DEFAULT_DATASETS, extend)
