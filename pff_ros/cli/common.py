"""What several ``pff`` commands share: output, reading strategies and parts, field
specs, running a strategy for pictures, cluster options."""

from __future__ import annotations

import json
import math

from ..argtypes import COUNT, PARTS, SEED, number
from ..core.devices import DEFAULT_DEVICE
from ..core.geometry.library import load_part

#: A part larger than this (m) is taken for one given in millimetres.
MAX_PART_SIZE = 1.0


def emit(args, obj, text):
    if getattr(args, "json", False):
        print(json.dumps(obj))
    else:
        print(text)


def load_strategy(path):
    """A strategy file, refused in one line when its part cannot fit its device (a part
    in millimetres where metres are expected)."""
    from ..core.run.execution import strategy_workspace
    from ..core.run.strategy import Strategy

    try:
        with open(path, encoding="utf-8") as fh:
            strategy = Strategy.loads(fh.read())
    except OSError as exc:
        raise ValueError(f"cannot read strategy {path}: {exc.strerror}") from None
    too_big = strategy_workspace(strategy).fit_refusal(strategy.part, strategy.device)
    if too_big:
        raise ValueError(too_big)
    return strategy


def load_sized_part(spec):
    """A part for the commands without a device (``equilibria``): refused in one line
    when it is over a metre across - coordinates in millimetres, most likely."""
    part = load_part(spec)
    size = 2.0 * part.mass.radius
    if size > MAX_PART_SIZE:
        raise ValueError(
            f"part {part.name} is {size:.3g} m across: are the coordinates in millimetres? "
            "parts are in metres"
        )
    return part


def parse_field(spec):
    """A field from JSON text, a JSON file, or a shorthand: squeeze[:DEG], skewed[:DEG],
    radial, coarse_radial, linear_radial, elliptic (centred at the origin, unit strength)."""
    from ..core.fields.field_json import field_from_json
    from ..core.fields.fields import (
        CoarseRadial,
        Elliptic,
        LinearRadial,
        Radial,
        Skewed,
        Squeeze,
    )

    text = spec.strip()
    if text.startswith("{"):
        try:
            return field_from_json(json.loads(text))
        except json.JSONDecodeError as exc:
            raise ValueError(f"--field: invalid JSON: {exc.msg}") from None
    name, _, arg = text.partition(":")
    try:
        angle = math.radians(float(arg)) if arg else 0.0
    except ValueError:
        raise ValueError(f"--field {spec}: the angle after ':' must be a number of degrees, "
                         f"got {arg!r}") from None
    if not math.isfinite(angle):
        raise ValueError(f"--field {spec}: the angle must be finite")
    short = {
        "squeeze": lambda: Squeeze(angle),
        "skewed": lambda: Skewed(angle, (0, 0), -2 / 3),
        "radial": Radial,
        "coarse_radial": CoarseRadial,
        "linear_radial": lambda: LinearRadial((0, 0), 500.0),
        "elliptic": lambda: Elliptic((0, 0), (500.0, 1000.0), angle),
    }
    if name in short:
        return short[name]()
    try:
        with open(text, encoding="utf-8") as fh:
            return field_from_json(json.load(fh))
    except OSError:
        raise ValueError(
            f"--field: {spec!r} is neither JSON, a file, nor one of {', '.join(short)}"
        ) from None


def run_strategy(args, progress=None):
    """The strategy file ``args.strategy`` run from ``args.starts`` seeded starts (a
    batch strategy: that many parts dropped at once): ``(strategy, starts, final,
    trajectories, realised fields, workspace)``."""
    from ..core.run.execution import strategy_workspace
    from ..core.run.samples import run_sample

    strategy = load_strategy(args.strategy)
    run = run_sample(strategy, args.starts, args.seed, progress)
    return (strategy, run.starts, run.final, run.trajectories, run.realised,
            strategy_workspace(strategy))


def add_drop_arguments(s, parts_help):
    """PART, ``--parts`` (``parts_help``), ``--device`` and ``--seed``: the arguments of the
    commands that put many parts on a device (``batch``, ``pack``, ``park``)."""
    s.add_argument("part")
    s.add_argument("--parts", type=PARTS, help=parts_help)
    s.add_argument("--device", help="device profile (default: microcilia)")
    s.add_argument("--seed", type=SEED, default=0)


def add_cluster_options(s):
    g = s.add_mutually_exclusive_group()
    g.add_argument("--jobs", type=COUNT, help="local worker processes (default: $PFF_JOBS, "
                   "else one per core; 1: in this process)")
    g.add_argument("--scheduler", help="address of a running Dask scheduler, tcp://HOST:PORT")
    s.add_argument("--connect-timeout", type=number(float, 0.1, 3600.0), default=20.0,
                   metavar="S", help="longest wait for the scheduler to answer, s (default 20)")


def part_and_device(args):
    """``(part, device)`` of a command with a PART argument and ``--device`` (default: the
    default device)."""
    from ..core.devices import load_device

    return load_part(args.part), load_device(args.device or DEFAULT_DEVICE)
