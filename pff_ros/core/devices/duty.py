"""Magnitude and direction by duty cycle on binary arrays (issue 24, section 2).

A binary actuator that is on for ``k`` of ``N`` command frames pushes, under the
first-order dynamics of these devices (velocity proportional to force), like one that
gives ``k / N`` of its force all the time, up to the *ripple*: how far the part strays
from the averaged path within one period of ``N`` frames.  A field that needs magnitude
or direction control (the unit radial field, R + delta S, R + delta G, elliptic fields)
is realised as a repeating frame sequence at the device's ``update_rate_hz``:

- each actuator's coefficient is rounded to a multiple of ``1 / N`` (with error
  diffusion along the rows where that is closer on a reference part);
- its ``k`` on-frames are spread evenly over the period (Bresenham), with a phase that
  differs from pixel to pixel so that the pixels under a part do not all switch at once;
- the time average is the realised field the planner sizes on; the frames are what the
  simulated array applies and what verification simulates.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..fields.fields import Field
from ..fields.grid import GridField
from ..geometry.part import Part
from ..physics.dynamics import Dynamics, SimulationResult, Stepper, wrap_angle

#: Frames per period on a device that declares ``duty_cycle`` without ``frames``.
DEFAULT_FRAMES = 8
#: Most frames per period a profile may declare (the command tensor grows with them).
MAX_FRAMES = 64


def frame_pattern(levels, n_frames, phase):
    """On/off frames of actuators that are on ``levels`` (integers in [0, N]) of
    ``n_frames``, spread evenly and shifted by ``phase`` (integers, same shape).

    Returns a bool array ``(N, *levels.shape)``; summed over frames it gives ``levels``
    exactly.
    """
    k = np.asarray(levels, dtype=np.int64)
    o = np.asarray(phase, dtype=np.int64) % n_frames
    f = np.arange(n_frames).reshape((-1,) + (1,) * k.ndim)
    on = ((f + 1 + o) * k) // n_frames - ((f + o) * k) // n_frames
    return on.astype(bool)


def pixel_phases(rows, cols, n_frames):
    """A phase per pixel that differs between neighbours in every direction (a 3-5
    lattice: the pixels under a part of a few pixels' width cover the phases evenly)."""
    r, c = np.meshgrid(np.arange(rows), np.arange(cols), indexing="ij")
    return (3 * r + 5 * c) % n_frames


@dataclass
class DutyCycle:
    """A realised field that repeats ``frames`` (one GridField per command frame, each
    applied for ``frame_s`` seconds); ``average`` is their time average.

    Attributes
    ----------
    frames : list of GridField
    frame_s : float
        Length of one frame (1 / update_rate_hz), s.
    average : GridField
    """

    frames: list
    frame_s: float
    average: GridField

    @property
    def n_frames(self):
        return len(self.frames)

    @property
    def period_s(self):
        return self.n_frames * self.frame_s

    def frame_at(self, t):
        """Index of the frame applied ``t`` seconds after the sequence started."""
        return int(math.floor(t / self.frame_s + 1e-9)) % self.n_frames


def duty_cycle_from_levels(device, levels, n_frames):
    """The DutyCycle of actuator levels (integers in [0, N], shape ``(rows, cols, D)``)
    on ``device``, and its command frames ``(N, rows, cols, D)`` in {0, 1}."""
    phase = pixel_phases(device.rows, device.cols, n_frames)[..., None]
    on = frame_pattern(levels, n_frames, np.broadcast_to(phase, np.shape(levels)))
    commands = on.astype(float)
    frames = [device.grid_from_pixels(commands[i]) for i in range(n_frames)]
    average = device.grid_from_pixels(np.asarray(levels, dtype=float) / n_frames)
    return DutyCycle(frames, 1.0 / device.update_rate_hz, average), commands


def run_frames(
    cycle: DutyCycle,
    part: Part,
    start_poses,
    duration,
    dynamics: Dynamics = Dynamics(),
    record=False,
    rtol=5e-3,
):
    """Move parts ``duration`` seconds under the frames of ``cycle``, frame by frame (the
    actual sequence, not its average).

    Returns a :class:`~pff_ros.core.physics.dynamics.SimulationResult` (``settled``: all True at
    the end of the run, ``settle_times`` NaN: a duty-cycled part never comes to rest; it
    rides its ripple).  ``record`` keeps ``[t, x, y, theta]`` at every frame boundary.
    """
    stepper = Stepper(part, start_poses, dynamics, rtol=rtol)
    n = len(stepper.y)
    t, k = 0.0, 0
    rows = [np.column_stack([np.zeros(n), stepper.poses])] if record else None
    while t < duration - 1e-12:
        dt = min(cycle.frame_s, duration - t)
        stepper.advance(cycle.frames[k % cycle.n_frames], dt, invalidate=False)
        t += dt
        k += 1
        if record:
            rows.append(np.column_stack([np.full(n, t), stepper.poses]))
    final = stepper.poses
    final[:, 2] = wrap_angle(final[:, 2])
    trajectories = [] if not record else list(np.stack(rows, axis=1))
    return SimulationResult(final, np.ones(n, bool), np.full(n, np.nan), float(t),
                            trajectories, k)


def ripple(cycle: DutyCycle, part: Part, poses, dynamics: Dynamics = Dynamics()):
    """How far parts stray within one period from where the averaged field takes them:
    ``(position m, angle rad)``, the largest over ``poses`` and over the period's frame
    boundaries."""
    stepper = Stepper(part, poses, dynamics)
    smooth = Stepper(part, poses, dynamics)
    worst_p = worst_a = 0.0
    for k in range(cycle.n_frames):
        stepper.advance(cycle.frames[k], cycle.frame_s, invalidate=False)
        smooth.advance(cycle.average, cycle.frame_s)
        a, b = stepper.y, smooth.y
        worst_p = max(worst_p, float(np.hypot(*(a[:, :2] - b[:, :2]).T).max()))
        worst_a = max(worst_a, float(np.abs(a[:, 2] - b[:, 2]).max()))
    return worst_p, worst_a


def orbit_stray(cycle: DutyCycle, part: Part, poses, periods, dynamics: Dynamics = Dynamics()):
    """How far (rad) parts turn away from ``poses`` (the averaged field's equilibria) over
    ``periods`` periods of the frames: the orbit the frames settle into about each, and
    the way there, included (:func:`ripple` looks at one period only)."""
    poses = np.asarray(poses, dtype=float)
    run = run_frames(cycle, part, poses, periods * cycle.period_s, dynamics, record=True)
    angles = np.stack(run.trajectories)[:, :, 3]  # (poses, frame boundaries)
    turn = np.mod(angles - poses[:, 2:3] + math.pi, 2.0 * math.pi) - math.pi
    return float(np.abs(turn).max())


def is_duty_cycle(field: Field | DutyCycle | None):
    return isinstance(field, DutyCycle)
