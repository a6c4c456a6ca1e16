"""`python -m sweeps.report --records`: one report from the committed records of a sweep's
parts (e.g. seeds 0-2 in one session, 3-4 in the next), without an MLflow store."""

import json
import subprocess
import sys

import pytest

from sweeps.report import borrowed_runs, report_from_records
from sweeps.stats import t_interval


def _run(method: str, seed: int, success: float, status: str = "FINISHED", **extra) -> dict:
    return {
        "name": f"pointmaze-medium-{method}-seed{seed}",
        "series": "pointmaze-medium",
        "value": method,
        "reference": False,
        "status": status,
        "reached_last_step": status == "FINISHED",
        "stopped_early": False,
        "params": {"algo": method, "seed": str(seed), "steps": "30000"},
        "final_success": success if status == "FINISHED" else None,
        "curve": [[100, 0.1], [30000, success]],
        **extra,
    }


def _record(runs: list[dict]) -> dict:
    return {"sweep": "reproduce", "swept": "method", "parent_run_id": "x", "runs": runs}


def test_parts_of_a_sweep_make_one_report(tmp_path):
    first = _record([_run("rvs", s, 0.1 * s) for s in (0, 1, 2)] + [_run("rvs", 9, 0, "KILLED")])
    second = _record([_run("rvs", s, 0.1 * s) for s in (3, 4)])
    report = report_from_records([{**first, "_path": "a"}, {**second, "_path": "b"}])
    (row,) = report.rows
    assert row["seed_list"] == [0, 1, 2, 3, 4] and row["seeds"] == 5
    assert row["success_mean"] == pytest.approx(0.2)
    assert (row["success_ci_low"], row["success_ci_high"]) == pytest.approx(
        t_interval([0.0, 0.1, 0.2, 0.3, 0.4])
    )
    assert report.excluded == {"killed": 1}
    assert report.curves[("pointmaze-medium", "rvs")][0][1] == ((100, 0.1), (30000, 0.0))


def test_a_run_finished_in_two_records_is_refused():
    one = _record([_run("rvs", 0, 0.5)])
    with pytest.raises(ValueError, match="'pointmaze-medium-rvs-seed0' finished in both a and b"):
        report_from_records([{**one, "_path": "a"}, {**one, "_path": "b"}])


def test_a_run_killed_in_one_part_and_finished_in_another_counts_once():
    stopped = _record(
        [_run("rvs", 0, 0.5), _run("rvs", 1, 0, "KILLED"), _run("rvs", 2, 0, "KILLED")]
    )
    rerun = _record([_run("rvs", 1, 0.7)])
    report = report_from_records([{**stopped, "_path": "a"}, {**rerun, "_path": "b"}])
    (row,) = report.rows
    assert row["seed_list"] == [0, 1] and row["scores"] == [0.5, 0.7]
    assert report.excluded == {"killed": 1}  # seed 2 was never finished


def test_seeds_of_different_configs_are_not_averaged_into_one_row():
    """A 30k-update seed and a 200k-update seed of one method are two experiments."""
    short = _record([_run("rvs", 0, 0.5)])
    long = _record([_run("rvs", 1, 0.7, params={"algo": "rvs", "seed": "1", "steps": "200000"})])
    with pytest.raises(ValueError, match=r"'pointmaze-medium-rvs-seed1' .* steps 30000 in a"):
        report_from_records([{**short, "_path": "a"}, {**long, "_path": "b"}])
    older = _record([_run("rvs", 1, 0.7, params={"algo": "rvs", "seed": "1"})])  # no steps key
    (row,) = report_from_records([{**short, "_path": "a"}, {**older, "_path": "b"}]).rows
    assert row["seed_list"] == [0, 1]


