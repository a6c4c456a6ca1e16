"""The Tune callback that mirrors a sweep into MLflow, from the driver only.

One child run per trial (found again by trial id after a resume), the resolved TrainConfig
as params, every reported metric at its training step, tags for the seed and the swept
value; FINISHED when the trial completes, FAILED with its error when it fails for good.
`reconcile` closes the books after `Tuner.fit`, so no run is left RUNNING even when the
driver was killed between a trial's end and its callback.

Restore-safe: Tune pickles the RunConfig's callbacks into its experiment state, and
`Tuner.restore` unpickles that *old* object and calls it (ray-project/ray#41364), not the one
the resuming driver just built. So the callback pickles only its sweep's key, and unpickling
in a driver that built the callback of that sweep makes the restored object share the live
one's state (tracker, CPU totals): whichever object Tune calls, the live books are kept.

Before a pending trial is (re)started, its recorded checkpoint is checked against storage
and, if Tune deleted it before recording the next one, repaired (sweeps/stale_checkpoints.py).
"""

from __future__ import annotations

import os
import time
from typing import Any

from ray import tune

from gcrsl.config import TrainConfig
from gcrsl.train import CHECKPOINT
from sweeps.stale_checkpoints import repair_stale_checkpoint
from sweeps.tracking import SweepTracker
from sweeps.tracking_store import (
    TAG_ORDER,
    TAG_REFERENCE,
    TAG_SERIES,
    TAG_STOPPED_EARLY,
    TAG_VALUE,
)
from trainables.payload import TrialParams

METRIC_PREFIXES = ("eval/", "train/", "time/", "trial/")
_LIVE: dict[str, MLflowSweepCallback] = {}  # sweep key -> the callback this driver built


