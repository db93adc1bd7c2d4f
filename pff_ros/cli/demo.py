"""``pff demo``."""

from __future__ import annotations

import json

from ..argtypes import SEED, STARTS
from ..progress import Progress


def add_parser(sub):
    """The ``demo`` subcommand and its arguments."""
    s = sub.add_parser(
        "demo", help="the main job: plan + execute for the default part on the default device"
    )
    s.add_argument("--part", help="library part or part file (default: library default)")
    s.add_argument("--device", help="device profile (default: the default device)")
    s.add_argument("--starts", type=STARTS, default=5, help="random start poses to execute from")
    s.add_argument("--seed", type=SEED, default=1)
    s.add_argument("--output", default="pff_demo.png", help="PNG to write ('' for none)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=run)
    return s


def run(args):
    from ..main_job import run_main_job

    out = run_main_job(
        part_name=args.part,
        device_name=args.device,
        starts=args.starts,
        seed=args.seed,
        picture=args.output or None,
        progress=Progress("demo", not args.json),
    )
    if args.json:
        print(json.dumps(out))
    else:
        print(out["summary"])
    return 0 if out["all_within_tolerance"] else 1
