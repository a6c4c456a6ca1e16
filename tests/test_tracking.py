"""MLflow bookkeeping without Ray: children found again by trial id, locks waited out."""

import sqlite3
import threading
import time

from gcrsl.tracking import SweepTracker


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
