"""The sweep platform end to end: real Ray, real MLflow store in a temp dir, real processes.

Each test runs `python sweeps/m_ablation.py` as a user would, at a shrunken smoke preset.
"""

from __future__ import annotations

import contextlib
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pyarrow.parquet as pq
import pytest

ROOT = Path(__file__).resolve().parent.parent
ENV = {**os.environ, "PYTHONUNBUFFERED": "1"}  # token auth, as tests/conftest.py sets it
ENV.pop("RAY_ADDRESS", None)
ENV.pop("MLFLOW_TRACKING_URI", None)


def sweep_cmd(tmp: Path, *extra: str, script: str = "m_ablation.py") -> list[str]:
    return [
        sys.executable,
        str(ROOT / "sweeps" / script),
        "--preset",
        "smoke",
        "--storage",
        str(tmp / "ray"),
        "--tracking-uri",
        f"sqlite:///{tmp / 'mlflow.db'}",
        "--status-dir",
        str(tmp / "status"),
        *extra,
    ]


def run_sweep(tmp: Path, *extra: str, script: str = "m_ablation.py") -> subprocess.CompletedProcess:
    """Run a sweep to its end in `tmp` and assert it succeeded."""
    proc = subprocess.run(
        sweep_cmd(tmp, *extra, script=script),
        capture_output=True,
        text=True,
        env=ENV,
        timeout=900,
        cwd=tmp,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    return proc


def client(tmp: Path):
    from mlflow import MlflowClient

    return MlflowClient(f"sqlite:///{tmp / 'mlflow.db'}")


def sweep_runs(tmp: Path):
    c = client(tmp)
    runs = c.search_runs([e.experiment_id for e in c.search_experiments()])
    parents = [r for r in runs if r.data.tags.get("gcrsl.role") == "sweep"]
    children = [r for r in runs if r.data.tags.get("gcrsl.role") == "trial"]
    return c, parents, children


def label_computations(tmp: Path) -> list[dict]:
    log = tmp / "ray" / "label_cache" / "computations.log"
    return [json.loads(x) for x in log.read_text().splitlines()] if log.exists() else []


def status(tmp: Path) -> dict[str, dict]:
    out = {}
    for f in (tmp / "status").glob("*.json"):
        out[f.stem] = json.loads(f.read_text())  # written atomically by the trainable
    return out


def kill_tree(proc: subprocess.Popen) -> None:
    """SIGKILL the driver's whole session: the driver and the local Ray it started."""
    with contextlib.suppress(ProcessLookupError):
        os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    out = subprocess.run(["ps", "-eo", "pid=,sid="], capture_output=True, text=True).stdout
    for line in out.splitlines():
        pid, sid = (int(x) for x in line.split())
        if sid == proc.pid:
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, signal.SIGKILL)
    time.sleep(1)


def stale_cluster_env() -> dict[str, str]:
    """An env whose Ray temp root names a head that died without `ray stop` (nothing listens
    at the address in its current-cluster file), as after a crash or a reboot."""
    import tempfile

    root = Path(tempfile.mkdtemp(prefix="rs", dir="/tmp"))  # short: Ray's socket paths
    (root / "ray").mkdir()
    (root / "ray" / "ray_current_cluster").write_text(f"127.0.0.1:{_free_port()}")
    return {**ENV, "RAY_TMPDIR": str(root)}


