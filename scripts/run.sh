#!/usr/bin/env bash
# The main job, set up from nothing: the ROS 2 system (simulator, driver, recorder) runs the
# 80 mm robot for 10 s, then prints where the bag went and the speed the robot walked.
# Extra arguments go to `bringup` (e.g. --frequency 120 --amplitude 40 --duration 30 --out /tmp/run1).
set -euo pipefail
. "$(dirname "${BASH_SOURCE[0]}")/env.sh"
exec bringup --robot proto_80mm --frequency 130 --amplitude 30 --duration 10 "$@"
