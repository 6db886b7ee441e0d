#!/usr/bin/env bash
# Set up stc_mj from scratch: a virtual environment in .venv with the package and its test tools.
# Used by the README's first command and by CI (.ci/run).
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
"$PY" -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e '.[test]'
echo "stc_mj installed in $(pwd)/.venv"
