# Sourced by the scripts: creates/refreshes .venv and sets the ROS network rule.
# DDS discovery stays on loopback, in a domain of our own (never the LAN).
export ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST
export ROS_DOMAIN_ID="${ROS_DOMAIN_ID:-$((20 + $$ % 80))}"
export MPLBACKEND=Agg
PFF_ROOT="$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)"
PFF_VENV="${PFF_VENV:-$PFF_ROOT/.venv}"
PY="${PYTHON:-python3}"

pff_pip() {  # quiet pip; on failure show its log and fail
  local log
  log="$(mktemp)"
  if ! "$PFF_VENV/bin/python" -m pip install -q "$@" >"$log" 2>&1; then
    grep -v "^WARNING: Location" "$log" >&2
    rm -f "$log"
    return 1
  fi
  rm -f "$log"
}

pff_setup() {
  local stamp want
  stamp="$PFF_VENV/.pff_stamp"
  want="$(cat "$PFF_ROOT/requirements.txt" "$PFF_ROOT/setup.py" | sha256sum | cut -c1-16)"
  if [ -x "$PFF_VENV/bin/python" ] && [ "$(cat "$stamp" 2>/dev/null)" = "$want" ]; then
    return 0
  fi
  echo "pff_ros: setting up $PFF_VENV (ROS 2 Jazzy wheels, numpy, shapely, scipy, matplotlib) ..." >&2
  "$PY" -m venv "$PFF_VENV" || return 1
  pff_pip --upgrade pip || return 1
  pff_pip -r "$PFF_ROOT/requirements.txt" || return 1
  pff_pip -e "$PFF_ROOT" || return 1
  "$PFF_VENV/bin/python" -c "import rclpy, shapely, numpy, pff_ros" || { echo "pff_ros: install check failed" >&2; return 1; }
  echo "$want" > "$stamp"
  echo "pff_ros: environment ready" >&2
}

pff_setup || { echo "pff_ros: set-up failed" >&2; return 1 2>/dev/null || exit 1; }
export PATH="$PFF_VENV/bin:$PATH"
