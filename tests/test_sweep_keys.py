"""A sweep's key names its Tune experiment, which a stopped sweep resumes by: the same
command must give the same key. The values are those the code gave before the sweep
modules were split; the swept value is read from the config by its typed key."""

import dataclasses
import importlib
from typing import get_type_hints

import pytest

from gcrsl.config import TrainConfig
from gcrsl.labels import VAEConfig
from sweeps.options import RunSpec, SweepSpec, base_parser, parse_options, platform_config
from sweeps.swept import SWEPT_KEYS, parse_value


def _m_spec() -> SweepSpec:
    runs = [
        RunSpec(
            TrainConfig(algo="gcreinsl-rvs", dataset="pointmaze-medium", seed=s, m=m),
            "gcreinsl-rvs",
            swept_key="m",
        )
        for m in (0.7, 0.9)
        for s in (0, 1)
    ]
    runs += [
        RunSpec(TrainConfig(algo="rvs", dataset="pointmaze-medium", seed=s), "rvs", reference=True)
        for s in (0, 1)
    ]
    options = {"m": [0.7, 0.9], "datasets": ["pointmaze-medium"]}
    return SweepSpec("m_ablation", "m", runs, options=options)


def test_a_fixed_spec_keeps_its_key():
    spec = _m_spec()
    assert [r.value for r in spec.runs] == [0.7, 0.7, 0.9, 0.9, None, None]
    assert spec.runs[0].name == "gcreinsl-rvs-0.7-seed0" and spec.runs[4].name == "rvs-ref-seed0"
    assert spec.key() == "94861667e2"
    method = RunSpec(
        TrainConfig(algo="rvs", dataset="pointmaze-umaze", augment="sgda"),
        "pointmaze-umaze",
        method="rvs+sgda",
    )
    spec = SweepSpec("reproduce", "method", [method], options={"datasets": ["pointmaze-umaze"]})
    assert spec.key() == "e3fb046925"


@pytest.mark.parametrize(
    ("module", "argv", "key"),
    [
        ("m_ablation", ["--preset", "smoke", "--seeds", "2", "--m", "0.7", "0.9"], "1a80f8820a"),
        ("l_ablation", ["--preset", "smoke", "--seeds", "1"], "6b5c30c266"),
        ("k_ablation", ["--preset", "smoke", "--seeds", "1"], "28699635c0"),
        ("reproduce", ["--controls", "--first-seed", "10", "--trial-order", "seeds"], "2d3d0c7098"),
    ],
)
def test_a_sweep_command_keeps_its_key(module, argv, key):
    """As run_sweep computes it: after the platform options are applied to every run."""
    sweep = importlib.import_module(f"sweeps.{module}")
    defaults = {
        "reproduce": ["pointmaze-umaze", "pointmaze-medium"],
        "l_ablation": ["pointmaze-large"],
    }
    parser = base_parser("test", defaults.get(module, ["pointmaze-medium"]))
    sweep.extend(parser)
    options = parse_options(parser, argv)
    spec = sweep.build(options)
    spec.runs = [
        dataclasses.replace(r, config=platform_config(r.config, options)) for r in spec.runs
    ]
    assert spec.key() == key


def test_swept_keys_have_their_config_fields_types():
    hints = {
        **get_type_hints(TrainConfig),
        **{f"vae.{k}": v for k, v in get_type_hints(VAEConfig).items()},
    }
    for swept, (key, kind) in SWEPT_KEYS.items():
        assert hints[key] in (kind, kind | None), (swept, key, hints[key])


def test_a_recorded_swept_value_reads_back_by_its_type():
    assert parse_value("m", "0.9") == 0.9 and isinstance(parse_value("L", "500"), int)
    assert parse_value("K", "5") == 5 and parse_value("m", "None") is None
    assert parse_value("method", "rvs+sgda") == "rvs+sgda" and parse_value("m", None) is None
    assert parse_value("method", "10") == "10"  # a label stays a label
    with pytest.raises(ValueError):
        parse_value("L", "0.5")