@pytest.mark.slow
def test_tiny_sweep_end_to_end(tmp_path):
    # a dead head in Ray's current-cluster file: plain `python sweeps/...` starts its own
    proc = subprocess.run(
        sweep_cmd(tmp_path, "--seeds", "2", "--m", "0.9", "0.99", "--smoke-steps", "60"),
        capture_output=True,
        text=True,
        env=stale_cluster_env(),
        timeout=900,
        cwd=tmp_path,
    )
    assert proc.returncode == 0, proc.stdout[-3000:] + proc.stderr[-3000:]
    assert "Failed to connect to GCS" not in proc.stderr
    assert "sweep: 6 of 6 trials done" in proc.stdout
    c, parents, children = sweep_runs(tmp_path)
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    parent = parents[0]
    # one child per (m, seed) plus the two reference runs, all finished, all under the parent
    assert len(children) == 2 * 2 + 2
    assert {r.info.status for r in children} == {"FINISHED"}
    assert {r.data.tags["mlflow.parentRunId"] for r in children} == {parent.info.run_id}
    keys = sorted(
        (r.data.params["algo"], r.data.params["m"], r.data.params["seed"]) for r in children
    )
    assert keys == sorted(
        [("gcreinsl-rvs", m, s) for m in ("0.9", "0.99") for s in ("0", "1")]
        + [("rvs", "None", s) for s in ("0", "1")]
    )
    for run in children:
        # the whole resolved config as params, versions and seed as tags
        assert run.data.params["dataset"] == "pointmaze-medium"
        assert run.data.params["steps"] == "60" and run.data.params["threads"] == "1"
        assert run.data.tags["gcrsl.seed"] == run.data.params["seed"]
        assert "gcrsl.code_sha256" in run.data.tags and "gcrsl.version.torch" in run.data.tags
        history = c.get_metric_history(run.info.run_id, "eval/success")
        assert [m.step for m in history] == [30, 60]
        for key in ("eval/success/6_6-to-6_3", "train/actor/mse", "train/loss"):
            assert key in run.data.metrics, key
        if run.data.params["algo"] == "gcreinsl-rvs":
            # the smoke preset's L (sweeps.options.preset_overrides)
            assert run.data.params["vae.samples"] == "20"
            assert "train/q/expectile_loss" in run.data.metrics
    # what an MLflow user browses: the sweep's own experiment, opened on its runs; who ran
    # it from where; the dataset each run trained on, with its sha256
    (experiment,) = [e for e in c.search_experiments() if e.name != "Default"]
    assert experiment.name == "m_ablation"
    assert experiment.tags["mlflow.experimentKind"] == "custom_model_development"
    from gcrsl.labels import dataset_fingerprint

    for run in [parent, *children]:
        assert run.data.tags["mlflow.source.name"] == "m_ablation.py"
        assert run.data.tags["mlflow.user"] and run.data.tags["mlflow.source.type"] == "LOCAL"
    data_file = tmp_path / "ray" / "datasets" / "pointmaze-medium" / "seed0-n100000.parquet"
    for run in children:
        (dataset,) = [d.dataset for d in c.get_run(run.info.run_id).inputs.dataset_inputs]
        assert dataset.name == "pointmaze-medium"
        assert dataset.digest == dataset_fingerprint(data_file)[:36]
    # each trial's final policy is an artifact of its child run, loadable with one call
    from gcrsl.train import load_trained

    gcr = next(r for r in children if r.data.params["algo"] == "gcreinsl-rvs")
    policy_file = c.download_artifacts(gcr.info.run_id, "policy/checkpoint.pt", str(tmp_path))
    model = load_trained(
        policy_file, tmp_path / "ray" / "datasets", tmp_path / "ray" / "label_cache"
    )
    with model.evaluating():
        actions = model.policy()(np.zeros((3, 4), np.float32), np.ones((3, 2), np.float32))
    assert actions.shape == (3, 2) and model.config.to_dict()["m"] == float(gcr.data.params["m"])
    # the VAE and labels were computed once, not once per trial: the smoke preset's one label
    # set for all seeds (vae.seed 0), its plain part (VAE and hindsight labels) and the
    # labelled-TGDA set built on it
    comps = label_computations(tmp_path)
    assert sorted(x["seed"] for x in comps) == [0, 0]
    assert len({x["key"] for x in comps}) == 2
    # the parent carries the report: figure, tables, aggregates
    artifacts = {a.path for a in c.list_artifacts(parent.info.run_id, "report")}
    assert artifacts == {
        "report/ablation.png",
        "report/ablation.parquet",
        "report/ablation.md",
        "report/curves.png",
    }
    assert "report/gcreinsl-rvs/m_0.9/success_mean" in parent.data.metrics
    assert "report/rvs/success_mean" in parent.data.metrics
    assert parent.data.metrics["sweep/failed_trials"] == 0
    local = Path(c.download_artifacts(parent.info.run_id, "report", str(tmp_path / "dl")))
    table = pq.read_table(local / "ablation.parquet").to_pylist()
    assert [(r["method"], r["value"], r["seeds"]) for r in table] == [
        ("gcreinsl-rvs", "0.9", 2),
        ("gcreinsl-rvs", "0.99", 2),
        ("rvs", None, 2),
    ]
    finals = {
        (r.data.params["m"], r.data.params["seed"]): r.data.metrics["eval/success"]
        for r in children
        if r.data.params["algo"] == "gcreinsl-rvs"
    }
    assert table[0]["success_mean"] == pytest.approx(
        (finals[("0.9", "0")] + finals[("0.9", "1")]) / 2
    )
    # `python -m sweeps.report` rebuilds the same report from MLflow alone
    rebuilt = subprocess.run(
        [
            sys.executable,
            "-m",
            "sweeps.report",
            "--sweep",
            "m_ablation",
            "--tracking-uri",
            f"sqlite:///{tmp_path / 'mlflow.db'}",
            "--out",
            str(tmp_path / "rebuilt"),
            "--json",
            str(tmp_path / "record.json"),
        ],
        capture_output=True,
        text=True,
        env=ENV,
        timeout=300,
    )
    assert rebuilt.returncode == 0, rebuilt.stderr
    assert (tmp_path / "rebuilt" / "ablation.md").read_text() == (local / "ablation.md").read_text()
    record = json.loads((tmp_path / "record.json").read_text())
    assert len(record["runs"]) == 6 and all(r["reached_last_step"] for r in record["runs"])
    assert {r["params"]["algo"] for r in record["runs"]} == {"gcreinsl-rvs", "rvs"}
    assert all([s for s, _ in r["curve"]] == [30, 60] for r in record["runs"])
    # and the committed record alone gives the same report (--records: no MLflow store)
    from_record = subprocess.run(
        [sys.executable, "-m", "sweeps.report", "--records", str(tmp_path / "record.json"),
         "--out", str(tmp_path / "from_record")],
        capture_output=True, text=True, env=ENV, timeout=300,
    )  # fmt: skip
    assert from_record.returncode == 0, from_record.stderr
    assert (tmp_path / "from_record" / "ablation.md").read_text() == (
        local / "ablation.md"
    ).read_text()
    parent = c.get_run(parent.info.run_id)  # the report is the parent run's description
    assert parent.data.tags["mlflow.note.content"] == (local / "ablation.md").read_text()


