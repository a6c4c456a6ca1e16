"""One `gcrsl train` run in its own process, as the experiments run them: one torch thread,
a run dir (so a rerun resumes), and the run's final JSON back; and a run dir's metrics."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path
from typing import Any


def gcrsl_train(args: list[str], run_dir: Path, extra: list[str] = ()) -> dict[str, Any]:
    """`gcrsl train ARGS --threads 1 --run-dir RUN_DIR EXTRA --json`; its final JSON object.
    A failed run raises RuntimeError with the command and the tail of its stderr."""
    cmd = [sys.executable, "-m", "gcrsl.cli", "train", *args, "--threads", "1",
           "--run-dir", str(run_dir), *extra, "--json"]  # fmt: skip
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise RuntimeError(f"{' '.join(cmd)} failed:\n{proc.stderr[-3000:]}")
    return json.loads(proc.stdout.strip().splitlines()[-1])


def evaluations(run_dir: Path) -> list[dict[str, Any]]:
    """The run's metrics at each evaluation, in order (its run dir's metrics.jsonl)."""
    lines = (run_dir / "metrics.jsonl").read_text().splitlines()
    return [json.loads(line) for line in lines if line.strip()]
