"""What the page holds: the claims table (`CLAIMS`, numbers as {report:key:field}) and
`BLOCKS`, every generated block with the renderer and the records it reads."""

from __future__ import annotations

import re
from collections.abc import Callable
from dataclasses import dataclass, field

from sweeps.paper.render import (
    controls,
    curves,
    decoder_scale,
    finals,
    interval,
    label_range,
    label_sets,
    long_finals,
    num,
    per_pair,
    probe_antmaze,
    probe_medium,
    probe_umaze,
    round1_curves,
    round2,
    selection_validation,
    table,
)
from sweeps.paper.sources import REPORTS, SELECTION_RECORDS, paired, report, row, score

# --- the claims table ---------------------------------------------------------------------

FIELD = re.compile(r"\{(\w+):([^:{}]+):(\w+)\}")


def fill(template: str) -> str:
    """Replace {report:key:field} by that number of the report's row `key`: mean, ci,
    mci (mean and interval), seeds (the per-seed finals), range (lowest–highest seed),
    n (the seeds), s<N> (seed N's final); in a paired report, diff (the paired difference
    against the reference arm with its 95 % t-interval), paired (diff and Holm's p) and
    signs (at how many of the paired seeds the arm is lower, higher, level)."""

    def one(match: re.Match) -> str:
        name, key, what = match.groups()
        r = row(report(name), key)
        if what in ("diff", "paired", "signs"):
            p = paired(report(name), r)
            if p is None:
                raise KeyError(f"no paired comparison for {key!r} in {name!r}")
            if what == "signs":
                return signs(p["differences"])
            text = f"{num(p['mean_difference'], sign=True)} "
            text += interval(p["ci_low"], p["ci_high"], sign=True)
            return text + (f", Holm {num(p['p_holm'], 3)}" if what == "paired" else "")
        if what == "mean":
            return num(r["success_mean"])
        if what == "ci":
            return interval(r["success_ci_low"], r["success_ci_high"])
        if what == "mci":
            return f"{num(r['success_mean'])} {interval(r['success_ci_low'], r['success_ci_high'])}"
        if what == "seeds":
            return ", ".join(num(x) for x in r["scores"])
        if what == "range":
            return f"{num(min(r['scores']))}–{num(max(r['scores']))}"
        if what == "n":
            return str(r["seeds"])
        if what.startswith("s") and what[1:].isdigit():
            return num(score(report(name), key, int(what[1:])))
        raise KeyError(f"unknown field {what!r} in {match.group(0)}")

    return FIELD.sub(one, template)


def signs(differences: list[float]) -> str:
    """The signs of an arm's paired differences: "lower at 2 of 3 seeds, higher at 1"."""
    lower = sum(x < 0 for x in differences)
    higher = sum(x > 0 for x in differences)
    text = f"lower at {lower} of {len(differences)} seeds, higher at {higher}"
    level = len(differences) - lower - higher
    return text + (f", level at {level}" if level else "")


