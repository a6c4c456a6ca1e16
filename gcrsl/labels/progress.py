"""Resumable label sets: the partial state of a label computation, kept in the label cache.

While `LabelCache.get` computes a set it keeps `<key>.partial/` next to the entry: `vae.pt`
(the trained VAE's weights and final loss terms) and one `<column>.npz` per label column
(`hindsight`, `augmented-0`, ...: the log-densities of the rows done, the importance-sampling
generator's state after them, the rows per pass). A later `get` of the same key continues
from them to the bytes of a computation without a stop (tests/test_label_progress.py); the
directory is deleted once the set is committed. See `LabelProgress` for when a saved state
is not used.
"""

from __future__ import annotations

import contextlib
import io
import json
import pickle
import time
import warnings
import zipfile
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
import pyarrow.fs as pafs
import torch

from gcrsl.compute import cpu_model

PARTIAL_EVERY_SECONDS = 60.0  # estimator work between two saves of a column's progress
# what reading a truncated or foreign state file raises: that part is computed again
UNREADABLE = (OSError, ValueError, KeyError, IndexError, EOFError, RuntimeError,
              pickle.UnpicklingError, zipfile.BadZipFile)  # fmt: skip


class LabelProgress:
    """The partial state of one label set under `directory` (a path in `fs`).

    It exists because a paper-scale label set is up to an hour of estimator work on one
    core of a CPU without AVX-512 (docs/benchmarks.md), and a trial stopped partway (a lost
    node, a Ctrl-C) would otherwise compute it again from the start. `vae.pt` is written
    once training ends, each column's file every `every_seconds` of estimator work.

    A state written by another torch, or on another device (CPU model and torch's kernel
    level, or GPU model), is not used: its generator state and its numbers would not
    continue the same computation, and the set would be neither machine's. Saving is best
    effort: a save that fails (a full disk, a lost object store) warns and the computation
    goes on, only less resumable.

    `write_bytes(path, payload)` writes a file atomically (the cache's own writer), so a
    reader sees a whole state file or the previous one. `resumed` records what a
    computation took from here: {"vae": bool, "rows": {column: rows}}."""

    def __init__(
        self,
        fs: pafs.FileSystem,
        directory: str,
        write_bytes: Callable[[str, bytes], None],
        device: torch.device | str,
        every_seconds: float | None = None,
    ):
        self.fs, self.directory, self.write_bytes = fs, directory, write_bytes
        self.stamp = progress_stamp(torch.device(device))
        self.every_seconds = PARTIAL_EVERY_SECONDS if every_seconds is None else every_seconds
        self.resumed: dict[str, Any] = {"vae": False, "rows": {}}
        self._created = False

    def _path(self, name: str) -> str:
        return f"{self.directory}/{name}"

    def _read(self, name: str) -> bytes | None:
        path = self._path(name)
        try:
            if self.fs.get_file_info(path).type != pafs.FileType.File:
                return None
            with self.fs.open_input_stream(path) as f:
                return f.read()
        except FileNotFoundError:  # deleted since it was listed: a commit in another process
            return None

    def _unreadable(self, name: str, exc: Exception) -> None:
        warnings.warn(
            f"label cache: the partial state {self._path(name)} is unreadable ({exc}); "
            "computing that part again",
            stacklevel=4,
        )

    def _write(self, name: str, payload: bytes) -> bool:
        """Write one state file atomically; False (with a warning) where that failed."""
        try:
            if not self._created:
                self.fs.create_dir(self.directory, recursive=True)
                self._created = True
            self.write_bytes(self._path(name), payload)
        except OSError as exc:  # the labels do not depend on it: go on, less resumable
            self._created = False
            warnings.warn(
                f"label cache: could not save the partial state {self._path(name)} ({exc}); "
                "the computation goes on",
                stacklevel=4,
            )
            return False
        return True

    def _usable(self, name: str, stamp: dict[str, Any], warn: bool = True) -> bool:
        if stamp == self.stamp:
            return True
        if warn:
            warnings.warn(
                f"label cache: the partial state {self._path(name)} was written with "
                f"{stamp}, not {self.stamp}; computing that part again",
                stacklevel=3,
            )
        return False

    def load_vae(self) -> tuple[dict[str, torch.Tensor], dict[str, float]] | None:
        """The saved VAE's state dict and final loss terms, or None."""
        saved = self._saved_vae(warn=True)
        if saved is not None:
            self.resumed["vae"] = True
        return saved

    def _saved_vae(self, warn: bool) -> tuple[dict[str, torch.Tensor], dict[str, float]] | None:
        """vae.pt's (state dict, final loss terms) if it is there, readable and written here."""
        payload = self._read("vae.pt")
        if payload is None:
            return None
        try:
            saved = torch.load(io.BytesIO(payload), map_location="cpu", weights_only=True)
            state, final, stamp = saved["state"], saved["final"], saved["stamp"]
        except UNREADABLE as exc:
            if warn:
                self._unreadable("vae.pt", exc)
            return None
        return (state, final) if self._usable("vae.pt", stamp, warn) else None

    def save_vae(self, model: torch.nn.Module, final: dict[str, float]) -> None:
        """Save the trained VAE (weights on the CPU) and its final loss terms."""
        state = {k: v.detach().cpu() for k, v in model.state_dict().items()}
        buf = io.BytesIO()
        torch.save({"state": state, "final": final, "stamp": self.stamp}, buf)
        self._write("vae.pt", buf.getvalue())

    def column(self, name: str) -> ColumnProgress:
        """The progress of the label column `name` (hindsight, augmented-0, ...)."""
        return ColumnProgress(self, name)

    def summary(self) -> dict[str, Any]:
        """What a computation here would resume from: {"vae": bool, "columns": {column:
        {"done": rows, "rows": rows}}}. State that it would not use (unreadable, or written
        by another torch or device) is left out."""
        try:
            selector = pafs.FileSelector(self.directory, allow_not_found=True)
            names = sorted(info.base_name for info in self.fs.get_file_info(selector))
        except FileNotFoundError:  # the set was committed since it was listed
            return {"vae": False, "columns": {}}
        columns = {}
        for name in names:
            payload = self._read(name) if name.endswith(".npz") else None
            if payload is None:  # not a column, or deleted since it was listed
                continue
            with contextlib.suppress(*UNREADABLE), np.load(io.BytesIO(payload)) as f:
                if self._usable(name, json.loads(str(f["stamp"])), warn=False):
                    columns[name.removesuffix(".npz")] = {
                        "done": len(f["done"]),
                        "rows": int(f["rows"]),
                    }
        return {"vae": self._saved_vae(warn=False) is not None, "columns": columns}

    def clear(self) -> None:
        """Delete the partial state (after the set is committed, or before a VAE is trained
        again; a failure is harmless)."""
        with contextlib.suppress(OSError):
            if self.fs.get_file_info(self.directory).type == pafs.FileType.Directory:
                self.fs.delete_dir(self.directory)
        self._created = False


