"""Fixed-seed regression: short seed-0 CPU runs of every algorithm and augmentation,
compared with committed goldens (tests/goldens/*.json) from real runs.

Every case runs in both precisions (fp32, and bf16 for the updates, the VAE and the
labels), so each precision's numbers are pinned. A change that alters the numbers fails
here. When the change is intended, refresh the goldens on purpose and commit them with it:

    GCRSL_UPDATE_GOLDENS=1 python -m pytest tests/test_regression.py

The numbers belong to the torch that made them (each golden records its version; the
project pins torch 2.13.0 in scripts/setup.sh): on another torch the test fails with that
message rather than with a numeric diff.

bf16 numbers also depend on the CPU's bf16 kernels. With AMX (Intel Xeon) the label
estimator takes oneDNN's AMX path; with AVX512-BF16 but no AMX (AMD EPYC Zen 4 and 5) its
AVX512-BF16 path, which rounds differently: the GCReinSL cases' label means differ from
AMX's by up to 0.6 %, and what follows from them more (a mean episode length by 4.7 %), while
RvS and DT, without labels, agree to 1e-5; with neither (an AVX2-only CPU such as AMD EPYC Zen 3)
the plain one. So the bf16 goldens come in three classes: `*-bf16.json` (AMX),
`*-bf16-avx512bf16.json` and `*-bf16-emulated.json`. The test compares with this CPU's
class, and a refresh on one kind of CPU refreshes only its class; to write a class without
touching the fp32 goldens, refresh the bf16 cases alone:

    GCRSL_UPDATE_GOLDENS=1 python -m pytest tests/test_regression.py -k bf16
"""

import json
import math
import os
from pathlib import Path

import pytest
import torch

from gcrsl.compute import matmul_class
from gcrsl.config import TrainConfig
from gcrsl.labels import VAEConfig
from gcrsl.train import train

GOLDENS = Path(__file__).parent / "goldens"
UPDATE = os.environ.get("GCRSL_UPDATE_GOLDENS") == "1"
CASES = [
    ("rvs", "none"),
    ("rvs", "sgda"),
    ("rvs", "tgda"),
    ("dt", "none"),
    ("dt", "sgda"),
    ("dt", "tgda"),
    ("gcreinsl-rvs", "none"),
    ("gcreinsl-dt", "none"),
    ("gcreinsl-rvs", "tgda"),  # the default (labelled TGDA goals)
    ("gcreinsl-dt", "tgda"),
]
RTOL, ATOL = 1e-5, 1e-7  # float noise between runs of one machine is 0; this leaves room for BLAS


PRECISIONS = ("fp32", "bf16")


def bf16_class() -> str:
    """This CPU's class of bf16 goldens: "" (AMX), "-avx512bf16" or "-emulated"."""
    return {"amx": "", "avx512bf16": "-avx512bf16"}.get(matmul_class(), "-emulated")


BF16_CLASS = bf16_class()


def regression_config(algo: str, augment: str, precision: str = "fp32") -> TrainConfig:
    return TrainConfig(
        algo=algo,
        dataset="pointmaze-umaze",
        augment=augment,
        seed=0,
        steps=40,
        eval_every=20,
        eval_episodes=2,
        transitions=20_000,
        threads=1,
        hidden_dim=64,
        embed_dim=32,
        batch_size=64,
        context=4 if algo in ("dt", "gcreinsl-dt") else None,
        device="cpu",
        precision=precision,
        vae=VAEConfig(
            width=32, steps=200, samples=8, precision=precision, label_precision=precision
        ),
    )


def _record(history):
    return [{k: v for k, v in h.items() if not k.startswith("time/")} for h in history]


@pytest.mark.parametrize("precision", PRECISIONS)
@pytest.mark.parametrize(("algo", "augment"), CASES, ids=[f"{a}-{g}" for a, g in CASES])
def test_matches_golden(data_dir, tmp_path, algo, augment, precision):
    config = regression_config(algo, augment, precision)
    result = train(config, data_dir=data_dir, cache=tmp_path)
    got = {
        "config": result.config.to_dict(),
        "history": _record(result.history),
        "torch": torch.__version__,
    }
    suffix = "" if precision == "fp32" else f"-{precision}{BF16_CLASS}"
    path = GOLDENS / f"{algo}-{augment}{suffix}.json"
    if UPDATE:
        GOLDENS.mkdir(exist_ok=True)
        path.write_text(json.dumps(got, indent=1, sort_keys=True) + "\n")
        pytest.skip(f"refreshed {path.name}")
    assert path.exists(), f"no golden {path.name}; create it with GCRSL_UPDATE_GOLDENS=1"
    golden = json.loads(path.read_text())
    if golden.get("torch") != torch.__version__:
        pytest.fail(
            f"{path.name} was made with torch {golden.get('torch')}, this is torch "
            f"{torch.__version__}: install the pinned torch (scripts/setup.sh) or refresh the "
            "goldens with GCRSL_UPDATE_GOLDENS=1"
        )
    assert got["config"] == golden["config"], "the regression config changed"
    assert len(got["history"]) == len(golden["history"])
    for mine, theirs in zip(got["history"], golden["history"], strict=True):
        assert mine.keys() == theirs.keys()
        for key, expected in theirs.items():
            assert math.isclose(mine[key], expected, rel_tol=RTOL, abs_tol=ATOL), (
                f"{key} at step {theirs['step']}: {mine[key]!r} != golden {expected!r} "
                f"({path.name})"
            )