def test_a_named_cluster_that_does_not_answer_fails_in_bounded_time(tmp_path):
    address = f"127.0.0.1:{_free_port()}"
    env = {**ENV, "GCRSL_RAY_CONNECT_TIMEOUT_S": "3"}
    for args, extra_env in [(["--address", address], {}), ([], {"RAY_ADDRESS": address})]:
        started = time.monotonic()
        proc = subprocess.run(sweep_cmd(tmp_path, "--seeds", "1", *args), capture_output=True,
                              text=True, env={**env, **extra_env}, timeout=120)  # fmt: skip
        assert proc.returncode != 0
        assert f"sweep: error: no Ray cluster answers at {address}" in proc.stderr, proc.stderr
        assert proc.stderr.strip().count("\n") == 0  # one line
        assert time.monotonic() - started < 60


def test_bad_options_fail_before_ray_starts(tmp_path):
    cases = [
        (["--m", "1.2"], "m must be in (0, 1), got 1.2"),
        (["--seeds", "0"], "--seeds must be >= 1, got 0"),
        (["--first-seed", "-1"], "--first-seed must be >= 0, got -1"),
        (["--datasets", "pointmaze-huge"], "unknown dataset 'pointmaze-huge'"),
        (["--device", "cuda"], "--device cuda needs --gpus-per-trial > 0"),
        (["--gpus-per-trial", "-1"], "--gpus-per-trial must be >= 0, got -1.0"),
        (["--vae-seed", "-2"], "--vae-seed must be >= 0, got -2"),
        (["--precision", "fp8"], "invalid choice: 'fp8'"),
        (["--trial-order", "random"], "--trial-order: invalid choice: 'random'"),
        (
            ["--trial-order", "seeds", "--optuna-storage", f"sqlite:///{tmp_path / 'o.db'}"],
            "--trial-order seeds needs a grid of runs",
        ),
    ]
    # side by side: each is an interpreter importing the sweep, nothing else
    procs = [
        subprocess.Popen(
            sweep_cmd(
                tmp_path,
                *extra,
                script="optuna_search.py" if "--optuna-storage" in extra else "m_ablation.py",
            ),
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
            env=ENV,
        )
        for extra, _ in cases
    ]
    try:
        for proc, (extra, message) in zip(procs, cases, strict=True):
            _, err = proc.communicate(timeout=300)
            assert proc.returncode != 0 and message in err, (extra, err)
            assert message in err.strip().splitlines()[-1], err  # the error is one line
    finally:  # none left behind when one fails
        for proc in procs:
            if proc.poll() is None:
                proc.kill()
                proc.wait()
    assert not (tmp_path / "ray").exists() and not (tmp_path / "mlflow.db").exists()


def test_a_dry_run_prints_the_trials_and_the_estimate_and_starts_nothing(tmp_path):
    smoke = sweep_cmd(tmp_path, "--dry-run")
    # the Fig. 5 command: paper size, an antmaze dataset this storage has not collected yet
    fig5 = sweep_cmd(tmp_path, "--dry-run", "--datasets", "antmaze-umaze", "--methods", "rvs",
                     "gcreinsl-rvs", "--seeds", "2", script="reproduce.py")  # fmt: skip
    fig5[fig5.index("smoke")] = "paper"
    procs = [subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                              env=ENV, cwd=tmp_path) for cmd in (smoke, fig5)]  # fmt: skip
    (out, err), (fig5_out, fig5_err) = (proc.communicate(timeout=300) for proc in procs)
    assert procs[0].returncode == 0, err
    assert "m_ablation: 25 trials, in the order they would start:" in out
    assert out.count("pointmaze-medium, 1000 updates") == 25
    assert "expected wall" in out and out.strip().endswith("dry run, nothing started")
    # a smoke sweep says what it is, and what the paper-size one would take here
    assert "sweep: SMOKE RUN: 1000 updates per run on 100,000-transition datasets" in out
    assert "`python sweeps/m_ablation.py --preset paper` (about " in out
    assert procs[1].returncode == 0, fig5_err
    assert "reproduce: 4 trials" in fig5_out and "antmaze-umaze, 60000 updates" in fig5_out
    assert "1 dataset collection(s)" in fig5_out  # its data is not in the storage yet
    assert not (tmp_path / "ray").exists() and not (tmp_path / "mlflow.db").exists()


FIGURE_TRIALS = {  # the paper's methods x datasets x 5 seeds (sweeps/figures.py)
    "fig4-rvs": 60,
    "fig4-dt": 60,
    "fig5": 120,
    "fig6-m": 25,
    "fig6-l": 25,
    "k-ablation": 25,
    "table1": 90,  # 6 datasets x 3 methods x 5 seeds
}


