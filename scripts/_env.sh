# Sourced by the scripts in scripts/: paths and small helpers, no side effects.
# shellcheck shell=bash

CTR_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd -P)"
CTR_VENV="$CTR_ROOT/.venv"
CTR_PY="$CTR_VENV/bin/python"
CTR_WS="$CTR_ROOT/ros2_ws"
# Where setup keeps its stamps and logs (inside the venv: a new venv starts clean).
CTR_STATE="$CTR_VENV/.ctr-setup"
# The Python packages installed editable into the venv (ament_python).
CTR_PY_PACKAGES=(ctr_sim ctr_estimator ctr_controller ctr_graph ctr_bringup ctr_tools)
# The interface packages built with colcon (ament_cmake, rosidl) and registered with the venv.
CTR_INTERFACE_PACKAGES=(ctr_interfaces tf2_msgs)

ctr_say() { printf '[%s] %s\n' "${CTR_TAG:-ctr}" "$*"; }
ctr_die() { printf '[%s] ERROR: %s\n' "${CTR_TAG:-ctr}" "$*" >&2; exit 1; }

# sha256 of stdin, hex only.
ctr_hash() { sha256sum | cut -d' ' -f1; }

# sha256 over the names and contents of the files under the given paths
# (relative to CTR_ROOT), ignoring Python caches.
ctr_hash_tree() {
  (cd "$CTR_ROOT" && find "$@" -type f ! -name '*.pyc' ! -path '*/__pycache__/*' -print0 \
     | LC_ALL=C sort -z | xargs -0 -r sha256sum) | ctr_hash
}

# True when the venv exists and runs.
ctr_venv_ok() { [ -x "$CTR_PY" ] && "$CTR_PY" -c 'import sys' >/dev/null 2>&1; }

# The ROS environment of a test or demo run: a ROS domain of its own (1..100,
# unless ROS_DOMAIN_ID is set), DDS discovery kept on this machine, Fast DDS.
ctr_ros_env() {
  export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( $$ % 100 + 1 ))}"
  export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
  export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
}
