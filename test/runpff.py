"""The `pff` command line in a subprocess, as users run it (shared by the CLI tests)."""

import subprocess
import sys


def pff(*args, check=False):
    """Run ``python -m pff_ros.cli ARGS``; with ``check`` the exit code must be 0."""
    proc = subprocess.run(
        [sys.executable, "-m", "pff_ros.cli", *args], capture_output=True, text=True, timeout=900
    )
    if check:
        assert proc.returncode == 0, proc.stderr
    return proc
