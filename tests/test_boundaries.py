"""The shape of the project: gcrsl is importable and trains without Ray or MLflow, and the
cluster recipe points at files that exist."""

import re
import subprocess
import sys
from pathlib import Path

import yaml

ROOT = Path(__file__).resolve().parent.parent


def test_gcrsl_imports_and_trains_without_ray_or_mlflow(data_dir, tmp_path):
    code = f"""
import sys
sys.modules["ray"] = None  # any import of ray or mlflow now fails
sys.modules["mlflow"] = None
import gcrsl.cli, gcrsl.collect, gcrsl.evaluate, gcrsl.train
from gcrsl.algos import build_algorithm
from gcrsl.config import TrainConfig
from gcrsl.labels import VAEConfig
from gcrsl.train import train
r = train(TrainConfig(algo="gcreinsl-rvs", dataset="pointmaze-umaze", steps=2, eval_every=2,
                      eval_episodes=1, transitions=3000, hidden_dim=16,
                      vae=VAEConfig(width=8, steps=3, samples=2)),
          data_dir={str(data_dir)!r}, cache={str(tmp_path)!r})
print(r.metrics["eval/success"])
"""
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=300)
    assert proc.returncode == 0, proc.stderr[-2000:]


def test_library_never_imports_the_platform():
    for path in (ROOT / "gcrsl").rglob("*.py"):
        text = path.read_text()
        assert not re.search(r"^\s*(from|import) (trainables|sweeps)\b", text, re.M), path
        assert not re.search(r"^\s*(from|import) (ray|mlflow|optuna)\b", text, re.M), path


def test_dockerfile_copies_what_exists():
    dockerfile = (ROOT / "docker" / "Dockerfile").read_text()
    for source in re.findall(r"^COPY (\S+)", dockerfile, re.M):
        assert (ROOT / source).exists(), source


def test_kuberay_recipe_runs_an_existing_sweep_against_a_tracking_server():
    docs = list(yaml.safe_load_all((ROOT / "docker" / "kuberay-sweep.yaml").read_text()))
    kinds = {d["kind"] for d in docs}
    assert {"RayJob", "Deployment", "Service"} <= kinds
    job = next(d for d in docs if d["kind"] == "RayJob")
    entry = job["spec"]["entrypoint"]
    script = re.search(r"/opt/gcrsl/(sweeps/\w+\.py)", entry).group(1)
    assert (ROOT / script).exists()
    assert "--tracking-uri http://mlflow" in entry
    lock = (ROOT / "constraints.txt").read_text()
    ray_version = re.search(r"^ray==(\S+)$", lock, re.M).group(1)
    assert job["spec"]["rayClusterSpec"]["rayVersion"] == ray_version
    # what made the shipped recipe fail: every pod uses the local image as it is, MLflow
    # accepts the service's Host header, S3 credentials and the auth mode reach every node
    cluster = job["spec"]["rayClusterSpec"]
    pods = [cluster["headGroupSpec"]["template"]] + [
        g["template"] for g in cluster["workerGroupSpecs"]
    ]
    mlflow = next(d for d in docs if d["kind"] == "Deployment")
    for container in [c for p in pods for c in p["spec"]["containers"]] + mlflow["spec"][
        "template"
    ]["spec"]["containers"]:
        assert container["imagePullPolicy"] == "IfNotPresent" and container["image"] != (
            "gcrsl:latest"
        )
    # token auth on every node, on the job's driver and on the pod that submits it
    token = {"secretKeyRef": {"name": "gcrsl-ray-token", "key": "auth_token"}}
    submitter = job["spec"]["submitterPodTemplate"]["spec"]["containers"]
    for pod in pods:
        (container,) = pod["spec"]["containers"]
        assert {"secretRef": {"name": "gcrsl-s3"}} in container["envFrom"]
    for container in [c for p in pods for c in p["spec"]["containers"]] + submitter:
        assert {"name": "RAY_AUTH_MODE", "value": "token"} in container["env"]
        assert {"name": "RAY_AUTH_TOKEN", "valueFrom": token} in container["env"]
    driver_env = yaml.safe_load(job["spec"]["runtimeEnvYAML"])["env_vars"]
    assert driver_env["RAY_AUTH_MODE"] == "token"
    allowed = mlflow["spec"]["template"]["spec"]["containers"][0]["command"]
    hosts = allowed[allowed.index("--allowed-hosts") + 1].split(",")
    assert "mlflow.default.svc.cluster.local:5000" in hosts
    assert any(d["kind"] == "Secret" and d["metadata"]["name"] == "gcrsl-s3" for d in docs)
    assert (ROOT / ".dockerignore").exists()


