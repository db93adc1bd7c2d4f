"""``pff parts``."""

from __future__ import annotations

from ..core.geometry.library import load_part, part_library
from .common import emit


def add_parser(sub):
    """The ``parts`` subcommand and its arguments."""
    s = sub.add_parser("parts", help="list the part library")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=run)
    return s


def run(args):
    names, default = part_library()
    rows = []
    for name, desc in names.items():
        p = load_part(name)
        rows.append(
            {
                "name": name,
                "description": desc,
                "vertices": p.n_vertices,
                "area_m2": p.mass.area,
                "radius_m": p.mass.radius,
                "symmetry_order": p.symmetry_order(),
                "default": name == default,
            }
        )
    width = max(len(r["name"]) for r in rows)
    text = "\n".join(
        f"{'*' if r['default'] else ' '} {r['name']:<{width}} {r['vertices']:>5} vertices  "
        f"r_P {r['radius_m'] * 1e3:6.3f} mm  k={r['symmetry_order']:<3} {r['description']}"
        for r in rows
    )
    emit(args, {"parts": rows}, text + "\n(* default)")
    return 0
