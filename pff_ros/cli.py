"""The ``pff`` command line."""
from __future__ import annotations

import argparse
import json
import math
import sys

import numpy as np

from .core.dynamics import Dynamics, simulate
from .core.fields import Squeeze
from .core.library import default_part_name, load_part


def _demo(args):
    part = load_part(args.part or default_part_name())
    rng = np.random.default_rng(args.seed)
    spread = 4.0 * part.mass.radius
    starts = np.column_stack([rng.uniform(-spread, spread, (args.starts, 2)),
                              rng.uniform(0.0, 2.0 * math.pi, args.starts)])
    field = Squeeze(args.angle)
    res = simulate(field, part, starts, record=True, dynamics=Dynamics())
    centroids = part.centroid_world(res.final)
    offsets = (centroids - field.through) @ field.normal
    out = {"part": part.name, "field": field.to_json(), "symmetry_order": part.symmetry_order(),
           "runs": [{"start": s.tolist(), "final": f.tolist(), "offset_m": float(o),
                     "settled": bool(ok), "settle_time_s": None if math.isnan(t) else float(t)}
                    for s, f, o, ok, t in zip(starts, res.final, offsets, res.settled, res.settle_times)]}
    if args.output:
        from .viz import plot_run
        plot_run(part, [(f"unit squeeze at {math.degrees(args.angle):.0f} deg", field)], starts, res.final,
                 [res.trajectories], args.output, title=f"{part.name}: first-order motion to equilibrium")
        out["picture"] = args.output
    if args.json:
        print(json.dumps(out))
    else:
        print(f"part {part.name}: {len(starts)} random starts in a unit squeeze at "
              f"{math.degrees(args.angle):.1f} deg")
        for run in out["runs"]:
            th = math.degrees(run["final"][2])
            st = "settled" if run["settled"] else "NOT settled"
            print(f"  final theta {th:7.2f} deg, centroid offset {run['offset_m'] * 1e3:+.4f} mm, {st}"
                  + (f" after {run['settle_time_s']:.3f} s" if run["settled"] else ""))
        if args.output:
            print(f"picture written to {args.output}")
    return 0 if all(r["settled"] for r in out["runs"]) else 1


def build_parser():
    parser = argparse.ArgumentParser(prog="pff", description=(
        "Programmable force fields for distributed manipulation: parts, fields, "
        "lifted forces, sensorless strategies."))
    parser.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = parser.add_subparsers(dest="command", required=True)
    demo = sub.add_parser("demo", help="the main job on the built-in default; prints the result, writes a PNG")
    demo.add_argument("--part", help="library part name or part file (default: the library default)")
    demo.add_argument("--angle", type=float, default=0.0, help="squeeze line angle (rad)")
    demo.add_argument("--starts", type=int, default=6, help="number of random start poses")
    demo.add_argument("--seed", type=int, default=1)
    demo.add_argument("--output", default="pff_demo.png", help="PNG to write ('' for none)")
    demo.add_argument("--json", action="store_true", help="machine-readable output")
    demo.set_defaults(func=_demo)
    return parser


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, OSError) as exc:
        if args.debug:
            raise
        print(f"pff: error: {exc}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
