"""Training steps with subnormal floats flushed to zero or not (`flush_denormal`).

    python -m benchmarks.denormal_speed [--algo rvs] [--dataset pointmaze-medium]
                                        [--steps 6000] [--data-dir DIR]
    python -m benchmarks.denormal_speed --scan CHECKPOINT   # where a run's subnormals are
    python -m benchmarks.denormal_speed --scan RUN/sac.zip  # an ant-policy run's SAC state

Runs the same `gcrsl train` twice side by side, one torch thread each, as a sweep's two
trial slots run them: once with `--set flush_denormal=true` (the default) and once with
`false`, same seed, same config otherwise. Reports each run's `time/step_ms` (the median
step time of each evaluation interval; the evaluations themselves are not in it), the median
over the intervals, the ratio off / on, and whether the final success and loss agree. Run it
on an otherwise idle machine. Writes benchmarks/results/denormal_speed.json.

`--scan` instead counts the subnormal values in each tensor of a `gcrsl train` checkpoint
(a run dir's checkpoint.pt, or a Tune trial's checkpoint_*/checkpoint.pt): the model, the
optimiser state, everything it holds.
"""

from __future__ import annotations

import argparse
import io
import statistics
import tempfile
import zipfile
from collections.abc import Iterator
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import torch

from benchmarks.common import machine, write_result
from experiments.train_process import evaluations, gcrsl_train


def float_tensors(obj: object, prefix: str = "") -> Iterator[tuple[str, torch.Tensor]]:
    """(path, tensor) for every floating tensor in `obj`, a state nested in dicts and lists."""
    if isinstance(obj, torch.Tensor):
        if obj.is_floating_point():
            yield prefix, obj
        return
    if isinstance(obj, dict):
        items = list(obj.items())
    elif isinstance(obj, list | tuple):
        items = list(enumerate(obj))
    else:
        return
    for key, value in items:
        yield from float_tensors(value, f"{prefix}.{key}" if prefix else str(key))


def subnormal_counts(obj: object) -> dict[str, tuple[int, int]]:
    """{path: (subnormal values, size)} of every floating tensor in `obj` that has any."""
    out = {}
    for path, tensor in float_tensors(obj):
        x = tensor.float().abs()
        sub = int(((x > 0) & (x < torch.finfo(torch.float32).tiny)).sum())
        if sub:
            out[path] = (sub, tensor.numel())
    return out


def zero_counts(obj: object) -> tuple[int, int]:
    """(exact zeros, values) over the floating tensors in `obj` of more than one value. In a
    run that flushed subnormals, the zeros of Adam's moments are where they would be."""
    big = [t for _, t in float_tensors(obj) if t.numel() > 1]
    return sum(int((t == 0).sum()) for t in big), sum(t.numel() for t in big)


def _states(path: Path) -> dict[str, object]:
    """A gcrsl checkpoint as {path.name: state}; a stable-baselines3 model zip (an
    `ant-policy train` run's sac.zip) as {member: state} for each of its .pth members."""
    if path.suffix != ".zip":
        return {path.name: torch.load(path, map_location="cpu", weights_only=True)}
    with zipfile.ZipFile(path) as archive:
        return {
            name: torch.load(io.BytesIO(archive.read(name)), map_location="cpu",
                             weights_only=False)  # SB3 pickles its optimiser states
            for name in archive.namelist() if name.endswith(".pth")
        }  # fmt: skip


def scan(path: Path) -> None:
    for member, state in _states(path).items():
        counts = subnormal_counts(state)
        for name, (sub, size) in counts.items():
            print(f"{member} {name}: {sub:,} of {size:,} subnormal ({sub / size:.1%})")
        zeros, size = zero_counts(state)
        print(
            f"{member}: {sum(s for s, _ in counts.values()):,} subnormal values in "
            f"{len(counts)} tensors; {zeros:,} of {size:,} exactly zero "
            f"({zeros / max(size, 1):.2%})"
        )


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--algo", default="rvs", help="gcrsl train --algo (default rvs)")
    parser.add_argument("--dataset", default="pointmaze-medium")
    parser.add_argument("--steps", type=int, default=6000, help="updates per run")
    parser.add_argument(
        "--data-dir", help="datasets (default $GCRSL_DATA_DIR); collected if missing"
    )
    parser.add_argument("--scan", type=Path, help="count the subnormals of this checkpoint")
    args = parser.parse_args()
    if args.scan:
        return scan(args.scan)
    if args.steps < 1000:
        raise SystemExit(f"denormal_speed: error: --steps must be >= 1000, got {args.steps}")
    common = ["--algo", args.algo, "--dataset", args.dataset, "--steps", str(args.steps),
              "--eval-every", "1000", "--eval-episodes", "2", "--seed", "0"]  # fmt: skip
    extra = ["--data-dir", args.data_dir] if args.data_dir else []
    with tempfile.TemporaryDirectory() as tmp, ThreadPoolExecutor(2) as pool:
        futures = {
            flag: pool.submit(
                gcrsl_train, [*common, "--set", f"flush_denormal={flag}"], Path(tmp) / flag, extra
            )
            for flag in ("true", "false")
        }
        results = {flag: f.result() for flag, f in futures.items()}
        histories = {flag: evaluations(Path(tmp) / flag) for flag in results}
    runs = {}
    for flag, result in results.items():
        steps_ms = [h["time/step_ms"] for h in histories[flag]]
        runs[flag] = {
            "step_ms_per_interval": steps_ms,
            "step_ms_median": statistics.median(steps_ms),
            "final_success": result["metrics"]["eval/success"],
            "final_train_loss": result["metrics"]["train/loss"],
        }
        run = runs[flag]
        intervals = ", ".join(f"{v:.1f}" for v in steps_ms)
        print(f"flush_denormal={flag}: step ms per 1000 updates {intervals}; median "
              f"{run['step_ms_median']:.1f}; final success {run['final_success']:.3f}, "
              f"loss {run['final_train_loss']:.5f}")  # fmt: skip
    ratio = runs["false"]["step_ms_median"] / runs["true"]["step_ms_median"]
    print(f"off / on: {ratio:.2f}x")
    path = write_result("denormal_speed", {
        "command": "python -m benchmarks.denormal_speed " + " ".join(
            f"--{k.replace('_', '-')} {v}" for k, v in vars(args).items() if v is not None
            and k != "scan"),
        "machine": machine(), "runs": runs, "ratio_off_over_on": ratio,
    })  # fmt: skip
    print(f"wrote {path}")


if __name__ == "__main__":
    main()