# claim -> (our measurement, with {report:key:field} numbers; the verdict, hand-written)
CLAIMS: dict[str, tuple[str, str]] = {
    (
        "the gain is Q-maximisation, not the learning rate or the fixed goal table "
        "(*Where the gain comes from*)"
    ): (
        "umaze, per-seed finals (seeds 10–14; the table in *Where the gain "
        "comes from* has the paired differences and Holm's p): gcreinsl-rvs "
        "{controls:pointmaze-umaze/gcreinsl-rvs:seeds}; same goal table with no Q "
        "{controls:pointmaze-umaze/goal-table-no-q:seeds}, with a hindsight/augmented flag "
        "for Q {controls:pointmaze-umaze/goal-table-flag:seeds}; GCReinSL at lr 10⁻³ "
        "{controls:pointmaze-umaze/gcreinsl-rvs@lr1e-3:seeds}; the paper's density labels "
        "and raw Q {controls:pointmaze-umaze/gcreinsl-rvs-paper:seeds}; rvs+tgda "
        "{controls:pointmaze-umaze/rvs+tgda:seeds} at lr 10⁻³ and "
        "{controls:pointmaze-umaze/rvs+tgda@lr2e-4:seeds} at GCReinSL's 2·10⁻⁴; rvs+sgda "
        "{controls:pointmaze-umaze/rvs+sgda:seeds} and "
        "{controls:pointmaze-umaze/rvs+sgda@lr2e-4:seeds}",
        "**does not hold on umaze** (five seeds of every arm): a binary hindsight/augmented "
        "flag in Q's place matches GCReinSL "
        "({controls:pointmaze-umaze/goal-table-flag:paired}), so the gain is not "
        "Q-maximisation; it needs the labelled goal table read with that indicator (a "
        "constant in Q's place: {controls:pointmaze-umaze/goal-table-no-q:paired}). The "
        "learning rate explains neither side: GCReinSL at 10⁻³ is level with it "
        "({controls:pointmaze-umaze/gcreinsl-rvs@lr1e-3:paired}), the lr-matched baselines "
        "far below ({controls:pointmaze-umaze/rvs+tgda@lr2e-4:paired}; "
        "{controls:pointmaze-umaze/rvs+sgda@lr2e-4:paired}); the paper's density labels with "
        "raw Q are level with the default ({controls:pointmaze-umaze/gcreinsl-rvs-paper:paired}). "
        "**Medium: no verdict** ({controls:pointmaze-medium/gcreinsl-rvs:n} seeds of four "
        "GCReinSL arms, {controls:pointmaze-medium/gcreinsl-rvs-paper:n} of the paper-form arm "
        "and {controls:pointmaze-medium/rvs:n} of rvs: the flag arm "
        "{controls:pointmaze-medium/goal-table-flag:diff} against GCReinSL "
        "({controls:pointmaze-medium/goal-table-flag:signs}); a constant in Q's place "
        "{controls:pointmaze-medium/goal-table-no-q:diff} "
        "({controls:pointmaze-medium/goal-table-no-q:signs}))",
    ),
    "Fig. 4: GCReinSL-RvS ≥ RvS, RvS+SGDA, RvS+TGDA on every pointmaze dataset": (
        "**umaze, 5 seeds, 18k updates, 100 final episodes per seed:** gcreinsl-rvs "
        "{umaze:gcreinsl-rvs:mci} against rvs {umaze:rvs:mci}, rvs+sgda {umaze:rvs+sgda:mci}, "
        "rvs+tgda {umaze:rvs+tgda:mci} (mean, 95 % t-interval). **medium, 5 seeds, 30k "
        "updates, 102 final episodes per seed:** gcreinsl-rvs {medium:gcreinsl-rvs:mci} "
        "against rvs {medium:rvs:mci}, rvs+sgda {medium:rvs+sgda:mci}, rvs+tgda "
        "{medium:rvs+tgda:mci}",
        "**holds on umaze** (above every baseline's mean; above rvs+tgda on 4 of 5 seeds, the "
        "intervals overlap with it); **holds on medium in the mean and per seed against RvS** "
        "(above every baseline's mean; above rvs and rvs+sgda on every seed, above rvs+tgda on "
        "4 of 5; the interval overlaps rvs's by 0.06 and rvs+tgda's; the margin over RvS is ≈ "
        "0.2, not Fig. 4's, and it solves other pairs than RvS, below)",
    ),
    "§5.2: the gain comes from sampling unseen (state, goal) combinations": (
        "seed 100, umaze: without cross-trajectory goals GCReinSL scores 0 on the test pairs "
        "under every Q conditioning while it reaches the goals its data demonstrates (1.0); "
        "with labelled SGDA/TGDA it scores 0.06–0.85 (below)",
        "holds (as a necessary condition)",
    ),
    "Fig. 6 right: success rises with m on medium": (
        "3 seeds, 30k updates, 102 final episodes per seed: m 0.7 {m:0.7:mci}, 0.9 "
        "{m:0.9:mci}, 0.99 {m:0.99:mci}, 0.999 {m:0.999:mci}; rvs {m:rvs:mci}",
        "partly: the means rise with m, by 0.03 in all, inside every interval (the seeds spread "
        "{m:0.7:range} at one m); every m is above RvS in the mean, none at 95 %",
    ),
    "Table 2: m = 0.9 for RvS on umaze, 0.99 on medium": (
        "umaze, 5 seeds: m 0.9 (Table 2) {umaze:gcreinsl-rvs:mci}, m 0.99 "
        "{umaze:gcreinsl-rvs_m0.99:mci}; seed 100: m 0.9 → {round1:gcreinsl-rvs+tgda:mean}, "
        "0.99 → {round2:pointmaze-umaze/tgda_m0.99:mean}, 0.999 → "
        "{round2:pointmaze-umaze/tgda_m0.999:mean}. medium, 3 seeds: m 0.99 {m:0.99:mci}, "
        "within 0.01 of the best mean, the narrowest interval",
        "partly: on medium 0.99 is not contradicted (no m is better); on umaze 0.99 is at least "
        "as good as Table 2's 0.9 (higher on 3 of 5 seeds, equal on 2), within the intervals",
    ),
    "Fig. 5: GCReinSL improves RvS on antmaze (and is below TGDA on medium)": (
        "**antmaze-umaze (the previous walker's data), 3 seeds, 60k updates, 100 final "
        "episodes per seed:** gcreinsl-rvs {fig5:gcreinsl-rvs:mci} against rvs {fig5:rvs:mci} "
        "and rvs+tgda {fig5:rvs+tgda:mci}. **On the shipped walker's data, 3 seeds (fp32):** "
        "gcreinsl-rvs {fig5c:gcreinsl-rvs:mci} ({fig5c:gcreinsl-rvs:seeds}) against rvs "
        "{fig5c:rvs:mci} ({fig5c:rvs:seeds}) and rvs+tgda {fig5c:rvs+tgda:mci} "
        "({fig5c:rvs+tgda:seeds})",
        "**partly:** on the previous data above RvS on every seed, as Fig. 5 says; on the "
        "shipped walker's data above RvS on seeds 0 and 1 and below it on seed 2 "
        "({fig5c:gcreinsl-rvs:s2} against {fig5c:rvs:s2}), means {fig5c:gcreinsl-rvs:mean} "
        "against {fig5c:rvs:mean}: not clearly reproduced. **Below or level with RvS + TGDA on "
        "every seed of both datasets** ({fig5:gcreinsl-rvs:s0} / {fig5:gcreinsl-rvs:s1} / "
        "{fig5:gcreinsl-rvs:s2} against {fig5:rvs+tgda:s0} / {fig5:rvs+tgda:s1} / "
        "{fig5:rvs+tgda:s2}; {fig5c:gcreinsl-rvs:s0} / {fig5c:gcreinsl-rvs:s1} / "
        "{fig5c:gcreinsl-rvs:s2} against {fig5c:rvs+tgda:s0} / {fig5c:rvs+tgda:s1} / "
        "{fig5c:rvs+tgda:s2}), which Fig. 5 reports for medium, not umaze. All three are far "
        "below the oracle (0.95). Medium and large not run",
    ),
    "reference baselines: RvS/DT fail to stitch, TGDA helps": (
        "umaze, 5 seeds: rvs {umaze:rvs:mean} at the end (1.00 at 100–178 updates on 4 of 5 "
        "seeds, then lost), TGDA {umaze:rvs+tgda:mean}, SGDA {umaze:rvs+sgda:mean}; medium, 5 "
        "seeds: rvs {medium:rvs:mean}, rvs+TGDA {medium:rvs+tgda:mean}, rvs+SGDA "
        "{medium:rvs+sgda:mean} final. At 2·10⁵ updates (seed 0): umaze rvs "
        "{long:pointmaze-umaze/rvs:mean}, rvs+SGDA {long:pointmaze-umaze/rvs+sgda:mean}, "
        "rvs+TGDA {long:pointmaze-umaze/rvs+tgda:mean}; medium rvs "
        "{long:pointmaze-medium/rvs:mean}, rvs+SGDA {long:pointmaze-medium/rvs+sgda:mean}, "
        "rvs+TGDA {long:pointmaze-medium/rvs+tgda:mean}",
        "holds on umaze; **does not hold on medium at 5 seeds**: TGDA is not above plain RvS "
        "({medium:rvs+tgda:mean} against {medium:rvs:mean}, above it on seed 0 only), SGDA is "
        "below it. Training 7–11× longer raises one baseline's final on its seed, umaze SGDA "
        "({umaze:rvs+sgda:s0} → {long:pointmaze-umaze/rvs+sgda:mean}, below GCReinSL's "
        "{umaze:gcreinsl-rvs:mean} mean), and no other (umaze TGDA falls to "
        "{long:pointmaze-umaze/rvs+tgda:mean}), so the rows are not undertrained except perhaps "
        "that one; DT was not run at a reference length",
    ),
    # experiments not run: their cost on 2 CPUs here (`--dry-run` of the command, 2026-12-22)
    "Table 1: GCReinSL-DT above DT and Reinformer on D4RL antmaze-v2, by far on medium and large": (
        "not run. The platform has it: the six datasets collect by D4RL's protocol, D4RL and "
        "Minari files load, DT and Reinformer are configs of the DT code "
        "(`python sweeps/table1.py`, *Table 1* below)",
        "**not run**: 90 trials, about 153 h here (281 training CPU-h); one seed of each "
        "method on umaze, medium-play and large-play about 20 h, umaze alone 5.4 h",
    ),
    "Fig. 4 on pointmaze-large (RvS panel)": (
        "not run (`python sweeps/reproduce.py --datasets pointmaze-large`)",
        "**not run**: 20 trials, about 6.0 h here",
    ),
    "Fig. 4, DT panel (dt, dt+sgda, dt+tgda, gcreinsl-dt)": (
        "not run on any maze (`python sweeps/figures.py fig4-dt`)",
        "**not run**: 60 trials, about 178 h here; DT-family updates are the cost",
    ),
    "Fig. 5 on antmaze-medium and antmaze-large": (
        "not run (`python sweeps/figures.py fig5 --datasets antmaze-medium antmaze-large`)",
        "**not run**: both panels 80 trials, about 358 h here; the RvS panel's rvs, "
        "rvs+tgda and gcreinsl-rvs on medium at 3 seeds about 5.8 h",
    ),
    "Fig. 6 left: success rises with the importance samples L on pointmaze-large": (
        "not run (`python sweeps/figures.py fig6-l`)",
        "**not run**: 25 trials, about 12.6 h here (3 seeds: 7.7 h; one VAE per seed for every L)",
    ),
    "Appendix D.2: K = 10 or 20 best on the stitching data, K = 2-3 on D4RL": (
        "not run (`python sweeps/figures.py k-ablation`)",
        "**not run**: 25 trials, about 132 h here",
    ),
}


