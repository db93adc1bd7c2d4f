"""The ``pff`` command line: one console script with subcommands, one module per command
(``pff_ros/cli/<command>.py``, each adding its own arguments in ``add_parser`` and running
in ``run``); what several share is in :mod:`.common`.

JSON outputs are contracts (``msg_docs/cli.md``).  Errors are one line on stderr and
exit code 2 (``--debug`` shows the traceback).
"""

from __future__ import annotations

import argparse
import functools
import importlib
import os
import sys

#: The subcommands in the order ``pff --help`` lists them, and the module of each.
COMMANDS = (
    ("parts", "parts"),
    ("equilibria", "equilibria"),
    ("plan", "plan"),
    ("orient", "orient"),
    ("simulate", "simulate"),
    ("verify", "verify"),
    ("devices", "devices"),
    ("compile", "compile_cmd"),
    ("plot", "plot"),
    ("animate", "animate"),
    ("batch", "batch"),
    ("feed", "feed"),
    ("park", "park"),
    ("pack", "pack"),
    ("analyse", "analyse"),
    ("robustness", "robustness"),
    ("catalogue", "catalogue"),
    ("bench", "bench"),
    ("demo", "demo"),
)


def build_parser():
    """The ``pff`` parser: each command's module adds its own subparser."""
    p = argparse.ArgumentParser(
        prog="pff",
        description=(
            "Programmable force fields for distributed manipulation (Böhringer, Donald, "
            "MacDonald 1999). "
            "A part on an actuator array moves under a force field; sequences of fields bring "
            "it from any "
            "start pose to one known pose with no sensing.  Units: metres, seconds, radians."
        ),
        epilog="PART is a library name (see `pff parts`) or a JSON/YAML file "
        '{"polygons": [[[x, y], ...]]}.',
    )
    p.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    # every subcommand's help shows its defaults
    sub.add_parser = functools.partial(
        sub.add_parser, formatter_class=argparse.ArgumentDefaultsHelpFormatter
    )
    for _, module in COMMANDS:
        importlib.import_module(f".{module}", __name__).add_parser(sub)
    return p


def _quiet_stdout():
    """After a broken pipe (``pff ... | head``): send what is left to /dev/null, so that
    the interpreter's last flush does not complain either."""
    devnull = os.open(os.devnull, os.O_WRONLY)
    os.dup2(devnull, sys.stdout.fileno())


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    from ..progress import stop_all

    try:
        try:
            return args.func(args)
        finally:
            stop_all()  # no progress line after the command's own last word
    except KeyboardInterrupt:
        print("pff: interrupted", file=sys.stderr)
        return 130
    except BrokenPipeError:  # the reader went away (| head): nothing more to say
        _quiet_stdout()
        return 141
    except (ValueError, OSError, KeyError) as exc:
        if args.debug:
            raise
        msg = str(exc).strip().splitlines()[0] if str(exc).strip() else type(exc).__name__
        print(f"pff: error: {msg}", file=sys.stderr)
        return 2
    except Exception as exc:  # noqa: BLE001 - a user sees one line, --debug shows the traceback
        if args.debug:
            raise
        print(
            f"pff: internal error: {type(exc).__name__}: {exc} (run with --debug for details)",
            file=sys.stderr,
        )
        return 3
