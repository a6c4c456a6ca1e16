"""docs/reproduction.md's number tables are generated from the committed records
(`python -m sweeps.paper`): the committed page must be what the records give, and the block
rewriting must fail loudly on a malformed page. No Ray, no training: reading JSON only."""

import pytest

from sweeps import paper
from sweeps.paper import PageError, rewrite


def test_committed_page_agrees_with_the_records():
    new, stale, missing = paper.build()
    assert not missing, f"blocks of sweeps.paper.BLOCKS not on the page: {missing}"
    assert not stale, (
        f"docs/reproduction.md differs from the records in {stale}: run python -m sweeps.paper"
    )
    assert new == paper.PAGE.read_text()


def test_check_mode_exits_1_naming_a_stale_block(tmp_path, capsys):
    page = tmp_path / "page.md"
    text = paper.PAGE.read_text()
    start = text.index("<!-- paper:umaze-finals -->") + len("<!-- paper:umaze-finals -->")
    page.write_text(
        text[:start] + "\n| stale |\n" + text[text.index("<!-- /paper:umaze-finals -->") :]
    )
    assert paper.main(["--page", str(page), "--check"]) == 1
    assert "umaze-finals" in capsys.readouterr().err
    assert paper.main(["--page", str(page)]) == 0  # rewrites it
    assert page.read_text() == text
    assert paper.main(["--page", str(page), "--check"]) == 0


def _render(name: str) -> str:
    return {"a": "\nA\n", "b": "B"}[name]


def test_rewrite_replaces_only_the_blocks_and_is_idempotent():
    head = "head\n<!-- paper:a -->\n"
    text = head + "old\n<!-- /paper:a -->\nprose <!-- paper:b -->x<!-- /paper:b -->.\n"
    new, stale = rewrite(text, _render)
    assert new == head + "A\n<!-- /paper:a -->\nprose <!-- paper:b -->B<!-- /paper:b -->.\n"
    assert stale == ["a", "b"]
    again, stale = rewrite(new, _render)
    assert again == new and stale == []


def test_a_missing_end_marker_is_one_error_naming_the_block():
    with pytest.raises(PageError, match=r"^block a: no end marker <!-- /paper:a --> after line 2$"):
        rewrite("x\n<!-- paper:a -->\nold\n<!-- paper:b -->B<!-- /paper:b -->\n", _render)
    with pytest.raises(PageError, match="block a: no end marker"):
        rewrite("<!-- paper:a -->\nold\n", _render)


def test_an_unknown_block_is_one_error_naming_it():
    with pytest.raises(PageError, match=r"^unknown block zzz on line 1$"):
        rewrite("<!-- paper:zzz -->\n<!-- /paper:zzz -->\n", _render)


def test_a_stray_end_marker_and_a_repeated_block_are_errors():
    with pytest.raises(PageError, match="block a: end marker on line 1 without a start marker"):
        rewrite("<!-- /paper:a -->\n", _render)
    with pytest.raises(PageError, match="block b: on the page twice"):
        rewrite("<!-- paper:b --><!-- /paper:b --> <!-- paper:b --><!-- /paper:b -->", _render)


def test_main_reports_a_malformed_page_in_one_line(tmp_path, capsys):
    page = tmp_path / "page.md"
    page.write_text("<!-- paper:claims -->\n")
    assert paper.main(["--page", str(page), "--check"]) == 2
    err = capsys.readouterr().err
    assert err == "paper: error: block claims: no end marker <!-- /paper:claims --> after line 1\n"


def test_intervals_are_rounded_once_from_the_full_bounds():
    # the umaze rvs+tgda lower bound is 0.11485: 0.11, not 0.115 rounded again to 0.12
    row = paper.row(paper.report("umaze"), "rvs+tgda")
    assert 0.114 < row["success_ci_low"] < 0.115
    assert paper.interval(row["success_ci_low"], row["success_ci_high"]) == "[0.11, 0.69]"
    assert paper.num(-0.001) == "0.00" and paper.num(-0.62) == "−0.62"


def test_figures_write_one_png_per_paper_figure(tmp_path):
    paths = paper.figures(tmp_path)
    assert sorted(p.name for p in paths) == sorted(f"{n}.png" for n in paper.FIGURES)
    assert all(p.stat().st_size > 1000 for p in paths)


def test_the_controls_table_groups_by_maze_with_the_reference_arm_first():
    from sweeps.paper.render import controls

    rows = [line.split(" | ") for line in controls("controls").splitlines()[2:]]
    rows = [r for r in rows if len(r) > 2 and r[0].startswith("| ")]
    mazes = [r[0].removeprefix("| ") for r in rows]
    assert mazes == sorted(mazes, key=["umaze", "medium", "large"].index), mazes
    for maze in dict.fromkeys(mazes):
        first = next(r for r in rows if r[0] == f"| {maze}")
        assert first[1] == "**gcreinsl-rvs**", (maze, first)


def test_claims_quote_paired_differences_and_holm_from_the_report():
    rep = paper.report("controls")
    p = next(x for x in rep.paired if x["value"] == "goal-table-flag" and "umaze" in x["series"])
    text = paper.fill("{controls:pointmaze-umaze/goal-table-flag:paired}")
    want = paper.num(p["mean_difference"], sign=True) + " "
    want += paper.interval(p["ci_low"], p["ci_high"], sign=True)
    assert text == want + f", Holm {paper.num(p['p_holm'], 3)}"
    assert paper.fill("{controls:pointmaze-umaze/goal-table-flag:diff}") == want
    with pytest.raises(KeyError, match="no paired comparison"):  # the reference arm itself
        paper.fill("{controls:pointmaze-umaze/gcreinsl-rvs:paired}")


def test_claims_count_the_signs_of_the_paired_differences():
    assert paper.signs([-0.1, 0.2, -0.05]) == "lower at 2 of 3 seeds, higher at 1"
    assert paper.signs([0.0, 0.1]) == "lower at 0 of 2 seeds, higher at 1, level at 1"
    rep = paper.report("controls")
    p = next(x for x in rep.paired if x["value"] == "goal-table-no-q" and "medium" in x["series"])
    lower = sum(x < 0 for x in p["differences"])
    text = paper.fill("{controls:pointmaze-medium/goal-table-no-q:signs}")
    assert text.startswith(f"lower at {lower} of {len(p['differences'])} seeds")
