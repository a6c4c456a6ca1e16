"""Every algorithm (and both augmentations) trains and evaluates from the CLI on every
pointmaze dataset — tiny runs, real subprocesses."""

import json
import os
import subprocess
import sys

import pytest

from gcrsl.config import ALGOS
from gcrsl.datasets import COLLECTABLE

CASES = [(a, "none", d) for a in ALGOS for d in COLLECTABLE]
CASES += [(a, g, "pointmaze-medium") for a in ("rvs", "dt") for g in ("sgda", "tgda")]


@pytest.mark.parametrize(("algo", "augment", "dataset"), CASES)
def test_train_from_the_cli(algo, augment, dataset, data_dir, tmp_path):
    args = [sys.executable, "-m", "gcrsl.cli", "train", "--algo", algo, "--augment", augment,
            "--dataset", dataset, "--steps", "4", "--eval-every", "2", "--eval-episodes", "1",
            "--transitions", "5000", "--threads", "1", "--set", "hidden_dim=32" if "rvs" in algo
            else "embed_dim=16", "--set", "batch_size=32", "--L", "2", "--set", "vae.steps=5",
            "--set", "vae.width=8", "--data-dir", str(data_dir), "--cache-dir", str(tmp_path),
            "--json"]  # fmt: skip
    proc = subprocess.run(args, capture_output=True, text=True, timeout=600, env=os.environ)
    assert proc.returncode == 0, proc.stderr[-3000:]
    out = json.loads(proc.stdout)
    assert out["config"]["algo"] == algo and out["config"]["augment"] == augment
    assert 0.0 <= out["metrics"]["eval/success"] <= 1.0
    pairs = [k for k in out["metrics"] if k.startswith("eval/success/")]
    assert (
        len(pairs) == {"pointmaze-umaze": 2, "pointmaze-medium": 6, "pointmaze-large": 7}[dataset]
    )


def test_train_rejects_bad_values_in_one_line():
    for args, message in [
        (["--algo", "gcreinsl-rvs", "--m", "1.0"], "m must be in (0, 1), got 1.0"),
        (["--algo", "dt", "--context", "1"], "context must be >= 2, got 1"),
        (["--algo", "gcreinsl-dt", "--L", "0"], "vae.samples (L) must be >= 1, got 0"),
        (["--algo", "rvs", "--set", "nope=1"], "unknown config keys ['nope']"),
        (["--algo", "ppo"], "invalid choice: 'ppo'"),
    ]:
        proc = subprocess.run([sys.executable, "-m", "gcrsl.cli", "train", "--dataset",
                               "pointmaze-umaze", *args], capture_output=True, text=True,
                              timeout=120)  # fmt: skip
        assert proc.returncode == 2
        assert proc.stderr.count("\n") == 1 and message in proc.stderr, proc.stderr
