#!/usr/bin/env bash
# The whole test suite, set up from nothing: bash scripts/test.sh [pytest args]
set -euo pipefail
if [ -z "${ROS_LOG_DIR:-}" ]; then  # the nodes' logs of this run, removed when it ends
  ROS_LOG_DIR="$(mktemp -d -t microwalk-roslog-XXXXXX)"
  export ROS_LOG_DIR
  trap 'rm -rf "$ROS_LOG_DIR"' EXIT
fi
. "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$ROOT"
ruff check microwalk_ros test bench launch
# a test stuck for 10 min prints every thread's stack (then CI's own limit ends it)
python -m pytest -q -ra --durations=15 -o faulthandler_timeout=600 "$@" test
