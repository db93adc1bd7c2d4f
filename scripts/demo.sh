#!/usr/bin/env bash
# The main job on the built-in default: prints the result and writes pff_demo.png.
# Extra arguments go to `pff demo` (see `pff demo --help`).
set -eo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh"
cd "$PFF_ROOT"
exec pff demo "$@"
