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

CHECKPOINT_DIR = re.compile(r"checkpoint_(\d+)$")  # Tune's checkpoint folder names


def newest_checkpoint_dir(fs: pyarrow.fs.FileSystem, trial_dir: str) -> str | None:
    """The path of the highest-numbered `checkpoint_NNNNNN` folder in `trial_dir`, or None."""
    try:
        entries = fs.get_file_info(pyarrow.fs.FileSelector(trial_dir, allow_not_found=True))
    except OSError:
        return None
    numbered = [
        (int(match.group(1)), entry.path)
        for entry in entries
        if entry.type == pyarrow.fs.FileType.Directory
        and (match := CHECKPOINT_DIR.search(entry.base_name))
    ]
    return max(numbered)[1] if numbered else None


def repair_stale_checkpoint(trial) -> str | None:
    """If the Tune `trial`'s latest checkpoint is missing on storage and a newer one of the
    same trial is there, record that one instead. Returns the path it now resumes from, or
    None when nothing needed (or allowed) a repair."""
    from ray.tune import Checkpoint

    result = trial.latest_checkpoint_result
    checkpoint = getattr(result, "checkpoint", None)
    if checkpoint is None:
        return None
    fs, path = checkpoint.filesystem, checkpoint.path
    if fs.get_file_info(path).type != pyarrow.fs.FileType.NotFound:
        return None
    newest = newest_checkpoint_dir(fs, path.rstrip("/").rsplit("/", 1)[0])
    stale = CHECKPOINT_DIR.search(path.rstrip("/"))
    newer = newest and stale and CHECKPOINT_DIR.search(newest)
    if not newer or int(newer.group(1)) <= int(stale.group(1)):
        return None  # no newer state of this trial: Tune reports the missing one
    # the same result object is Tune's latest and its kept list: one assignment updates both
    result.checkpoint = Checkpoint(path=newest, filesystem=fs)
    # and the folder index moves on as the lost registrations would have moved it, so the
    # trial's next checkpoint gets a new folder instead of overwriting (then deleting) this one
    trial.storage.current_checkpoint_index += int(newer.group(1)) - int(stale.group(1))
    trial.invalidate_json_state()
    return newest
