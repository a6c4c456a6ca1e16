"""Helpers shared by the benchmark scripts: machine description and atomic JSON results."""

from __future__ import annotations

import os
import platform
from pathlib import Path
from typing import Any

from gcrsl.files import atomic_write_json

RESULTS = Path(__file__).resolve().parent / "results"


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


def write_result(name: str, payload: dict[str, Any]) -> Path:
    """Write benchmarks/results/<name>.json atomically and return its path."""
    return atomic_write_json(RESULTS / f"{name}.json", {"machine": machine(), **payload})