def test_every_figure_has_a_command_with_a_dry_run(tmp_path):
    from sweeps.figures import FIGURES

    assert set(FIGURES) == set(FIGURE_TRIALS)
    procs = {}
    for name in FIGURES:
        cmd = sweep_cmd(tmp_path, name, "--dry-run", script="figures.py")
        cmd[cmd.index("smoke")] = "paper"
        procs[name] = subprocess.Popen(
            cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, env=ENV, cwd=tmp_path
        )
    for name, proc in procs.items():
        out, err = proc.communicate(timeout=300)
        assert proc.returncode == 0, err
        assert f": {FIGURE_TRIALS[name]} trials, in the order they would start:" in out, out
        assert "expected wall" in out and out.strip().endswith("dry run, nothing started")
    assert not (tmp_path / "ray").exists() and not (tmp_path / "mlflow.db").exists()
    bad = subprocess.run(
        [sys.executable, str(ROOT / "sweeps" / "figures.py"), "fig9"],
        capture_output=True, text=True, env=ENV, cwd=tmp_path,
    )  # fmt: skip
    assert bad.returncode == 2 and "invalid choice: 'fig9'" in bad.stderr


def _wait(predicate, timeout: float, proc: subprocess.Popen | None = None) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline:
        if predicate():
            return
        if proc is not None and proc.poll() is not None:
            raise AssertionError(f"the sweep exited early ({proc.returncode})")
        time.sleep(0.05)
    raise AssertionError("timed out waiting")


def first_checkpoint(tmp_path: Path, trial_id: str) -> Path:
    """The trial's first Tune checkpoint folder (it may not exist yet)."""
    trial_dirs = list((tmp_path / "ray").glob(f"*/*-{trial_id}"))
    return (trial_dirs[0] if trial_dirs else tmp_path / "none") / "checkpoint_000000"


RESUME_ARGS = ("--seeds", "2", "--m", "0.9", "--smoke-steps", "1500")


def _recorded_first_checkpoint(tmp_path: Path, trial_id: str) -> bool:
    """Whether Tune's newest experiment state has the trial's last result at its first
    checkpoint (the driver writes a trial's new checkpoint into it by the end of the step)."""
    states = sorted((tmp_path / "ray").glob("*/experiment_state-*.json"), key=os.path.getmtime)
    try:
        trial_data = json.loads(states[-1].read_text())["trial_data"] if states else []
    except (ValueError, OSError):  # being replaced
        return False
    for trial_json, run_json in trial_data:
        if json.loads(trial_json)["trial_id"] == trial_id:
            last = json.loads(run_json).get("last_result") or {}
            return last.get("checkpoint_dir_name") == "checkpoint_000000"
    return False


@pytest.mark.slow
def test_killed_driver_resumes_the_sweep(tmp_path):
    def ready():  # one trial finished, another between its two checkpoints, and recorded
        s = status(tmp_path).items()
        between = [k for k, v in s if v["step"] == 750]
        return (
            any(v["step"] == 1500 for _, v in s)
            and len(between) > 0
            and all(_recorded_first_checkpoint(tmp_path, k) for k in between)
        )

    with open(tmp_path / "first.log", "w") as log:
        proc = subprocess.Popen(
            sweep_cmd(tmp_path, *RESUME_ARGS),
            stdout=log,
            stderr=subprocess.STDOUT,
            env=ENV,
            cwd=tmp_path,
            start_new_session=True,
        )
        _wait(ready, 600, proc)
        kill_tree(proc)
    before = status(tmp_path)
    finished_before = {k for k, v in before.items() if v["step"] == 1500}
    interrupted = {k for k, v in before.items() if v["step"] == 750}
    assert finished_before and interrupted
    # ray-project/ray#27790 made on purpose: as if the driver had registered each interrupted
    # trial's next checkpoint, deleting the one its state names, and died before recording it
    for trial_id in interrupted:
        folder = first_checkpoint(tmp_path, trial_id)
        folder.rename(folder.with_name("checkpoint_000001"))
    _, parents, children = sweep_runs(tmp_path)
    assert any(r.info.status == "RUNNING" for r in [*parents, *children])  # what a crash leaves

    again = run_sweep(tmp_path, *RESUME_ARGS)
    assert "resuming the earlier run of this sweep" in again.stdout
    after = status(tmp_path)
    _, parents, children = sweep_runs(tmp_path)
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    assert len(children) == 4  # no duplicates
    assert {r.info.status for r in children} == {"FINISHED"}
    by_trial = {r.data.tags["gcrsl.trial_id"]: r for r in children}
    for trial_id in finished_before:  # not rerun
        assert after[trial_id] == before[trial_id]
        assert by_trial[trial_id].data.metrics["trial/resumed_from_step"] == 0
    for trial_id in interrupted:  # continued from its checkpoint, the repaired record's
        assert by_trial[trial_id].data.metrics["trial/resumed_from_step"] == 750
        assert after[trial_id]["step"] == 1500
        trial_dir = first_checkpoint(tmp_path, trial_id).parent
        # its next checkpoint got a new folder, and it is the one kept
        assert [p.name for p in trial_dir.glob("checkpoint_*")] == ["checkpoint_000002"]
        artifacts = client(tmp_path).list_artifacts(by_trial[trial_id].info.run_id, "policy")
        assert [a.path for a in artifacts] == ["policy/checkpoint.pt"]
    assert again.stdout.count("(ray-project/ray#27790); it resumes from") == len(interrupted)
    # the smoke preset's one label set (vae.seed 0: its plain and its TGDA part), computed
    # once for both seeds and not again after the kill
    assert sorted(x["seed"] for x in label_computations(tmp_path)) == [0, 0]
    # the resumed driver's own callback saw the work done after the resume (Tune calls the
    # callback it unpickled from the old state, ray-project/ray#41364)
    assert "sweep: " in again.stdout and any(
        "step 1500 success" in line for line in again.stdout.splitlines()
    )
    resumed_cpu = sum(
        by_trial[t].data.metrics["trial/cpu_seconds"] for t in set(by_trial) - finished_before
    )
    # the parent's total sums the same per-trial floats in another order, so it can fall short
    # of this sum in the last bit (CI, 2026-12-17: 33.989825999999994 against 33.989826)
    total = parents[0].data.metrics["sweep/trial_cpu_seconds"]
    assert resumed_cpu > 0 and total >= resumed_cpu * (1 - 1e-12)
    c = client(tmp_path)
    for trial_id in interrupted:  # every evaluation is in MLflow, before and after the resume
        history = c.get_metric_history(by_trial[trial_id].info.run_id, "eval/success")
        assert sorted({m.step for m in history}) == [750, 1500]


