#!/usr/bin/env bash
# One idempotent set-up step: .venv (Python 3.11) from requirements.txt, the ROS wheel
# path repair (inside og_interfaces_msgs' CMake, nothing to do here) and colcon build.
# A second run with nothing changed skips both the install and the build.
set -euo pipefail
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$root"

missing=""
command -v python3.11 >/dev/null 2>&1 || missing="$missing python3.11 (with venv: e.g. apt-get install python3.11 python3.11-venv python3.11-dev)"
if command -v python3.11 >/dev/null 2>&1 && ! python3.11 -c 'import venv, ensurepip' >/dev/null 2>&1; then
  missing="$missing python3.11-venv (apt-get install python3.11-venv)"
fi
command -v cmake >/dev/null 2>&1 || missing="$missing cmake>=3.19 (apt-get install cmake)"
command -v cc >/dev/null 2>&1 || command -v gcc >/dev/null 2>&1 || missing="$missing a C compiler (apt-get install build-essential)"
command -v c++ >/dev/null 2>&1 || command -v g++ >/dev/null 2>&1 || missing="$missing a C++ compiler (apt-get install build-essential)"
if [ -n "$missing" ]; then
  echo "setup: missing prerequisites:$missing" >&2
  exit 1
fi
cmake_version=$(cmake --version | head -1 | sed -E 's/[^0-9]*([0-9]+)\.([0-9]+).*/\1 \2/')
read -r cmake_major cmake_minor <<<"$cmake_version"
if [ "$cmake_major" -lt 3 ] || { [ "$cmake_major" -eq 3 ] && [ "$cmake_minor" -lt 19 ]; }; then
  echo "setup: cmake >= 3.19 is required (found $(cmake --version | head -1)); apt-get install cmake" >&2
  exit 1
fi

# One set-up at a time in this checkout (parallel callers wait for each other).
exec 9>"$root/.og_setup.lock"
flock 9

venv="$root/.venv"
req_hash=$(cat requirements.txt | sha256sum | cut -d' ' -f1)
if [ ! -x "$venv/bin/python" ] || [ "$(cat "$venv/.og_requirements" 2>/dev/null)" != "$req_hash" ]; then
  echo "setup: creating $venv from requirements.txt"
  python3.11 -m venv "$venv"
  "$venv/bin/python" -m pip install --quiet --disable-pip-version-check -r requirements.txt 2>&1 \
    | { grep -v '^WARNING: Location' || true; }
  echo "$req_hash" > "$venv/.og_requirements"
fi

# shellcheck disable=SC1091
. "$venv/bin/activate"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV"
ws="$root/ros2_ws"
# tf2_msgs (for the simulated robot's /tf): a ROS install has it, the PyPI wheels do not. Then
# build the minimal one in third_party/ (TFMessage only, upstream definition) with the
# workspace: third_party/ is outside ros2_ws/src, so a plain `colcon build` in ros2_ws on a
# real ROS install never overlays that install's tf2_msgs.
base_paths=(src)
if [ ! -f "$VIRTUAL_ENV/share/tf2_msgs/package.xml" ] \
    && ! env -u PYTHONPATH "$venv/bin/python" -c 'import tf2_msgs' >/dev/null 2>&1; then
  base_paths+=(../third_party)
fi
src_hash=$( (cd "$root" && find og_interfaces_msgs og_planner sim_robot third_party -type f \
  -not -name '*.pyc' -not -path '*/__pycache__/*' -not -path '*/.pytest_cache/*' -print0 \
  | sort -z | xargs -0 sha256sum; echo "$req_hash ${base_paths[*]}") | sha256sum | cut -d' ' -f1)
if [ -f "$ws/install/setup.bash" ] && [ "$(cat "$ws/install/.og_sources" 2>/dev/null)" = "$src_hash" ]; then
  echo "setup: workspace up to date"
  exit 0
fi
echo "setup: colcon build in $ws"
cd "$ws"
# colcon runs make with -jN -lN (N cores) unless MAKEFLAGS sets -j or -l: with the load
# average above N (other jobs, the stress test's busy loops) -lN lets make run one job at a
# time, so the message package's C/C++ type supports compiled serially. Keep -jN, drop -lN
# (MAKEFLAGS with command-line variables, after "--", is left to colcon).
if ! grep -qE '(^|[[:space:]])(-?[jl]([0-9]|[[:space:]]|$)|--([[:space:]]|$))' <<<"${MAKEFLAGS:-}"; then
  export MAKEFLAGS="${MAKEFLAGS:+$MAKEFLAGS }-j$(nproc)"
fi
colcon build --symlink-install --base-paths "${base_paths[@]}" \
  --event-handlers console_cohesion- summary+ \
  --cmake-args -DBUILD_TESTING=OFF -DPython3_EXECUTABLE="$venv/bin/python"
# Byte-compile our packages and the generated message modules once: with
# PYTHONDONTWRITEBYTECODE=1 (set on this kind of machine) no process writes its .pyc, so
# every node, og-* command and test process compiled them again at import (≈ 0.3 s each).
# Python still reads these caches and ignores any that is older than its source.
"$venv/bin/python" -m compileall -q -j 0 "$root/og_planner/og_planner" "$root/sim_robot/sim_robot" \
  "$ws/install" > /dev/null
echo "$src_hash" > "$ws/install/.og_sources"
