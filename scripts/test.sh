#!/usr/bin/env bash
# The whole test suite, set up from nothing: bash scripts/test.sh [pytest args]
set -euo pipefail
if [ -z "${ROS_LOG_DIR:-}" ]; then  # the nodes' logs of this run, removed when it ends
  ROS_LOG_DIR="$(mktemp -d -t microwalk-roslog-XXXXXX)"
  export ROS_LOG_DIR
  trap 'rm -rf "$ROS_LOG_DIR"' EXIT
fi
. "$(dirname "${BASH_SOURCE[0]}")/env.sh"
# the figures page's browser test needs Debian's chromium: installed when missing where we may
# (root, apt-get); MICROWALK_NO_APT=1 leaves the system alone and the test is skipped
if ! command -v chromium >/dev/null 2>&1 && [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null 2>&1 \
  && [ -z "${MICROWALK_NO_APT:-}" ]; then
  echo "microwalk: installing Debian's chromium for the figures page's browser test (MICROWALK_NO_APT=1 skips this)"
  if ! (apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends chromium) \
    >"${ROS_LOG_DIR}/apt-chromium.log" 2>&1; then
    echo "microwalk: could not install chromium, the browser test is skipped; apt-get said:" >&2
    tail -3 "${ROS_LOG_DIR}/apt-chromium.log" >&2 || true
  fi
fi
cd "$ROOT"
ruff check microwalk_ros test bench launch
# a test stuck for 10 min prints every thread's stack (then CI's own limit ends it)
python -m pytest -q -ra --durations=15 -o faulthandler_timeout=600 "$@" test
