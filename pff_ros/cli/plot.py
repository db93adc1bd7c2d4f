"""``pff plot``."""

from __future__ import annotations

import numpy as np

from ..argtypes import FINITE, SEED, STARTS
from ..core.geometry.library import default_part_name, load_part
from .common import emit, parse_field, run_strategy


def add_parser(sub):
    """The ``plot`` subcommand and its arguments."""
    s = sub.add_parser(
        "plot", help="pictures: field, squeeze, potential, command, run, sorting, architecture, "
        "layers (the core's layers and modules), vocabulary (a plate's nodal fields and "
        "their equilibria, Fig. 22)"
    )
    s.add_argument(
        "kind",
        choices=["field", "squeeze", "potential", "command", "run", "sorting", "architecture",
                 "layers", "vocabulary"],
    )
    s.add_argument("--part")
    s.add_argument("--part2", help="the large part (plot sorting)")
    s.add_argument("--field", help="as for compile")
    s.add_argument("--pose", type=FINITE, nargs=3, metavar=("X", "Y", "THETA"))
    s.add_argument("--device")
    s.add_argument("--strategy", help="strategy JSON (plot run)")
    s.add_argument("--starts", type=STARTS, default=5)
    s.add_argument("--seed", type=SEED, default=0)
    s.add_argument("--output", help="PNG (default pff_KIND.png)")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=run)
    return s


def run(args):
    from .. import viz

    kind = args.kind
    out = args.output or f"pff_{kind}.png"
    if kind == "architecture":
        viz.plot_architecture(out)
    elif kind == "layers":
        from ..layout import core_layout, layer_descriptions

        viz.plot_layers(core_layout(), out, layer_descriptions())
    elif kind == "field":
        part = load_part(args.part or default_part_name())
        field = parse_field(args.field or "squeeze")
        viz.plot_field(part, field, args.pose or [0.0, 0.0, 0.3], out)
    elif kind == "squeeze":
        viz.plot_squeeze_functions(load_part(args.part or default_part_name()), out)
    elif kind == "potential":
        names = [args.part] if args.part else ["s_part_10", "s_part_5", "s_part_1"]
        viz.plot_potential_moment([load_part(n) for n in names], out)
    elif kind == "command":
        from ..core.devices import DEFAULT_DEVICE, load_device
        from ..core.devices.compiler import compile_field

        dev = load_device(args.device or DEFAULT_DEVICE)
        viz.plot_command_map(
            compile_field(parse_field(args.field or "squeeze"), dev, nearest=True), out
        )
    elif kind == "run":
        return _plot_run(args, out)
    elif kind == "vocabulary":
        from ..core.devices import load_device
        from ..core.planning.partial import vocabulary_equilibria
        from ..core.planning.plan_context import DeviceContext

        dev = load_device(args.device or "vibratory_plate")
        part = load_part(args.part or "plate_trapezoid")
        nodes = vocabulary_equilibria(part, DeviceContext(dev), starts=args.starts,
                                      seed=args.seed)
        viz.plot_vocabulary(part, dev, nodes, out)
    elif kind == "sorting":
        from ..core.devices import load_device
        from ..core.planning.sorting import fig1_sorter, plan_sorting, sorting_stages

        ws = load_device("ideal").workspace
        small, large = load_part(args.part or "chip_1x1mm"), load_part(args.part2 or "die_3x3mm")
        vocabulary, regions = fig1_sorter(small, large, ws)
        result = plan_sorting([small, large], regions, vocabulary, ws, starts=12, seed=args.seed)
        if not result.sorted:
            raise ValueError(f"no sorting sequence found (best {result.success})")
        rng = np.random.default_rng(args.seed)
        starts = [
            ws.random_starts(small, args.starts, rng),
            ws.random_starts(large, args.starts, rng),
        ]
        stages = sorting_stages([small, large], result.sequence, starts)
        viz.plot_sorting([small, large], result.sequence, stages, out, ws)
    emit(args, {"picture": out}, f"picture written to {out}")
    return 0


def _plot_run(args, out):
    from ..core.fields.fields import field_label
    from ..viz import free_line_of, plot_run

    if not args.strategy:
        raise ValueError("pff plot run needs --strategy FILE")
    from ..core.devices.duty import is_duty_cycle

    strategy, starts, final, runs, fields, ws = run_strategy(args)
    labels = []
    for s, f in zip(strategy.steps, fields or [None] * len(strategy.steps)):
        if is_duty_cycle(f):  # frames played in turn: the panel shows their time average
            labels.append((field_label(s.field) + " (duty cycle: average)", f.average))
        else:
            labels.append((field_label(s.field), f if f is not None else s.field))
    plot_run(
        strategy.part,
        labels,
        starts,
        final,
        runs,
        out,
        extent=(ws.xmin, ws.ymin, ws.xmax, ws.ymax),
        predicted=strategy.predicted.poses if strategy.predicted else None,
        free_line=free_line_of(strategy.predicted),
        title=f"{strategy.family} strategy on {strategy.device}",
    )
    emit(args, {"picture": out}, f"picture written to {out}")
    return 0
