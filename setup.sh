#!/usr/bin/env bash
# Set up stc_mj from scratch: Debian's offscreen OpenGL libraries (for headless rendering) and xvfb
# (a virtual display for the interactive viewer's test), Chromium (report.html's test opens it
# headless), then a virtual environment in .venv with
# the package, its test tools and the media extra (MP4).
# Used by the README's first command and by CI (.ci/run).
set -euo pipefail
cd "$(dirname "$0")"
GL_PACKAGES="libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1 libosmesa6"
PACKAGES="$GL_PACKAGES xvfb chromium"
if command -v apt-get >/dev/null 2>&1; then
  SUDO=""
  [ "$(id -u)" -eq 0 ] || SUDO="sudo"
  if [ -z "$SUDO" ] || command -v sudo >/dev/null 2>&1; then
    missing=""
    for p in $PACKAGES; do dpkg -s "$p" >/dev/null 2>&1 || missing="$missing $p"; done
    if [ -n "$missing" ]; then
      $SUDO apt-get update -qq
      DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq $missing >/dev/null
    fi
  else
    echo "note: headless rendering and the viewer's test need the Debian packages: $PACKAGES" >&2
  fi
else
  echo "note: no apt-get; headless rendering needs EGL or OSMesa (Debian: $GL_PACKAGES)," \
    "the viewer's test xvfb-run (Debian: xvfb)" >&2
fi
PY=${PYTHON:-python3}
"$PY" -m venv .venv
.venv/bin/python -m pip install --quiet --upgrade pip
.venv/bin/python -m pip install --quiet -e '.[test,media,thirdparty]'
echo "stc_mj installed in $(pwd)/.venv"
