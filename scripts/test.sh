#!/usr/bin/env bash
# The whole test suite (pytest).  "No tests collected" (exit 5) is a failure.
set -o pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh" || exit 1
cd "$PFF_ROOT"
python -m pytest -ra "$@" test
rc=$?
if [ "$rc" -eq 5 ]; then
  echo "pff_ros: pytest collected no tests - failing" >&2
  exit 1
fi
exit "$rc"
