#!/usr/bin/env bash
# The suite under load: two CPU-bound processes run beside it on this (2-core) machine
# and the whole suite must pass RUNS times in a row (default 5).  Exits non-zero at the
# first failing run.  Usage: bash scripts/stress_tests.sh [RUNS]
set -o pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh" || exit 1
cd "$PFF_ROOT"
runs="${1:-5}"
burners=()
for _ in 1 2; do
  python -c "while True: pass" &
  burners+=("$!")
done
trap 'kill "${burners[@]}" 2>/dev/null' EXIT
for i in $(seq 1 "$runs"); do
  start=$(date +%s)
  if ! bash scripts/test.sh > "/tmp/pff_stress_run_$i.log" 2>&1; then
    echo "stress run $i/$runs FAILED after $(( $(date +%s) - start )) s (log: /tmp/pff_stress_run_$i.log)"
    tail -30 "/tmp/pff_stress_run_$i.log"
    exit 1
  fi
  echo "stress run $i/$runs passed in $(( $(date +%s) - start )) s: $(tail -1 "/tmp/pff_stress_run_$i.log")"
done
echo "all $runs stress runs passed with two CPU-bound processes beside the suite"
