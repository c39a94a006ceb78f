# Source me (bash): the project's environment for every process it starts.
# Discovery never leaves the machine: LOCALHOST range and an explicit domain id.
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
_og_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export OG_ROOT="$_og_root"
export ROS_LOG_DIR="${ROS_LOG_DIR:-$_og_root/ros2_ws/log/ros}"
if [ -f "$_og_root/.venv/bin/activate" ]; then
  # shellcheck disable=SC1091
  . "$_og_root/.venv/bin/activate"
  export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
fi
if [ -f "$_og_root/ros2_ws/install/setup.bash" ]; then
  # setup.bash is not `set -u` clean (COLCON_TRACE unbound).
  _og_nounset=$(set -o | awk '$1=="nounset"{print $2}')
  set +u
  # shellcheck disable=SC1091
  # (colcon warns that the venv prefix has no local_setup files: expected, filtered.)
  . "$_og_root/ros2_ws/install/setup.bash" 2> >(grep -v "in the environment variable AMENT_PREFIX_PATH doesn.t contain any" >&2)
  [ "$_og_nounset" = on ] && set -u
  unset _og_nounset
fi
# The console scripts (og-demo, og-plan, og-report, og-report-all and the node
# executables) live where `ros2 run` finds them: put them on PATH.
if [ -d "$_og_root/ros2_ws/install/og_planner/lib/og_planner" ]; then
  case ":$PATH:" in
    *":$_og_root/ros2_ws/install/og_planner/lib/og_planner:"*) ;;
    *) export PATH="$_og_root/ros2_ws/install/og_planner/lib/og_planner:$PATH" ;;
  esac
fi
unset _og_root
