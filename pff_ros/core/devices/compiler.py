"""Field compiler: an ideal field and a device -> actuator commands, the realised field,
and honest error figures (§7 "Abstraction barriers"); and the command tensor's wire
layout (``std_msgs/Float64MultiArray``).

How a field is realised is the device's own answer (:meth:`DeviceProfile.compile
<pff_ros.core.devices.DeviceProfile.compile>`: :mod:`pff_ros.core.devices.array`,
``.plate``, ``.ideal``); these functions are the compiler's entry points over it.  A
field the device cannot realise is refused with a reason naming field and device,
unless ``nearest=True``.  The compiler may realise a positive multiple ``scale * field``
exactly (for example a 45 degree squeeze on a binary array, whose unit squeeze
components are 0.707): the same equilibria, with speeds multiplied by ``scale``;
``allow_scale=False`` forbids it.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..fields.fields import Field
from ..geometry.part import Part
from . import (
    FAITHFUL_RMS,
    CompiledField,
    DeviceProfile,
    NotRealisableError,
    exact_errors,
)

__all__ = [
    "FAITHFUL_RMS",
    "CompiledField",
    "NotRealisableError",
    "command_layout",
    "compile_field",
    "decode_command",
    "exact_errors",
    "load_kernels",
    "morph_refusal",
    "realise_exactly",
    "realised_from_command",
    "single_command",
]


def compile_field(
    field: Field,
    device: DeviceProfile,
    s=None,
    nearest=False,
    allow_scale=True,
    reference_part: Part | None = None,
    tol=1e-9,
) -> CompiledField:
    """Compile ``field`` (at step fraction ``s`` for morphs) for ``device``.

    Parameters
    ----------
    field : Field
    device : DeviceProfile
    s : float, optional
        Step fraction of a time-varying field.
    nearest : bool
        Approximate a field the device cannot realise (the result says how near).
    allow_scale : bool
        Let a binary array scale the field to its one force level.
    reference_part : Part, optional
        The part the realisation's error is measured on (default: the device's).
    tol : float
        Relative error below which the realisation counts as exact.

    Returns
    -------
    CompiledField
        The command tensor, the realised field and its error figures.

    Raises
    ------
    NotRealisableError
        When the device cannot realise the field and ``nearest`` is False.
    """
    return device.compile(field, s, nearest, allow_scale, reference_part, tol)


def morph_refusal(device: DeviceProfile):
    """Why ``device`` cannot stream a morph step (a field interpolated in time), or None.

    A morph needs continuous magnitudes: the ideal device and arrays with continuous
    actuators stream it; binary or N-level arrays and plates (a finite vocabulary) do
    not.  The planner and the field compiler both ask this one question."""
    return device.morph_refusal()


def single_command(device: DeviceProfile) -> DeviceProfile:
    """``device`` commanding one frame per field (no duty cycle): what tiled batch
    strategies and the squeeze family's exact angles are planned on."""
    return dataclasses.replace(device, duty_cycle_frames=0) if device.duty_cycle_frames \
        else device


def realise_exactly(device: DeviceProfile, fields, planning=False, realise_one=None):
    """``(strategy_fields, realised_fields)``: see
    :meth:`~pff_ros.core.devices.DeviceProfile.realise_exactly`.

    Raises
    ------
    NotRealisableError
        Naming the first field the device cannot realise (or a morph it cannot stream).
    """
    return device.realise_exactly(fields, planning, realise_one)


def realised_from_command(device: DeviceProfile, command):
    """The field a device produces from a command tensor (what the array driver applies);
    a tensor with one more leading axis than the device's unit shape is a duty cycle of
    frames (a :class:`~pff_ros.core.devices.duty.DutyCycle`)."""
    return device.realised_from_command(command)


# ------------------------------------------------------------------ command encoding
def command_layout(shape, labels):
    """``[(label, size, stride), ...]`` per the MultiArrayLayout rules: the stride of a
    dimension is the product of its size and the sizes of all later dimensions."""
    if len(shape) != len(labels):
        raise ValueError(f"command has {len(shape)} axes but {len(labels)} labels")
    strides = []
    acc = 1
    for size in reversed(shape):
        acc *= int(size)
        strides.append(acc)
    return [(lab, int(n), st) for lab, n, st in zip(labels, shape, reversed(strides))]


def decode_command(layout, data, expected_labels, expected_shape):
    """Check a received command against the receiver's own device and return the tensor.

    ``layout`` is ``[(label, size, stride), ...]`` and ``data_offset`` must be 0 (checked
    by the caller).  Raises ValueError naming the first mismatch.
    """
    labels = tuple(d[0] for d in layout)
    if labels != tuple(expected_labels):
        raise ValueError(
            f"command layout labels {list(labels)} do not match the device's "
            f"{list(expected_labels)}"
        )
    sizes = tuple(int(d[1]) for d in layout)
    if sizes != tuple(int(x) for x in expected_shape):
        raise ValueError(
            f"command sizes {list(sizes)} do not match the device's {list(expected_shape)}"
        )
    want = command_layout(expected_shape, expected_labels)
    for (lab, _, stride), (_, _, good) in zip(layout, want):
        if int(stride) != good:
            raise ValueError(f"command stride of {lab!r} is {stride}, expected {good}")
    arr = np.asarray(data, dtype=float)
    total = int(np.prod(expected_shape)) if len(expected_shape) else 0
    if arr.size != total:
        raise ValueError(f"command has {arr.size} values, expected {total}")
    if not np.all(np.isfinite(arr)):
        raise ValueError("command contains NaN or infinite values")
    if arr.size and (arr.min() < 0.0 or arr.max() > 1.0):
        raise ValueError(
            f"command values must lie in [0, 1], got [{arr.min():.3g}, {arr.max():.3g}]"
        )
    return arr.reshape(expected_shape)


def load_kernels():
    """Load the compiled integration kernels now (numba's import, and its cache or, on a
    fresh install, a compile of a few seconds): a node calls it while it starts, so its
    first tick or plan does not stall for them mid-run (an array that fell silent for
    that long was taken for dead by a compiler with a 2 s ``array_timeout``).  Lifts one
    small part under a grid's cell sum, a squeeze and a radial field, and the compiler's
    error figures, through the same calls as real work; without numba it does nothing.

    Returns
    -------
    bool
        Whether the compiled kernels are in use.
    """
    from ..fields.fields import Radial, Squeeze
    from ..fields.grid import GridField
    from ..geometry import integrals

    fast = integrals.compiled()
    if fast is None:
        return False
    part = Part([[(0.0, 0.0), (1e-3, 0.0), (0.2e-3, 0.9e-3)]])
    poses = np.array([[0.7e-3, 0.6e-3, 0.3], [0.2e-3, 1.1e-3, 2.0]])
    forces = np.arange(8.0).reshape(2, 2, 2)  # neither one force per side nor separable
    GridField((0.0, 0.0), 1e-3, forces).lift(part, poses)
    Squeeze(0.2).lift(part, poses)
    Radial().lift(part, poses)
    fast.sample_errors(forces, np.zeros((2, 2, 2, 2, 2)), 1.0)
    return True
