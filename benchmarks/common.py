"""Helpers shared by the benchmark scripts: machine description and atomic JSON results."""

from __future__ import annotations

import argparse
import os
import platform
from pathlib import Path
from typing import Any

from gcrsl.files import atomic_write_json
from sweeps.budget import RESULTS, cpu_results_dir


def machine() -> dict[str, Any]:
    """What the numbers were measured on."""
    import torch

    from gcrsl.compute import cpu_model

    return {
        "cpu": cpu_model(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "torch": torch.__version__,
        "platform": platform.platform(),
    }


def add_per_cpu_flag(parser: argparse.ArgumentParser) -> None:
    parser.add_argument(
        "--per-cpu",
        action="store_true",
        help="write the result for this machine's CPU model (benchmarks/results/cpus/<cpu>/), "
        "whose entries a sweep's estimate on that CPU uses instead of the reference "
        "machine's (benchmarks/results/)",
    )


def results_dir(per_cpu: bool = False) -> Path:
    """Where a result goes: the reference folder, or this CPU's (sweeps.budget)."""
    return cpu_results_dir() if per_cpu else RESULTS


def write_result(name: str, payload: dict[str, Any], per_cpu: bool = False) -> Path:
    """Write <results_dir>/<name>.json atomically and return its path."""
    path = results_dir(per_cpu) / f"{name}.json"
    path.parent.mkdir(parents=True, exist_ok=True)
    return atomic_write_json(path, {"machine": machine(), **payload})
