# shellcheck shell=bash
# Common environment of the project's scripts; sourced, never run.
# Sets: FDA_ROOT, FDA_VENV, the ROS environment of the built workspace, a loopback-only DDS profile
# (unless FDA_DDS_PROFILE names the user's own) and a ROS_DOMAIN_ID claimed for this run.

FDA_ROOT=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
FDA_VENV=${FDA_VENV:-$FDA_ROOT/.venv}
export FDA_ROOT FDA_VENV

fda_die() {
  # fda_die STEP MESSAGE: stop with the failing step and what to do about it. In an interactive
  # shell that sourced this file it only returns 1 (callers pass it on), never closing the shell.
  echo "error: [$1] $2" >&2
  case $- in *i*) return 1 ;; esac
  exit 1
}

fda_ros_is_sourced() {
  [ "${ROS_DISTRO:-}" = jazzy ] && command -v ros2 >/dev/null 2>&1
}

fda_dds_env() {
  # Loopback-only DDS by default. A user spreading the graph over several machines sets
  # FDA_DDS_PROFILE to their own Fast DDS XML profile.
  if [ -n "${FDA_DDS_PROFILE:-}" ]; then
    [ -f "$FDA_DDS_PROFILE" ] || { fda_die dds "FDA_DDS_PROFILE=$FDA_DDS_PROFILE is not a file"; return 1; }
    export FASTRTPS_DEFAULT_PROFILES_FILE=$FDA_DDS_PROFILE
  else
    export FASTRTPS_DEFAULT_PROFILES_FILE=$FDA_ROOT/config/fastdds_loopback.xml
    # Counter-intuitive but measured (tests/e2e/test_loopback.py): with
    # ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST rmw_fastrtps opens extra sockets on the external
    # interface; the profile alone keeps every socket on 127.0.0.1.
    unset ROS_AUTOMATIC_DISCOVERY_RANGE ROS_LOCALHOST_ONLY
  fi
  export RMW_IMPLEMENTATION=${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}
}

fda_claim_domain() {
  # Claim a ROS_DOMAIN_ID no other run on this machine holds, by an flock kept on fd 9 for the
  # life of the calling shell (and of its children). FDA_DOMAIN_ID forces one.
  local dir=${TMPDIR:-/tmp}/fda-domains id
  mkdir -p "$dir"
  if [ -n "${FDA_DOMAIN_ID:-}" ]; then
    export ROS_DOMAIN_ID=$FDA_DOMAIN_ID
    return 0
  fi
  for id in $(shuf -i 1-100); do
    exec 9>"$dir/$id.lock"
    if flock -n 9; then
      export ROS_DOMAIN_ID=$id
      return 0
    fi
  done
  fda_die dds "no free ROS_DOMAIN_ID in 1..100 (locks in $dir)"
  return 1
}

fda_activate() {
  # Enter the built environment: venv (or the sourced ROS 2), then the workspace overlay.
  [ -d "$FDA_VENV" ] || { fda_die env "no virtual environment at $FDA_VENV: run scripts/setup.sh"; return 1; }
  [ -f "$FDA_ROOT/ros_ws/install/setup.bash" ] || { fda_die env "workspace not built: run scripts/setup.sh"; return 1; }
  # shellcheck disable=SC1091
  . "$FDA_VENV/bin/activate"
  if ! fda_ros_is_sourced; then
    export AMENT_PREFIX_PATH=$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}
    export CMAKE_PREFIX_PATH=$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}
    export LD_LIBRARY_PATH=$VIRTUAL_ENV/lib${LD_LIBRARY_PATH:+:$LD_LIBRARY_PATH}
  fi
  # setup.bash reads unset variables; relax nounset around it.
  local had_u=0
  case $- in *u*) had_u=1; set +u ;; esac
  # shellcheck disable=SC1091
  . "$FDA_ROOT/ros_ws/install/setup.bash"
  [ "$had_u" = 1 ] && set -u
  fda_dds_env || return 1
  fda_claim_domain || return 1
}
