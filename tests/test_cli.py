"""The `gcrsl` command as a user runs it: a real subprocess, real files."""

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest


def gcrsl(*args, env=None):
    return subprocess.run(
        [sys.executable, "-m", "gcrsl.cli", *args],
        capture_output=True,
        text=True,
        env={**os.environ, **(env or {})},
        timeout=600,
    )


def test_collect_then_info(tmp_path):
    out = tmp_path / "u.parquet"
    proc = gcrsl(
        "collect", "pointmaze-umaze", "--transitions", "3000", "--seed", "2", "--out", str(out)
    )
    assert proc.returncode == 0, proc.stderr
    assert "transitions/s" in proc.stdout and out.exists()
    info = gcrsl("info", str(out), "--json")
    assert info.returncode == 0, info.stderr
    stats = json.loads(info.stdout)
    assert stats["dataset"] == "pointmaze-umaze" and stats["seed"] == 2
    assert stats["transitions"] >= 3000 and stats["terminal_fraction"] == 1.0
    from gcrsl.datasets import load_dataset

    goals = load_dataset(out).next_achieved_goals
    assert stats["goal_xy"]["std"] == pytest.approx(goals.std(0).tolist())
    assert stats["goal_xy"]["mean"] == pytest.approx(goals.mean(0).tolist())


def test_collect_defaults_to_the_data_dir(tmp_path):
    proc = gcrsl(
        "collect", "pointmaze-umaze", "--transitions", "500", env={"GCRSL_DATA_DIR": str(tmp_path)}
    )
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "pointmaze-umaze" / "seed0-n500.parquet").exists()


def test_evaluate_json_is_one_object():
    proc = gcrsl("evaluate", "pointmaze-umaze", "--policy", "oracle", "--episodes", "3", "--json")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert result["success"] >= 0.95
    assert set(result["success_per_pair"]) == {"3_1-to-1_1", "1_1-to-3_1"}
    assert result["episodes_per_pair"] == 3 and result["horizon"] == 300
    # a horizon too short for the oracle: every episode runs out
    proc = gcrsl("evaluate", "pointmaze-umaze", "--policy", "oracle", "--episodes", "2",
                 "--horizon", "5", "--json")  # fmt: skip
    result = json.loads(proc.stdout)
    assert result["horizon"] == 5 and result["success"] == 0.0
    assert set(result["mean_length_per_pair"].values()) == {5.0}
    assert "ant_actions" not in result and "ant_lookahead" not in result  # a point oracle


def test_the_ant_oracles_json_records_how_the_ant_walked():
    short = ("--episodes", "1", "--horizon", "2", "--json")
    proc = gcrsl("evaluate", "antmaze-umaze", "--policy", "oracle", "--ant-lookahead", "2",
                 "--ant-actions", "sampled", *short)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert (result["ant_lookahead"], result["ant_actions"]) == (2.0, "sampled")
    proc = gcrsl("evaluate", "antmaze-umaze", "--policy", "oracle", *short)
    result = json.loads(proc.stdout)
    assert (result["ant_lookahead"], result["ant_actions"]) == (1.0, "mean")  # the defaults
    proc = gcrsl("evaluate", "antmaze-umaze", "--policy", "random", *short)
    assert "ant_actions" not in json.loads(proc.stdout)


@pytest.mark.parametrize(
    ("args", "expected"),
    [
        (
            ["collect", "pointmaze-tiny"],
            "invalid choice: 'pointmaze-tiny' (choose from 'pointmaze-umaze'",
        ),
        (["collect", "pointmaze-umaze", "--transitions", "0"], "--transitions: must be > 0, got 0"),
        (
            ["collect", "pointmaze-umaze", "--transitions", "-5"],
            "--transitions: must be > 0, got -5",
        ),
        (
            ["evaluate", "antmaze-umaze", "--policy", "oracle", "--ant-policy", "/no/w.pt"],
            "no ant policy weights at /no/w.pt",
        ),
        (
            ["collect", "antmaze-large", "--ant-policy", "/no/w.pt"],
            "cannot collect 'antmaze-large': no ant policy weights at /no/w.pt",
        ),
        (
            ["evaluate", "pointmaze-umaze", "--policy", "greedy"],
            "invalid choice: 'greedy' (choose from 'oracle', 'random')",
        ),
        (
            ["evaluate", "pointmaze-umaze", "--policy", "oracle", "--episodes", "0"],
            "--episodes: must be > 0",
        ),
        (
            ["evaluate", "pointmaze-umaze", "--policy", "oracle", "--horizon", "0"],
            "--horizon: must be > 0",
        ),
        (
            ["evaluate", "antmaze-umaze", "--policy", "oracle", "--ant-lookahead", "-1"],
            "--ant-lookahead: must be >= 0, got -1.0",
        ),
        (
            ["evaluate", "antmaze-umaze", "--policy", "oracle", "--ant-actions", "greedy"],
            "invalid choice: 'greedy' (choose from 'sampled', 'mean')",
        ),
        (
            ["collect", "antmaze-umaze", "--ant-lookahead", "nan"],
            "--ant-lookahead: must be >= 0, got nan",
        ),
        (["info", "/no/such/file.parquet"], "/no/such/file.parquet: no such file"),
        (
            ["evaluate", "pointmaze-umaze", "--policy", "random", "--seed", "x"],
            "--seed: expected an integer >= 0, got 'x'",
        ),
        (["ant-policy", "evaluate", "--distance", "nan"], "--distance: must be > 0, got nan"),
        (
            ["ant-policy", "train", "--out", "/tmp/never", "--ctrl-cost", "-1"],
            "--ctrl-cost: must be >= 0, got -1.0",
        ),
        (["labels", "--cache-dir", "/no/cache"], "--cache-dir /no/cache is not a directory"),
    ],
)
def test_bad_input_gives_one_line_error(args, expected):
    proc = gcrsl(*args)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1, proc.stderr
    assert lines[0].startswith("gcrsl: error: ") and expected in lines[0]


