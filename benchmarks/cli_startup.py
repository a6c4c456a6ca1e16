"""How long the `gcrsl` CLI takes to answer help and bad arguments, before any compute.

    python -m benchmarks.cli_startup [--repeats 15]

Runs `python -m gcrsl.cli ARGS` in a fresh interpreter `--repeats` times for each of the
commands below, and reports per command the median wall time of the whole process (in ms),
the median time spent importing (the sum of `python -X importtime`'s self times, in ms) and
the number of modules imported. The parser imports only what its help lists, so these answer
in a fraction of a second where torch alone takes seconds to import; tests/test_cli.py checks
the module count, which a loaded machine does not change. Also records the load average,
because the times are only comparable on a quiet machine. Writes
benchmarks/results/cli_startup.json.
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import time

from benchmarks.common import write_result

COMMANDS: tuple[tuple[str, ...], ...] = (
    ("--help",),
    ("train", "--help"),
    ("evaluate", "--help"),
    ("train", "--algo", "nope"),
)


def one_start(argv: tuple[str, ...]) -> tuple[float, float, int]:
    """(wall ms, import ms, modules imported) of one `python -X importtime -m gcrsl.cli ARGV`."""
    start = time.perf_counter()
    proc = subprocess.run(
        [sys.executable, "-X", "importtime", "-m", "gcrsl.cli", *argv],
        capture_output=True,
        text=True,
        timeout=120,
    )
    wall_ms = (time.perf_counter() - start) * 1e3
    # "import time: self [us] | cumulative | name", one line per module after the header
    lines = [
        line
        for line in proc.stderr.splitlines()
        if line.startswith("import time:") and "self [us]" not in line
    ]
    import_ms = sum(int(line.split("|")[0].split(":")[1]) for line in lines) / 1e3
    return wall_ms, import_ms, len(lines)


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--repeats", type=int, default=15, help="starts per command (default: 15)")
    args = parser.parse_args(argv)
    if args.repeats < 1:
        parser.error(f"--repeats: must be >= 1, got {args.repeats}")
    load_before = os.getloadavg()[0]
    rows = []
    for command in COMMANDS:
        starts = [one_start(command) for _ in range(args.repeats)]
        row = {
            "command": "gcrsl " + " ".join(command),
            "wall_ms_median": round(statistics.median(s[0] for s in starts), 1),
            "import_ms_median": round(statistics.median(s[1] for s in starts), 1),
            "modules": max(s[2] for s in starts),
        }
        rows.append(row)
        print(
            f"{row['command']:<28} wall {row['wall_ms_median']:7.1f} ms   "
            f"imports {row['import_ms_median']:7.1f} ms   {row['modules']} modules"
        )
    load_after = os.getloadavg()[0]
    load = {"load_average_1min_before": load_before, "load_average_1min_after": load_after}
    print(f"load average (1 min): {load_before:.2f} before, {load_after:.2f} after")
    path = write_result("cli_startup", {"repeats": args.repeats, **load, "commands": rows})
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
