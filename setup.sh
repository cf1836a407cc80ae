#!/usr/bin/env bash
# Set up rollrl in ./.venv on a fresh machine: a virtual environment, PyTorch (the CPU wheel
# where this machine offers one, so that no multi-GB CUDA build is pulled in), then rollrl
# itself with its development and sweep (Ray Tune) extras.  Safe to run again: it only installs what is missing.
set -euo pipefail
cd "$(dirname "$0")"
PY=${PYTHON:-python3}
if [ ! -x .venv/bin/python ]; then
  echo "[setup] creating .venv with $($PY --version)"
  "$PY" -m venv .venv
fi
VPY=.venv/bin/python
if ! "$VPY" -c "import torch" 2>/dev/null; then
  # A pinned CPU wheel lies on disk on the project's machines; elsewhere this pin may not exist,
  # and torch is then resolved from the project's range by the next step.
  "$VPY" -m pip install -q "torch==2.13.0" \
    || echo "[setup] torch==2.13.0 is not offered here; installing torch from the project's range"
fi
"$VPY" -m pip install -q -e ".[dev,sweep]"
echo "[setup] done: $("$VPY" -c 'import rollrl, torch, numpy; print("rollrl", rollrl.__version__, "| torch", torch.__version__, "| numpy", numpy.__version__)')"
