#!/usr/bin/env bash
# The main job, set up from nothing: simulate the 80 mm robot and print its speed.
# Extra arguments go to `microwalk simulate` (e.g. --frequency 120 --out /tmp/run1).
set -euo pipefail
. "$(dirname "${BASH_SOURCE[0]}")/env.sh"
microwalk simulate --robot proto_80mm --frequency 130 --amplitude 30 --surface wood --duration 5 "$@"
