"""``pff plan``."""

from __future__ import annotations

import json
import math

from ..argtypes import CLEARANCE, SEED, TRIALS
from ..core.devices import DEFAULT_DEVICE
from ..core.geometry.library import default_part_name, load_part
from ..core.planning.registry import FAMILIES
from ..progress import Progress


def add_parser(sub):
    """The ``plan`` subcommand and its arguments."""
    s = sub.add_parser(
        "plan", help="plan a sensorless strategy (prints strategy JSON with --json)"
    )
    s.add_argument("part", nargs="?", help="default: the library default part")
    s.add_argument(
        "--family",
        default="auto",
        choices=["auto", *FAMILIES],  # every family the planner knows (its registry)
    )
    s.add_argument("--device", default=DEFAULT_DEVICE,
                   help="device profile (see msg_docs/devices.md); the same default as pff demo")
    s.add_argument(
        "--goal",
        default="pose",
        choices=["pose", "orientation"],
        help="a unique pose, or a unique orientation with the position free where the device "
        "cannot fix it (row-controlled arrays); out of reach: the best reachable result, "
        "metadata.complete false",
    )
    s.add_argument(
        "--min-clearance",
        type=CLEARANCE,
        metavar="DEG",
        help="orientation error (degrees) the plan must tolerate before every squeeze "
        "(push plans: every step after the first), with up to two extra steps spent on it; "
        "a part that cannot keep it fails naming the largest it can.  Default: 2 where two "
        "extra steps buy it, else the most within reach (said in the notes); 0: the "
        "shortest plan",
    )
    s.add_argument("--trials", type=TRIALS, default=200, help="verification starts")
    s.add_argument("--seed", type=SEED, default=0)
    s.add_argument("--no-verify", action="store_true", help="skip verification")
    s.add_argument("--output", help="also write the strategy JSON to this file")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=run)
    return s


def run(args):
    from ..core.devices import load_device
    from ..core.planning.planner import PlanOptions, plan

    part = load_part(args.part or default_part_name())
    device = load_device(args.device)
    opts = PlanOptions(
        verify=not args.no_verify,
        trials=args.trials,
        seed=args.seed,
        goal=args.goal,
        **(
            {}
            if args.min_clearance is None
            else {"min_clearance": math.radians(args.min_clearance), "clearance_required": True}
        ),
    )
    bar = Progress("plan", not args.json)
    result = plan(part, device=device, family=args.family, options=opts, progress=bar)
    bar.done()
    s = result.strategy
    if args.output:
        with open(args.output, "w", encoding="utf-8") as fh:
            fh.write(s.dumps(indent=1))
    if args.json:
        print(s.dumps())
        return 0
    print(
        f"{part.name} on {s.device}: family {s.family}, {len(s.steps)} steps, "
        f"{s.total_duration:.2f} s simulated"
    )
    print(f"  ({s.time_basis()})")
    for i, st in enumerate(s.steps):
        print(f"  {i + 1}. {st.duration:8.2f} s  {json.dumps(st.field.to_json())}")
    print(f"  predicted: {s.predicted.describe()}")
    report = s.report
    for pose in s.predicted.poses:
        share = report.pose_shares.get(tuple(float(v) for v in pose))
        print(
            f"  predicted pose x {pose[0] * 1e3:+.4f} mm  y {pose[1] * 1e3:+.4f} mm  "
            f"theta {math.degrees(pose[2]):.3f} deg (mod {360 / s.predicted.symmetry_order:g})"
            + ("" if share is None else f"  share {share:.1%}")
        )
    if report.clearance is not None:
        print(
            f"  clearance: {math.degrees(report.clearance):.3f} deg of orientation error "
            + ("before every step" if s.family == "push" else "before every squeeze")
        )
    if report.complete is False:
        print(f"  incomplete: {report.reason}")
    if result.verification:
        print(f"  verified: {result.verification.describe()}")
    for note in result.notes:
        print(f"  note: {note}")
    if args.output:
        print(f"strategy written to {args.output}")
    return 0
