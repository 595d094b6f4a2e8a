#!/usr/bin/env bash
# Set up .venv/ (if needed), then lint and run the whole test suite. CI runs exactly this.
set -euo pipefail
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"
bash scripts/setup.sh
# The Blender Cycles back end's tests need bpy (the `photoreal` extra). bpy 4.5.15 declares numpy<2,
# which pip cannot resolve beside numpy>=2, although it renders with numpy 2: hence --no-deps.
if ! .venv/bin/python -c "import bpy" >/dev/null 2>&1; then
  echo "test: installing bpy 4.5.15 (Blender as a module, ~370 MB) for the Blender back end's tests"
  .venv/bin/python -m pip install --quiet --disable-pip-version-check --no-deps bpy==4.5.15 \
    || echo "test: could not install bpy; the Blender back end's tests will be skipped (failed under CI)"
fi
# The board's real-browser test drives Debian's Chromium (never a downloaded browser build).
if [ ! -x /usr/bin/chromium ] && command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
  echo "test: installing Debian's chromium for the browser test"
  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq chromium >/dev/null; } \
    || echo "test: could not install chromium; the browser test will be skipped"
fi
# The live-input tests serve RTSP with GStreamer's RTSP server, run by Debian's Python
# (scripts/rtsp_server.py); its `check` names the Debian packages it lacks.
rtsp_missing="python3 python3-gi python3-gst-1.0 gir1.2-gst-rtsp-server-1.0 gstreamer1.0-plugins-base gstreamer1.0-plugins-good gstreamer1.0-plugins-bad"
if [ -x /usr/bin/python3 ]; then
  rtsp_missing="$(/usr/bin/python3 scripts/rtsp_server.py check || true)"
fi
if [ -n "$rtsp_missing" ] && command -v apt-get >/dev/null && [ "$(id -u)" = 0 ]; then
  echo "test: installing Debian's $rtsp_missing for the RTSP stream tests"
  # shellcheck disable=SC2086  # one word per package
  { apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends $rtsp_missing >/dev/null; } \
    || echo "test: could not install $rtsp_missing; the RTSP stream tests will be skipped (failed under CI)"
fi
.venv/bin/ruff check src tests benchmarks references scripts
.venv/bin/ruff format --check src tests benchmarks references scripts
.venv/bin/python -m pytest "$@"
