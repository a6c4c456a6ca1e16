"""The Ray cluster of a sweep: start or join it, check it answers, what it holds."""

from __future__ import annotations

import os
import socket
import time
from dataclasses import dataclass
from pathlib import Path
from urllib.parse import urlsplit

from sweeps.options import SweepOptions

# how long a named cluster may take to answer before the sweep gives up (seconds)
CONNECT_TIMEOUT_S = float(os.environ.get("GCRSL_RAY_CONNECT_TIMEOUT_S", "15"))


def init_ray(address: str | None) -> None:
    """Connect to the cluster at `address` (else $RAY_ADDRESS), or start a local instance.

    Without an address the sweep starts its own local Ray: plain `ray.init()` would attach
    to whatever cluster Ray's current-cluster file names, and when that head died without
    `ray stop` it retries the dead address forever. With an address, a head that does not
    answer within CONNECT_TIMEOUT_S is a one-line error naming it."""
    import ray  # deferred: importing ray takes seconds, and planning runs without it

    # Tune warns when saving its experiment state takes long; on a loaded 2-CPU box it does.
    os.environ.setdefault("TUNE_WARN_EXCESSIVE_EXPERIMENT_CHECKPOINT_SYNC_THRESHOLD_S", "0")
    address = address or os.environ.get("RAY_ADDRESS")
    if not address or address == "local":
        ray.init(address="local", log_to_driver=False, include_dashboard=False)
        return
    check_reachable(address)
    ray.init(address=address, log_to_driver=True)


def check_reachable(address: str, timeout: float = CONNECT_TIMEOUT_S) -> None:
    """Raise SystemExit (one line) unless something listens at a Ray address's host:port.

    Takes the forms `ray.init` takes: host:port (the GCS), ray://host:port (Ray Client);
    "auto" reads Ray's current-cluster file."""
    target = address
    if address == "auto":
        from ray._common.utils import get_ray_address_file  # deferred: ray is heavy

        path = Path(get_ray_address_file(None))
        if not path.exists():
            raise SystemExit(
                f"sweep: error: --address auto, but no Ray cluster was started here "
                f"({path} is missing)"
            )
        target = path.read_text().strip()
    parts = urlsplit(target if "://" in target else f"gcs://{target}")
    if parts.hostname is None or parts.port is None:
        raise SystemExit(
            f"sweep: error: Ray address {address!r} is not host:port or ray://host:port"
        )
    deadline = time.monotonic() + timeout
    while True:
        try:
            with socket.create_connection((parts.hostname, parts.port), timeout=min(timeout, 5.0)):
                return
        except OSError as exc:
            if time.monotonic() >= deadline:
                raise SystemExit(
                    f"sweep: error: no Ray cluster answers at {address} ({exc.strerror or exc} "
                    f"for {timeout:.0f} s); start one (ray start --head) or leave out "
                    "--address and RAY_ADDRESS to run on a local instance"
                ) from None
            time.sleep(1.0)


def largest_node_cpus() -> int:
    """CPUs of the cluster's largest live node: what one task or trial can get at most."""
    import ray  # deferred: ray is heavy

    nodes = [n for n in ray.nodes() if n.get("Alive")]
    return max([int(n["Resources"].get("CPU", 0)) for n in nodes] or [1])


@dataclass(frozen=True)
class Cluster:
    """What the sweep runs on: all CPUs and GPUs of the cluster."""

    cpus: int  # all CPUs of the cluster
    gpus: float


def connect(options: SweepOptions) -> Cluster:
    """Start or join Ray, and check the per-trial resources fit one node."""
    import ray  # deferred: ray is heavy

    init_ray(options.address)
    resources = ray.cluster_resources()
    cluster = Cluster(cpus=int(resources.get("CPU", 1)), gpus=float(resources.get("GPU", 0)))
    widest = largest_node_cpus()
    if options.cpus_per_trial > widest:
        raise SystemExit(
            f"sweep: error: --cpus-per-trial {options.cpus_per_trial} exceeds the "
            f"{widest} CPUs of the cluster's largest node"
        )
    if options.gpus_per_trial > cluster.gpus:
        raise SystemExit(
            f"sweep: error: --gpus-per-trial {options.gpus_per_trial} exceeds the "
            f"cluster's {cluster.gpus:g} GPUs"
        )
    return cluster
