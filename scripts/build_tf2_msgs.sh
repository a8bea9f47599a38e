#!/usr/bin/env bash
# Builds the tf2_msgs interface package (TFMessage, interfaces/tf2_msgs) into a pip-only venv, so that
# `from tf2_msgs.msg import TFMessage` works there and the nodes publish /tf and /tf_static live, as on a ROS install.
# No wheel of tf2_msgs exists; the ros-jazzy rosidl / ament_cmake wheels (requirements-interfaces.txt) and cmake with a
# C/C++ compiler generate it from its .msg definition (~1 min on 2 cores).
#
#   scripts/build_tf2_msgs.sh [VENV]        # default .venv; `make venv` runs it
#
# Cached: a stamp in the venv holds the hash of the package's sources and of this script; while it matches (and the
# module imports) a second run does nothing. Exit 0 on success or when cached; 1 when it cannot build (no cmake, no
# compiler, a build error: the log names it). The nodes then keep their guarded path: frames on /sim/transforms only,
# and one log line saying so.
set -euo pipefail
cd "$(dirname "$0")/.."
VENV=$(cd "${1:-.venv}" && pwd)
PKG=interfaces/tf2_msgs
BUILD=$VENV/build/tf2_msgs
STAMP=$VENV/.tf2_msgs.stamp
PY=$VENV/bin/python
LOG=$VENV/build/tf2_msgs.log

hash=$(cat "$0" "$PKG/CMakeLists.txt" "$PKG/package.xml" "$PKG"/msg/*.msg | sha256sum | cut -d' ' -f1)
importable() { AMENT_PREFIX_PATH=$VENV "$PY" -c "from tf2_msgs.msg import TFMessage" 2>/dev/null; }
if [ -f "$STAMP" ] && [ "$(cat "$STAMP")" = "$hash" ] && importable; then
    touch "$STAMP"
    echo "tf2_msgs: up to date in $VENV"
    exit 0
fi
for tool in cmake cc c++; do
    if ! command -v "$tool" >/dev/null; then
        echo "tf2_msgs: not built, no $tool on PATH (live /tf needs it; the nodes publish /sim/transforms only)" >&2
        exit 1
    fi
done
GEN=()
if command -v ninja >/dev/null; then GEN=(-G Ninja); fi
mkdir -p "$VENV/build"
rm -rf "$BUILD" "$STAMP"
t0=$(date +%s)
echo "tf2_msgs: building into $VENV (log $LOG)"
if ! (
    export AMENT_PREFIX_PATH=$VENV CMAKE_PREFIX_PATH=$VENV PATH=$VENV/bin:$PATH
    cmake -S "$PKG" -B "$BUILD" "${GEN[@]}" -DCMAKE_BUILD_TYPE=Release -DBUILD_TESTING=OFF \
        -DCMAKE_INSTALL_PREFIX="$VENV" -DCMAKE_PREFIX_PATH="$VENV" -DPython3_EXECUTABLE="$PY" \
        -DPython3_FIND_VIRTUALENV=ONLY
    cmake --build "$BUILD" -j "$(nproc)"
    cmake --install "$BUILD"
) >"$LOG" 2>&1; then
    echo "tf2_msgs: build failed, the end of $LOG:" >&2
    tail -20 "$LOG" >&2
    exit 1
fi
if ! importable; then
    echo "tf2_msgs: built, but 'from tf2_msgs.msg import TFMessage' fails in $VENV (see $LOG)" >&2
    exit 1
fi
echo "$hash" >"$STAMP"
echo "tf2_msgs: built in $(($(date +%s) - t0)) s"