@dataclass
class ColumnProgress:
    """The progress of one label column: what `gcrsl.labels.estimate.estimate_log_density` saves
    and resumes from."""

    store: LabelProgress
    name: str
    _last_save: float = field(default_factory=time.monotonic)

    @property
    def file(self) -> str:
        return f"{self.name}.npz"

    def load(self, rows: int, chunk: int) -> tuple[np.ndarray, torch.Tensor] | None:
        """(log p of the first rows done (n,) float32, the generator state after them), or
        None when nothing usable is saved for a column of `rows` rows in passes of `chunk`."""
        payload = self.store._read(self.file)
        if payload is None:
            return None
        try:
            with np.load(io.BytesIO(payload)) as saved:
                stamp = json.loads(str(saved["stamp"]))
                done, state = saved["done"], saved["generator_state"]
                shape = (int(saved["rows"]), int(saved["chunk"]))
        except UNREADABLE as exc:
            self.store._unreadable(self.file, exc)
            return None
        if not self.store._usable(self.file, stamp):
            return None
        if shape != (rows, chunk):  # not this column's computation: start it again
            return None
        self.store.resumed["rows"][self.name] = len(done)
        return done, torch.from_numpy(state)

    def due(self) -> bool:
        """Whether `every_seconds` have passed since the last save (or the start)."""
        return time.monotonic() - self._last_save >= self.store.every_seconds

    def save(self, done: np.ndarray, generator_state: torch.Tensor, rows: int, chunk: int) -> None:
        """Save the first len(done) log-densities of the column ((n,) float32) and the
        generator state after them (uint8, torch.Generator.get_state) of a column of `rows`
        rows computed in passes of `chunk`. A failed save warns; the next one tries again."""
        buf = io.BytesIO()
        np.savez(
            buf,
            done=done,
            generator_state=generator_state.cpu().numpy(),
            rows=np.int64(rows),
            chunk=np.int64(chunk),
            stamp=np.array(json.dumps(self.store.stamp)),
        )
        self.store._write(self.file, buf.getvalue())
        self._last_save = time.monotonic()


def progress_stamp(device: torch.device) -> dict[str, str]:
    """What must match for a partial state to continue the same computation: the torch
    version and the device. On a CPU the model and torch's kernel level (AVX2, AVX512, ...)
    decide which kernels run and so the float results; on CUDA the GPU model does."""
    stamp = {"torch": str(torch.__version__), "device": device.type}
    if device.type == "cpu":
        stamp["cpu"] = f"{cpu_model()} / {torch.backends.cpu.get_cpu_capability()}"
    elif device.type == "cuda" and torch.cuda.is_available():
        stamp["gpu"] = torch.cuda.get_device_name(device)
    return stamp
