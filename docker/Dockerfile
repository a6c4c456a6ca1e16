# The gcrsl cluster image: one image for the Ray head and the workers, the project installed.
#   docker build -f docker/Dockerfile -t gcrsl:latest .
# CPU torch by default; for GPU nodes pass a CUDA wheel index, e.g.
#   --build-arg TORCH_INDEX=https://download.pytorch.org/whl/cu128 --build-arg TORCH_SPEC=torch
# and run sweeps with --gpus-per-trial (trials then train with --device cuda). The CUDA path
# is tested on CPU in CI (device=cpu through the same code); docs/benchmarks.md says where it
# was run on a GPU.
FROM python:3.11-slim

ARG TORCH_SPEC="torch==2.13.0"
ARG TORCH_INDEX="https://download.pytorch.org/whl/cpu"

ENV PYTHONUNBUFFERED=1 \
    PIP_NO_CACHE_DIR=1 \
    PIP_DISABLE_PIP_VERSION_CHECK=1 \
    MUJOCO_GL=egl \
    GCRSL_PROJECT_DIR=/opt/gcrsl \
    GCRSL_DATA_DIR=/var/lib/gcrsl/datasets

# git records the code version in MLflow; libgl/libegl let MuJoCo load headless
RUN apt-get update \
    && apt-get install -y --no-install-recommends git libgl1 libegl1 procps \
    && rm -rf /var/lib/apt/lists/*

WORKDIR /opt/gcrsl
# constraints.txt is the lock scripts/setup.sh installs from too: image, CI and clients match
COPY constraints.txt pyproject.toml README.md ./
# TORCH_SPEC is pinned (torch==2.13.0) unless a build overrides it; hadolint cannot see that
# hadolint ignore=DL3013
RUN pip install --index-url "${TORCH_INDEX}" "${TORCH_SPEC}"
COPY gcrsl ./gcrsl
COPY trainables ./trainables
COPY sweeps ./sweeps
RUN pip install --constraint constraints.txt --editable . \
    && python -c "import gcrsl.mazes, gcrsl.sim, ray, mlflow, torch"

RUN useradd --create-home --uid 1000 ray \
    && mkdir -p /var/lib/gcrsl/datasets \
    && chown -R 1000 /var/lib/gcrsl /opt/gcrsl
USER 1000

# Ray's ports: GCS 6379, dashboard and job server 8265, client 10001
EXPOSE 6379 8265 10001
CMD ["ray", "start", "--head", "--block", "--dashboard-host", "0.0.0.0"]
