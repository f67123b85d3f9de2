#!/usr/bin/env bash
# Install everything the toolkit needs into ./.venv (and, as root on Debian, the system packages).
# Idempotent: a rerun installs only what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

if [ "$(id -u)" = "0" ] && command -v apt-get >/dev/null 2>&1; then
  pkgs="libosmesa6 libgl1 ffmpeg chromium postgresql nginx fonts-dejavu-core"
  missing=""
  for p in $pkgs; do dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"; done
  if [ -n "$missing" ]; then
    echo "==> apt-get install$missing"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $missing
  fi
else
  echo "==> not root or no apt-get: install libosmesa6 ffmpeg chromium postgresql nginx yourself"
fi

PY=${PYTHON:-python3}
[ -x .venv/bin/python ] || "$PY" -m venv .venv
VPIP=".venv/bin/python -m pip"
# torch first, pinned: on this machine kind the CPU wheel lies on disk; a bare 'torch'
# could pull a multi-GB CUDA build.
.venv/bin/python -c "import torch" 2>/dev/null || $VPIP install -q "torch==2.13.0"
# pyrender pins PyOpenGL==3.1.0, which cannot do OSMesa: install it without its deps; the
# project's own dependency list carries a newer PyOpenGL and pyrender's other needs.
.venv/bin/python -c "import importlib.metadata as m; assert m.version('pyrender') == '0.1.45'" 2>/dev/null \
  || $VPIP install -q --no-deps "pyrender==0.1.45"
$VPIP install -q -e ".[test]"
echo "==> installed into $(pwd)/.venv"
