#!/usr/bin/env bash
# Create .venv with vltsafe-bench and its dev extra (pytest, ruff, mypy, and the vlm and ray extras
# the tests exercise). Safe to run again: it only adds what is missing.
set -euo pipefail
cd "$(dirname "$0")/.."

# Headless rendering needs EGL (Mesa); most images have it, a bare Debian one may not.
if command -v apt-get >/dev/null 2>&1 && ! ldconfig -p 2>/dev/null | grep -q "libEGL.so.1"; then
    echo "installing EGL for headless rendering"
    (apt-get update -qq && apt-get install -y -qq libegl1 libegl-mesa0 libgl1-mesa-dri) >/dev/null \
        || echo "warning: could not install EGL; rendering will fail (set MUJOCO_GL=osmesa with libosmesa6)"
fi

python3 -m venv .venv
# The CPU build of torch: a plain 'torch' requirement would pull a multi-GB CUDA build.
.venv/bin/pip install -q --disable-pip-version-check "torch==2.13.0"
.venv/bin/pip install -q --disable-pip-version-check -e ".[dev]"
echo "ready: .venv/bin/vltsafe-bench --help"
