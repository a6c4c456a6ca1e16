"""Where and in which number format the tensors of a run are computed.

Two config choices, validated when a config is built and resolved when a run starts:

- device: `auto` (CUDA when torch sees a GPU, else CPU), `cpu` or `cuda`. A run records the
  name it was given; the device it actually used goes into its metrics (`time/device`).
- precision: `fp32`, or `bf16` = autocast to bfloat16 for matmuls and attention with fp32
  master weights, fp32 optimiser state and fp32 losses. On CPUs with AMX (this project's
  machines) a bf16 matmul runs about 8x faster than an fp32 one; docs/benchmarks.md has the
  measurements of what it does to speed and to the numbers.
"""

from __future__ import annotations

import contextlib
from collections.abc import Iterator

import torch

DEVICES = ("auto", "cpu", "cuda")
PRECISIONS = ("fp32", "bf16")


def check_device_name(name: str, key: str = "device") -> None:
    if name not in DEVICES:
        raise ValueError(f"{key}={name!r} is not one of {', '.join(DEVICES)}")


def check_precision_name(name: str, key: str = "precision") -> None:
    if name not in PRECISIONS:
        raise ValueError(f"{key}={name!r} is not one of {', '.join(PRECISIONS)}")


def resolve_device(name: str) -> torch.device:
    """`auto` | `cpu` | `cuda` -> a torch device; ValueError if CUDA is asked for and absent."""
    check_device_name(name)
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if name == "cuda" and not torch.cuda.is_available():
        raise ValueError(
            "device='cuda' but this torch sees no GPU "
            f"(torch {torch.__version__}, CUDA build: {torch.version.cuda or 'no'}); "
            "use --device cpu or auto"
        )
    return torch.device(name)


@contextlib.contextmanager
def autocast(device: torch.device, precision: str) -> Iterator[None]:
    """bf16 autocast on `device` for precision 'bf16'; nothing for 'fp32'."""
    check_precision_name(precision)
    if precision == "fp32":
        yield
        return
    with torch.autocast(device_type=device.type, dtype=torch.bfloat16):
        yield


def torch_dtype(precision: str) -> torch.dtype:
    check_precision_name(precision)
    return torch.bfloat16 if precision == "bf16" else torch.float32
