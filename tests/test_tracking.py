"""MLflow bookkeeping without Ray: children found again by trial id, locks waited out."""

import sqlite3
import subprocess
import sys
import threading
import time

from sweeps.tracking import SweepTracker


def tracker(tmp_path, key="sweep-a"):
    return SweepTracker(
        f"sqlite:///{tmp_path / 'mlflow.db'}",
        "gcrsl",
        sweep_key=key,
        sweep_name="m_ablation",
        swept="m",
        params={"seeds": 2},
    )


def test_resumed_sweep_reuses_its_parent_and_children(tmp_path):
    first = tracker(tmp_path)
    run = first.child("trial_1", "gcreinsl-rvs-0.9-seed0", {"m": 0.9}, {"gcrsl.seed": "0"})
    first.log_metrics(run, {"eval/success": 0.5}, step=10)
    again = tracker(tmp_path)
    assert again.resumed and again.parent_id == first.parent_id
    assert again.child("trial_1", "gcreinsl-rvs-0.9-seed0", {"m": 0.9}, {}) == run
    other = tracker(tmp_path, key="sweep-b")
    assert other.parent_id != first.parent_id and not other.resumed
    assert len(again.children()) == 1


def test_new_store_keeps_artifacts_next_to_the_database(tmp_path):
    t = tracker(tmp_path)
    roots = {e.name: e.artifact_location for e in t.client.search_experiments()}
    assert roots["gcrsl"] == (tmp_path / "artifacts").as_uri()
    assert roots["Default"].startswith((tmp_path / "artifacts").as_uri())


def test_a_locked_database_delays_a_metric_but_does_not_lose_it(tmp_path):
    t = tracker(tmp_path)
    run = t.child("trial_1", "r", {}, {})
    locked = threading.Event()

    def hold_lock():
        con = sqlite3.connect(tmp_path / "mlflow.db", timeout=0.1)
        con.execute("BEGIN EXCLUSIVE")
        locked.set()
        time.sleep(8)  # longer than SQLite's own busy timeout
        con.rollback()
        con.close()

    holder = threading.Thread(target=hold_lock)
    holder.start()
    locked.wait()
    start = time.time()
    t.log_metrics(run, {"eval/success": 0.25}, step=3)
    waited = time.time() - start
    holder.join()
    history = t.client.get_metric_history(run, "eval/success")
    assert [(m.step, m.value) for m in history] == [(3, 0.25)]
    assert waited > 5


def test_close_makes_statuses_final(tmp_path):
    t = tracker(tmp_path)
    run = t.child("trial_1", "r", {}, {})
    t.close("KILLED", "stopped")
    t.end(run, "FAILED", error="late callback")
    assert t.client.get_run(run).info.status == "KILLED"
    assert t.client.get_run(t.parent_id).info.status == "KILLED"


class _Trial:
    """What the callback reads of a Tune trial."""

    def __init__(self, trial_id: str, steps: int, last_step: int):
        self.trial_id = trial_id
        self.config = {
            "run": {
                "train": {"algo": "rvs", "dataset": "pointmaze-umaze", "steps": steps},
                "series": "rvs",
                "value": None,
                "reference": True,
                "order": 0,
                "name": f"rvs-{trial_id}",
            },
            "paths": {"storage": "/s", "tracking_uri": "sqlite:///x", "label_cache": "/s/l"},
        }
        self.last_result = {"step": last_step}

    def __str__(self) -> str:
        return f"rvs-{self.trial_id}"


def test_a_trial_the_scheduler_stopped_is_tagged_and_left_out_of_the_report(tmp_path):
    from sweeps.mlflow_callback import MLflowSweepCallback

    t = tracker(tmp_path)
    callback = MLflowSweepCallback(t, spec=None)
    for trial_id, last in (("full", 100), ("asha", 50)):
        trial = _Trial(trial_id, steps=100, last_step=last)
        callback.on_trial_start(0, [], trial)
        callback.on_trial_result(0, [], trial, {"step": last, "eval/success": 0.5})
        callback.on_trial_complete(0, [], trial)
    runs = {r.data.tags["gcrsl.trial_id"]: r for r in t.children()}
    assert runs["asha"].data.tags["gcrsl.stopped_early"] == "true"
    assert runs["asha"].data.tags["gcrsl.stopped_at_step"] == "50"
    assert "gcrsl.stopped_early" not in runs["full"].data.tags
    report = t.publish_report()
    assert [r["seeds"] for r in report.rows] == [1]  # only the trial that ran its steps
    assert "Not in the table (no final score): 1 stopped early by the scheduler." in (
        report.markdown()
    )


