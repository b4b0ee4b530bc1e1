# Sourced by the project's commands: creates .venv on first use, then activates it and
# sets the ROS 2 environment so that DDS traffic never leaves this machine.
set -euo pipefail
ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
VENV="${MICROWALK_VENV:-$ROOT/.venv}"
STAMP="$VENV/.microwalk-deps"
if [ ! -x "$VENV/bin/python" ]; then
  echo "microwalk: creating $VENV (first run; installs ROS 2 Jazzy wheels and the package)" >&2
  python3 -m venv "$VENV"
fi
# shellcheck disable=SC1091
. "$VENV/bin/activate"
want="$(cat "$ROOT/requirements.txt" "$ROOT/requirements-dev.txt" "$ROOT/setup.py" | sha256sum | cut -d' ' -f1)"
if [ ! -f "$STAMP" ] || [ "$(cat "$STAMP")" != "$want" ]; then
  python -m pip install --quiet --upgrade pip >/dev/null 2>&1 || true
  python -m pip install --quiet -r "$ROOT/requirements-dev.txt" 2>&1 | grep -v "^WARNING: Location" >&2 || true
  python -m pip install --quiet --no-deps -e "$ROOT" 2>&1 | grep -v "^WARNING: Location" >&2 || true
  python -c "import rclpy, numba, mcap, rosbags, hypothesis, distributed, SALib" || { echo "microwalk: dependency install failed" >&2; exit 1; }
  echo "$want" > "$STAMP"
  # compile the kernels now, at set-up, not inside the first run's clock
  "$VENV/bin/microwalk" compile >&2 || { echo "microwalk: compiling the kernels failed" >&2; exit 1; }
fi
export AMENT_PREFIX_PATH="$VENV${AMENT_PREFIX_PATH:+:$AMENT_PREFIX_PATH}"
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-42}"
# the nodes' logs: one directory per user (rclpy adds a file per process), not a new one
# each time this is sourced (scripts/test.sh makes its own and removes it)
export ROS_LOG_DIR="${ROS_LOG_DIR:-${TMPDIR:-/tmp}/microwalk-roslog-$(id -u)}"
mkdir -p "$ROS_LOG_DIR"
export MPLBACKEND=Agg