def claims() -> str:
    rows = [[claim, fill(ours), fill(verdict)] for claim, (ours, verdict) in CLAIMS.items()]
    return table(["claim (paper)", "our measurement", "verdict"], rows)


# --- the manifest -------------------------------------------------------------------------

RVS4 = {"rvs": "rvs", "rvs+sgda": "rvs + SGDA", "rvs+tgda": "rvs + TGDA"}
ANT = {"rvs": "rvs", "rvs+tgda": "rvs + TGDA"}
M_ROWS = {"0.7": "0.7", "0.9": "0.9", "0.99": "0.99", "0.999": "0.999", "rvs": "rvs"}
LONG = {
    f"pointmaze-{d}/{k}": v for d in ("umaze", "medium") for k, v in RVS4.items()
}  # dataset/method -> label
MEDIUM_PROBES = tuple(f"medium-s{i}-gcreinsl-rvs-reported-final" for i in range(5))


@dataclass(frozen=True)
class Block:
    """One generated block of the page: `render()` is its text; `inline` blocks sit inside
    a sentence (no blank lines around them)."""

    render: Callable[[], str]
    records: tuple[str, ...] = field(default=())  # for the docs: which records it reads
    inline: bool = False


def _block(fn: Callable[..., str], *args, records=(), inline=False, bold=(), **kwargs) -> Block:
    """A block of `fn(*args, **kwargs)`; `bold`: (row label, column) cells to set in bold."""
    return Block(lambda: _bolden(fn(*args, **kwargs), bold), tuple(records), inline)


