"""One command per figure of the paper: its methods, datasets, seeds and steps, run by the
sweep script that owns them (so every option of that script, --dry-run and --preset smoke
included, works here too; options given after the figure's name override the figure's).

    python sweeps/figures.py --list
    python sweeps/figures.py --budget                   # every figure's CPU-hours here
    python sweeps/figures.py fig4-dt --dry-run          # the trials and their wall time here
    ray job submit --working-dir . -- python sweeps/figures.py fig6-l --seeds 3
"""

from __future__ import annotations

import argparse
import runpy
import sys
from dataclasses import dataclass
from pathlib import Path

POINTMAZES = ["pointmaze-umaze", "pointmaze-medium", "pointmaze-large"]
ANTMAZES = ["antmaze-umaze", "antmaze-medium", "antmaze-large"]
RVS_PANEL = ["rvs", "rvs+sgda", "rvs+tgda", "gcreinsl-rvs"]
DT_PANEL = ["dt", "dt+sgda", "dt+tgda", "gcreinsl-dt"]


@dataclass(frozen=True)
class Figure:
    what: str  # the paper's figure, in one line
    script: str  # the sweep script under sweeps/ that runs it
    argv: tuple[str, ...]  # its options for this figure (the script's defaults otherwise)


FIGURES = {
    "fig4-rvs": Figure(
        "Fig. 4, RvS panel: OCBC, +SGDA, +TGDA, GCReinSL-RvS on the three pointmazes",
        "reproduce",
        ("--methods", *RVS_PANEL, "--datasets", *POINTMAZES),
    ),
    "fig4-dt": Figure(
        "Fig. 4, DT panel: OCBC, +SGDA, +TGDA, GCReinSL-DT on the three pointmazes",
        "reproduce",
        ("--methods", *DT_PANEL, "--datasets", *POINTMAZES),
    ),
    "fig5": Figure(
        "Fig. 5: both panels on the three antmazes (111-dim observations)",
        "reproduce",
        ("--methods", *RVS_PANEL, *DT_PANEL, "--datasets", *ANTMAZES),
    ),
    "fig6-m": Figure(
        "Fig. 6 right: the expectile m of GCReinSL-RvS, RvS as the reference",
        "m_ablation",
        (),
    ),
    "fig6-l": Figure(
        "Fig. 6 left: importance samples L of the Q estimator on pointmaze-large",
        "l_ablation",
        (),
    ),
    "k-ablation": Figure(
        "Appendix D.2: GCReinSL-DT's context length K, DT as the reference",
        "k_ablation",
        (),
    ),
    "table1": Figure(
        "Table 1: DT, Reinformer and GCReinSL-DT on D4RL's six antmaze-v2 datasets",
        "table1",
        (),
    ),
}


def script_path(name: str) -> Path:
    return Path(__file__).resolve().parent / f"{name}.py"


def command(figure: str, extra: list[str]) -> list[str]:
    """sys.argv of the figure's sweep: the script, the figure's options, then the user's
    (argparse keeps the last value of an option, so the user's win)."""
    f = FIGURES[figure]
    return [str(script_path(f.script)), *f.argv, *extra]


def figure_spec(figure: str, extra: list[str] = ()):
    """The sweep spec and options the figure's command builds (nothing runs)."""
    import importlib

    from sweeps.options import base_parser, parse_options

    f = FIGURES[figure]
    module = importlib.import_module(f"sweeps.{f.script}")
    parser = base_parser(module.__doc__.splitlines()[0], module.DEFAULT_DATASETS)
    module.extend(parser)
    options = parse_options(parser, [*f.argv, *extra])
    return module.build(options), options


def budget_table(cpus: tuple[int, ...] = (2, 16), extra: list[str] = ()) -> str:
    """Markdown: each figure's trials, CPU-hours and wall time on `cpus` CPUs (one CPU per
    trial), from this machine's measured costs (sweeps.budget; every label set and
    dataset counted as missing)."""
    from sweeps.budget import estimate_sweep
    from sweeps.options import platform_config

    head = ["figure", "trials", "training CPU-h", "label CPU-h"]
    head += [f"wall on {n} CPUs" for n in cpus]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for name in FIGURES:
        spec, options = figure_spec(name, list(extra))
        configs = [platform_config(r.config, options) for r in spec.runs]
        est = [estimate_sweep(configs, n, options.cpus_per_trial) for n in cpus]
        cells = [f"`{name}`", str(est[0].trials), f"{est[0].trial_seconds / 3600:.1f}"]
        cells += [f"{est[0].label_seconds / 3600:.1f}"]
        cells += [f"{e.wall_seconds / 3600:.1f} h" for e in est]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """`figures.py FIGURE [options of its script]`; the figure's name may stand anywhere
    among the options (no option takes a figure's name as its value)."""
    argv = sys.argv[1:] if argv is None else argv
    named = [a for a in argv if a in FIGURES]
    if argv[:1] == ["--budget"]:  # every figure's cost here, e.g. for docs/benchmarks.md
        print(budget_table(extra=argv[1:]))
        return
    if argv[:1] == ["--list"]:
        for name, f in FIGURES.items():
            print(f"{name:11} {f.what}\n{'':11} python sweeps/{f.script}.py {' '.join(f.argv)}")
        return
    if not named:
        p = argparse.ArgumentParser(
            prog="sweeps/figures.py",
            description=__doc__.splitlines()[0],
            epilog="figures: " + "; ".join(f"{k}: {v.what}" for k, v in FIGURES.items()),
        )
        p.add_argument("figure", choices=list(FIGURES), help="the figure to run")
        p.parse_args(argv)  # prints the help, or the one-line error naming the bad figure
        raise SystemExit(2)
    if len(named) > 1:
        raise SystemExit(f"figures: error: one figure at a time, got {', '.join(named)}")
    extra = [a for a in argv if a != named[0]]
    sys.argv = command(named[0], extra)
    runpy.run_path(sys.argv[0], run_name="__main__")


if __name__ == "__main__":
    main()