@pytest.mark.slow
def test_dead_worker_is_retried_from_its_checkpoint(tmp_path):
    proc = subprocess.Popen(
        sweep_cmd(tmp_path, *RESUME_ARGS),
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
        env=ENV,
        cwd=tmp_path,
    )
    killed = {}

    def kill_one():
        for trial_id, s in status(tmp_path).items():
            if s["step"] == 750:
                os.kill(s["pid"], signal.SIGKILL)
                killed[trial_id] = s["pid"]
                return True
        return False

    _wait(kill_one, 600, proc)
    out, _ = proc.communicate(timeout=900)
    assert proc.returncode == 0, out[-3000:]
    _, parents, children = sweep_runs(tmp_path)
    assert parents[0].info.status == "FINISHED" and len(children) == 4
    assert {r.info.status for r in children} == {"FINISHED"}
    (trial_id,) = killed
    run = next(r for r in children if r.data.tags["gcrsl.trial_id"] == trial_id)
    assert run.data.tags.get("gcrsl.retries") == "1"
    assert run.data.metrics["trial/resumed_from_step"] == 750
    assert status(tmp_path)[trial_id]["pid"] != killed[trial_id]


@pytest.mark.slow
def test_failed_trial_ends_failed_with_its_error(tmp_path):
    proc = subprocess.run(
        sweep_cmd(
            tmp_path,
            "--seeds",
            "1",
            "--m",
            "0.9",
            "--smoke-steps",
            "40",
            "--max-failures",
            "0",
            "--fail-run",
            "rvs-ref-seed0:20",
        ),
        capture_output=True,
        text=True,
        env=ENV,
        timeout=900,
        cwd=tmp_path,
    )
    assert proc.returncode != 0 and "1 trial(s) failed" in proc.stderr, proc.stderr[-2000:]
    c, parents, children = sweep_runs(tmp_path)
    by_name = {r.info.run_name: r for r in children}
    failed = by_name["rvs-ref-seed0"]
    assert failed.info.status == "FAILED"
    assert "injected failure at step 20" in failed.data.tags["gcrsl.error"]
    assert by_name["gcreinsl-rvs-0.9-seed0"].info.status == "FINISHED"
    assert (
        parents[0].info.status == "FAILED" and parents[0].data.metrics["sweep/failed_trials"] == 1
    )
    # the finished trials still make a report
    assert {a.path for a in c.list_artifacts(parents[0].info.run_id, "report")} >= {
        "report/ablation.md"
    }


def _free_port() -> int:
    import socket

    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.slow
