"""``pff devices``."""

from __future__ import annotations

from ..core.devices import DEFAULT_DEVICE
from .common import emit


def add_parser(sub):
    """The ``devices`` subcommand and its arguments."""
    s = sub.add_parser("devices", help="list the device profiles")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=run)
    return s


def run(args):
    from ..core.devices import device_names, load_device

    rows = [dict(load_device(n).summary(), default=n == DEFAULT_DEVICE) for n in device_names()]
    text = "\n".join(
        f"{'*' if r['default'] else ' '} {r['name']:<16} {r['kind']:<6} {r['control']:<6} "
        f"{r['magnitude']:<10} {r['description']}"
        for r in rows
    )
    emit(args, {"devices": rows}, text + "\n(* default)")
    return 0
