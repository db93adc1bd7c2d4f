"""``pff equilibria``."""

from __future__ import annotations

import math
import sys

from ..argtypes import FINITE, POSITIVE
from .common import emit, load_sized_part


def add_parser(sub):
    """The ``equilibria`` subcommand and its arguments."""
    s = sub.add_parser(
        "equilibria",
        help="orientation equilibria of a part in a field",
        description="Every orientation equilibrium theta in [0, 2 pi) of the part (rotation of "
        "its body frame) in a field through the origin; offset is the centroid's "
        "signed distance from the squeeze line, positive on its left.",
    )
    s.add_argument("part")
    s.add_argument("--field", choices=["squeeze", "radial-squeeze", "elliptic"], default="squeeze")
    g = s.add_mutually_exclusive_group()
    g.add_argument("--angle", type=FINITE, default=0.0,
                   help="squeeze line (or elliptic axis) angle, degrees (as in squeeze:DEG)")
    g.add_argument("--angle-rad", type=FINITE, help="the same angle in radians")
    s.add_argument("--delta", type=POSITIVE, help="squeeze weight of R + delta S (radial-squeeze)")
    s.add_argument(
        "--gains", type=POSITIVE, nargs=2, metavar=("A", "B"), help="elliptic gains (N/m^3)"
    )
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=run)
    return s


def run(args):
    from ..core.analysis.equilibria import (
        elliptic_equilibria,
        radial_squeeze_equilibria,
        squeeze_analysis,
    )

    part = load_sized_part(args.part)
    a = args.angle_rad if args.angle_rad is not None else math.radians(args.angle)
    if args.angle_rad is not None and abs(args.angle_rad) > 2 * math.pi:
        print(f"pff: warning: --angle-rad {args.angle_rad:g} is more than a full turn (2 pi); "
              "degrees are --angle", file=sys.stderr)
    if args.field == "squeeze":
        an = squeeze_analysis(part)
        if an.neutral:
            raise ValueError(f"part {part.name} is neutral in a squeeze: no isolated equilibria")
        eqs = [
            (math.fmod(a + e.psi, 2 * math.pi) % (2 * math.pi), e.offset, e.stable)
            for e in an.equilibria
        ]
    elif args.field == "radial-squeeze":
        if args.delta is None or not args.delta > 0:
            raise ValueError("--field radial-squeeze needs --delta D > 0")
        eqs = [(e.psi, e.offset, e.stable) for e in radial_squeeze_equilibria(part, args.delta, a)]
    else:
        if not args.gains:
            raise ValueError("--field elliptic needs --gains a b")
        found, neutral = elliptic_equilibria(part, args.gains, a)
        if neutral:
            raise ValueError(
                f"part {part.name} is neutral in this elliptic field (isotropic second moments)"
            )
        eqs = [(e.psi, 0.0, e.stable) for e in found]
    eqs.sort(key=lambda e: e[0])
    out = {
        "equilibria": [
            {"theta": float(t), "offset": float(o), "stable": bool(s)} for t, o, s in eqs
        ]
    }
    text = "\n".join(
        f"theta {math.degrees(t):9.4f} deg  offset {o * 1e3:+.6f} mm  "
        f"{'stable' if s else 'unstable'}"
        for t, o, s in eqs
    )
    emit(args, out, f"{part.name} in {args.field} at {math.degrees(a):.2f} deg:\n{text}")
    return 0
