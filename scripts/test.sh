#!/usr/bin/env bash
# The whole test suite, set up from nothing: bash scripts/test.sh [pytest args]
set -euo pipefail
. "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$ROOT"
ruff check microwalk_ros test bench launch
python -m pytest -q -ra "$@" test
