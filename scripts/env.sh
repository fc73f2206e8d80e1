# Sourced by scripts/ltl-coord and scripts/test (after scripts/setup): the venv with the ROS 2
# Jazzy wheels plus the colcon workspace overlay, so that nobody has to `source` anything by hand.
# Usable by hand too:  source scripts/env.sh
_ltl_coord_root="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$_ltl_coord_root/.venv/bin/activate"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
# shellcheck disable=SC1091
source "$_ltl_coord_root/install/setup.bash"
# colcon's setup.bash prepends the workspace; the venv prefix (the ROS wheels) must stay on the path.
case ":$AMENT_PREFIX_PATH:" in *":$VIRTUAL_ENV:"*) ;; *) export AMENT_PREFIX_PATH="$AMENT_PREFIX_PATH:$VIRTUAL_ENV" ;; esac
export ROS_DISTRO="${ROS_DISTRO:-jazzy}"
export ROS_VERSION=2
export ROS_PYTHON_VERSION=3
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Traffic stays on this host unless the user says otherwise (e.g. SUBNET for robots on a LAN).
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export LTL_COORD_ROOT="$_ltl_coord_root"
unset _ltl_coord_root
