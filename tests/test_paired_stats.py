"""The paired statistics of the report: t-test, Holm's correction, pairing by seed."""

import json
import math

import numpy as np
import pytest
from scipy.stats import ttest_rel

from sweeps.ablation_report import TrialOutcome, build_report
from sweeps.stats import holm, paired_t_p


def test_paired_t_p_is_scipys_paired_t_test():
    a = np.array([0.80, 0.75, 0.90, 0.60, 0.85])
    b = np.array([0.40, 0.55, 0.45, 0.50, 0.30])
    assert paired_t_p(list(a - b)) == pytest.approx(ttest_rel(a, b).pvalue, rel=1e-12)


def test_paired_t_p_edge_cases():
    assert math.isnan(paired_t_p([0.3]))  # one pair: no test
    assert math.isnan(paired_t_p([0.0, 0.0, 0.0]))  # no spread: no test, whatever the mean
    assert math.isnan(paired_t_p([-0.95, -0.95]))  # not p = 0 from two equal differences


def test_holm_on_a_known_family():
    # sorted 0.01, 0.03, 0.04 of m = 3: 3 * 0.01, max(0.03, 2 * 0.03), max(0.06, 1 * 0.04)
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    assert holm([0.5, 0.9]) == pytest.approx([1.0, 1.0])  # capped at 1
    out = holm([0.02, math.nan, 0.04])  # NaN is not in the family (m = 2)
    assert out[0] == pytest.approx(0.04) and math.isnan(out[1]) and out[2] == pytest.approx(0.04)


def _outcome(arm: str, seed: int, success: float) -> TrialOutcome:
    return TrialOutcome("pointmaze-umaze", arm, seed, success, steps=18000)


def test_pair_against_pairs_by_seed_within_a_series(tmp_path):
    base = {10: 0.8, 11: 0.7, 12: 0.9}
    arm = {10: 0.5, 11: 0.6, 12: 0.4, 13: 0.3}  # seed 13 has no partner: not paired
    flat = {10: 0.8, 11: 0.7}
    outcomes = [_outcome("gcreinsl-rvs", s, x) for s, x in base.items()]
    outcomes += [_outcome("rvs+tgda", s, x) for s, x in arm.items()]
    outcomes += [_outcome("flag", s, x) for s, x in flat.items()]
    report = build_report(outcomes, "method")
    rows = {r["value"]: r for r in report.pair_against("gcreinsl-rvs")}
    assert set(rows) == {"rvs+tgda", "flag"}
    tgda = rows["rvs+tgda"]
    assert tgda["seeds"] == [10, 11, 12]
    assert tgda["differences"] == pytest.approx([-0.3, -0.1, -0.5])
    assert tgda["mean_difference"] == pytest.approx(-0.3)
    assert tgda["p"] == pytest.approx(ttest_rel([0.5, 0.6, 0.4], [0.8, 0.7, 0.9]).pvalue)
    assert tgda["ci_low"] == pytest.approx(-0.3 - 4.302653 * 0.2 / math.sqrt(3), abs=1e-5)
    assert tgda["ci_high"] == pytest.approx(-0.3 + 4.302653 * 0.2 / math.sqrt(3), abs=1e-5)
    assert rows["flag"]["mean_difference"] == 0.0 and math.isnan(rows["flag"]["p"])
    assert tgda["p_holm"] == pytest.approx(tgda["p"])  # the flag's untested row is not counted
    text = report.markdown()
    assert "Paired against gcreinsl-rvs" in text and "| rvs+tgda | 3 | -0.300 |" in text.replace(
        "pointmaze-umaze | ", ""
    )
    paths = report.write(tmp_path)
    saved = json.loads(paths["paired"].read_text())["paired"]
    assert {r["value"] for r in saved} == {"rvs+tgda", "flag"}


def test_pair_against_an_unknown_value_names_the_values():
    report = build_report([_outcome("rvs", 0, 0.1)], "method")
    with pytest.raises(ValueError, match=r"no row of value 'gcreinsl-rvs'.*'rvs'"):
        report.pair_against("gcreinsl-rvs")
