#!/usr/bin/env bash
# Refresh constraints.txt, the lock, from a fresh venv built from pyproject.toml's ranges;
# then run the tests and commit both. torch stays pinned apart (GCRSL_TORCH_VERSION).
set -euo pipefail
cd "$(dirname "$0")/.."
tmp=$(mktemp -d)
python3 -m venv "$tmp/venv"
"$tmp/venv/bin/pip" install -q "torch==${GCRSL_TORCH_VERSION:-2.13.0}"
"$tmp/venv/bin/pip" install -q -e ".[dev,ant]"
{
  sed -n '1,/^# Refresh/p' constraints.txt
  "$tmp/venv/bin/pip" freeze --exclude-editable | grep -v -e "^torch==" -e "^gcrsl"
} > constraints.txt.new
mv constraints.txt.new constraints.txt
rm -rf "$tmp"
echo "lock: wrote constraints.txt ($(grep -vc '^#' constraints.txt) packages)"
