"""What a trial is: the typed contract between the sweep driver, the trainable and the MLflow
callback.

Tune's `param_space` holds plain values (`grid_search` over dicts, pickled into the experiment
state), so each type goes to a dict in the driver (`to_dict`) and comes back from the dict
Tune hands a trial (`TrialParams.from_tune`). Nothing else reads these dicts by key.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field
from typing import Any


@dataclass(frozen=True)
class SweepPaths:
    """Where a sweep's state goes; absolute, because trials run in other directories."""

    storage: str  # Tune's experiment folder: a local path or a pyarrow URI
    tracking_uri: str  # MLflow (only the driver writes to it)
    label_cache: str  # the label cache every trial and node shares (path or URI)
    data_dir: str = ""  # datasets; "" = $GCRSL_DATA_DIR (else the default) on each node
    status_dir: str = ""  # testing only: trials write {pid, step} files here

    def to_dict(self) -> dict[str, str]:
        return asdict(self)


@dataclass(frozen=True)
class TrialRun:
    """One run of the sweep's list: its config and its place in the report."""

    train: dict[str, Any]  # TrainConfig.to_dict() (the run's record)
    name: str  # e.g. "gcreinsl-rvs-0.9-seed0": the Tune trial and MLflow run name
    series: str  # the report line it belongs to, e.g. "gcreinsl-rvs"
    value: Any  # the swept parameter's value; None for a reference run
    reference: bool = False  # a reference method's run (drawn as a band, not a point)
    order: int = 0  # its index in the sweep's list: the report keeps that order
    fail_at_step: int | None = None  # testing only: the trial raises at this step

    def to_dict(self) -> dict[str, Any]:
        return asdict(self)


@dataclass(frozen=True)
class TrialParams:
    """Everything a trial receives: its run, the sweep's paths, what a searcher sampled."""

    run: TrialRun
    paths: SweepPaths
    space: dict[str, Any] = field(default_factory=dict)  # sampled keys (Optuna), else empty

    @classmethod
    def from_tune(cls, config: dict[str, Any]) -> TrialParams:
        """From a trial's `config` as Tune hands it back (`trial.config`, a function's arg)."""
        return cls(
            run=TrialRun(**config["run"]),
            paths=SweepPaths(**config["paths"]),
            space=dict(config.get("space") or {}),
        )

    def train_config(self) -> dict[str, Any]:
        """The TrainConfig dict of the trial: its run's config plus what was sampled."""
        return {**self.run.train, **self.space}

    @property
    def label(self) -> str:
        """The report's value of this trial: the swept value, or the sampled keys."""
        if not self.space:
            return str(self.run.value)
        return ",".join(f"{k}={v}" for k, v in sorted(self.space.items()))
