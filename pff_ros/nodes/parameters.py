"""The three nodes' parameters, in one place: ``(name, default value or type,
descriptor)`` in the order each node declares them, with the ranges its validating
callback enforces.  ``msg_docs/nodes.md`` documents each (a test compares them)."""

from __future__ import annotations

import math

from rclpy.parameter import Parameter

from ..argtypes import MAX_PARTS, MAX_TRIALS
from ..core.devices import DEFAULT_DEVICE, device_names
from ..core.geometry.library import default_part_name
from ..core.planning.planner import FAMILIES
from .common import DEFAULT_FRAME, describe


def plan_options(value):
    """The planner's ``PlanOptions`` keywords from its parameters (``value(name)``: a
    parameter's value): what the planner node sends its plan worker, and what
    ``pff_bringup`` plans with when it measures a batch capacity the node will read."""
    return {
        "verify": bool(value("verify")),
        "trials": int(value("trials")),
        "seed": int(value("seed")),
        "position_tol": value("position_tolerance") or None,
        "angle_tol": value("angle_tolerance") or None,
        "goal": value("goal"),
        "min_clearance": math.radians(value("min_clearance")),
    }


def planner_parameters():
    """``pff_planner``'s parameters, in the order it declares them."""
    return [
        (
            "device",
            DEFAULT_DEVICE,
            describe(
                "device profile to plan for", constraints="one of: " + ", ".join(device_names())
            ),
        ),
        (
            "family",
            "auto",
            describe("planner family", constraints="auto or one of: " + ", ".join(FAMILIES)),
        ),
        (
            "goal",
            "pose",
            describe(
                "pose: a unique pose; orientation: a unique orientation, position free where "
                "the device cannot fix it (row-controlled arrays give their best either way)",
                constraints="pose or orientation",
            ),
        ),
        ("verify", True, describe("verify every strategy by batch simulation")),
        (
            "trials",
            200,
            describe(
                "random starts of the verification", minimum=1, maximum=MAX_TRIALS, integer=True
            ),
        ),
        ("seed", 0, describe("seed of durations and verification", minimum=0, integer=True)),
        (
            "position_tolerance",
            0.0,
            describe(
                "prediction tolerance on position, m (0: 2% of the part radius)",
                minimum=0.0,
                maximum=1.0,
            ),
        ),
        (
            "angle_tolerance",
            0.0,
            describe(
                "prediction tolerance on angle, rad (0: 0.02 rad)", minimum=0.0, maximum=math.pi
            ),
        ),
        (
            "min_clearance",
            2.0,
            describe(
                "orientation error, degrees, plans keep before every squeeze (push plans: "
                "every step after the first) where up to two extra steps buy it; else the "
                "most within reach, said in the notes.  0: the shortest plan",
                minimum=0.0,
                maximum=89.0,
            ),
        ),
    ] + _planner_service_and_part()


def _planner_service_and_part():
    """Service timeouts and the part (see :func:`planner_parameters`)."""
    return [
        (
            "plan_timeout",
            300.0,
            describe(
                "longest planning time per request, s (then the worker is stopped and the "
                "request fails)",
                minimum=1.0,
                maximum=86400.0,
            ),
        ),
        (
            "ack_timeout",
            10.0,
            describe(
                "after publishing a strategy, ~/plan answers once every field compiler has "
                "acknowledged it (loaded, queued behind a run, or refused), or after this "
                "long, s of steady time; 0: answer at once",
                minimum=0.0,
                maximum=600.0,
            ),
        ),
        (
            "part.name",
            default_part_name(),
            describe(
                "part: a name from config/parts.yaml or a file in the part folders "
                "(config/parts, $PFF_PART_DIRS)"
            ),
        ),
        (
            "part.vertices",
            Parameter.Type.DOUBLE_ARRAY,
            describe(
                "one polygon as [x0, y0, x1, y1, ...] in metres (overrides part.name when set)"
            ),
        ),
    ]


