"""argparse types shared by ``pff`` and ``pff_bringup``: numbers in documented ranges and
output files that can be written, each refused in one line naming the option (exit 2)."""

from __future__ import annotations

import argparse
import math
import os


def number(kind=float, low=None, high=None, low_open=False, high_open=False):
    """An argparse ``type``: a finite number (``int`` or ``float``) in a range; anything
    else is one line naming the option and the range, exit 2."""
    word = "a whole number" if kind is int else "a number"
    bounds = []
    if low is not None:
        bounds.append(f"{'>' if low_open else '>='} {low:g}")
    if high is not None:
        bounds.append(f"{'<' if high_open else '<='} {high:g}")
    want = word + (" " + " and ".join(bounds) if bounds else "")

    def parse(text):
        try:
            value = kind(text)
        except ValueError:
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r}") from None
        if not math.isfinite(value):
            raise argparse.ArgumentTypeError(f"expected {want}, got {text!r} (not finite)")
        if low is not None and (value <= low if low_open else value < low):
            raise argparse.ArgumentTypeError(f"expected {want}, got {text}")
        if high is not None and (value >= high if high_open else value > high):
            raise argparse.ArgumentTypeError(f"expected {want}, got {text}")
        return value

    parse.__name__ = want  # argparse names the type in "invalid ... value" messages
    return parse


COUNT = number(int, 1)          # trials, runs, starts, frames, parts
SEED = number(int, 0)
FRACTION = number(float, 0.0, 1.0)
NONNEGATIVE = number(float, 0.0)
POSITIVE = number(float, 0.0, low_open=True)
FINITE = number(float)
CLEARANCE = number(float, 0.0, 90.0, high_open=True)  # degrees: below half a turn of pi
# upper bounds of work a command may be asked for (each documented in msg_docs/cli.md)
MAX_TRIALS = 100_000        # random starts of a verification (as the planner node's trials)
MAX_RUNS = 100_000          # Monte Carlo runs
MAX_STARTS = 1000           # starts drawn in a picture or a demo
MAX_FRAMES = 2000           # frames of an animation
MAX_PARTS = 200             # parts on one array (pff_array, pff_bringup, pff batch)
MAX_FEED_RATE = 600.0       # parts per minute entering a feeder (10 a second)
MAX_FEED_DURATION = 3600.0  # simulated seconds of a feeder run
TRIALS = number(int, 1, MAX_TRIALS)
RUNS = number(int, 1, MAX_RUNS)
STARTS = number(int, 1, MAX_STARTS)
FRAMES = number(int, 1, MAX_FRAMES)
PARTS = number(int, 1, MAX_PARTS)
FEED_RATE = number(float, 0.0, MAX_FEED_RATE, low_open=True)
FEED_DURATION = number(float, 0.0, MAX_FEED_DURATION, low_open=True)




def output_file(text):
    """An argparse ``type``: a picture path that can be written ('' for none), checked
    before any work starts by opening it for appending (a file it creates is removed
    again).  Without an extension, ``.png`` is added, as matplotlib does."""
    if text == "":
        return text
    path = text if os.path.splitext(text)[1] else text + ".png"
    if os.path.isdir(path):
        raise argparse.ArgumentTypeError(f"{path} is a folder")
    existed = os.path.exists(path)
    try:
        with open(path, "ab"):
            pass
    except OSError as exc:
        raise argparse.ArgumentTypeError(f"cannot write {path}: {exc.strerror}") from None
    if not existed:
        os.remove(path)
    return path
