#!/usr/bin/env bash
# Creates .venv with everything mvdesc needs (CPU torch first, so no resolver pulls a CUDA build).
# Safe to re-run. Needs Python >= 3.10; installs the system library Open3D needs when missing.
set -euo pipefail
cd "$(dirname "$0")/.."
PY=${PYTHON:-python3}
VENV=${VENV:-.venv}
TORCH_SPEC=${TORCH_SPEC:-torch==2.13.0}

if ! ldconfig -p 2>/dev/null | grep -q 'libusb-1.0.so.0'; then
  echo "setup: installing libusb-1.0-0 (needed by open3d)" >&2
  SUDO=""
  if [ "$(id -u)" != 0 ]; then SUDO=sudo; fi
  $SUDO apt-get install -y -q libusb-1.0-0 >/dev/null 2>&1 \
    || { $SUDO apt-get update -q >/dev/null && $SUDO apt-get install -y -q libusb-1.0-0 >/dev/null; }
fi

if [ ! -x "$VENV/bin/python" ]; then
  "$PY" -m venv "$VENV"
fi
PIP=("$VENV/bin/python" -m pip install -q --disable-pip-version-check)
# The CPU build of torch (on this project's machines it comes from local disk). Elsewhere set
# TORCH_SPEC and PIP_EXTRA_INDEX_URL=https://download.pytorch.org/whl/cpu for a CPU wheel.
"${PIP[@]}" "$TORCH_SPEC"
"${PIP[@]}" -e ".[dev]"
"$VENV/bin/python" -c "import torch, open3d, numba, mvdesc; print('setup: torch', torch.__version__, '| open3d', open3d.__version__, '| numba', numba.__version__, '| mvdesc', mvdesc.__version__)"
