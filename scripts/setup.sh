#!/usr/bin/env bash
# Create .venv and install softland with everything (CPU build of torch), idempotently.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  "$PY" -m venv .venv
fi
# A plain `pip install torch` from PyPI pulls a CUDA build of several GB; on these machines pip finds
# the CPU wheel of torch 2.13.0 on local disk (pip's find-links), so pin that version first.
if ! .venv/bin/python -c "import torch" 2>/dev/null; then
  .venv/bin/pip install -q "torch==2.13.0"
fi
# The rest by uv where it installs (faster than pip on a fresh venv, the same releases); torch
# above stays, as uv keeps an installed release that meets the requirement. --compile-bytecode:
# pip writes the .pyc files at install and PYTHONDONTWRITEBYTECODE may forbid them later, which
# left every process (Ray's workers, the tests' subprocesses) compiling torch and jax anew.
if .venv/bin/pip install -q uv 2>/dev/null \
  && .venv/bin/uv pip install -q --compile-bytecode --python .venv/bin/python -e ".[dev]"; then
  :
else
  .venv/bin/pip install -q -e ".[dev]"
fi
