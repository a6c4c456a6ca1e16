"""Shared fixtures: small datasets collected once per test session into a temp folder."""

from __future__ import annotations

import os
import secrets
import tempfile
from pathlib import Path

import pytest
from filelock import FileLock


def _test_ray_token() -> Path:
    """A Ray token of the tests' own (made once, shared by the pytest-xdist workers), so
    that the tests' clusters run with token auth as the scripts' do without touching this
    user's ~/.ray/auth_token."""
    path = Path(tempfile.gettempdir()) / f"gcrsl-tests-{os.getuid()}" / "ray_auth_token"
    path.parent.mkdir(mode=0o700, exist_ok=True)
    with FileLock(str(path) + ".lock"):
        if not path.exists() or not path.read_text().strip():
            path.write_text(secrets.token_hex(32))
            path.chmod(0o600)
    return path


os.environ.setdefault("RAY_AUTH_MODE", "token")
if os.environ["RAY_AUTH_MODE"] == "token" and not os.environ.get("RAY_AUTH_TOKEN"):
    os.environ.setdefault("RAY_AUTH_TOKEN_PATH", str(_test_ray_token()))

if os.environ.get("PYTEST_XDIST_WORKER"):
    # Under pytest-xdist (scripts/test.sh runs two workers) each worker, and every process it
    # starts, gets one torch thread: two multi-threaded torch processes on two busy cores spin
    # in OpenMP's barriers and run up to 100x slower. Set before torch is imported.
    os.environ.setdefault("OMP_NUM_THREADS", "1")


def pytest_collection_modifyitems(config: pytest.Config, items: list[pytest.Item]) -> None:
    """The sweeps' tests each start a Ray cluster sized to the machine's CPUs and time their
    trials against it: under pytest-xdist they share one group (`--dist loadgroup`), so one
    runs at a time while the other worker takes the rest of the suite."""
    for item in items:
        if item.path.name in ("test_sweeps.py", "test_cluster.py"):
            item.add_marker(pytest.mark.xdist_group("ray"))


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