def test_setup_and_the_image_install_from_one_lock():
    """constraints.txt pins every dependency; setup.sh and the Dockerfile both use it, and
    this environment is what it says (so goldens and timings name a known stack)."""
    import tomllib
    from importlib.metadata import version

    pins = {}
    for line in (ROOT / "constraints.txt").read_text().splitlines():
        if line and not line.startswith("#"):
            name, pinned = line.split("==")
            pins[re.sub(r"[-_.]+", "-", name).lower()] = pinned
    project = tomllib.loads((ROOT / "pyproject.toml").read_text())["project"]
    for spec in project["dependencies"] + project["optional-dependencies"]["dev"]:
        name = re.sub(r"[-_.]+", "-", re.split(r"[\[<>=~! ]", spec)[0]).lower()
        if name == "torch":  # pinned apart: GCRSL_TORCH_VERSION / TORCH_SPEC
            assert name not in pins
            continue
        assert name in pins, f"{name} is not in constraints.txt (scripts/lock.sh)"
        assert version(name) == pins[name], f"{name} {version(name)} != lock {pins[name]}"
    assert "-c constraints.txt" in (ROOT / "scripts" / "setup.sh").read_text()
    assert "--constraint constraints.txt" in (ROOT / "docker" / "Dockerfile").read_text()


def _imports(path: Path) -> set[str]:
    """Every module `path` imports, at the top or inside a function (ast, so a local import
    that would hide an import circle counts like any other)."""
    import ast

    package = ".".join(path.relative_to(ROOT).with_suffix("").parts[:-1])
    found = set()
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):  # imports only for type checkers never run: not an edge
        if isinstance(node, ast.If) and "TYPE_CHECKING" in ast.unparse(node.test):
            node.body = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            found |= {a.name for a in node.names}
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:  # relative: from the file's package
                parts = package.split(".")[: len(package.split(".")) - node.level + 1]
                base = ".".join([*parts, base] if base else parts)
            found.add(base)
            found |= {f"{base}.{a.name}" for a in node.names}  # `from pkg import module`
    return found


def _module_graph() -> dict[str, set[str]]:
    modules = {}
    for top in ("gcrsl", "sweeps", "trainables"):
        for path in (ROOT / top).rglob("*.py"):
            parts = path.relative_to(ROOT).with_suffix("").parts
            name = ".".join(parts[:-1] if parts[-1] == "__init__" else parts)
            modules[name] = path
    return {m: {i for i in _imports(p) if i in modules and i != m} for m, p in modules.items()}


def test_no_import_circle_even_through_function_local_imports():
    graph = _module_graph()
    # a package's __init__ that re-exports its submodules is not a circle with them
    graph = {m: {d for d in deps if not m.startswith(d + ".")} for m, deps in graph.items()}
    index, low, stack, on_stack, circles = {}, {}, [], set(), []

    def visit(v: str) -> None:  # Tarjan's strongly connected components
        index[v] = low[v] = len(index)
        stack.append(v)
        on_stack.add(v)
        for w in graph[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on_stack:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            component = []
            while True:
                w = stack.pop()
                on_stack.discard(w)
                component.append(w)
                if w == v:
                    break
            if len(component) > 1:
                circles.append(sorted(component))

    for v in sorted(graph):
        if v not in index:
            visit(v)
    assert circles == [], f"import circles: {circles}"


def test_layers_point_inward_and_only_the_cli_imports_the_cli():
    graph = _module_graph()
    for module, deps in graph.items():
        if module.startswith("trainables"):
            assert not {d for d in deps if d.startswith("sweeps")}, module
        if not module.startswith(("gcrsl.cli", "gcrsl.commands", "sweeps.cli_reference")):  # CLI
            assert "gcrsl.cli" not in deps, f"{module} imports gcrsl.cli"
