"""The smoke sweep across a two-node Ray cluster with an MLflow tracking server, all on
loopback: `ray start` twice (a head and a worker node, separate temp dirs and ports), shared
storage (a common local folder, as NFS would be), `mlflow server` with served artifacts.

Opt-in (`-m cluster`; about 4 minutes on two cores, which the CI budget does not leave):

    .venv/bin/python -m pytest -m cluster tests/test_cluster.py
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
import urllib.request
from pathlib import Path

import pytest
from test_sweeps import ENV, ROOT, _free_port, stop_cluster

pytestmark = pytest.mark.cluster
BIN = Path(sys.executable).parent


def _start_node(temp: Path, head_port: int | None, env: dict) -> int:
    """Start one Ray node with one CPU; the head when head_port is None. Returns the GCS port."""
    port = head_port or _free_port()
    common = ["--num-cpus", "1", "--temp-dir", str(temp / "ray"), "--disable-usage-stats",
              "--dashboard-agent-listen-port", str(_free_port()),
              "--node-ip-address", "127.0.0.1"]  # fmt: skip
    if head_port is None:
        args = ["--head", "--port", str(port), "--include-dashboard", "false",
                "--ray-client-server-port", str(_free_port())]  # fmt: skip
    else:
        args = ["--address", f"127.0.0.1:{head_port}"]
    proc = subprocess.run([str(BIN / "ray"), "start", *args, *common], capture_output=True,
                          text=True, env={**env, "RAY_TMPDIR": str(temp)}, timeout=300)  # fmt: skip
    assert proc.returncode == 0, proc.stderr[-3000:]
    return port


def _wait_http(url: str, timeout: float) -> None:
    deadline = time.time() + timeout
    while time.time() < deadline:
        try:
            with urllib.request.urlopen(url, timeout=2):
                return
        except OSError:
            time.sleep(0.5)
    raise AssertionError(f"{url} did not answer in {timeout} s")


def test_smoke_sweep_on_two_nodes_with_an_mlflow_server(tmp_path):
    head_tmp = Path(tempfile.mkdtemp(prefix="rh", dir="/tmp"))
    worker_tmp = Path(tempfile.mkdtemp(prefix="rw", dir="/tmp"))
    shared = tmp_path / "shared"  # Tune storage, label cache and datasets of both nodes
    mlflow_port = _free_port()
    env = {**ENV, "PATH": f"{BIN}{os.pathsep}{ENV.get('PATH', '')}"}
    server = subprocess.Popen(
        [str(BIN / "mlflow"), "server", "--host", "127.0.0.1", "--port", str(mlflow_port),
         "--backend-store-uri", f"sqlite:///{tmp_path / 'server.db'}",
         "--artifacts-destination", str(tmp_path / "server-artifacts"), "--serve-artifacts",
         "--workers", "1"],
        stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL, env=env, start_new_session=True,
    )  # fmt: skip
    try:
        _wait_http(f"http://127.0.0.1:{mlflow_port}/health", 120)
        port = _start_node(head_tmp, None, env)
        _start_node(worker_tmp, port, env)
        sweep = subprocess.run(
            [sys.executable, str(ROOT / "sweeps" / "m_ablation.py"), "--preset", "smoke",
             "--seeds", "1", "--m", "0.9", "--smoke-steps", "20",
             "--address", f"127.0.0.1:{port}", "--storage", str(shared),
             "--tracking-uri", f"http://127.0.0.1:{mlflow_port}",
             "--status-dir", str(shared / "status")],
            capture_output=True, text=True, env=env, timeout=900, cwd=tmp_path,
        )  # fmt: skip
        assert sweep.returncode == 0, sweep.stdout[-3000:] + sweep.stderr[-3000:]
        statuses = [json.loads(p.read_text()) for p in (shared / "status").glob("*.json")]
        # one CPU per node and two trials at once: both nodes trained
        assert len({s["node_id"] for s in statuses}) == 2, statuses
        from mlflow import MlflowClient

        client = MlflowClient(f"http://127.0.0.1:{mlflow_port}")
        runs = client.search_runs([e.experiment_id for e in client.search_experiments()])
        assert {r.info.status for r in runs} == {"FINISHED"} and len(runs) == 3
        parent = next(r for r in runs if r.data.tags.get("gcrsl.role") == "sweep")
        artifacts = {a.path for a in client.list_artifacts(parent.info.run_id, "report")}
        assert "report/ablation.md" in artifacts  # uploaded through the server
        assert any((tmp_path / "server-artifacts").rglob("ablation.md"))
    finally:
        stop_cluster(worker_tmp)
        stop_cluster(head_tmp)
        server.terminate()
        server.wait(timeout=30)
