#!/usr/bin/env bash
# README command 1: install everything, then run the main job on the embedded default.
set -euo pipefail
cd "$(dirname "$0")"
bash scripts/install.sh
export PYOPENGL_PLATFORM=${PYOPENGL_PLATFORM:-osmesa}
.venv/bin/b2f demo --out demo_out "$@"
