"""The fidelity controls of issue-style attribution: the q_input and eval_pairs config
keys, the Q targets each q_input gives, the control arms of `sweeps/reproduce.py
--controls`, and the validation pairs (disjoint from the test pairs, stitching tasks)."""

import numpy as np
import pytest

from gcrsl.config import TrainConfig
from gcrsl.labels import LabelSet, q_input_labels
from gcrsl.mazes import STITCHING_TASKS, get_task
from sweeps.options import base_parser, parse_options, platform_config
from sweeps.plan import label_identity


def test_q_input_defaults_to_label_for_gcreinsl_and_applies_to_it_alone():
    assert TrainConfig("gcreinsl-rvs", "pointmaze-umaze").resolved().q_input == "label"
    assert TrainConfig("gcreinsl-dt", "pointmaze-umaze").resolved().q_input == "label"
    assert TrainConfig("rvs", "pointmaze-umaze").resolved().q_input is None
    with pytest.raises(
        ValueError, match="q_input applies to gcreinsl-rvs and gcreinsl-dt, not rvs"
    ):
        TrainConfig("rvs", "pointmaze-umaze", q_input="flag")
    with pytest.raises(ValueError, match=r"q_input='value' is not one of label, constant, flag"):
        TrainConfig("gcreinsl-rvs", "pointmaze-umaze", q_input="value")


def test_eval_pairs_accepts_test_and_validation_only():
    assert TrainConfig("rvs", "pointmaze-umaze").eval_pairs == "test"
    TrainConfig("rvs", "pointmaze-umaze", eval_pairs="validation")
    with pytest.raises(ValueError, match=r"eval_pairs='train' is not one of test, validation"):
        TrainConfig("rvs", "pointmaze-umaze", eval_pairs="train")


def _labels() -> LabelSet:
    rng = np.random.default_rng(0)
    meta = {"vae": {"goals_per_transition": 1}}
    return LabelSet(
        goal_rows=rng.integers(100, size=(2, 100)),
        log_density=rng.normal(size=(2, 100)).astype(np.float32),
        labels=rng.normal(size=(2, 100)).astype(np.float32),
        meta=meta,
    )


def test_q_input_keeps_the_goal_table_and_replaces_only_the_targets():
    labels = _labels()
    assert q_input_labels(labels, "label") is labels
    for kind in ("constant", "flag"):
        out = q_input_labels(labels, kind)
        assert out.goal_rows is labels.goal_rows  # the same goals: one thing differs
        assert out.meta["q_input"] == kind
    assert not q_input_labels(labels, "constant").labels.any()
    flag = q_input_labels(labels, "flag").labels
    assert (flag[0] == 1).all() and (flag[1] == 0).all()  # hindsight 1, augmented 0
    with pytest.raises(ValueError, match="q_input='x' is not one of label, constant, flag"):
        q_input_labels(labels, "x")


def _controls(*argv: str):
    from sweeps.reproduce import build, extend

    parser = base_parser("test", ["pointmaze-umaze"])
    extend(parser)
    args = parse_options(parser, ["--controls", "--seeds", "1", *argv])
    return args, build(args)


def test_each_control_arm_differs_from_its_counterpart_in_one_key():
    from sweeps.reproduce import CONTROLS

    _, spec = _controls()
    by = {r.value: r.config.resolved() for r in spec.runs}
    assert list(by) == list(CONTROLS)
    gcr, tgda = by["gcreinsl-rvs"], by["rvs+tgda"]

    def differ(a: TrainConfig, b: TrainConfig) -> set[str]:
        return {k.split(".")[0] for k in a.diff(b)}

    assert (gcr.lr, tgda.lr) == (2e-4, 1e-3)
    assert differ(by["rvs+tgda@lr2e-4"], tgda) == {"lr"}
    assert differ(by["rvs+sgda@lr2e-4"], by["rvs+sgda"]) == {"lr"}
    assert differ(by["gcreinsl-rvs@lr1e-3"], gcr) == {"lr"}
    assert differ(by["goal-table-no-q"], gcr) == {"q_input"}
    assert by["goal-table-no-q"].q_input == "constant"
    assert differ(by["goal-table-flag"], gcr) == {"q_input"}
    assert by["goal-table-flag"].q_input == "flag"
    paper = by["gcreinsl-rvs-paper"]
    assert differ(paper, gcr) == {"label_transform", "q_condition"}
    assert (paper.label_transform, paper.q_condition) == ("density", "raw")
    # every GCReinSL arm of a seed reads one label set: the controls share GCReinSL's goals
    idents = {label_identity(r.config) for r in spec.runs if r.config.uses_labels}
    assert len(idents) == 1


def test_arms_pick_and_order_the_controls_and_bad_combinations_fail():
    _, spec = _controls("--arms", "goal-table-flag", "rvs")
    assert [r.value for r in spec.runs] == ["goal-table-flag", "rvs"]
    from sweeps.reproduce import build, extend

    parser = base_parser("test", ["pointmaze-umaze"])
    extend(parser)
    with pytest.raises(SystemExit, match="--controls runs its own arms"):
        build(parse_options(parser, ["--controls", "--variants"]))
    with pytest.raises(SystemExit):
        parser.parse_args(["--controls", "--arms", "nope"])


def test_a_variant_can_name_its_algorithm():
    _, spec = _controls()  # the parser knows --variant too
    from sweeps.reproduce import build, extend

    parser = base_parser("test", ["pointmaze-umaze"])
    extend(parser)
    spec = build(
        parse_options(parser, ["--seeds", "1", "--variant", "slow:algo=rvs,augment=tgda,lr=2e-4"])
    )
    slow = next(r for r in spec.runs if r.value == "slow").config.resolved()
    assert (slow.algo, slow.augment, slow.lr) == ("rvs", "tgda", 2e-4)
    with pytest.raises(SystemExit, match=r"--variant algo='ppo' is not one of"):
        build(parse_options(parser, ["--variant", "x:algo=ppo"]))


def test_pairs_validation_scores_every_run_on_the_validation_pairs_with_100_episodes():
    args, spec = _controls("--pairs", "validation")
    for run in spec.runs:
        cfg = platform_config(run.config, args).resolved()
        assert cfg.eval_pairs == "validation"
        pairs = len(get_task(cfg.dataset).validation_pairs)
        assert cfg.final_eval_episodes * pairs >= 100
    args, spec = _controls()
    assert {platform_config(r.config, args).eval_pairs for r in spec.runs} == {"test"}


@pytest.mark.parametrize("name", sorted(STITCHING_TASKS))
def test_validation_pairs_are_disjoint_stitching_tasks(name):
    task = get_task(name)
    task.validate()  # free cells, and no pair both test and validation
    assert task.validation_pairs
    assert not set(task.validation_pairs) & set(task.test_pairs)
    assert len(set(task.validation_pairs)) == len(task.validation_pairs)
    for pair in task.validation_pairs:
        assert pair.start != pair.goal
        for region in task.regions:  # no collection region holds it: it needs stitching
            assert not (pair.start in region.starts and pair.goal in region.goals), (pair, region)
    assert task.pairs("validation") == task.validation_pairs
    with pytest.raises(ValueError, match="pairs='train' is not one of test, validation"):
        task.pairs("train")
