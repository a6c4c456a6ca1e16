import math
import re

import pyarrow.parquet as pq
import pytest
from scipy import stats

from sweeps.ablation_report import TrialOutcome, build_report
from sweeps.stats import t_interval


def outcomes():
    out = [
        TrialOutcome("gcreinsl-rvs", m, s, 0.1 * s + m / 10)
        for m in (0.9, 0.7, 0.99)
        for s in range(5)
    ]
    out += [TrialOutcome("rvs", None, s, 0.2) for s in range(5)]
    return out


def test_five_seed_interval_is_the_student_t_interval():
    scores = [0.1, 0.2, 0.4, 0.5, 0.3]
    lo, hi = t_interval(scores)
    # scipy's own t-interval of the mean, and its half-width from the t quantile with 4 dof
    ref = stats.t.interval(0.95, 4, loc=0.3, scale=stats.sem(scores))
    assert (lo, hi) == (pytest.approx(ref[0]), pytest.approx(ref[1]))
    assert hi - lo == pytest.approx(2 * 2.7764451 * stats.sem(scores))
    # wider than the sample's own range allows a percentile bootstrap to be
    assert lo < 0.16 and hi > 0.44
    assert t_interval([0.0, 0.0, 0.1, 0.0, 0.0])[0] == 0.0  # clipped to [0, 1]
    assert t_interval([0.3, 0.3, 0.3]) == (pytest.approx(0.3), pytest.approx(0.3))
    # paired differences keep their negative side
    diffs = [-0.1, 0.0, -0.2]
    ref = stats.t.interval(0.95, 2, loc=-0.1, scale=stats.sem(diffs))
    assert t_interval(diffs, bounds=(-1.0, 1.0)) == (pytest.approx(ref[0]), pytest.approx(ref[1]))
    assert all(math.isnan(x) for x in t_interval([0.5]))  # one seed: no interval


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
    # a comparison of methods: the series is the dataset
    methods = [TrialOutcome("pointmaze-umaze", m, s, 0.5) for m in ("rvs", "x") for s in (0, 1)]
    assert build_report(methods, "method").markdown().startswith("| dataset | method |")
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


def test_runs_with_curves_get_a_learning_curve_figure(tmp_path):
    curve = lambda s: ((100, 1.0), (1000, 0.5 - 0.1 * s), (10000, 0.1 * s))  # noqa: E731
    outs = [TrialOutcome("gcreinsl-rvs", m, s, 0.1 * s, 10000, curve(s))
            for m in (0.9, 0.99) for s in range(3)]  # fmt: skip
    outs += [TrialOutcome("rvs", None, s, 0.0, 10000, curve(0)) for s in range(3)]
    report = build_report(outs, "m")
    assert report.curves[("gcreinsl-rvs", 0.9)] == [(s, curve(s)) for s in range(3)]
    paths = report.write(tmp_path)
    assert paths["curves"].read_bytes()[:4] == b"\x89PNG"
    fig = report.curves_figure()
    assert [ax.get_title() for ax in fig.axes] == ["gcreinsl-rvs", "rvs"]
    means = fig.axes[0].lines[0].get_ydata()  # the 0.9 mean over seeds, per evaluation
    assert list(means) == pytest.approx([1.0, 0.4, 0.1])
    assert "curves" not in build_report(outcomes(), "m").write(tmp_path / "none")


def test_the_markdown_has_mean_curves_and_per_pair_finals():
    curve = lambda s: ((100, 1.0), (1000, 0.5 - 0.1 * s), (10000, 0.1 * s))  # noqa: E731
    pairs = lambda s: (("a-to-b", 0.2 * s), ("c-to-d", 1.0))  # noqa: E731
    outs = [TrialOutcome("gcreinsl-rvs", 0.9, s, 0.1 * s, 10000, curve(s), pairs(s))
            for s in range(3)]  # fmt: skip
    outs.append(TrialOutcome("rvs", None, 0, 0.0, 10000, ((100, 0.5), (20000, 0.0)), ()))
    text = build_report(outs, "m").markdown()
    # one seed has no spread: no interval and no std, rather than a std of 0
    assert "| rvs | — | 1 | 0.000 | — | — | 0: 0.00 |" in text
    assert "clipped to [0, 1]" in text
    # one curve table per evaluation schedule, the mean over seeds at each evaluation
    assert "| method | m | 100 | 1000 | 10000 |\n|---|---|---|---|---|\n" in text
    assert "| gcreinsl-rvs | 0.9 | 1.00 | 0.40 | 0.10 |" in text
    assert "| method | m | 100 | 20000 |" in text and "| rvs | — | 0.50 | 0.00 |" in text
    # the per-pair finals of the runs that have them
    assert "| method | m | seeds | a-to-b | c-to-d |" in text
    assert "| gcreinsl-rvs | 0.9 | 3 | 0.20 | 1.00 |" in text
    assert text.split("Final success per test pair")[1].count("| rvs |") == 0


def test_the_short_markdown_is_the_main_table_alone():
    curve = ((100, 1.0), (1000, 0.5))
    outs = [TrialOutcome("gcreinsl-rvs", 0.9, s, 0.5, 1000, curve, (("a-to-b", 1.0),))
            for s in range(2)]  # fmt: skip
    report = build_report(outs, "m")
    short, full = report.markdown(tables=False), report.markdown()
    assert full.startswith(short.rstrip("\n")) and "per test pair" in full
    assert "Success against updates" not in short and "per test pair" not in short