def field_compiler_parameters():
    """``pff_field_compiler``'s parameters, in the order it declares them."""
    return [
        ("device", DEFAULT_DEVICE, describe("device profile to compile for",
                                            constraints="one of: " + ", ".join(device_names()))),
        ("heartbeat_hz", 10.0, describe("command heartbeat rate, Hz", minimum=0.1, maximum=1e3)),
        ("nearest", False, describe(
            "approximate fields the device cannot realise (the error figures say how near)")),
        ("frame_id", DEFAULT_FRAME, describe("frame of the field markers")),
        ("marker_stride", 1, describe("draw every n-th pixel's arrow", minimum=1, maximum=1000,
                                      integer=True)),
        ("monitor.enabled", False, describe(
            "watch parts/poses (a camera) after each step and at the end of the strategy; "
            "restart it when a part is outside the predicted equilibrium set")),
        ("monitor.max_restarts", 3, describe("restarts before giving up", minimum=0,
                                             maximum=1000, integer=True)),
        ("array_timeout", 3.0, describe(
            "a run fails when no parts/poses arrive for this long, s of steady wall time "
            "(the array is gone); 0: do not watch (a driver without pose feedback)",
            minimum=0.0, maximum=3600.0)),
    ]


#: Parameters applied as they are set: ``name -> (attribute, type)``.
COMPILER_SIMPLE = {"array_timeout": ("array_timeout", float), "nearest": ("nearest", bool),
          "frame_id": ("frame_id", str), "marker_stride": ("marker_stride", int),
          "monitor.enabled": ("monitor_enabled", bool)}


#: Fastest simulation with ``publish_clock`` (simulated s per wall s).
MAX_TIME_SCALE = 100.0


#: Longest simulated time one tick may advance (s): commands change only between ticks,
#: so ``time_scale / rate_hz`` is bounded (a step switch is late by at most this much).
MAX_TICK_SIM_S = 0.25


def array_parameters():
    """``pff_array``'s parameters, in the order it declares them."""
    return [
        (
            "device",
            DEFAULT_DEVICE,
            describe("device profile", constraints="one of: " + ", ".join(device_names())),
        ),
        ("part.name", default_part_name(), describe("part from config/parts.yaml")),
        (
            "part.names",
            Parameter.Type.STRING_ARRAY,
            describe(
                "a mixed batch: one library part per entry (overrides part.name and parts "
                "when set)"
            ),
        ),
        (
            "parts",
            1,
            describe("number of parts on the array", minimum=1, maximum=MAX_PARTS, integer=True),
        ),
        ("seed", 0, describe("seed of the random start poses", minimum=0, integer=True)),
        (
            "start_poses",
            Parameter.Type.DOUBLE_ARRAY,
            describe(
                "start poses [x0, y0, theta0, x1, ...] (m, rad); unset: seeded random poses "
                "on the array, "
                "not overlapping"
            ),
        ),
        (
            "rate_hz",
            100.0,
            describe(
                "simulation and pose publication rate (wall clock), Hz",
                minimum=1.0,
                maximum=2000.0,
            ),
        ),
        (
            "watchdog_timeout",
            1.0,
            describe(
                "no command for this long (s of steady wall time, whatever the clock) turns "
                "every actuator off",
                minimum=0.01,
                maximum=3600.0,
            ),
        ),
    ] + _array_faults_and_clock()


def _array_faults_and_clock():
    """Injected faults, the simulated clock and the frame (see :func:`array_parameters`)."""
    return [
        (
            "dead_rows",
            Parameter.Type.INTEGER_ARRAY,
            describe("fault: rows whose actuators never fire"),
        ),
        (
            "dead_actuators",
            Parameter.Type.INTEGER_ARRAY,
            describe("fault: flat indices into the command tensor that never fire"),
        ),
        (
            "drop_probability",
            0.0,
            describe("fault: probability that a command is lost", minimum=0.0, maximum=1.0),
        ),
        (
            "pose_noise",
            0.0,
            describe(
                "fault: std of noise on published positions (m) and angles (rad / 1 mm)",
                minimum=0.0,
                maximum=1.0,
            ),
        ),
        (
            "publish_clock",
            False,
            describe("publish /clock (sim time) - set use_sim_time on the other nodes"),
        ),
        (
            "time_scale",
            1.0,
            describe(
                "simulated seconds per wall second with publish_clock (time_scale / rate_hz "
                f"at most {MAX_TICK_SIM_S:g} s per tick)",
                minimum=0.01,
                maximum=MAX_TIME_SCALE,
            ),
        ),
        ("frame_id", DEFAULT_FRAME, describe("frame of the published poses")),
    ]
