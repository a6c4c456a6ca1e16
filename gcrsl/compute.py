"""Where and in which number format the tensors of a run are computed.

Two config choices, validated when a config is built and resolved when a run starts:

- device: `auto` (CUDA when torch sees a GPU, else CPU), `cpu` or `cuda`. A run records the
  name it was given; the device it actually used goes into its metrics (`time/device`).
- precision: `fp32`, or `bf16` = autocast to bfloat16 for matmuls and attention with fp32
  master weights, fp32 optimiser state and fp32 losses; or `auto` (the default of the
  policy updates and the VAE training; the label estimator's stays fp32), which a config
  resolves to `bf16` where the device does bf16 matmuls in hardware (a CUDA GPU, or a
  CPU with AMX or AVX512-BF16, as torch probes it) and to `fp32` elsewhere, where bf16 is
  emulated and slower than fp32. The resolved name is what a run records and what a label
  set's cache key holds. On CPUs with AMX (this project's machines) a bf16 matmul runs about
  8x faster than an fp32 one; docs/benchmarks.md has the measurements of what it does to
  speed and to the numbers (the evidence for the `auto` default).
"""

from __future__ import annotations

import contextlib
import functools
from collections.abc import Iterator
from pathlib import Path

import torch

from gcrsl.choices import DEVICES, FORMATS, PRECISIONS  # noqa: F401 (re-exported)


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


def matmul_class() -> str:
    """This CPU's matmul hardware, which decides its speed and its bf16 rounding more than
    its name does: "amx" (Intel AMX tiles), "avx512bf16" (AVX512-BF16, no AMX: AMD EPYC Zen
    4 and 5), else torch's kernel level in lower case ("avx512", "avx2", "default"; bf16
    emulated there)."""
    if getattr(torch.cpu, "_is_amx_tile_supported", lambda: False)():
        return "amx"
    if getattr(torch.cpu, "_is_avx512_bf16_supported", lambda: False)():
        return "avx512bf16"
    return torch.backends.cpu.get_cpu_capability().lower()


def cpu_name(cpuinfo: str) -> str:
    """The "model name" in the text of /proc/cpuinfo ("unknown" where it has none)."""
    for line in cpuinfo.splitlines():
        if line.startswith("model name"):
            return line.split(":", 1)[1].strip()
    return "unknown"


@functools.cache
def cpu_model() -> str:
    """This machine's CPU as a benchmark result records it and a sweep's estimate matches
    it against the results: /proc/cpuinfo's model name and `matmul_class()`, e.g. "AMD EPYC
    (avx2)". The name alone is not enough: an AVX2-only EPYC (Zen 3) and an AVX512-BF16 one
    (CPU family 26) both call themselves "AMD EPYC", and the second trains about 1.1x (fp32)
    to 3x (bf16) faster, so one's costs mispredict the other's sweeps (docs/benchmarks.md)."""
    try:
        name = cpu_name(Path("/proc/cpuinfo").read_text())
    except OSError:
        name = "unknown"
    return f"{name} ({matmul_class()})"


def native_bf16(device: torch.device) -> bool:
    """Whether `device` does bf16 matmuls in hardware: CUDA (every GPU since Ampere; older
    ones emulate bf16, set fp32 there), or a CPU with AMX or AVX512-BF16 (torch's probes)."""
    if device.type == "cuda":
        return True
    return matmul_class() in ("amx", "avx512bf16")


def resolve_precision(name: str, device: torch.device | str, key: str = "precision") -> str:
    """`auto` -> `bf16` where `device` (a torch device or a config's device name) has
    native bf16 matmuls, else `fp32`; `fp32` and `bf16` as they are. A device name is not
    checked against the hardware (`cuda` resolves without a GPU in sight), so a sweep's
    driver resolves its GPU trials' configs as the trials will."""
    check_precision_name(name, key)
    if name != "auto":
        return name
    if isinstance(device, str):
        check_device_name(device)
        device = resolve_device("auto") if device == "auto" else torch.device(device)
    return "bf16" if native_bf16(device) else "fp32"


@contextlib.contextmanager
def flush_denormal(enabled: bool) -> Iterator[None]:
    """CPU floats below the normal range (|x| < 1.2e-38 in fp32) computed as 0 inside, when
    `enabled` and the CPU supports it (x86 with SSE3); torch's default (off) afterwards.
    Training produces such values, and an x86 core takes ~100x longer on each: measured
    here, an RvS trial's step is ~2x faster with them flushed (docs/benchmarks.md)."""
    if not enabled:
        yield
        return
    torch.set_flush_denormal(True)
    try:
        yield
    finally:
        torch.set_flush_denormal(False)


@contextlib.contextmanager
def autocast(device: torch.device, precision: str) -> Iterator[None]:
    """bf16 autocast on `device` for precision 'bf16'; nothing for 'fp32'; 'auto' as
    `resolve_precision` resolves it for `device`."""
    precision = resolve_precision(precision, device)
    if precision == "fp32":
        yield
        return
    with torch.autocast(device_type=device.type, dtype=torch.bfloat16):
        yield


def torch_dtype(precision: str, device: torch.device | str = "cpu") -> torch.dtype:
    """The dtype of `precision` ('auto' resolved for `device`)."""
    precision = resolve_precision(precision, device)
    return torch.bfloat16 if precision == "bf16" else torch.float32
