# Source me: the project's environment (virtual env, built packages, console scripts, DDS on localhost).
_here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
# shellcheck disable=SC1091
source "$_here/.venv/bin/activate"
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"
if [ -f "$_here/install/setup.bash" ]; then
  # shellcheck disable=SC1091
  source "$_here/install/setup.bash"
  export PATH="$_here/install/manip_learning_ros/lib/manip_learning_ros:$PATH"
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-57}"
export PYTHONUNBUFFERED=1
unset _here
