#!/usr/bin/env bash
# Create the virtual environment and install gcrsl with its dev tools. Safe to rerun.
#
# torch: with no torch in the venv this installs GCRSL_TORCH_VERSION (default 2.13.0, the CPU
# wheel on our machines). To use a newer torch or a CUDA build, install it into the venv first
# (or set GCRSL_TORCH_VERSION); an installed torch >= 2.13 is kept as it is.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=${GCRSL_VENV:-.venv}
PYTHON=${PYTHON:-python3}

if [ ! -x "$VENV/bin/python" ]; then
  echo "setup: creating $VENV"
  "$PYTHON" -m venv "$VENV"
fi
PIP=("$VENV/bin/python" -m pip --disable-pip-version-check)

stamp="$VENV/.gcrsl-installed"
want=$(cat pyproject.toml constraints.txt | sha256sum | cut -c1-16)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && "$VENV/bin/python" -c "import gcrsl, torch" 2>/dev/null; then
  exit 0
fi
if ! "$VENV/bin/python" -c "import torch" 2>/dev/null; then
  echo "setup: installing torch==${GCRSL_TORCH_VERSION:-2.13.0}"
  "${PIP[@]}" install -q "torch==${GCRSL_TORCH_VERSION:-2.13.0}"
fi
echo "setup: installing gcrsl and its dependencies"
log=$(mktemp)
# constraints.txt pins every package to the versions the suite ran with (the image uses it too)
if ! "${PIP[@]}" install -q -c constraints.txt -e ".[dev,ant]" >"$log" 2>&1; then
  cat "$log"
  exit 1
fi
grep -v -e "^WARNING: Location" -e "^\s*$" "$log" || true  # this machine's pip prints index noise
rm -f "$log"
"$VENV/bin/python" -c "import gcrsl, torch, ray, mlflow" # fails loudly if the install did not take
echo "$want" > "$stamp"
