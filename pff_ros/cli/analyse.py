"""``pff analyse``."""

from __future__ import annotations

from ..argtypes import POSITIVE
from ..core.devices import DEFAULT_DEVICE
from .common import emit, parse_field


def add_parser(sub):
    """The ``analyse`` subcommand and its arguments."""
    s = sub.add_parser(
        "analyse", help="field analysis: potential, inward-directed criterion, Lemma 4"
    )
    s.add_argument("--field", required=True, help="as for compile")
    s.add_argument("--device", help="its area is the region (default: the default device)")
    s.add_argument("--radius", type=POSITIVE, default=1e-3, help="part radius r (m)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=run)
    return s


def run(args):
    from ..core.analysis.analysis import analyse
    from ..core.devices import load_device

    dev = load_device(args.device or DEFAULT_DEVICE)
    ws = dev.workspace
    if 2 * args.radius >= min(ws.xmax - ws.xmin, ws.ymax - ws.ymin):
        raise ValueError(
            f"--radius {args.radius:g} m: a part of that radius does not fit {dev.name} "
            f"({(ws.xmax - ws.xmin) * 1e3:g} mm x {(ws.ymax - ws.ymin) * 1e3:g} mm) - is it in "
            "millimetres? parts are in metres")
    rep = analyse(parse_field(args.field), ws, args.radius)
    emit(args, rep.to_json(), "\n".join(f"{k}: {v}" for k, v in rep.to_json().items()))
    return 0
