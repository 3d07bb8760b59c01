# shellcheck shell=bash
# The one environment entry point: every script in scripts/ sources this file.
#
# - activates the project's .venv (ROS 2 Jazzy from pip wheels, Pinocchio, mcap, ...)
# - sources the colcon workspace (install/setup.bash) so the swingup packages and their
#   generated interfaces are found, exactly as on a full Jazzy install
# - keeps DDS discovery on this machine: ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST unless the
#   user already chose a range (export ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET to opt in)
#
# Set SWINGUP_ENV_NO_INSTALL=1 to use it before the workspace is built (scripts/setup does).

SWINGUP_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
export SWINGUP_ROOT

if [ ! -x "$SWINGUP_ROOT/.venv/bin/python" ]; then
  echo "swingup: no .venv yet; run scripts/setup first" >&2
  return 1 2>/dev/null || exit 1
fi

# shellcheck disable=SC1091
source "$SWINGUP_ROOT/.venv/bin/activate"

# The ROS wheels install their CMake configs, share/ and libraries under the venv prefix.
export AMENT_PREFIX_PATH="$VIRTUAL_ENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export CMAKE_PREFIX_PATH="$VIRTUAL_ENV${CMAKE_PREFIX_PATH:+:$CMAKE_PREFIX_PATH}"

if [ -z "${SWINGUP_ENV_NO_INSTALL:-}" ]; then
  if [ ! -f "$SWINGUP_ROOT/install/setup.bash" ]; then
    echo "swingup: the workspace is not built; run scripts/setup first" >&2
    return 1 2>/dev/null || exit 1
  fi
  # colcon's setup scripts read unset variables; relax nounset while sourcing them.
  case $- in *u*) _swingup_nounset=1; set +u ;; *) _swingup_nounset= ;; esac
  # shellcheck disable=SC1091
  source "$SWINGUP_ROOT/install/setup.bash"
  [ -n "$_swingup_nounset" ] && set -u
  unset _swingup_nounset
fi

# Discovery stays on loopback unless the user opted in to something wider.
export ROS_AUTOMATIC_DISCOVERY_RANGE="${ROS_AUTOMATIC_DISCOVERY_RANGE:-LOCALHOST}"
export RMW_IMPLEMENTATION="${RMW_IMPLEMENTATION:-rmw_fastrtps_cpp}"
# Unbuffered so that progress lines and node logs interleave in order.
export PYTHONUNBUFFERED=1
