#!/usr/bin/env bash
# Install navflow into ./.venv on a fresh Debian/Ubuntu machine.
#   ./setup.sh          runtime only
#   ./setup.sh --test   plus the test tools and the data the tests use
# System packages: Mesa EGL for headless MuJoCo rendering (MUJOCO_GL=egl), python3-venv when the
# Python has no ensurepip (Debian's own) and, for the tests, Debian's opencv-doc (real chessboard
# stereo pairs and videos under /usr/share/doc/opencv-doc).
set -euo pipefail
cd "$(dirname "$0")"
extra=""
pkgs=(libegl1 libegl-mesa0 libgl1-mesa-dri libgbm1)
case "$#:${1:-}" in
  0:) ;;
  1:--test) extra="[test]"; pkgs+=(opencv-doc) ;;
  *) echo "setup: unknown arguments: $* (usage: ./setup.sh [--test])" >&2; exit 2 ;;
esac
PY=${PYTHON:-python3}
"$PY" -c 'import sys; sys.exit(0 if sys.version_info >= (3, 11) else 1)' \
  || { echo "setup: navflow needs Python >= 3.11 (found $("$PY" --version 2>&1)); set PYTHON=..." >&2; exit 1; }
# Debian/Ubuntu's own Python makes venvs only with python3-venv (its ensurepip) installed
if ! "$PY" -c 'import ensurepip, venv' 2>/dev/null; then
  pkgs+=(python3-venv "python$("$PY" -c 'import sys; print("%d.%d" % sys.version_info[:2])')-venv")
fi
missing=()
for p in "${pkgs[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if [ ${#missing[@]} -gt 0 ]; then
  echo "setup: installing system packages: ${missing[*]}" >&2
  SUDO=""
  [ "$(id -u)" = 0 ] || SUDO="sudo"
  $SUDO apt-get update -qq
  DEBIAN_FRONTEND=noninteractive $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi
# a .venv left without pip (a venv made before python3-venv was there) is made again
if [ -x .venv/bin/python ] && ! .venv/bin/python -m pip --version >/dev/null 2>&1; then
  rm -rf .venv
fi
[ -x .venv/bin/python ] || "$PY" -m venv .venv
.venv/bin/python -m pip install -q --disable-pip-version-check -e ".${extra}"
echo "setup: navflow installed in $(pwd)/.venv" >&2
# compile every numba kernel into the cache once (10-15 s), so the first run starts warm
MUJOCO_GL="${MUJOCO_GL:-egl}" .venv/bin/navflow warmup >&2