def test_ray_job_submit_with_token_auth_lands_results_in_the_project(tmp_path):
    """The README's path: scripts/ray_head.sh starts a local head with token auth, and
    `ray job submit --working-dir .` runs the smoke sweep. A request or a submission without
    this user's token is refused; from a fresh environment (no Ray variables, only the
    user's home with the token the script made) the README's commands work. The driver runs
    in Ray's unpacked copy, and the results must still reach the project's mlruns/."""
    import tempfile
    import urllib.error
    import urllib.request

    ray = str(Path(sys.executable).parent / "ray")
    port, dashboard = _free_port(), _free_port()
    home = tmp_path / "home"  # this user's home: ~/.ray/auth_token is made there
    home.mkdir()
    # its own cluster beside any other on this machine: own ports, own temp root (short, for
    # Ray's socket paths), own current-cluster file; stopped by its processes, not `ray stop`
    temp = Path(tempfile.mkdtemp(prefix="rj", dir="/tmp"))
    # as in scripts/ray_head.sh: the head (and so the job's `python`) runs from the venv
    path = f"{Path(sys.executable).parent}{os.pathsep}/usr/bin{os.pathsep}/bin"
    fresh = {"HOME": str(home), "PATH": path, "RAY_TMPDIR": str(temp)}  # a new shell
    head_env = {
        **fresh,
        "GCRSL_VENV": str(Path(sys.executable).parent.parent),
        "GCRSL_RAY_PORT": str(port),
        "GCRSL_DASHBOARD_PORT": str(dashboard),
        "GCRSL_HEAD_CPUS": "2",
    }
    start = subprocess.run(
        [
            "bash",
            str(ROOT / "scripts" / "ray_head.sh"),
            "--temp-dir",
            str(temp / "ray"),
        ],
        capture_output=True,
        text=True,
        env=head_env,
        timeout=300,
    )
    try:
        assert start.returncode == 0, start.stdout[-2000:] + start.stderr[-2000:]
        token = (home / ".ray" / "auth_token").read_text().strip()
        assert token and token not in start.stdout + start.stderr  # never printed
        jobs_api = f"http://127.0.0.1:{dashboard}/api/jobs/"
        with pytest.raises(urllib.error.HTTPError) as refused:
            urllib.request.urlopen(jobs_api, timeout=30)
        assert refused.value.code in (401, 403)
        request = urllib.request.Request(jobs_api, headers={"Authorization": f"Bearer {token}"})
        with urllib.request.urlopen(request, timeout=30) as answer:
            assert answer.status == 200

        runtime_env = {
            "env_vars": {"GCRSL_PROJECT_DIR": str(tmp_path), "RAY_JOB_STOP_WAIT_TIME_S": "60"},
            "excludes": [".git", ".venv", "mlruns", "ray_results", "runs", "data"],
        }
        submit = [
            ray,
            "job",
            "submit",
            "--address",
            f"http://127.0.0.1:{dashboard}",
            "--working-dir",
            str(ROOT),
            "--runtime-env-json",
            json.dumps(runtime_env),
            "--",
            "python",
            "sweeps/m_ablation.py",
            "--preset",
            "smoke",
            "--seeds",
            "1",
            "--m",
            "0.9",
            "--smoke-steps",
            "20",
        ]
        # another user's shell: no token, so the job server refuses the job
        stranger = {**fresh, "HOME": str(tmp_path / "elsewhere")}
        denied = subprocess.run(submit, capture_output=True, text=True, env=stranger, timeout=300)
        assert denied.returncode != 0
        assert "Authentication" in denied.stdout + denied.stderr, denied.stderr[-2000:]
        deadline = time.time() + 120
        while True:  # the head's job agent can take a while to come up on a loaded machine
            job = subprocess.run(submit, capture_output=True, text=True, env=fresh, timeout=900)
            if "No available agent" not in job.stderr or time.time() > deadline:
                break
            time.sleep(3)
        assert job.returncode == 0, job.stdout[-3000:] + job.stderr[-2000:]
        # the workers' own output reaches the job's logs (what `ray job logs -f` shows)
        assert "gcrsl trial rvs-ref-seed0: 1 CPU(s) on node" in job.stdout, job.stdout[-3000:]
        # the README's follow-up commands, from the same kind of fresh shell
        for follow_up in (
            [ray, "job", "list", "--address", f"http://127.0.0.1:{dashboard}"],
            [ray, "status", "--address", f"127.0.0.1:{port}"],
        ):
            done = subprocess.run(follow_up, capture_output=True, text=True, env=fresh, timeout=120)
            assert done.returncode == 0, (follow_up, done.stderr[-2000:])
        db = tmp_path / "mlruns" / "mlflow.db"
        assert db.exists() and (tmp_path / "ray_results").is_dir()
        from mlflow import MlflowClient

        c = MlflowClient(f"sqlite:///{db}")
        runs = c.search_runs([e.experiment_id for e in c.search_experiments()])
        assert {r.info.status for r in runs} == {"FINISHED"} and len(runs) == 3
        (sweep_dir,) = (tmp_path / "ray_results").glob("m_ablation-smoke-*")
        assert not (ROOT / "ray_results" / sweep_dir.name).exists()  # nothing in the checkout
    finally:
        stop_cluster(temp)


def stop_cluster(temp: Path) -> None:
    """Kill the processes of the Ray cluster whose temp root is `temp`, and only those
    (`ray stop` would stop every Ray on the machine). SIGTERM, then SIGKILL what is left."""

    def ours() -> list[int]:
        # -ww: whole command lines (ps cuts them to $COLUMNS otherwise)
        ps = ["ps", "-eww", "-o", "pid=,args="]
        out = subprocess.run(ps, capture_output=True, text=True).stdout
        return [int(line.split()[0]) for line in out.splitlines() if str(temp) in line]

    for sig, wait in ((signal.SIGTERM, 10.0), (signal.SIGKILL, 5.0)):
        for pid in ours():
            with contextlib.suppress(ProcessLookupError):
                os.kill(pid, sig)
        deadline = time.time() + wait
        while ours() and time.time() < deadline:
            time.sleep(0.2)


def test_driver_in_rays_copy_refuses_default_paths(tmp_path):
    copy = tmp_path / "session" / "runtime_resources" / "working_dir_files" / "_ray_pkg_abc"
    copy.mkdir(parents=True)
    for folder in ("sweeps", "trainables", "gcrsl"):
        subprocess.run(["cp", "-r", str(ROOT / folder), str(copy / folder)], check=True)
    env = {k: v for k, v in ENV.items() if k != "GCRSL_PROJECT_DIR"}
    env["PYTHONPATH"] = str(copy)  # what Ray's working_dir does: the copy comes first
    proc = subprocess.run(
        [sys.executable, "sweeps/m_ablation.py", "--preset", "smoke"],
        capture_output=True,
        text=True,
        env=env,
        cwd=copy,
        timeout=120,
    )
    assert proc.returncode != 0
    assert "runs in Ray's copy of the working directory" in proc.stderr, proc.stderr[-2000:]
    code = (
        "from sweeps.options import SweepOptions; from sweeps.plan import "
        "resolve_paths; print(resolve_paths(SweepOptions()))"
    )
    proc = subprocess.run(
        [sys.executable, "-c", code],
        capture_output=True,
        text=True,
        cwd=copy,
        env={**env, "GCRSL_PROJECT_DIR": str(tmp_path / "proj")},
        timeout=120,
    )
    assert proc.returncode == 0, proc.stderr
    assert f"sqlite:///{tmp_path / 'proj' / 'mlruns' / 'mlflow.db'}" in proc.stdout
    assert str(tmp_path / "proj" / "ray_results") in proc.stdout


