"""``pff bench``."""

from __future__ import annotations

import sys
from pathlib import Path


def add_parser(sub):
    """The ``bench`` subcommand and its arguments."""
    s = sub.add_parser(
        "bench", help="run every benchmark and print one table (from a source checkout)"
    )
    s.add_argument("--quick", action="store_true")
    s.add_argument("--only", nargs="*")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=run)
    return s


def run(args):
    bench = _checkout_benchmarks()
    argv = (
        (["--quick"] if args.quick else [])
        + (["--json"] if args.json else [])
        + (["--only", *args.only] if args.only else [])
    )
    return bench.main(argv)


def _checkout_benchmarks():
    """The ``benchmarks`` package of the source checkout this pff_ros comes from (an
    editable install: ``benchmarks/`` beside ``pff_ros/``), or of the current folder."""
    import importlib

    here = Path(__file__).resolve().parents[2]  # the folder that holds pff_ros/
    for root in (here, Path.cwd()):
        if (root / "benchmarks" / "run.py").is_file():
            if str(root) not in sys.path:
                sys.path.insert(0, str(root))
            return importlib.import_module("benchmarks.run")
    raise ValueError(
        f"pff bench runs the benchmarks of a source checkout (benchmarks/ beside pff_ros/); "
        f"this pff_ros is installed from {here}, which has none: run pff from a clone of the "
        "repository (pip install -e CLONE) or from the clone's folder"
    )
