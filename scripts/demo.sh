#!/usr/bin/env bash
# The main job on the built-in default, over ROS 2: the planner, field compiler and
# simulated array nodes in one process plan a strategy for the default part on the
# default device, execute it, print predicted vs simulated final poses and write
# pff_demo.png.  Extra arguments go to pff_bringup (see pff_bringup --help).
set -eo pipefail
source "$(dirname "${BASH_SOURCE[0]}")/env.sh" || exit 1
cd "$PFF_ROOT"
exec pff_bringup "$@"
