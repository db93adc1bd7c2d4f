"""The ``pff`` command line: one console script with subcommands.

JSON outputs are contracts (``msg_docs/cli.md``).  Errors are one line on stderr and
exit code 2 (``--debug`` shows the traceback).
"""
from __future__ import annotations

import argparse
import json
import math
import sys
import time

import numpy as np

from .core.library import default_part_name, load_part, part_library


class Progress:
    """A one-line progress bar on a terminal's stderr; silent otherwise."""

    def __init__(self, label, enabled=True):
        self.label = label
        self.enabled = enabled and sys.stderr.isatty()
        self.last = 0.0

    def __call__(self, fraction):
        if not self.enabled:
            return
        now = time.monotonic()
        if now - self.last < 0.1 and fraction < 1.0:
            return
        self.last = now
        n = int(30 * min(max(fraction, 0.0), 1.0))
        sys.stderr.write(f"\r{self.label} [{'#' * n}{'.' * (30 - n)}] {100 * fraction:5.1f}%")
        sys.stderr.flush()

    def done(self):
        if self.enabled:
            sys.stderr.write("\r" + " " * (len(self.label) + 42) + "\r")
            sys.stderr.flush()


def _emit(args, obj, text):
    if getattr(args, "json", False):
        print(json.dumps(obj))
    else:
        print(text)


def _load_strategy(path):
    from .core.strategy import Strategy
    try:
        with open(path, encoding="utf-8") as fh:
            return Strategy.loads(fh.read())
    except OSError as exc:
        raise ValueError(f"cannot read strategy {path}: {exc.strerror}") from None


# ------------------------------------------------------------------ subcommands
def cmd_parts(args):
    names, default = part_library()
    rows = []
    for name, desc in names.items():
        p = load_part(name)
        rows.append({"name": name, "description": desc, "vertices": p.n_vertices, "area_m2": p.mass.area,
                     "radius_m": p.mass.radius, "symmetry_order": p.symmetry_order(),
                     "default": name == default})
    text = "\n".join(f"{'*' if r['default'] else ' '} {r['name']:<12} {r['vertices']:>5} vertices  "
                     f"r_P {r['radius_m'] * 1e3:6.3f} mm  k={r['symmetry_order']:<3} {r['description']}"
                     for r in rows)
    _emit(args, {"parts": rows}, text + "\n(* default)")
    return 0


def cmd_equilibria(args):
    from .core.equilibria import elliptic_equilibria, radial_squeeze_equilibria, squeeze_analysis
    part = load_part(args.part)
    a = args.angle
    if args.field == "squeeze":
        an = squeeze_analysis(part)
        if an.neutral:
            raise ValueError(f"part {part.name} is neutral in a squeeze: no isolated equilibria")
        eqs = [(math.fmod(a + e.psi, 2 * math.pi) % (2 * math.pi), e.offset, e.stable) for e in an.equilibria]
    elif args.field == "radial-squeeze":
        if args.delta is None or not args.delta > 0:
            raise ValueError("--field radial-squeeze needs --delta D > 0")
        eqs = [(e.psi, e.offset, e.stable) for e in radial_squeeze_equilibria(part, args.delta, a)]
    else:
        if not args.gains:
            raise ValueError("--field elliptic needs --gains a b")
        found, neutral = elliptic_equilibria(part, args.gains, a)
        if neutral:
            raise ValueError(f"part {part.name} is neutral in this elliptic field (isotropic second moments)")
        eqs = [(e.psi, 0.0, e.stable) for e in found]
    eqs.sort(key=lambda e: e[0])
    out = {"equilibria": [{"theta": float(t), "offset": float(o), "stable": bool(s)} for t, o, s in eqs]}
    text = "\n".join(f"theta {math.degrees(t):9.4f} deg  offset {o * 1e3:+.6f} mm  "
                     f"{'stable' if s else 'unstable'}" for t, o, s in eqs)
    _emit(args, out, f"{part.name} in {args.field} at {math.degrees(a):.2f} deg:\n{text}")
    return 0


def cmd_plan(args):
    from .core.planner import PlanOptions, plan
    from .core.devices import load_device
    part = load_part(args.part or default_part_name())
    device = load_device(args.device)
    opts = PlanOptions(verify=not args.no_verify, trials=args.trials, seed=args.seed)
    result = plan(part, device=device, family=args.family, options=opts)
    s = result.strategy
    if args.output:
        with open(args.output, "w", encoding="utf-8") as fh:
            fh.write(s.dumps(indent=1))
    if args.json:
        print(s.dumps())
        return 0
    print(f"{part.name} on {s.device}: family {s.family}, {len(s.steps)} steps, {s.total_duration:.2f} s")
    for i, st in enumerate(s.steps):
        print(f"  {i + 1}. {st.duration:8.2f} s  {json.dumps(st.field.to_json())}")
    for pose in s.predicted.poses:
        print(f"  predicted pose x {pose[0] * 1e3:+.4f} mm  y {pose[1] * 1e3:+.4f} mm  "
              f"theta {math.degrees(pose[2]):.3f} deg (mod {360 / s.predicted.symmetry_order:g})")
    if result.verification:
        v = result.verification
        print(f"  verified: {v.successes}/{v.trials} random starts, worst error "
              f"{v.worst_position_error * 1e3:.4f} mm / {math.degrees(v.worst_angle_error):.3f} deg")
    for note in result.notes:
        print(f"  note: {note}")
    if args.output:
        print(f"strategy written to {args.output}")
    return 0