def test_unreadable_file_gives_one_line_error(tmp_path):
    bad = tmp_path / "bad.parquet"
    bad.write_bytes(b"not parquet at all")
    proc = gcrsl("info", str(bad))
    assert proc.returncode == 2
    assert proc.stderr.count("\n") == 1 and "not a readable Parquet file" in proc.stderr


def test_unwritable_output_gives_one_line_error(tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    proc = gcrsl(
        "collect", "pointmaze-umaze", "--transitions", "100", "--out", str(blocker / "d.parquet")
    )
    assert proc.returncode == 2
    assert proc.stderr.strip().count("\n") == 0 and "gcrsl: error:" in proc.stderr


def test_plain_gcrsl_prints_usage_and_help_shows_defaults():
    proc = subprocess.run([sys.executable, "-m", "gcrsl.cli"], capture_output=True, text=True,
                          timeout=60)  # fmt: skip
    assert proc.returncode == 0 and proc.stdout.startswith("usage: gcrsl")
    assert "{collect,info,evaluate,train,labels,ant-policy}" in proc.stdout
    proc = subprocess.run([sys.executable, "-m", "gcrsl.cli", "train", "--help"],
                          capture_output=True, text=True, timeout=60)  # fmt: skip
    assert "seed of the run (default: 0)" in proc.stdout
    assert "goal augmentation (default: tgda for gcreinsl-*" in " ".join(proc.stdout.split())


HEAVY = (
    "torch",
    "gymnasium",
    "mujoco",
    "sklearn",
    "pyarrow",
    "matplotlib",
    "scipy",
    "pandas",
    "ray",
    "mlflow",
    "optuna",
)
# The parser's imports: numpy and the stdlib are about 215 modules (2026-12-22). Torch alone
# brings some 1,500 and gymnasium several hundred, so a bound on the count catches a heavy
# import that HEAVY does not name, and, unlike a time limit, does not fail on a loaded machine
# (CI measured 1.04 s for these 0.1 s of imports beside the suite). The time itself is a
# benchmark: `python -m benchmarks.cli_startup`.
MAX_MODULES = 300


@pytest.mark.parametrize(
    "argv",
    [["--help"], ["train", "--help"], ["evaluate", "--help"], ["train", "--algo", "nope"], []],
)
def test_cli_answers_without_the_heavy_imports(argv):
    """`gcrsl --help`, a command's help and a bad argument answer before torch, gymnasium
    or mujoco load (they take seconds): the parser imports only what it lists, counted by
    `python -X importtime`."""
    code = (
        "import sys\n"
        "from gcrsl.cli import main\n"
        f"try:\n    main({argv!r})\nexcept SystemExit:\n    pass\n"
        f"loaded = sorted(m for m in {HEAVY!r} if m in sys.modules)\n"
        "print('LOADED', loaded)\n"
    )
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", "-c", code], capture_output=True, text=True
    )
    assert "LOADED []" in proc.stdout, proc.stdout[-500:]
    # -X importtime: "import time: self | cumulative | name", one line per imported module
    imported = [
        line.split("|")[2].strip()
        for line in proc.stderr.splitlines()
        if line.startswith("import time:") and "self [us]" not in line
    ]
    assert 0 < len(imported) < MAX_MODULES, (len(imported), imported[-20:])


def test_cli_description_is_one_whole_sentence():
    proc = subprocess.run(
        [sys.executable, "-m", "gcrsl.cli", "--help"], capture_output=True, text=True
    )
    assert proc.returncode == 0
    text = " ".join(proc.stdout.split())
    assert "(the method, no Ray or MLflow; sweeps and their reports are the platform's:" in text
    assert "`python -m sweeps.report`)." in text


def test_the_command_reference_page_is_generated_from_the_parsers():
    """docs/cli.md is `python -m sweeps.cli_reference`'s output: an option added, renamed or
    given another default without regenerating the page fails here."""
    from sweeps.cli_reference import page

    committed = (Path(__file__).resolve().parent.parent / "docs" / "cli.md").read_text()
    text = page()
    assert "| `--pairs` | `test` \\| `validation` | `test` |" in text  # options, values, defaults
    assert "## `python sweeps/reproduce.py`" in text and "### `gcrsl train`" in text
    assert committed == text, "docs/cli.md is stale: python -m sweeps.cli_reference > docs/cli.md"
