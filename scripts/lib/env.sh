# Shared environment for the scripts: sourced, not run.  Sets REPO, VENV, PY and the ROS variables.
# shellcheck shell=bash
REPO="$(cd "$(dirname "${BASH_SOURCE[0]}")/../.." && pwd)"
VENV="$REPO/.venv"
PY="$VENV/bin/python"
WS="$REPO/ros2_ws"
export REPO VENV PY WS

# Environment of a built workspace: the venv prefix (ROS wheels) under the colcon install space.
ros_env() {
    export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
    export CMAKE_PREFIX_PATH="$VENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
    export LD_LIBRARY_PATH="$VENV/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}"
    export PATH="$VENV/bin:$PATH"
    export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
    if [ -f "$WS/install/setup.bash" ]; then
        # colcon's setup scripts reference unset variables; relax -u while sourcing.
        local had_u=0
        case $- in *u*) had_u=1; set +u ;; esac
        # shellcheck disable=SC1091
        COLCON_TRACE= AMENT_TRACE_SETUP_FILES= source "$WS/install/setup.bash"
        [ "$had_u" = 1 ] && set -u
    fi
    return 0
}
