# Source me: puts the project venv first on PATH and loads the catkin workspace (ROS messages, ROS_PACKAGE_PATH).
# Usage: source tools/env.sh   (after tools/bootstrap.sh)
_dmp_here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
for _d in /opt/ros/*/setup.bash; do [ -f "$_d" ] && { source "$_d"; break; }; done
[ -f "$_dmp_here/build/ws/devel/setup.bash" ] && source "$_dmp_here/build/ws/devel/setup.bash"
export PATH="$_dmp_here/.venv/bin:$PATH"
export PYTHONPATH="${PYTHONPATH:+$PYTHONPATH:}$_dmp_here/src"
export PYTHONDONTWRITEBYTECODE=1
unset _dmp_here _d