def test_the_cli_writes_the_report_and_refuses_bad_records(tmp_path):
    a, b, bad = tmp_path / "a.json", tmp_path / "b.json", tmp_path / "bad.json"
    a.write_text(json.dumps(_record([_run("rvs", 0, 0.5), _run("gcreinsl-rvs", 0, 0.9)])))
    b.write_text(json.dumps(_record([_run("rvs", 1, 0.3), _run("gcreinsl-rvs", 1, 0.7)])))
    bad.write_text("[1, 2]")
    cli = [sys.executable, "-m", "sweeps.report", "--records"]
    out = tmp_path / "report"
    proc = subprocess.run([*cli, str(a), str(b), "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 0, proc.stderr
    assert "| pointmaze-medium | gcreinsl-rvs | 2 | 0.800 |" in proc.stdout
    assert (out / "ablation.md").exists() and (out / "curves.png").exists()
    proc = subprocess.run([*cli, str(bad), "--out", str(out)], capture_output=True, text=True)
    assert proc.returncode == 2
    assert (
        proc.stderr
        == f"report: error: {bad} is not a sweep record (python -m sweeps.report --json)\n"
    )
    proc = subprocess.run([*cli, str(a)], capture_output=True, text=True)
    assert proc.returncode == 2 and "give --out DIR" in proc.stderr


def _m_run(m, seed: int, success: float, status: str = "FINISHED", **params) -> dict:
    algo = "rvs" if m is None else "gcreinsl-rvs"
    run = _run(algo, seed, success, status)
    run.update(name=f"{algo}-{m}-seed{seed}", series=algo, value=None if m is None else str(m),
               reference=m is None)  # fmt: skip
    run["params"].update({"m": str(m), "augment": "tgda", **params})
    return run


def test_borrow_puts_back_the_run_a_sweep_skipped_and_nothing_else(tmp_path):
    """The m ablation skips m 0.99 (the reproduction ran it): --borrow takes exactly the
    reproduction's runs of the same config but for m, on the ablation's finished seeds."""
    ablation = {"sweep": "m_ablation", "swept": "m", "parent_run_id": "m", "_path": "m.json",
                "runs": [_m_run(0.7, 0, 0.6), _m_run(0.7, 1, 0.4), _m_run(0.9, 0, 0.3),
                         _m_run(None, 0, 0.2), _m_run(0.7, 2, 0, "KILLED")]}  # fmt: skip
    repro_runs = [
        _m_run(0.99, 0, 0.5),  # borrowed: seed 0 ran here
        _m_run(0.99, 1, 0.7),  # borrowed
        _m_run(0.99, 2, 0.9),  # seed 2 never finished in the ablation
        _m_run(0.99, 3, 0.9),  # seed 3 is not the ablation's
        _m_run(0.9, 1, 0.1),  # m 0.9 is a value the ablation runs itself
        _m_run(0.99, 0, 0.1, augment="sgda"),  # another config
        _m_run(None, 1, 0.2),  # a reference is not a swept run
        _m_run(0.99, 1, 0.0, "KILLED"),  # only finished runs stand in
    ]
    for run in repro_runs:
        run["series"], run["value"] = "pointmaze-medium", "gcreinsl-rvs"
    repro = {**_record(repro_runs), "_path": "r.json"}
    borrowed = borrowed_runs([ablation], [repro])
    assert [(r["series"], r["value"], r["params"]["seed"]) for r in borrowed] == [
        ("gcreinsl-rvs", "0.99", "0"), ("gcreinsl-rvs", "0.99", "1"),
    ]  # fmt: skip
    report = report_from_records([ablation], borrowed)
    by = {(r["method"], r["value"]): r for r in report.rows}
    assert by[("gcreinsl-rvs", 0.99)]["seed_list"] == [0, 1]
    assert by[("gcreinsl-rvs", 0.99)]["success_mean"] == pytest.approx(0.6)
    assert report.excluded == {"killed": 1}
    paths = [tmp_path / "m.json", tmp_path / "r.json"]
    for path, record in zip(paths, (ablation, repro), strict=True):
        path.write_text(json.dumps({k: v for k, v in record.items() if k != "_path"}))
    cli = [sys.executable, "-m", "sweeps.report", "--records", str(paths[0])]
    proc = subprocess.run([*cli, "--borrow", str(paths[1]), "--out", str(tmp_path / "rep")],
                          capture_output=True, text=True, timeout=120)  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("borrowed ") == 2 and "| gcreinsl-rvs | 0.99 | 2 |" in proc.stdout
    lone = [sys.executable, "-m", "sweeps.report", "--sweep", "x", "--borrow", str(paths[1])]
    alone = subprocess.run(lone, capture_output=True, text=True, timeout=120)
    assert alone.returncode == 2 and "--borrow adds to --records" in alone.stderr
