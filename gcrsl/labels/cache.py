"""The content-addressed label cache (local path or pyarrow.fs URI), and its atomic writes.

An entry is `<key>.npz` (the arrays and metadata; its presence commits the entry),
`<key>.json` (the metadata) and `<key>.vae.pt` (the VAE's weights), keyed by
gcrsl.labels.identity.label_key; `computations.log` has one line per computation. A trained
VAE is also kept as `vae-<key>.pt` and `vae-<key>.json` (its loss terms), keyed by
`identity.vae_key`, so sets that differ only in the estimator (L) train one VAE.
"""

from __future__ import annotations

import contextlib
import io
import json
import os
import pickle
import tempfile
import time
import warnings
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
import pyarrow.fs as pafs
import torch
from filelock import FileLock

from gcrsl.datasets import Dataset
from gcrsl.files import aside_name, atomic_write
from gcrsl.labels.estimate import compute_labels
from gcrsl.labels.identity import label_key, vae_key
from gcrsl.labels.identity import plain as plain_of
from gcrsl.labels.labelset import LabelSet
from gcrsl.labels.progress import LabelProgress
from gcrsl.labels.vae import ConditionalVAE, VAEConfig, vae_stats


class LabelCache:
    """Content-addressed store of label sets on a local path or a pyarrow.fs URI.

    `get` returns the stored set for a key, or computes it once: a file lock next to the
    entry (local storage) or in the local temp folder (remote storage) lets one process
    compute while the others wait and then read. Entries are written to a temporary name and
    moved into place, so a reader sees a whole entry or none. Each computation appends a
    line to `computations.log`. A computation keeps its progress in `<key>.partial/`, and
    one that was stopped resumes from it (gcrsl.labels.progress).
    """

    def __init__(self, root: str | Path | None = None, filesystem: pafs.FileSystem | None = None):
        """`root`: a local path or a pyarrow.fs URI (s3://..., gs://...); or, with
        `filesystem`, a path inside that filesystem (any pyarrow FileSystem)."""
        root = str(root or default_cache_dir())
        if filesystem is not None:
            self.fs, self.root = filesystem, root
        elif "://" in root:
            self.fs, self.root = pafs.FileSystem.from_uri(root)
        else:
            self.fs, self.root = pafs.LocalFileSystem(), str(Path(root).expanduser().resolve())
        self.uri = root
        self.local = isinstance(self.fs, pafs.LocalFileSystem)
        self.fs.create_dir(self.root, recursive=True)

    def path(self, key: str, suffix: str = ".npz") -> str:
        return f"{self.root}/{key}{suffix}"

    def exists(self, key: str) -> bool:
        return self.fs.get_file_info(self.path(key)).type == pafs.FileType.File

    def lock_path(self, key: str) -> str:
        if self.local:
            return self.path(key, ".lock")
        return os.path.join(tempfile.gettempdir(), f"gcrsl-labels-{key}.lock")

    def get(
        self,
        data: Dataset,
        fingerprint: str,
        config: VAEConfig,
        seed: int,
        progress: bool = False,
        device: torch.device | str = "cpu",
    ) -> LabelSet:
        """The label set of (dataset, config, seed), computed on `device` if absent. The
        device is not part of the key: a set computed on a GPU serves CPU runs too (the
        precisions are, with `auto` resolved for `device`)."""
        config = config.precision_for(torch.device(device))
        key = label_key(fingerprint, config, seed, device)
        if self.exists(key):
            stored = self._load_or_set_aside(key)
            if stored is not None:
                self.partial(key).clear()  # left by a process stopped after the commit
                return stored
        with FileLock(self.lock_path(key)):
            if self.exists(key):  # computed by another process while we waited
                stored = self._load_or_set_aside(key)
                if stored is not None:
                    return stored
            base, shared, vae_lock = None, None, None
            if config.augment != "none":
                base = self._plain_base(data, fingerprint, config, seed, progress, device)
            else:
                # a set that differs only in L may be training this VAE now: wait for it
                vkey = vae_key(fingerprint, config, seed, device)
                vae_lock = FileLock(self.lock_path(vkey))
                vae_lock.acquire()
                # a stopped computation of this set resumes with the VAE it saved instead
                if not self.partial(key, device).summary()["vae"]:
                    shared = self._shared_vae(data, fingerprint, config, seed, device)
                if shared is not None:
                    vae_lock.release()
                    vae_lock = None

            def vae_ready(model: ConditionalVAE, info: dict[str, float]) -> None:
                """Keep the VAE for the sets that differ only in L, and let them go on."""
                nonlocal vae_lock
                if vae_lock is None:
                    return
                state = {k: v.cpu() for k, v in model.state_dict().items()}
                self._write_bytes(self.path(vkey, ".json"), json.dumps(info).encode())
                self._write_bytes(self.path(vkey, ".pt"), _torch_bytes(state))
                vae_lock.release()
                vae_lock = None

            partial = self.partial(key, device)
            try:
                labels, model = compute_labels(
                    data,
                    config,
                    seed,
                    progress=progress,
                    device=device,
                    base=base,
                    partial=partial,
                    vae=shared,
                    vae_ready=vae_ready,
                )
            finally:
                if vae_lock is not None:  # stopped before its VAE was trained
                    vae_lock.release()
            labels.meta.update({"key": key, "dataset_sha256": fingerprint})
            state = {k: v.cpu() for k, v in model.state_dict().items()}
            self._write_bytes(self.path(key, ".vae.pt"), _torch_bytes(state))
            self._write_bytes(self.path(key, ".json"), json.dumps(labels.meta, indent=2).encode())
            self._write_bytes(self.path(key), _npz_bytes(labels))  # the commit point
            partial.clear()
            self._log_computation(key, labels.meta)
            return labels

    def partial(self, key: str, device: torch.device | str = "cpu") -> LabelProgress:
        """The saved progress of the computation of `key` (gcrsl.labels.progress)."""
        return LabelProgress(self.fs, self.path(key, ".partial"), self._write_bytes, device)

    def _plain_base(
        self,
        data: Dataset,
        fingerprint: str,
        config: VAEConfig,
        seed: int,
        progress: bool,
        device: torch.device | str,
    ) -> tuple[LabelSet, ConditionalVAE] | None:
        """The plain set (augment none) of an augmented config, computed if absent, with its
        VAE: an augmented set shares its VAE and hindsight columns, so the TGDA and SGDA
        sets of one seed train one VAE. None if the stored VAE cannot be read (then the
        augmented set is computed from scratch, with the same result)."""
        plain_config = plain_of(config)
        plain = self.get(data, fingerprint, plain_config, seed, progress, device)
        key = plain.meta["key"]
        try:
            model = self._read_vae(self.path(key, ".vae.pt"), plain_config, data, device)
        except (OSError, RuntimeError, EOFError, ValueError, pickle.UnpicklingError) as exc:
            warnings.warn(
                f"label cache: the VAE of {key} is unreadable ({exc}); computing the "
                "augmented set from scratch",
                stacklevel=3,
            )
            return None
        return plain, model

    def _shared_vae(
        self,
        data: Dataset,
        fingerprint: str,
        config: VAEConfig,
        seed: int,
        device: torch.device | str,
    ) -> tuple[ConditionalVAE, dict[str, float], str] | None:
        """The VAE another set of this dataset, VAE config and seed trained (one that
        differs only in L or the estimate's precision), with its loss terms and key; None
        if there is none or it cannot be read (then this set trains its own, the same)."""
        vkey = vae_key(fingerprint, config, seed, device)
        if not self.fs.get_file_info(self.path(vkey, ".pt")).is_file:
            return None
        try:
            with self.fs.open_input_file(self.path(vkey, ".json")) as f:
                info = json.loads(f.read())
            model = self._read_vae(self.path(vkey, ".pt"), config, data, device)
        except (OSError, RuntimeError, EOFError, ValueError, pickle.UnpicklingError) as exc:
            warnings.warn(
                f"label cache: the shared VAE {vkey} is unreadable ({exc}); training one",
                stacklevel=3,
            )
            return None
        return model, info, vkey

    def _read_vae(
        self, path: str, config: VAEConfig, data: Dataset, device: torch.device | str
    ) -> ConditionalVAE:
        """A VAE the cache stored at `path` (a state dict), in eval mode on `device`."""
        with self.fs.open_input_file(path) as f:
            state = torch.load(io.BytesIO(f.read()), map_location=device, weights_only=True)
        with torch.random.fork_rng(devices=[]):  # as train_vae: leave the global RNG be
            model = ConditionalVAE(config, vae_stats(data)).to(device)
        model.load_state_dict(state)
        return model.eval()

    def load(self, key: str) -> LabelSet:
        with self.fs.open_input_file(self.path(key)) as f:
            payload = np.load(io.BytesIO(f.read()))
            return LabelSet(
                goal_rows=payload["goal_rows"],
                log_density=payload["log_density"],
                labels=payload["labels"],
                meta=json.loads(str(payload["meta"])),
            )

    def _load_or_set_aside(self, key: str) -> LabelSet | None:
        """The stored set, or None after moving an unreadable entry aside (it is rebuilt)."""
        try:
            return self.load(key)
        except (OSError, ValueError, KeyError, zipfile.BadZipFile, EOFError) as exc:
            aside = aside_name(self.path(key))
            with contextlib.suppress(OSError):  # another process moved it first
                self.fs.move(self.path(key), aside)
            warnings.warn(
                f"label cache entry {self.path(key)} is unreadable ({exc}); moved it to "
                f"{aside} and computing it again",
                stacklevel=3,
            )
            return None

    def entries(self) -> list[dict[str, Any]]:
        """The metadata of every whole label set in the cache (its .npz present), by key."""
        selector = pafs.FileSelector(self.root, allow_not_found=True)
        names = {info.base_name for info in self.fs.get_file_info(selector)}
        metas = []
        for name in sorted(names):
            key = name.removesuffix(".npz")
            if key == name or f"{key}.json" not in names:
                continue
            with self.fs.open_input_stream(self.path(key, ".json")) as f:
                metas.append(json.loads(f.read().decode()))
        return metas

    def in_progress(self) -> list[dict[str, Any]]:
        """The label sets whose computation has saved progress and no whole entry yet:
        [{"key", "vae", "columns"}] (LabelProgress.summary), by key."""
        selector = pafs.FileSelector(self.root, allow_not_found=True)
        keys = sorted(
            info.base_name.removesuffix(".partial")
            for info in self.fs.get_file_info(selector)
            if info.type == pafs.FileType.Directory and info.base_name.endswith(".partial")
        )
        return [{"key": k, **self.partial(k).summary()} for k in keys if not self.exists(k)]

    def resolve_key(self, prefix: str) -> str:
        """The key of the one whole entry that starts with `prefix`; ValueError otherwise."""
        keys = [m["key"] for m in self.entries() if m.get("key", "").startswith(prefix)]
        if len(keys) != 1:
            found = "no label set" if not keys else f"{len(keys)} label sets"
            raise ValueError(
                f"{found} in {self.uri} with a key starting {prefix!r}; `gcrsl labels "
                f"--cache-dir {self.uri}` lists them"
            )
        return keys[0]

    def computations(self) -> list[dict[str, Any]]:
        """One record per label computation ever done in this cache."""
        path = self.path("computations", ".log")
        if self.fs.get_file_info(path).type != pafs.FileType.File:
            return []
        with self.fs.open_input_stream(path) as f:
            return [json.loads(line) for line in f.read().decode().splitlines() if line]

    def _write_bytes(self, path: str, payload: bytes) -> None:
        if self.local:
            atomic_write(path, payload)
            return
        # a remote store: write a temporary object, then move it into place (a rename where
        # the filesystem has one); the temporary object never outlives a failure
        tmp = f"{path}.tmp-{os.getpid()}-{time.monotonic_ns()}"
        try:
            with self.fs.open_output_stream(tmp) as f:
                f.write(payload)
            self.fs.move(tmp, path)
        except BaseException:
            with contextlib.suppress(OSError):
                self.fs.delete_file(tmp)
            raise

    def _log_computation(self, key: str, meta: dict[str, Any]) -> None:
        record = {
            "key": key,
            "pid": os.getpid(),
            "time": time.time(),
            "seed": meta["seed"],
            "dataset": meta["dataset"],
            "samples": meta["vae"]["samples"],
            "seconds": meta["seconds"],
        }
        if "resumed" in meta:
            record["resumed"] = meta["resumed"]
        path = self.path("computations", ".log")
        with FileLock(self.lock_path("computations")):
            old = b""
            if self.fs.get_file_info(path).type == pafs.FileType.File:
                with self.fs.open_input_stream(path) as f:
                    old = f.read()
            self._write_bytes(path, old + (json.dumps(record) + "\n").encode())


def default_cache_dir() -> Path:
    """$GCRSL_CACHE_DIR, else ~/.cache/gcrsl/labels."""
    env = os.environ.get("GCRSL_CACHE_DIR")
    base = Path(env) if env else Path.home() / ".cache" / "gcrsl" / "labels"
    return base.expanduser().resolve()


def _npz_bytes(labels: LabelSet) -> bytes:
    buf = io.BytesIO()
    np.savez(
        buf,
        goal_rows=labels.goal_rows,
        log_density=labels.log_density,
        labels=labels.labels,
        meta=np.array(json.dumps(labels.meta)),
    )
    return buf.getvalue()


def _torch_bytes(state: dict) -> bytes:
    buf = io.BytesIO()
    torch.save(state, buf)
    return buf.getvalue()
