#!/usr/bin/env bash
# The whole test suite (pytest, in parallel on every core with pytest-xdist; each worker
# gets a ROS domain of its own in test/conftest.py).  Arguments go to pytest, e.g.
#   bash scripts/test.sh -m "not slow"        # the fast core, about a minute
#   bash scripts/test.sh test/test_dynamics.py -k squeeze
# and run in parallel too unless they choose the workers (-n N, -p no:xdist).
# "No tests collected" (exit 5) is a failure.
set -o pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh" || exit 1
cd "$PFF_ROOT"
PFF_CACHE_DIR="$(mktemp -d)"  # measured batch capacities: this run's own cache
export PFF_CACHE_DIR
trap 'rm -rf "$PFF_CACHE_DIR"' EXIT
parallel=1
for arg in "$@"; do
  case "$arg" in -n|-n*|--numprocesses*|no:xdist) parallel=0 ;; esac
done
if [ "$parallel" -eq 1 ]; then
  set -- -n "${PFF_TEST_WORKERS:-auto}" --dist loadgroup "$@"
fi
python -m pytest -ra "$@"
rc=$?
if [ "$rc" -eq 5 ]; then
  echo "pff_ros: pytest collected no tests - failing" >&2
  exit 1
fi
exit "$rc"