@pytest.mark.slow
@pytest.mark.parametrize(
    ("script", "extra", "runs"),
    [
        ("k_ablation.py", ["--K", "2", "3"], 3),
        ("l_ablation.py", ["--L", "5"], 2),
        ("main_comparison.py", ["--families", "rvs", "--datasets", "pointmaze-umaze"], 4),
        ("optuna_search.py", ["--trials", "2"], 2),
        ("reproduce.py", ["--datasets", "pointmaze-umaze"], 5),
        ("figures.py", ["fig4-dt", "--datasets", "pointmaze-umaze"], 4),  # Fig. 4's DT panel
        # the --variants table (8 variants, 4 label sets) has a unit test; here two of them,
        # their label sets precomputed: the plain set that trains their VAE, then the two
        (
            "reproduce.py",
            [
                "--variant",
                "aug:augment=sgda",
                "--variant",
                "clamp:q_condition=clamp",
                "--datasets",
                "pointmaze-umaze",
                "--precompute-labels",
            ],
            3,
        ),
    ],
)
def test_every_sweep_runs_at_a_tiny_size(tmp_path, script, extra, runs):
    more = ["--optuna-storage", f"sqlite:///{tmp_path / 'optuna.db'}"] if "optuna" in script else []
    done = run_sweep(tmp_path, "--seeds", "1", "--smoke-steps", "10", *extra, *more,
                     script=script)  # fmt: skip
    if "--precompute-labels" in extra:
        assert re.search(r"computing 3 label set\(s\) on \d+ CPU\(s\), in 2 wave", done.stdout)
        assert "label set 3 of 3 ready" in done.stdout
    c, parents, children = sweep_runs(tmp_path)
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    assert len(children) == runs and {r.info.status for r in children} == {"FINISHED"}
    assert "report/ablation.png" in {
        a.path for a in c.list_artifacts(parents[0].info.run_id, "report")
    }
    local = Path(c.download_artifacts(parents[0].info.run_id, "report", str(tmp_path / "dl")))
    table = pq.read_table(local / "ablation.parquet").to_pylist()
    if script == "reproduce.py" and "--variant" not in extra:
        assert [r["value"] for r in table] == [
            "rvs",
            "rvs+sgda",
            "rvs+tgda",
            "gcreinsl-rvs",
            "gcreinsl-rvs+sgda",
        ]
    if script == "figures.py":
        assert [r["value"] for r in table] == ["dt", "dt+sgda", "dt+tgda", "gcreinsl-dt"]
    if "--variant" in extra:  # the variants, then the rvs reference
        assert [r["value"] for r in table] == ["aug", "clamp", "rvs"]
    if script == "main_comparison.py":  # datasets are the series, methods the x axis
        assert {r["method"] for r in table} == {"pointmaze-umaze"}
        assert [r["value"] for r in table] == ["rvs", "rvs+sgda", "rvs+tgda", "gcreinsl-rvs"]
    if script == "k_ablation.py":
        assert [(r["method"], r["value"]) for r in table] == [
            ("gcreinsl-dt", "2"),
            ("gcreinsl-dt", "3"),
            ("dt", None),
        ]
    if "optuna" in script:
        import optuna

        (study,) = optuna.study.get_all_study_summaries(f"sqlite:///{tmp_path / 'optuna.db'}")
        assert study.n_trials == 2


@pytest.mark.slow
@pytest.mark.parametrize("signum", [signal.SIGTERM, signal.SIGINT])
def test_a_stop_signal_leaves_no_run_running(tmp_path, signum):
    """`ray job stop` sends SIGTERM, Ctrl-C SIGINT: every open run must end KILLED, and no
    interrupted trial may pass for finished with a mid-training score."""
    args = ("--seeds", "1", "--m", "0.9", "--smoke-steps", "600")  # two trials, 300-step evals
    proc = subprocess.Popen(sweep_cmd(tmp_path, *args), stdout=subprocess.DEVNULL,
                            stderr=subprocess.DEVNULL, env=ENV, cwd=tmp_path,
                            start_new_session=True)  # fmt: skip
    _wait(lambda: any(v["step"] >= 300 for v in status(tmp_path).values()), 600, proc)
    proc.send_signal(signum)
    assert proc.wait(timeout=120) != 0
    _, parents, children = sweep_runs(tmp_path)
    statuses = {r.info.status for r in [*parents, *children]}
    assert "RUNNING" not in statuses and parents[0].info.status == "KILLED"
    assert "KILLED" in {r.info.status for r in children}
    steps = {t: v["step"] for t, v in status(tmp_path).items()}
    for run in children:  # only a trial that reached its last step may end FINISHED
        if run.info.status == "FINISHED":
            assert steps[run.data.tags["gcrsl.trial_id"]] == 600
    kill_tree(proc)  # whatever of the local Ray is left


