"""Issue 7 targets: compiling a pixel-wise field for a 256 x 256 array, and a manipulation
grammar transition table for m = 6 operators."""

from __future__ import annotations

import math
import time

import numpy as np
from scipy.optimize import nnls

from benchmarks.common import Row, best_time
from pff_ros.core.devices import load_device, parse_device
from pff_ros.core.devices.compiler import compile_field
from pff_ros.core.fields.fields import Radial, Squeeze
from pff_ros.core.geometry.library import library_part
from pff_ros.core.physics.dynamics import Dynamics
from pff_ros.core.planning.grammar import Operator, build_table


def big_array():
    return parse_device(
        {
            "name": "array256",
            "kind": "array",
            "control": "pixel",
            "geometry": {
                "origin": [-0.0128, -0.0128],
                "pitch": [1e-4, 1e-4],
                "rows": 256,
                "cols": 256,
            },
            "directions": [[1, 0], [0, 1], [-1, 0], [0, -1]],
            "magnitude": {"mode": "continuous"},
            "force_per_area": 1.0,
            "update_rate_hz": 100.0,
            "dynamics": {"translational_mobility": 0.01, "rotational_mobility": 0.01},
        }
    )


def naive_compile(field, device, cells):
    """Baseline: a per-pixel Python loop with scipy's NNLS over the four directions."""
    d = device.directions.T
    out = []
    for r, c in cells:
        x = device.origin[0] + (c + 0.5) * device.pitch[0]
        y = device.origin[1] + (r + 0.5) * device.pitch[1]
        f = field(np.array([[x, y]]))[0]
        out.append(np.clip(nnls(d, f)[0], 0, 1))
    return out


def run(quick=False):
    rows = []
    dev = big_array()
    field = Radial((0.0, 0.0))
    compile_field(field, dev)
    t_fast, c = best_time(lambda: compile_field(field, dev), repeat=10)
    cells = [(r, c_) for r in range(0, 256, 16) for c_ in range(0, 256, 16)]
    t_base, _ = best_time(lambda: naive_compile(field, dev, cells), repeat=1)
    rows.append(
        Row(
            7,
            "compile a pixel-wise radial field, 256 x 256 array",
            "ms",
            20.0,
            1e3 * t_fast,
            1e3 * t_base * (256 * 256) / len(cells),
            "per-pixel NNLS loop (extrapolated)",
            note=f"rms vector error {c.errors['rms_vector_error']:.3g} N/m^2 (discreteness only)",
        )
    )
    part = library_part("l_shape")
    ideal = load_device("ideal")
    ops = [
        Operator(f"S{d}*S{d + 90}", [Squeeze(math.radians(d)), Squeeze(math.radians(d + 90))])
        for d in (0, 30, 60, 90, 120, 150)
    ]
    shown = []
    t0 = time.perf_counter()
    table = build_table(
        part,
        ops,
        ideal.workspace,
        Dynamics(),
        samples=24,
        progress=lambda f: shown.append(f) if time.perf_counter() - t0 > 1.0 else None,
    )
    t_table = time.perf_counter() - t0
    sizes = table.sizes
    rows.append(
        Row(
            7,
            "grammar transition table, m = 6 operators (L-shape)",
            "s",
            10.0,
            t_table,
            note=f"equilibria per operator {sizes} (E <= 8: {max(sizes) <= 8}); "
            f"progress reported {len(shown)} times after the first second",
        )
    )
    return rows


if __name__ == "__main__":
    from benchmarks.run import print_table

    print_table(run())
