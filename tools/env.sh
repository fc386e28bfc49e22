# Source me: the environment every build, test, demo and benchmark runs in.
# DDS stays on this machine; each run gets its own ROS_DOMAIN_ID unless one is set.
_ipcs_root="$(cd "$(dirname "${BASH_SOURCE[0]:-$0}")/.." && pwd)"
if [ -f "$_ipcs_root/ros2_ws/install/setup.bash" ] && [ -n "${BASH_VERSION:-}" ]; then
  # shellcheck disable=SC1091
  . "$_ipcs_root/ros2_ws/install/setup.bash"
else
  # shellcheck disable=SC1091
  . "$_ipcs_root/.venv/local_setup.sh"
fi
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$(( ($$ % 90) + 10 ))}"
export RMW_IMPLEMENTATION=rmw_fastrtps_cpp
export PYTHONDONTWRITEBYTECODE=1
unset _ipcs_root