class MLflowSweepCallback(tune.Callback):
    def __init__(self, tracker: SweepTracker, spec: Any):
        self.key = tracker.sweep_key
        self.tracker: SweepTracker | None = tracker
        self.spec = spec
        self._cpu: dict[str, float] = {}  # trial id -> CPU seconds of its latest attempt
        self._cpu_done: dict[str, float] = {}  # CPU seconds of attempts that died
        self._datasets: set[str] = set()  # trials whose dataset input is logged
        self._total = (spec.num_samples if spec.search else len(spec.runs)) if spec else 0
        self._ended: set[str] = set()  # trials that completed or failed for good
        self._started = time.time()
        self._checkpoints_checked: set[tuple[str, str]] = set()  # (trial id, path) on storage
        _LIVE[self.key] = self

    def __getstate__(self) -> dict:
        return {"key": self.key}

    def __setstate__(self, state: dict) -> None:
        live = _LIVE.get(state["key"])
        if live is not None:
            self.__dict__ = live.__dict__  # one set of books, whichever object Tune calls
        else:  # unpickled outside a sweep driver (e.g. reading Tune's state): inert
            self.__dict__.update(
                key=state["key"], tracker=None, spec=None, _cpu={}, _cpu_done={}, _datasets=set()
            )
            self.__dict__.update(_total=0, _ended=set(), _started=time.time())
            self.__dict__.update(_checkpoints_checked=set())

    def _run_id(self, trial) -> str:
        known = self.tracker._children.get(trial.trial_id)
        if known is not None:
            return known
        params = TrialParams.from_tune(trial.config)
        config = TrainConfig.from_dict(params.train_config()).resolved()
        tags = {
            "gcrsl.seed": str(config.seed),
            "gcrsl.trial_name": str(trial),
            TAG_SERIES: params.run.series,
            TAG_ORDER: str(params.run.order),
            TAG_VALUE: params.label,
            TAG_REFERENCE: "true" if params.run.reference else "false",
        }
        return self.tracker.child(trial.trial_id, str(trial), config.to_params(), tags)

    def on_step_begin(self, iteration, trials, **info):
        # before the step starts actors: a resumed or retried trial is PENDING until then;
        # each recorded checkpoint is looked up on storage once
        checked = self._checkpoints_checked
        for trial in trials:
            if trial.status not in (trial.PENDING, trial.PAUSED):
                continue
            recorded = getattr(trial.latest_checkpoint_result, "checkpoint", None)
            if recorded is None or (trial.trial_id, recorded.path) in checked:
                continue
            checked.add((trial.trial_id, recorded.path))
            try:
                repaired = repair_stale_checkpoint(trial)
            except OSError as exc:  # storage unreadable: leave it to Tune, which will say so
                print(f"sweep: could not check {trial}'s checkpoint: {exc}", flush=True)
                continue
            if repaired:
                checked.add((trial.trial_id, repaired))
                print(
                    f"sweep: {trial}'s recorded checkpoint is gone from storage "
                    f"(ray-project/ray#27790); it resumes from {repaired}",
                    flush=True,
                )

    def on_trial_start(self, iteration, trials, trial, **info):
        if self.tracker is None:
            return
        self._run_id(trial)

    def on_trial_result(self, iteration, trials, trial, result, **info):
        if self.tracker is None:
            return
        metrics = {k: v for k, v in result.items() if k.startswith(METRIC_PREFIXES)}
        step = int(result.get("step", result.get("training_iteration", 0)))
        run_id = self._run_id(trial)
        self.tracker.log_metrics(run_id, metrics, step)
        if "trial/dataset_sha256" in result and trial.trial_id not in self._datasets:
            params = TrialParams.from_tune(trial.config)
            self.tracker.log_dataset(
                run_id,
                params.run.train["dataset"],
                result["trial/dataset_path"],
                result["trial/dataset_sha256"],
            )
            self._datasets.add(trial.trial_id)
        if "trial/cpu_seconds" in result:
            self._cpu[trial.trial_id] = float(result["trial/cpu_seconds"])
        print(
            f"sweep: {trial} step {step} success {result.get('eval/success', float('nan')):.3f}",
            flush=True,
        )

    def on_trial_recover(self, iteration, trials, trial, **info):
        if self.tracker is None:
            return
        # the attempt died; its CPU time was spent all the same
        self._cpu_done[trial.trial_id] = self._cpu_done.get(trial.trial_id, 0.0) + self._cpu.pop(
            trial.trial_id, 0.0
        )
        run_id = self._run_id(trial)
        retries = int(self.tracker.client.get_run(run_id).data.tags.get("gcrsl.retries", "0"))
        self.tracker.set_tags(run_id, {"gcrsl.retries": str(retries + 1)})

    def on_trial_complete(self, iteration, trials, trial, **info):
        if self.tracker is None:
            return
        run_id = self._run_id(trial)
        step = int((trial.last_result or {}).get("step", 0))
        if self._stopped_early(run_id, trial.config, step):
            print(f"sweep: {trial} stopped early by the scheduler at step {step}", flush=True)
        else:
            print(f"sweep: {trial} finished", flush=True)
        self._log_policy(run_id, trial)
        self.tracker.end(run_id, "FINISHED")
        self._progress(trial)

    def _log_policy(self, run_id: str, trial) -> None:
        """The trial's final checkpoint as the child run's `policy/checkpoint.pt`; load it
        with `gcrsl.train.load_trained(path)` (docs/sweeps.md)."""
        checkpoint = getattr(trial, "checkpoint", None)
        if checkpoint is None:
            return
        with checkpoint.as_directory() as folder:  # downloads it from remote storage
            self.tracker.log_artifact(run_id, os.path.join(folder, CHECKPOINT), "policy")

    def _progress(self, trial) -> None:
        """One line per ended trial: n of N done and a naive ETA (this driver's pace)."""
        self._ended.add(trial.trial_id)
        done, total = len(self._ended), self._total
        elapsed = time.time() - self._started
        eta = elapsed / done * (total - done) if total > done else 0.0
        print(
            f"sweep: {done} of {total} trials done, {elapsed / 60:.0f} min so far, "
            f"ETA {eta / 60:.0f} min",
            flush=True,
        )

    def _stopped_early(self, run_id: str, trial_config: dict, step: int) -> bool:
        """Tag a trial that ended before its steps (ASHA stopped it): not a final score."""
        train = TrialParams.from_tune(trial_config).train_config()
        steps = TrainConfig.from_dict(train).resolved().steps
        if step >= steps:
            return False
        self.tracker.set_tags(
            run_id, {TAG_STOPPED_EARLY: "true", "gcrsl.stopped_at_step": str(step)}
        )
        return True

    def on_trial_error(self, iteration, trials, trial, **info):
        if self.tracker is None:
            return
        self.tracker.end(self._run_id(trial), "FAILED", error=_error_text(trial))
        print(f"sweep: {trial} FAILED", flush=True)
        self._progress(trial)

    def trial_cpu_seconds(self) -> float:
        return sum(self._cpu.values()) + sum(self._cpu_done.values())

    def reconcile(self, results) -> int:
        """End every child run by its trial's final state; return how many trials failed."""
        failed = 0
        finished_ids = {}  # trial id -> its Result
        for result in results:
            trial_id = (result.metrics or {}).get("trial_id")
            if result.error is not None:
                failed += 1
            elif trial_id:
                finished_ids[trial_id] = result
        for run in self.tracker.children():
            trial_id = run.data.tags.get("gcrsl.trial_id")
            if run.info.status == "RUNNING":
                if trial_id in finished_ids:
                    result = finished_ids[trial_id]
                    self._stopped_early(
                        run.info.run_id, result.config, int(result.metrics.get("step", 0))
                    )
                    self.tracker.end(run.info.run_id, "FINISHED")
                else:
                    self.tracker.end(run.info.run_id, "FAILED", error="trial did not finish")
        return failed


def _error_text(trial) -> str:
    """The trial's traceback as Tune stored it, else whatever it can say."""
    local = trial.error_file  # written at failure time; storage gets a copy later
    if local and os.path.exists(local):
        with open(local) as f:
            return f.read()
    for read in (trial.get_error, trial.get_pickled_error):
        try:
            error = read()
        except Exception:  # storage not reachable: fall back to the next source
            continue
        if error:
            return str(error)
    return f"trial {trial} ended in status {trial.status}"
