"""``pff orient``."""

from __future__ import annotations

import math

from ..argtypes import CLEARANCE
from .common import emit, load_sized_part


def add_parser(sub):
    """The ``orient`` subcommand and its arguments."""
    s = sub.add_parser(
        "orient",
        help="squeeze plans that orient parts (field or gripper model), no positioning",
        description="Goldberg's sensorless orienting plans of greatest clearance.  angles: "
        "squeeze-line (jaw) directions in the world frame (rad), in order; final: the body "
        "orientation after the last squeeze, in [0, 2 pi / lcm(k, 2)); clearance: the "
        "orientation error (rad) tolerated before every squeeze.  The gripper model sees "
        "the convex hull, so k is the hull's symmetry there.",
    )
    s.add_argument("parts", nargs="+", metavar="PART")
    s.add_argument("--model", choices=["field", "gripper"], default="field")
    s.add_argument(
        "--min-clearance",
        type=CLEARANCE,
        metavar="DEG",
        help="clearance (degrees) to keep, with up to two extra squeezes",
    )
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=run)
    return s


def run(args):
    import time

    import scipy.spatial  # noqa: F401 - loaded once here, not inside the first part's time

    from ..core.analysis.orienting import orient

    results = []
    for spec in args.parts:
        start = time.perf_counter()
        part = load_sized_part(spec)
        o = orient(
            part,
            args.model,
            None if args.min_clearance is None else math.radians(args.min_clearance),
        )
        results.append(
            {
                "part": spec,
                "model": o.model,
                "symmetry_order": o.symmetry_order,
                "angles": [float(a) for a in o.plan.angles],
                "final": o.plan.final_theta,
                "clearance": o.plan.clearance,
                "time_s": time.perf_counter() - start,
            }
        )
    lines = []
    for r in results:
        angles = ", ".join(f"{math.degrees(a):.3f}" for a in r["angles"])
        lines.append(
            f"{r['part']} ({r['model']}, symmetry {r['symmetry_order']}): squeeze at "
            f"[{angles}] deg -> {math.degrees(r['final']):.3f} deg mod "
            f"{360 / math.lcm(r['symmetry_order'], 2):g}, clearance "
            f"{math.degrees(r['clearance']):.3f} deg, {r['time_s'] * 1e3:.1f} ms"
        )
    emit(args, {"results": results}, "\n".join(lines))
    return 0
