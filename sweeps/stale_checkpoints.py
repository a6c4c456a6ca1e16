"""Resuming a trial whose recorded checkpoint Tune has already deleted (ray-project/ray#27790).

With `CheckpointConfig(num_to_keep=1)` the driver deletes a trial's previous checkpoint as soon
as it registers the next one, and writes that change to the experiment state only at the end
of the step (or later). A driver killed in between leaves a state that names the deleted
checkpoint, and `Tuner.restore` then fails that trial ("Could not recover from checkpoint as
it does not exist on storage anymore"): its work is lost and the sweep ends with a failure.
Measured here: 1 of 9 fresh-clone CI runs, on a loaded machine, in
tests/test_sweeps.py::test_killed_driver_resumes_the_sweep.

The checkpoint that replaced it is on storage, in the same trial folder. Before a trial is
(re)started, `repair_stale_checkpoint` points its record at the newest checkpoint there, which
is the trial's own newer state (gcrsl's checkpoints hold their step, so the resume is exact),
and moves its checkpoint index past it. This reaches into Tune's trial record (its latest
result's `checkpoint`, `storage.current_checkpoint_index`); tests/test_sweeps.py makes the
stale state on purpose and resumes it, so a Ray upgrade that changes them fails there.
"""

from __future__ import annotations

import re

import pyarrow.fs

from gcrsl.train import CHECKPOINT

CHECKPOINT_DIR = re.compile(r"checkpoint_(\d+)$")  # Tune's checkpoint folder names


def _has_checkpoint_file(fs: pyarrow.fs.FileSystem, folder: str) -> bool:
    info = fs.get_file_info(f"{folder}/{CHECKPOINT}")
    return info.type == pyarrow.fs.FileType.File and info.size > 0


def newest_checkpoint_dir(fs: pyarrow.fs.FileSystem, trial_dir: str) -> str | None:
    """The path of the highest-numbered `checkpoint_NNNNNN` folder in `trial_dir` that holds
    a gcrsl checkpoint file (a folder a dying driver left half-copied or half-deleted does
    not count), or None."""
    entries = fs.get_file_info(pyarrow.fs.FileSelector(trial_dir, allow_not_found=True))
    numbered = sorted(
        (int(match.group(1)), entry.path)
        for entry in entries
        if entry.type == pyarrow.fs.FileType.Directory
        and (match := CHECKPOINT_DIR.search(entry.base_name))
    )
    for _, path in reversed(numbered):
        if _has_checkpoint_file(fs, path):
            return path
    return None


def repair_stale_checkpoint(trial) -> str | None:
    """If the Tune `trial`'s latest checkpoint is missing on storage and a newer one of the
    same trial is there, record that one instead. Returns the path it now resumes from, or
    None when nothing needed (or allowed) a repair. Raises OSError if storage cannot be read.

    Tune's own counters (its iteration, the trial's last result) stay those of the recorded
    checkpoint: the lost registrations are not replayed. gcrsl's step, the one every report
    uses, comes from the checkpoint file itself."""
    from ray.tune import Checkpoint

    result = trial.latest_checkpoint_result
    checkpoint = getattr(result, "checkpoint", None)
    if checkpoint is None:
        return None
    fs, path = checkpoint.filesystem, checkpoint.path.rstrip("/")
    stale = CHECKPOINT_DIR.search(path)
    if stale is None or fs.get_file_info(path).type != pyarrow.fs.FileType.NotFound:
        return None
    newest = newest_checkpoint_dir(fs, path.rsplit("/", 1)[0])
    newer = CHECKPOINT_DIR.search(newest) if newest else None
    if newer is None or int(newer.group(1)) <= int(stale.group(1)):
        return None  # no newer state of this trial: Tune reports the missing one
    # the same result object is Tune's latest and its kept list: one assignment updates both
    result.checkpoint = Checkpoint(path=newest, filesystem=fs)
    # the folder index as if that checkpoint had been registered, so the trial's next one
    # gets a new folder instead of overwriting (and then deleting) the one it resumes from
    trial.storage.current_checkpoint_index = max(
        trial.storage.current_checkpoint_index, int(newer.group(1))
    )
    trial.invalidate_json_state()  # both caches Tune's own on_checkpoint clears
    trial.run_metadata.invalidate_cache()
    return newest
