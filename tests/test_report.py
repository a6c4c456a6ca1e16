import re

import pyarrow.parquet as pq
import pytest

from gcrsl.report import TrialOutcome, bootstrap_interval, build_report


def outcomes():
    out = [
        TrialOutcome("gcreinsl-rvs", m, s, 0.1 * s + m / 10)
        for m in (0.9, 0.7, 0.99)
        for s in range(5)
    ]
    out += [TrialOutcome("rvs", None, s, 0.2) for s in range(5)]
    return out


def test_bootstrap_interval_brackets_the_mean_and_is_seeded():
    scores = [0.0, 0.2, 0.4, 0.6, 1.0]
    lo, hi = bootstrap_interval(scores)
    assert lo < sum(scores) / 5 < hi and lo >= 0.0 and hi <= 1.0
    assert (lo, hi) == bootstrap_interval(scores)
    assert bootstrap_interval([0.3, 0.3, 0.3]) == (pytest.approx(0.3), pytest.approx(0.3))
    assert bootstrap_interval([0.5]) == (0.5, 0.5)


def test_rows_group_by_method_and_value_in_numeric_order():
    report = build_report(outcomes(), "m")
    assert [(r["method"], r["value"]) for r in report.rows] == [
        ("gcreinsl-rvs", 0.7),
        ("gcreinsl-rvs", 0.9),
        ("gcreinsl-rvs", 0.99),
        ("rvs", None),
    ]
    row = report.rows[0]
    assert row["seeds"] == 5 and row["seed_list"] == [0, 1, 2, 3, 4]
    assert row["success_mean"] == pytest.approx(0.2 + 0.07)
    assert report.reference == "rvs" and report.best_value() == 0.99


def test_metric_names_are_valid_mlflow_names():
    names = build_report(outcomes(), "m").metrics()
    assert "report/gcreinsl-rvs/m_0.9/success_mean" in names
    assert "report/rvs/success_ci_low" in names
    assert all(re.fullmatch(r"[A-Za-z0-9_\-.:/ ]+", n) for n in names)


def test_write_produces_figure_and_tables(tmp_path):
    paths = build_report(outcomes(), "m").write(tmp_path)
    assert paths["figure"].read_bytes()[:4] == b"\x89PNG"
    table = pq.read_table(paths["parquet"]).to_pylist()
    assert [r["value"] for r in table] == ["0.7", "0.9", "0.99", None]
    md = paths["markdown"].read_text()
    assert md.startswith("| method | m |") and "| rvs | — | 5 |" in md
    assert sorted(p.name for p in tmp_path.iterdir()) == [
        "ablation.md",
        "ablation.parquet",
        "ablation.png",
    ]


def test_categorical_values_keep_the_sweeps_order():
    outs = [TrialOutcome("umaze", m, 0, 0.5) for m in ("rvs", "rvs+tgda", "gcreinsl-rvs")]
    assert [r["value"] for r in build_report(outs, "method").rows] == [
        "rvs",
        "rvs+tgda",
        "gcreinsl-rvs",
    ]
