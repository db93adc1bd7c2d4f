"""``pff compile``."""

from __future__ import annotations

from ..argtypes import FRACTION
from .common import emit, parse_field


def add_parser(sub):
    """The ``compile`` subcommand and its arguments."""
    s = sub.add_parser(
        "compile",
        help="compile a field for a device: command tensor and error figures",
        description="FIELD is JSON, a JSON file, or squeeze[:DEG], skewed[:DEG], radial, "
        "coarse_radial, linear_radial, elliptic[:DEG].",
    )
    s.add_argument("device")
    s.add_argument("--field", required=True)
    s.add_argument("--s", type=FRACTION, help="step fraction for a morph field")
    s.add_argument(
        "--nearest", action="store_true", help="approximate a field the device cannot realise"
    )
    s.add_argument("--plot", help="also draw the command map and the realised field to this PNG")
    s.add_argument("--json", action="store_true")
    s.set_defaults(func=run)
    return s


def run(args):
    from ..core.devices import load_device
    from ..core.devices.compiler import compile_field

    device = load_device(args.device)
    field = parse_field(args.field)
    compiled = compile_field(field, device, s=args.s, nearest=args.nearest)
    out = compiled.summary()
    if args.plot:
        from ..viz import plot_command_map

        plot_command_map(compiled, args.plot)
        out["picture"] = args.plot
    err = compiled.errors
    # what is exact is the decomposition into actuator commands; the realised (pixel)
    # field still differs from the ideal one, by the vector error
    text = (
        f"{field.type_name} field on {device.name}: command decomposition "
        f"{'exact' if compiled.exact else 'approximated'} (realisation rms "
        f"{err.get('realisation_rms', float('nan')):.3g}); realised field vs the ideal field: "
        f"rms vector error {err.get('rms_vector_error', float('nan')):.3g} "
        f"({100 * err.get('relative_rms', float('nan')):.3g} % relative); scale "
        f"{compiled.scale:.4g}, command {list(compiled.command.shape)} {list(compiled.labels)}\n"
        + "\n".join(f"  {k}: {v}" for k, v in err.items())
    )
    emit(args, out, text)
    return 0
