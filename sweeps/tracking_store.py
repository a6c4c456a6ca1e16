"""MLflow tags, store set-up and provenance shared by the sweeps' bookkeeping (sweeps.tracking)
and reading results back (sweeps.tracking_results).

Every write goes through `retry`, which waits out SQLite's "database is locked" (another
process such as the UI or `python -m sweeps.report` holding the file) instead of dropping metrics.
"""

from __future__ import annotations

import contextlib
import getpass
import hashlib
import os
import random
import subprocess
import sys
import time
from collections.abc import Callable
from importlib.metadata import PackageNotFoundError, version
from pathlib import Path
from typing import TypeVar

T = TypeVar("T")
TAG_ROLE = "gcrsl.role"  # "sweep" (parent) or "trial" (child)
TAG_SWEEP_KEY = "gcrsl.sweep_key"  # identity of a sweep (its experiment path)
TAG_SWEEP_NAME = "gcrsl.sweep"  # e.g. "m_ablation"
TAG_SWEPT = "gcrsl.swept"  # the swept parameter, on the parent
TAG_VALUE = "gcrsl.swept_value"  # the trial's value of it, on a child
TAG_REFERENCE = "gcrsl.reference"  # "true" on reference-method children
TAG_SERIES = "gcrsl.series"  # the report line a child belongs to (a method, or a dataset)
TAG_ORDER = "gcrsl.order"  # the run's place in the sweep's list: the report's x order
TAG_TRIAL = "gcrsl.trial_id"
TAG_STOPPED_EARLY = "gcrsl.stopped_early"  # "true": a scheduler (ASHA) stopped the trial
TAG_PARENT = "mlflow.parentRunId"
TAG_CAPTION = "gcrsl.caption"  # on the parent: what its report says first (e.g. "SMOKE RUN")
FINAL_METRIC = "eval/success"
MAX_NOTE_CHARS = 8000  # MLflow's limit on a tag value
NOTE_MORE = "\nThe curves and per-pair tables are in the `report/ablation.md` artifact.\n"
RETRY_SECONDS = 120.0


def sqlite_uri(db_path: Path | str) -> str:
    return f"sqlite:///{Path(db_path).expanduser().resolve()}"


def artifact_root(tracking_uri: str) -> str | None:
    """Artifacts next to a SQLite database (mlruns/artifacts); a server decides its own."""
    if tracking_uri.startswith("sqlite:///"):
        db = Path(tracking_uri[len("sqlite:///") :])
        return (db.parent / "artifacts").as_uri()
    return None


def init_sqlite_store(tracking_uri: str) -> None:
    """Create a new SQLite store with its artifact root next to it. Left to MLflow, the first
    client would give the store's Default experiment an artifact root under the current
    directory, which under `ray job submit` is Ray's temporary copy of the project."""
    db = Path(tracking_uri[len("sqlite:///") :])
    db.parent.mkdir(parents=True, exist_ok=True)
    # deferred: mlflow loads only where a store is used
    from filelock import FileLock
    from mlflow.store.tracking.sqlalchemy_store import SqlAlchemyStore

    # Two sweeps started together on a new store would both create its tables, and the
    # second fails ("table ... already exists"); the file exists before its tables do. One
    # creates them, the other waits for it and finds the store made.
    with FileLock(str(db) + ".init.lock"):
        if not db.exists():
            SqlAlchemyStore(tracking_uri, artifact_root(tracking_uri))


def retry(fn: Callable[[], T], what: str) -> T:
    """fn(), again while SQLite says the database is locked (up to RETRY_SECONDS)."""
    deadline = time.monotonic() + RETRY_SECONDS
    delay = 0.05
    while True:
        try:
            return fn()
        except Exception as exc:  # sqlite3 / SQLAlchemy OperationalError, wrapped by mlflow
            if "locked" not in str(exc).lower() or time.monotonic() > deadline:
                raise
            time.sleep(delay * (1 + random.random()))
            delay = min(delay * 2, 2.0)


def versions() -> dict[str, str]:
    """Library versions and the code version, as run tags."""
    tags = {"gcrsl.python": sys.version.split()[0]}
    for package in (
        "gcrsl",
        "torch",
        "numpy",
        "ray",
        "mlflow",
        "optuna",
        "mujoco",
        "gymnasium",
        "gymnasium-robotics",
        "scikit-learn",
        "pyarrow",
    ):
        with contextlib.suppress(PackageNotFoundError):
            tags[f"gcrsl.version.{package}"] = version(package)
    tags.update(code_version())
    return tags


def source_tags() -> dict[str, str]:
    """MLflow's own provenance tags: who ran it and from which entry point."""
    tags = {"mlflow.source.type": "JOB" if os.environ.get("RAY_JOB_ID") else "LOCAL"}
    with contextlib.suppress(Exception):  # no user name in some containers
        tags["mlflow.user"] = getpass.getuser()
    if sys.argv and sys.argv[0]:
        tags["mlflow.source.name"] = Path(sys.argv[0]).name
    return tags


def code_version() -> dict[str, str]:
    """sha256 of the project's Python sources (always), and the git commit when known."""
    root = Path(__file__).resolve().parent.parent
    digest = hashlib.sha256()
    for folder in ("gcrsl", "trainables", "sweeps"):
        for path in sorted((root / folder).rglob("*.py")):
            digest.update(path.relative_to(root).as_posix().encode())
            digest.update(path.read_bytes())
    out = {"gcrsl.code_sha256": digest.hexdigest()[:16]}
    for where in (os.environ.get("GCRSL_PROJECT_DIR"), str(root)):
        if not where:
            continue
        try:
            commit = subprocess.run(
                ["git", "-C", where, "rev-parse", "HEAD"],
                capture_output=True,
                text=True,
                timeout=5,
                check=True,
            ).stdout.strip()
            dirty = subprocess.run(
                [
                    "git",
                    "-C",
                    where,
                    "status",
                    "--porcelain",
                    "--",
                    "gcrsl",
                    "trainables",
                    "sweeps",
                ],
                capture_output=True,
                text=True,
                timeout=5,
            ).stdout.strip()
            out["mlflow.source.git.commit"] = commit
            out["gcrsl.git_dirty"] = "true" if dirty else "false"
            break
        except (OSError, subprocess.SubprocessError):
            continue
    return out


def quote(text: str) -> str:
    """`text` inside a single-quoted MLflow search string."""
    return text.replace("'", "\\'")