def _bolden(text: str, cells: tuple[tuple[str, int], ...]) -> str:
    lines = text.split("\n")
    for label, column in cells:
        at = [i for i, line in enumerate(lines) if line.startswith(f"| {label} |")]
        if len(at) != 1:
            raise ValueError(f"{len(at)} rows labelled {label!r} to set in bold")
        parts = lines[at[0]].split(" | ")
        parts[column] = f"**{parts[column]}**"
        lines[at[0]] = " | ".join(parts)
    return "\n".join(lines)


def _reports(*names: str) -> tuple[str, ...]:
    return tuple(p for n in names for p in REPORTS[n].records + REPORTS[n].borrow)


BLOCKS: dict[str, Block] = {
    "claims": Block(claims, _reports(*REPORTS)),
    "controls": _block(controls, "controls", records=_reports("controls")),
    "controls-labels": _block(
        label_sets,
        "controls_umaze_seed12_labels.json",
        inline=True,
        records=("controls_umaze_seed12_labels.json",),
    ),
    "umaze-finals": _block(
        finals,
        "umaze",
        records=_reports("umaze"),
        bold_mean=("gcreinsl-rvs",),
        labels={
            **RVS4,
            "gcreinsl-rvs": "**gcreinsl-rvs** (labelled TGDA, clamped Q, m 0.9)",
            "gcreinsl-rvs_m0.99": "gcreinsl-rvs, m 0.99",
        },
    ),
    "umaze-curves": _block(
        curves,
        "umaze",
        records=_reports("umaze"),
        labels={
            **RVS4,
            "gcreinsl-rvs": "gcreinsl-rvs",
            "gcreinsl-rvs_m0.99": "gcreinsl-rvs, m 0.99",
        },
    ),
    "medium-finals": _block(
        finals,
        "medium",
        records=_reports("medium"),
        bold_mean=("gcreinsl-rvs",),
        labels={**RVS4, "gcreinsl-rvs": "**gcreinsl-rvs** (labelled TGDA, clamped Q, m 0.99)"},
    ),
    "medium-curves": _block(
        curves,
        "medium",
        records=_reports("medium"),
        labels={**RVS4, "gcreinsl-rvs": "gcreinsl-rvs"},
    ),
    "medium-pairs": _block(
        per_pair,
        "medium",
        records=_reports("medium"),
        labels={**RVS4, "gcreinsl-rvs": "gcreinsl-rvs"},
    ),
    "long-finals": _block(
        long_finals,
        "long",
        LONG,
        {"pointmaze-umaze": "umaze", "pointmaze-medium": "medium"},
        records=_reports("long", "umaze", "medium"),
    ),
    "long-curves": _block(curves, "long", LONG, dataset=True, records=_reports("long")),
    "probe-medium": _block(probe_medium, MEDIUM_PROBES, records=("inference_probe.json",)),
    "probe-medium-range": _block(
        label_range, MEDIUM_PROBES, records=("inference_probe.json",), inline=True
    ),
    "m-finals": _block(
        finals, "m", {**M_ROWS, "0.99": "0.99 (Table 2's)"}, head="m", records=_reports("m")
    ),
    "m-curves": _block(curves, "m", M_ROWS, head="m", records=_reports("m")),
    "m-pairs": _block(per_pair, "m", M_ROWS, head="m", records=_reports("m")),
    "probe-umaze-s100": _block(
        probe_umaze,
        records=("inference_probe.json",),
        bold=(("gcreinsl-rvs + labelled TGDA", 2),),
        labels={
            "umaze-s100-gcreinsl-rvs-final": "gcreinsl-rvs (no augmentation)",
            "umaze-s100-vae_goals_discounted-final": "gcreinsl-rvs, VAE goals discounted (γ 0.99)",
            "umaze-s100-gcreinsl-rvs+sgda-final": "gcreinsl-rvs + labelled SGDA",
            "umaze-s100-gcreinsl-rvs+tgda-final": "gcreinsl-rvs + labelled TGDA",
        },
    ),
    "round1-curves": _block(
        round1_curves,
        "selection_round1_umaze.json",
        records=("selection_round1_umaze.json",),
        labels={
            "rvs": "rvs",
            "gcreinsl-rvs": "gcreinsl-rvs",
            "vae_goals_discounted": "gcreinsl-rvs, discounted VAE goals",
            "gcreinsl-rvs+sgda": "gcreinsl-rvs + SGDA",
            "gcreinsl-rvs+tgda": "gcreinsl-rvs + TGDA",
            "q_clamp": "q_clamp (trained as gcreinsl-rvs)",
        },
    ),
    "round2": _block(
        round2,
        "selection_round2.json",
        records=("selection_round2.json", "inference_probe.json"),
        best=("pointmaze-umaze/rvs",),
        bold=(
            ("umaze | gcreinsl-rvs + TGDA, m 0.99", 4),
            ("medium | gcreinsl-rvs + SGDA, m 0.99", 2),
        ),
        labels={
            "pointmaze-umaze/rvs": ("rvs", None),
            "pointmaze-umaze/sgda_m0.99": (
                "gcreinsl-rvs + SGDA, m 0.99",
                "umaze-s100-sgda_m0.99-final",
            ),
            "pointmaze-umaze/tgda_m0.99": (
                "gcreinsl-rvs + TGDA, m 0.99",
                "umaze-s100-tgda_m0.99-final",
            ),
            "pointmaze-umaze/tgda_m0.999": (
                "gcreinsl-rvs + TGDA, m 0.999",
                "umaze-s100-tgda_m0.999-final",
            ),
            "pointmaze-medium/rvs": ("rvs", None),
            "pointmaze-medium/sgda_m0.99": (
                "gcreinsl-rvs + SGDA, m 0.99",
                "medium-s100-sgda_m0.99-final",
            ),
            "pointmaze-medium/tgda_m0.99": (
                "gcreinsl-rvs + TGDA, m 0.99",
                "medium-s100-tgda_m0.99-final",
            ),
        },
    ),
    "selection-validation": Block(selection_validation, SELECTION_RECORDS),
    "decoder-scale": _block(decoder_scale, records=("decoder_scale.json",), inline=True),
    "fig5c-finals": _block(
        finals,
        "fig5c",
        records=_reports("fig5c", "fig5"),
        bold_mean=("gcreinsl-rvs",),
        mean_head="mean, seeds 0–2",
        pairs=True,
        beside=("fig5", "previous walker's data, seeds 0–2 (mean)"),
        labels={**ANT, "gcreinsl-rvs": "**gcreinsl-rvs**"},
    ),
    "fig5c-curves": _block(
        curves, "fig5c", {**ANT, "gcreinsl-rvs": "gcreinsl-rvs"}, records=_reports("fig5c")
    ),
    "fig5-finals": _block(
        finals,
        "fig5",
        records=(*_reports("fig5"), "ant_walker_fast/oracle_test50_mean.json"),
        bold_mean=("gcreinsl-rvs",),
        pairs=True,
        oracle="ant_walker_fast/oracle_test50_mean.json",
        labels={**ANT, "gcreinsl-rvs": "**gcreinsl-rvs** (labelled TGDA, clamped Q, m 0.99)"},
    ),
    "fig5-curves": _block(
        curves, "fig5", {**ANT, "gcreinsl-rvs": "gcreinsl-rvs"}, records=_reports("fig5")
    ),
    "probe-antmaze": _block(
        probe_antmaze,
        records=("inference_probe.json",),
        bold=(("rvs", 2),),
        labels={
            "rvs": ("antmaze-umaze/rvs/seed0/final", "None"),
            "rvs + TGDA": ("antmaze-umaze/rvs+tgda/seed0/final", "None"),
            "gcreinsl-rvs, Q clamped (the default)": (
                "antmaze-umaze/gcreinsl-rvs/seed0/final",
                "clamp",
            ),
            "gcreinsl-rvs, raw Q": ("antmaze-umaze/gcreinsl-rvs/seed0/final", "raw"),
            "gcreinsl-rvs, max Q": ("antmaze-umaze/gcreinsl-rvs/seed0/final", "max"),
        },
    ),
}
