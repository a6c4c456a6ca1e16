"""`python -m sweeps.selection`: the default selection's rule, fixed before its runs, applied
to validation-pair records; test-pair runs and reported seeds cannot enter it."""

import json
import subprocess
import sys

import pytest

from sweeps.report import report_from_records
from sweeps.selection import MARGIN, decide, finals_table


def _run(dataset: str, variant: str, seed: int, success: float, pairs="validation") -> dict:
    params = {"algo": "gcreinsl-rvs", "seed": str(seed), "steps": "18000"}
    if pairs is not None:
        params["eval_pairs"] = pairs
    return {
        "name": f"{dataset}-{variant}-seed{seed}",
        "series": dataset,
        "value": variant,
        "reference": False,
        "status": "FINISHED",
        "reached_last_step": True,
        "stopped_early": False,
        "params": params,
        "final_success": success,
        "curve": [[100, 0.0], [18000, success]],
    }


CELLS = [(d, s) for d in ("pointmaze-umaze", "pointmaze-medium") for s in (100, 101)]


def _records(default: list[float], variants: dict[str, list[float]], cells=CELLS) -> list[dict]:
    runs = [_run(d, "gcreinsl-rvs", s, x) for (d, s), x in zip(cells, default, strict=True)]
    for name, finals in variants.items():
        runs += [_run(d, name, s, x) for (d, s), x in zip(cells, finals, strict=True)]
    runs += [_run(d, "rvs", s, 0.0) for d, s in cells]  # the reference: never a candidate
    return [{"sweep": "reproduce_variants", "swept": "method", "runs": runs, "_path": "r.json"}]


def test_the_rule_replaces_keeps_and_stays_provisional():
    base = [0.5, 0.4, 0.3, 0.2]
    records = _records(
        base,
        {
            "sgda": [0.7, 0.6, 0.5, 0.1],  # +0.125 mean, 3 of 4 higher: replaces
            "labels_density": [0.6, 0.5, 0.4, 0.3],  # +0.10 at every cell: on the margin
            "q_raw": [0.9, 0.9, 0.0, 0.0],  # +0.10 mean but 2 wins: kept
            "q_max": [0.55, 0.45, 0.35, 0.25],  # 4 wins but +0.05: kept
        },
    )
    got = {x.variant: x for x in decide(records)}
    assert set(got) == {"sgda", "labels_density", "q_raw", "q_max"}  # not rvs: a reference
    assert got["sgda"].verdict == "replaces the default" and got["sgda"].wins == 3
    assert got["sgda"].mean_difference == pytest.approx(0.125)
    assert got["labels_density"].mean_difference == pytest.approx(MARGIN)
    assert got["labels_density"].verdict == "replaces the default"
    assert got["q_raw"].verdict == "default kept" and got["q_raw"].wins == 2
    assert got["q_max"].verdict == "default kept"
    assert got["sgda"].differences == pytest.approx([0.2, -0.1, 0.2, 0.2])  # medium first

    one_cell = _records([0.2], {"sgda": [0.9]}, cells=[("pointmaze-umaze", 100)])
    (x,) = decide(one_cell)
    assert not x.complete and x.verdict == "provisional (1 of 4 cells): leads"


@pytest.mark.parametrize(
    ("seed", "pairs", "message"),
    [
        (100, "test", "scored on 'test'; the selection reads validation-pair runs only"),
        (100, None, "does not record its pairs"),
        (4, "validation", "has seed 4; the selection reads seeds >= 100 only"),
    ],
)
def test_test_pair_runs_and_reported_seeds_cannot_enter(seed, pairs, message):
    records = _records([0.5], {}, cells=[("pointmaze-umaze", 100)])
    records[0]["runs"].append(_run("pointmaze-umaze", "sgda", seed, 1.0, pairs=pairs))
    with pytest.raises(ValueError, match=message):
        decide(records)


def test_a_row_cannot_mix_test_and_validation_seeds():
    old = _run("pointmaze-umaze", "gcreinsl-rvs", 0, 0.5, pairs=None)  # an old record: test
    new = _run("pointmaze-umaze", "gcreinsl-rvs", 100, 0.5)
    with pytest.raises(ValueError, match="eval_pairs test in a but validation"):
        report_from_records(
            [{"swept": "method", "runs": [old], "_path": "a"},
             {"swept": "method", "runs": [new], "_path": "b"}]
        )  # fmt: skip


def test_the_cli_prints_the_table_and_names_a_bad_record(tmp_path):
    path = tmp_path / "selection.json"
    record = _records([0.5, 0.4, 0.3, 0.2], {"sgda": [0.7, 0.6, 0.5, 0.1]})[0]
    path.write_text(json.dumps(record))
    out = tmp_path / "decisions.json"
    cmd = [sys.executable, "-m", "sweeps.selection", "--records", str(path), "--json", str(out)]
    done = subprocess.run(cmd, capture_output=True, text=True, check=True)
    assert "| sgda | 4 |" in done.stdout and "replaces the default" in done.stdout
    assert json.loads(out.read_text())["decisions"][0]["verdict"] == "replaces the default"

    record["runs"][0]["params"]["eval_pairs"] = "test"
    path.write_text(json.dumps(record))
    bad = subprocess.run(cmd, capture_output=True, text=True)
    assert bad.returncode == 2
    assert bad.stderr.count("\n") == 1 and bad.stderr.startswith("selection: error: run ")


def test_the_page_table_shows_every_cell_and_the_verdicts():
    records = _records([0.5, 0.4, 0.3, 0.2], {"sgda": [0.7, 0.6, 0.5, 0.1]})
    lines = finals_table(records).splitlines()
    assert lines[0].startswith("| arm | umaze 100 | umaze 101 | medium 100 | medium 101 |")
    assert lines[2] == "| **gcreinsl-rvs** | 0.50 | 0.40 | 0.30 | 0.20 |  |  | the default |"
    sgda = "| sgda | 0.70 | 0.60 | 0.50 | 0.10 | +0.12 | 3 of 4 | replaces the default |"
    assert lines[3] == sgda
    assert lines[4].startswith("| rvs | 0.00 |") and "a reference" in lines[4]

    worse = _records([0.5], {"q_raw": [0.2]}, cells=[("pointmaze-umaze", 100)])
    row = finals_table(worse).splitlines()[3]
    assert row == "| q_raw | 0.20 | −0.30 | 0 of 1 | provisional (1 of 4 cells): does not lead |"

    alone = _records([0.5], {}, cells=[("pointmaze-umaze", 100)])
    alone[0]["runs"].append(_run("pointmaze-umaze", "sgda", 101, 0.9))  # no default at 101
    row = finals_table(alone).splitlines()[3]
    assert row == "| sgda | — | 0.90 | — | 0 of 0 | provisional (0 of 4 cells): does not lead |"

    elsewhere = _records([0.5], {}, cells=[("pointmaze-umaze", 100)])
    elsewhere[0]["runs"].append(_run("pointmaze-medium", "sgda", 100, 0.9))  # no default there
    row = finals_table(elsewhere).splitlines()[3]
    assert row == "| sgda | — | 0.90 |  |  | not paired: no gcreinsl-rvs run in its dataset |"
