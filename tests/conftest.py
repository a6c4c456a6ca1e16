"""Shared fixtures: small datasets collected once per test session into a temp folder."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

os.environ.setdefault("RAY_AUTH_MODE", "disabled")


@pytest.fixture(scope="session")
def data_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("data")
    os.environ["GCRSL_DATA_DIR"] = str(path)
    return path


@pytest.fixture(scope="session")
def small_datasets(data_dir: Path) -> dict[str, Path]:
    """20k-transition datasets for each pointmaze, seed 0."""
    from gcrsl.collect import collect
    from gcrsl.datasets import COLLECTABLE

    return {
        name: collect(name, 20_000, seed=0, out=data_dir / f"{name}-small.parquet", progress=False)
        for name in COLLECTABLE
    }
