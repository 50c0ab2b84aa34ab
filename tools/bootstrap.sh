#!/usr/bin/env bash
# One-shot, idempotent set-up of everything dmp_recognition needs on Debian bookworm (as root):
#   1. ROS 1 + LCM system packages (Debian's own ROS, or an existing ROS under /opt/ros),
#   2. .venv from /usr/bin/python3 with system site packages, pinned requirements.txt (runtime) and
#      requirements-dev.txt (tests, lint),
#   3. a catkin workspace in build/ws (src/dmp_recognition: links to this repository), built with catkin_make.
# A second run does no network work: each step is skipped when its stamp is up to date.
set -euo pipefail
here="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
cd "$here"
venv="$here/.venv"
build="$here/build"
ws="$build/ws"
mkdir -p "$build"

log() { printf '[bootstrap] %s\n' "$*"; }

# ---------------------------------------------------------------- 1. system packages
ROS_PACKAGES=(
  ros-core python3-rospy python3-roslaunch python3-rostest python3-rosbag catkin rosbash
  ros-message-generation ros-message-runtime python3-catkin-pkg python3-genpy python3-yaml
  libstd-msgs-dev ros-std-msgs python3-std-msgs libstd-srvs-dev python3-std-srvs
  libsensor-msgs-dev python3-sensor-msgs libgeometry-msgs-dev python3-geometry-msgs
  libtrajectory-msgs-dev python3-trajectory-msgs libdiagnostic-msgs-dev python3-diagnostic-msgs
  python3-diagnostic-updater libvisualization-msgs-dev python3-visualization-msgs
  python3-tf2-ros python3-tf2-msgs libtf2-msgs-dev
  ros-geometry-msgs ros-sensor-msgs ros-std-srvs ros-trajectory-msgs ros-diagnostic-msgs ros-visualization-msgs
  librostest-dev python3-rospkg python3-dynamic-reconfigure libdynamic-reconfigure-config-init-mutex-dev
)
# catkin build (catkin_tools); iproute2 for the two-machine test (network namespaces)
BASE_PACKAGES_ROS=(catkin-tools)
BASE_PACKAGES=(python3-venv python3-dev libglib2.0-0 cmake g++ make tmux iproute2)

apt_ensure() {  # install the named Debian packages that are missing (no network when none is)
  local missing=() p
  for p in "$@"; do
    dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
  done
  [ ${#missing[@]} -eq 0 ] && return 0
  if [ "$(id -u)" != 0 ]; then
    echo "[bootstrap] missing system packages: ${missing[*]}" >&2
    echo "[bootstrap] run as root (or: sudo apt-get install ${missing[*]})" >&2
    exit 1
  fi
  log "installing ${#missing[@]} Debian packages: ${missing[*]}"
  export DEBIAN_FRONTEND=noninteractive
  apt-get update -qq
  apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
}

ros_existing=""
for d in /opt/ros/*/setup.bash; do
  [ -f "$d" ] && ros_existing="$d" && break
done
if [ -n "$ros_existing" ]; then
  log "using existing ROS at $(dirname "$ros_existing")"
  # shellcheck disable=SC1090
  set +u; source "$ros_existing"; set -u
  apt_ensure "${BASE_PACKAGES[@]}"
else
  apt_ensure "${ROS_PACKAGES[@]}" "${BASE_PACKAGES_ROS[@]}" "${BASE_PACKAGES[@]}"
fi

# ---------------------------------------------------------------- 2. venv + pinned requirements
if [ ! -x "$venv/bin/python" ]; then
  log "creating $venv from /usr/bin/python3 (system site packages for rospy)"
  /usr/bin/python3 -m venv --system-site-packages "$venv"
fi
req_stamp="$venv/.requirements.sha256"
req_hash="$(cat requirements.txt requirements-dev.txt | sha256sum | cut -d' ' -f1)"
if [ ! -f "$req_stamp" ] || [ "$(cat "$req_stamp")" != "$req_hash" ]; then
  log "installing pinned requirements (runtime + development) into $venv"
  "$venv/bin/python" -m pip install -q --disable-pip-version-check -r requirements.txt -r requirements-dev.txt
  echo "$req_hash" > "$req_stamp"
fi

# ---------------------------------------------------------------- 3. catkin workspace
mkdir -p "$ws/src"
# The package folder in the workspace is a real folder of links to the repository's top-level entries, minus
# build/ and .venv/: a link to the repository root itself would contain build/ws/src/... again, and roslaunch /
# rosrun, which walk the package folder following links, would recurse without end.
pkg="$ws/src/dmp_recognition"
[ -L "$pkg" ] && rm -f "$pkg"
mkdir -p "$pkg"
for entry in "$here"/* "$here"/.[!.]*; do
  name="$(basename "$entry")"
  case "$name" in build|.venv|.git|.ci|.pytest_cache|.ruff_cache|.hypothesis|'.[!.]*') continue ;; esac
  [ -e "$entry" ] && ln -sfn "$entry" "$pkg/$name"
done
for link in "$pkg"/* ; do [ -L "$link" ] && [ ! -e "$link" ] && rm -f "$link"; done
inputs_hash="$( { cat CMakeLists.txt package.xml setup.py; { find msg srv cfg -name '*.msg' -o -name '*.srv' -o -name '*.cfg' 2>/dev/null || true; } | sort | xargs -r cat; } | sha256sum | cut -d' ' -f1)"
cat_stamp="$ws/.catkin.sha256"
if [ ! -f "$cat_stamp" ] || [ "$(cat "$cat_stamp")" != "$inputs_hash" ] || [ ! -f "$ws/devel/setup.bash" ]; then
  log "building catkin workspace in $ws"
  (
    cd "$ws"
    set +u
    [ -n "$ros_existing" ] && source "$ros_existing"
    set -u
    # --force-cmake: re-run CMake so that new msg/srv files are globbed again
    PATH="$venv/bin:$PATH" catkin_make --force-cmake -DPYTHON_EXECUTABLE="$venv/bin/python" \
      -DCATKIN_ENABLE_TESTING=ON > "$build/catkin_make.log" 2>&1 \
      || { tail -40 "$build/catkin_make.log" >&2; echo "[bootstrap] catkin_make failed (log: $build/catkin_make.log)" >&2; exit 1; }
  )
  echo "$inputs_hash" > "$cat_stamp"
fi

log "ready: venv $venv, workspace $ws (source tools/env.sh to use them)"