@pytest.mark.slow
def test_ctrl_c_while_label_sets_are_precomputed_ends_the_sweep_killed(tmp_path):
    """With --precompute-labels the driver first waits on its label sets' Ray tasks, for
    tens of minutes at paper size; Ctrl-C there must end it within seconds, its parent run
    KILLED and no trial started, not once the sets are done."""
    log = tmp_path / "driver.log"
    args = ("--seeds", "1", "--L", "1000", "--precompute-labels")  # one slow set (L = 1000)
    with log.open("w") as out:
        proc = subprocess.Popen(sweep_cmd(tmp_path, *args, script="l_ablation.py"), stdout=out,
                                stderr=subprocess.STDOUT, env=ENV, cwd=tmp_path,
                                start_new_session=True)  # fmt: skip
    try:
        _wait(lambda: "label set(s) on" in log.read_text(), 600, proc)
        time.sleep(3)  # in the wait now
        assert "ready" not in log.read_text(), "the label set was done before the signal"
        proc.send_signal(signal.SIGINT)
        sent = time.monotonic()
        assert proc.wait(timeout=90) != 0
        assert time.monotonic() - sent < 60, log.read_text()
        _, parents, children = sweep_runs(tmp_path)
        assert [p.info.status for p in parents] == ["KILLED"]
        assert children == []  # no trial had started
    finally:
        kill_tree(proc)


def test_a_stale_checkpoint_record_moves_to_the_trials_newer_checkpoint(tmp_path):
    """ray-project/ray#27790: the state names checkpoint_000001, which Tune deleted after it
    registered checkpoint_000002; the record moves there, and the folder index moves on."""
    from types import SimpleNamespace

    from ray.train._internal.session import _TrainingResult
    from ray.tune import Checkpoint

    from sweeps.stale_checkpoints import repair_stale_checkpoint

    trial_dir = tmp_path / "trial"
    for name in ("checkpoint_000002", "checkpoint_000000_tmp"):  # the second: not Tune's name
        (trial_dir / name).mkdir(parents=True)
        (trial_dir / name / "checkpoint.pt").write_bytes(b"state")
    (trial_dir / "checkpoint_000003").mkdir()  # left empty by a dying driver: not a state
    result = _TrainingResult(Checkpoint(str(trial_dir / "checkpoint_000001")), {"step": 750})
    invalidated = []
    trial = SimpleNamespace(
        latest_checkpoint_result=result,
        storage=SimpleNamespace(current_checkpoint_index=1),  # the recorded one's number
        invalidate_json_state=lambda: invalidated.append("trial"),
        run_metadata=SimpleNamespace(invalidate_cache=lambda: invalidated.append("metadata")),
    )
    assert repair_stale_checkpoint(trial) == str(trial_dir / "checkpoint_000002")
    assert result.checkpoint.path == str(trial_dir / "checkpoint_000002")
    # as if checkpoint_000002 had been registered: the next one is checkpoint_000003
    assert trial.storage.current_checkpoint_index == 2
    assert invalidated == ["trial", "metadata"]
    assert repair_stale_checkpoint(trial) is None  # it exists now: nothing to do
    # no newer checkpoint of the trial: left for Tune to report
    result.checkpoint = Checkpoint(str(trial_dir / "checkpoint_000005"))
    assert repair_stale_checkpoint(trial) is None
    assert result.checkpoint.path == str(trial_dir / "checkpoint_000005")
    trial.latest_checkpoint_result = None  # a trial that never saved one
    assert repair_stale_checkpoint(trial) is None


@pytest.mark.slow
def test_table1_smoke_runs_through_the_platform_and_reports_like_the_paper(tmp_path):
    """`python sweeps/table1.py --preset smoke` on a small D4RL-protocol collection: the three
    methods finish under one parent, and the report lays them out beside the paper's."""
    run_sweep(
        tmp_path,
        *("--datasets", "antmaze-v2-umaze", "--seeds", "1", "--smoke-steps", "10"),
        script="table1.py",
    )
    _, parents, children = sweep_runs(tmp_path)
    assert len(parents) == 1 and parents[0].info.status == "FINISHED"
    assert {r.info.status for r in children} == {"FINISHED"}
    params = {r.data.tags["gcrsl.swept_value"]: r.data.params for r in children}
    assert set(params) == {"dt", "reinformer", "gcreinsl-dt"}
    assert params["dt"]["condition"] == params["reinformer"]["condition"] == "return"
    assert params["gcreinsl-dt"]["condition"] == "goal"
    assert {p["transitions"] for p in params.values()} == {"5000"}
    record = tmp_path / "table1.json"
    subprocess.run(
        [sys.executable, "-m", "sweeps.report", "--sweep", parents[0].info.run_id,
         "--tracking-uri", f"sqlite:///{tmp_path / 'mlflow.db'}", "--json", str(record)],
        check=True, capture_output=True, cwd=ROOT, env=ENV,
    )  # fmt: skip
    out = subprocess.run(
        [sys.executable, "-m", "sweeps.table1_report", "--records", str(record)],
        capture_output=True, text=True, cwd=ROOT, env=ENV,
    )  # fmt: skip
    assert out.returncode == 0, out.stderr
    (umaze,) = [line for line in out.stdout.splitlines() if line.startswith("| umaze |")]
    assert umaze.count("(n=1)") == 3 and "64.5 ± 2.1" in umaze