def test_a_finished_run_that_ended_before_its_last_step_has_no_final_score(tmp_path):
    """A run marked FINISHED whose evaluations stop short of its steps (a driver stopped
    before statuses were fixed) is left out of the report built from the store."""
    t = tracker(tmp_path)
    for name, last in (("whole", 100), ("short", 40)):
        run = t.child(name, f"rvs-{name}", {"steps": 100, "seed": 0 if name == "whole" else 1},
                      {"gcrsl.series": "rvs", "gcrsl.reference": "true"})  # fmt: skip
        t.log_metrics(run, {"eval/success": 0.25}, step=last)
        t.end(run, "FINISHED")
    report = t.publish_report()
    assert [r["seed_list"] for r in report.rows] == [[0]]
    assert report.excluded == {"stopped before its last step": 1}


def test_a_restored_callback_keeps_the_live_books(tmp_path):
    """Tuner.restore calls the callback it unpickled (ray-project/ray#41364): that object
    must log through, and count CPU into, the callback the resuming driver built."""
    import pickle

    from sweeps.mlflow_callback import MLflowSweepCallback

    old = pickle.dumps(MLflowSweepCallback(tracker(tmp_path), spec=None))
    live = MLflowSweepCallback(tracker(tmp_path), spec=None)  # the resumed driver's
    restored = pickle.loads(old)
    trial = _Trial("t1", steps=100, last_step=100)
    restored.on_trial_start(0, [], trial)
    restored.on_trial_result(0, [], trial, {"step": 100, "trial/cpu_seconds": 7.0})
    restored.on_trial_complete(0, [], trial)
    assert restored.tracker is live.tracker and live.trial_cpu_seconds() == 7.0
    assert [r.info.status for r in live.tracker.children()] == ["FINISHED"]


TRACKER_AT_GO = """
import pathlib, sys, time
from sweeps.tracking import SweepTracker
here = pathlib.Path(sys.argv[1])
(here / f"ready-{sys.argv[2]}").touch()
while not (here / "go").exists():
    time.sleep(0.01)
SweepTracker(f"sqlite:///{here / 'mlflow.db'}", "gcrsl", sweep_key=f"sweep-{sys.argv[2]}",
             sweep_name="reproduce", swept="method", params={})
"""


def test_sweeps_started_together_on_a_new_store_all_start(tmp_path):
    """Two sweeps submitted at once to a fresh SQLite store: before the store's creation was
    locked, the second died with "table latest_metrics already exists"."""
    n = 3
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", TRACKER_AT_GO, str(tmp_path), str(i)],
            stderr=subprocess.PIPE,
            text=True,
        )
        for i in range(n)
    ]
    deadline = time.monotonic() + 120
    while len(list(tmp_path.glob("ready-*"))) < n and time.monotonic() < deadline:
        time.sleep(0.05)
    (tmp_path / "go").touch()
    errors = [p.communicate(timeout=120)[1] for p in procs]
    assert [p.returncode for p in procs] == [0] * n, "\n".join(errors)
    parents = tracker(tmp_path).client.search_runs(
        [tracker(tmp_path).experiment_id], "tags.`gcrsl.role` = 'sweep'"
    )
    assert len(parents) == n + 1  # theirs and the one tracker() made here


def test_a_sweep_is_found_by_a_prefix_of_its_parent_run_id(tmp_path, monkeypatch):
    """`sweeps.report --sweep 8285ec42`: the records and commit messages cite a parent by its
    first hex digits; a prefix that names two sweeps, or too short a one, is an error that
    says so, never a guess."""
    import pytest

    from sweeps.tracking_results import MIN_RUN_ID_PREFIX, find_sweep

    a, b = tracker(tmp_path, key="sweep-a"), tracker(tmp_path, key="sweep-b")
    client = a.client
    for t in (a, b):
        assert find_sweep(client, t.parent_id).info.run_id == t.parent_id
        assert find_sweep(client, t.parent_id[:8]).info.run_id == t.parent_id
        assert find_sweep(client, t.parent_id[:8].upper()).info.run_id == t.parent_id
    assert find_sweep(client, "m_ablation").info.run_id == b.parent_id  # the newest by name
    child = a.child("trial_1", "rvs-seed0", {}, {})
    with pytest.raises(ValueError, match="no sweep named or with run id"):
        find_sweep(client, child[:8])  # a trial's run is not a sweep
    with pytest.raises(ValueError, match=f"at least {MIN_RUN_ID_PREFIX} of its first hex"):
        find_sweep(client, a.parent_id[: MIN_RUN_ID_PREFIX - 1])
    # two parents whose ids share the prefix (real ids rarely do: stand two in)
    import types

    import sweeps.tracking_results as tr

    twins = [types.SimpleNamespace(info=types.SimpleNamespace(run_id=f"abcdef{i}" + "0" * 25))
             for i in (1, 2)]  # fmt: skip
    monkeypatch.setattr(tr, "_sweep_parents", lambda client, experiments: twins)
    with pytest.raises(ValueError, match="'abcdef' names 2 sweeps: abcdef1"):
        find_sweep(client, "abcdef")
    assert find_sweep(client, "abcdef2") is twins[1]