def cmd_simulate(args):
    from .core.strategy import execute
    strategy = _load_strategy(args.strategy)
    if not args.start:
        raise ValueError("give at least one --start x y theta")
    starts = np.array(args.start, dtype=float)
    if not np.all(np.isfinite(starts)):
        raise ValueError("--start values must be finite numbers")
    final, results = execute(strategy, starts)
    before = sum(s.duration for s in strategy.steps[:-1])
    last = results[-1]
    settle = [None if not ok else float(before + t) for ok, t in zip(last.settled, last.settle_times)]
    out = {"final": final.tolist(), "settle_times": settle}
    text = "\n".join(f"start {s.tolist()} -> final x {f[0] * 1e3:+.4f} mm y {f[1] * 1e3:+.4f} mm "
                     f"theta {math.degrees(f[2]):.3f} deg" for s, f in zip(starts, final))
    _emit(args, out, text)
    return 0


def cmd_verify(args):
    from .core.planner import verify
    strategy = _load_strategy(args.strategy)
    bar = Progress("verify", not args.json)
    v = verify(strategy, trials=args.trials, seed=args.seed, progress=bar)
    bar.done()
    _emit(args, v.to_json(), f"{v.successes}/{v.trials} random starts reached the predicted pose; worst error "
                             f"{v.worst_position_error * 1e3:.4f} mm, {math.degrees(v.worst_angle_error):.3f} deg")
    return 0 if v.success_rate == 1.0 else 1


def cmd_demo(args):
    from .main_job import run_main_job
    out = run_main_job(part_name=args.part, device_name=args.device, starts=args.starts, seed=args.seed,
                       picture=args.output or None, progress=Progress("demo", not args.json))
    if args.json:
        print(json.dumps(out))
    else:
        print(out["summary"])
    return 0 if out["all_within_tolerance"] else 1


# ------------------------------------------------------------------ parser
def build_parser():
    p = argparse.ArgumentParser(
        prog="pff", description=(
            "Programmable force fields for distributed manipulation (Böhringer, Donald, MacDonald 1999). "
            "A part on an actuator array moves under a force field; sequences of fields bring it from any "
            "start pose to one known pose with no sensing.  Units: metres, seconds, radians."),
        epilog="PART is a library name (see `pff parts`) or a JSON/YAML file {\"polygons\": [[[x, y], ...]]}.")
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")

    s = sub.add_parser("parts", help="list the part library")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_parts)

    s = sub.add_parser("equilibria", help="orientation equilibria of a part in a field",
                       description="Every orientation equilibrium theta in [0, 2 pi) of the part (rotation of "
                                   "its body frame) in a field through the origin; offset is the centroid's "
                                   "signed distance from the squeeze line, positive on its left.")
    s.add_argument("part")
    s.add_argument("--field", choices=["squeeze", "radial-squeeze", "elliptic"], default="squeeze")
    s.add_argument("--angle", type=float, default=0.0, help="squeeze line (or elliptic axis) angle, rad")
    s.add_argument("--delta", type=float, help="squeeze weight of R + delta S (radial-squeeze)")
    s.add_argument("--gains", type=float, nargs=2, metavar=("A", "B"), help="elliptic gains (N/m^3)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_equilibria)

    s = sub.add_parser("plan", help="plan a sensorless strategy (prints strategy JSON with --json)")
    s.add_argument("part", nargs="?", help="default: the library default part")
    s.add_argument("--family", default="auto", choices=["auto", "squeeze", "radial", "elliptic", "ufo"])
    s.add_argument("--device", default="ideal", help="device profile (see msg_docs/devices.md)")
    s.add_argument("--trials", type=int, default=200, help="verification starts")
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--no-verify", action="store_true", help="skip verification")
    s.add_argument("--output", help="also write the strategy JSON to this file")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_plan)

    s = sub.add_parser("simulate", help="simulate a strategy from given start poses")
    s.add_argument("strategy", help="strategy JSON file")
    s.add_argument("--start", nargs=3, type=float, action="append", metavar=("X", "Y", "THETA"))
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_simulate)

    s = sub.add_parser("verify", help="verify a strategy from random starts")
    s.add_argument("strategy", help="strategy JSON file")
    s.add_argument("--trials", type=int, default=200)
    s.add_argument("--seed", type=int, default=0)
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_verify)

    s = sub.add_parser("demo", help="the main job: plan + execute for the default part on the default device")
    s.add_argument("--part", help="library part or part file (default: library default)")
    s.add_argument("--device", help="device profile (default: the default device)")
    s.add_argument("--starts", type=int, default=5, help="random start poses to execute from")
    s.add_argument("--seed", type=int, default=1)
    s.add_argument("--output", default="pff_demo.png", help="PNG to write ('' for none)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=cmd_demo)
    return p


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    try:
        return args.func(args)
    except (ValueError, OSError, KeyError) as exc:
        if args.debug:
            raise
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"pff: error: {msg}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())
