"""The run folder of an ant policy training run: what a rerun may change (`check_run_dir`),
its config (`run_config`), the command that makes it and exporting its actor."""

from __future__ import annotations

import json
from dataclasses import asdict, fields
from pathlib import Path

from gcrsl.ant.learners import LEARNERS
from gcrsl.ant.policy import AntTrainingConfig
from gcrsl.files import atomic_write_json


def export_run_actor(out: Path | str, to: Path | str) -> dict:
    """The actor of the SAC model in run dir `out` (its latest checkpoint, also mid-run: the
    model file is replaced atomically) saved as AntPolicy weights at `to`, in which
    `{env_steps}` becomes the model's env steps; returns a record {run, env_steps, weights},
    also written beside them as JSON."""
    out, to = Path(out).expanduser().resolve(), Path(to).expanduser().resolve()
    if to.suffix != ".pt":
        raise ValueError(f"--to {to} must be a .pt file (its record goes beside it as .json)")
    if to.parent == out:  # its record could replace the run's config.json or curve.json
        raise ValueError(f"--to {to} is inside the run dir {out}; write the export elsewhere")
    if not (out / "config.json").is_file():
        raise ValueError(f"no training run at {out} (no config.json): train with --out {out}")
    config = run_config(out)
    model_path = out / LEARNERS[config.sac].model_file
    if not model_path.exists():
        raise ValueError(f"no SAC model at {model_path}: train with --out {out} first")
    env_steps, policy = LEARNERS[config.sac].saved_actor(model_path, config)
    to = Path(str(to).replace("{env_steps}", str(env_steps)))
    to.parent.mkdir(parents=True, exist_ok=True)
    policy.save(to)
    record = {"run": str(out), "env_steps": env_steps, "weights": str(to)}
    atomic_write_json(to.with_suffix(".json"), record)
    return record


# what a rerun may change: none of these alters the optimisation
# (flush_denormal only changes how floats below 1.2e-38 are computed: a speed knob)
RESUMABLE_CHANGES = ("steps", "threads", "eval_trials", "save_every", "flush_denormal")


def check_run_dir(out: Path | str, config: AntTrainingConfig) -> None:
    """A rerun in `out` may ask for more steps (or change RESUMABLE_CHANGES); any other
    change of config is an error (a key that an older run's config lacks had its default).
    A new run that starts from `init_from` needs that run's SAC model, of the same width."""
    saved = Path(out).expanduser() / "config.json"
    now = asdict(config)
    if saved.exists():
        before = asdict(run_config(saved.parent))
        changed = sorted(k for k in now if k not in RESUMABLE_CHANGES and before[k] != now[k])
        if changed == ["sac"]:  # e.g. an SB3 run from before gcrsl became the default
            raise ValueError(
                f"{saved.parent} holds a run of sac {before['sac']}: resume it with --sac "
                f"{before['sac']}, or use another --out"
            )
        if changed:
            raise ValueError(
                f"{saved.parent} holds a run with another {', '.join(changed)}; use another --out"
            )
    model_file = LEARNERS[config.sac].model_file
    if config.init_from and not (Path(out).expanduser() / model_file).exists():
        parent = Path(config.init_from).expanduser()
        has_config = (parent / "config.json").is_file()
        parent_config = run_config(parent) if has_config else None
        if parent_config is not None and parent_config.sac != config.sac:
            raise ValueError(
                f"init_from {parent}: trained by sac {parent_config.sac}, this run's sac is "
                f"{config.sac}"
            )
        if not (parent / model_file).is_file():
            raise ValueError(f"init_from {parent}: no SAC model ({model_file}) there")
        if parent_config is None:
            raise ValueError(f"init_from {parent}: no config.json there (not a training run)")
        if config.learning_starts < config.batch_size:
            raise ValueError(
                f"learning_starts {config.learning_starts}: a run from init_from fills its new "
                f"buffer first and needs at least batch_size ({config.batch_size}) env steps"
            )
        if parent_config.hidden != config.hidden:
            raise ValueError(
                f"init_from {parent}: its networks have {parent_config.hidden} units per "
                f"layer, this run's hidden is {config.hidden}"
            )


def run_config(run: Path) -> AntTrainingConfig:
    """The config of training run dir `run`: its config.json, with the defaults for keys it
    predates, without keys this version no longer has."""
    saved = json.loads((run / "config.json").read_text())
    saved.setdefault("sac", "sb3")  # a run from before --sac was SB3's, whatever the default
    keys = {f.name for f in fields(AntTrainingConfig)}
    return AntTrainingConfig(**{k: v for k, v in saved.items() if k in keys})


def command_line(out: Path, config: AntTrainingConfig) -> str:
    """The `gcrsl ant-policy train` command that makes this run."""
    flags = []
    for key, value in asdict(config).items():
        flag = key.replace("_", "-")
        if isinstance(value, bool):
            flags.append(f"--{flag}" if value else f"--no-{flag}")
        elif key != "lr" and value != "":  # an empty init_from: a run from scratch
            flags.append(f"--{flag} {value}")
    return f"gcrsl ant-policy train --out {out} {' '.join(flags)}"
