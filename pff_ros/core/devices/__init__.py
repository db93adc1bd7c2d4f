"""Devices as types: what each kind of device realises, and how it is commanded.

- :class:`DeviceProfile` (:mod:`.profile`): the questions every device answers for the
  planner, the field compiler and the simulated array - its workspace and fences, its
  command shape (``unit_shape``), how it realises a field (``compile``,
  ``realise_exactly``, ``realised_from_command``), whether it streams morphs
  (``morph_refusal``), and which part of a pose it cannot fix (``free_line_angle``,
  ``partial_reason``);
- :class:`IdealDevice` (:mod:`.ideal`): any field, no command;
- :class:`ArrayDevice` (:mod:`.array`): pixels of actuators, per pixel, row, column or
  globally controlled, binary, N-level or continuous, optionally duty-cycled;
- :class:`PlateDevice` (:mod:`.plate`): a vocabulary of nodal-line fields;
- :func:`load_device` and :func:`parse_device` (:mod:`.loading`): profiles from
  ``config/devices/*.yaml``, validated, as one of those types.

Outside this package no code asks a device its ``kind`` or ``control``: it asks the
device.
"""

from ..geometry.workspace import MAX_FENCES, Workspace, fence_segments
from .array import ArrayDevice, cell_targets, decompose, quantise, rect_fraction_positive
from .ideal import IdealDevice
from .loading import device_names, devices_dir, load_device, parse_device
from .plate import PlateDevice
from .profile import (
    BOUNDARIES,
    CONTROLS,
    DEFAULT_DEVICE,
    KINDS,
    MAGNITUDE_MODES,
    DeviceProfile,
    VocabularyEntry,
)
from .realisation import (
    FAITHFUL_RMS,
    CompiledField,
    NotRealisableError,
    describe_field,
    exact_errors,
)

__all__ = [
    "ArrayDevice",
    "BOUNDARIES",
    "CONTROLS",
    "CompiledField",
    "DEFAULT_DEVICE",
    "DeviceProfile",
    "FAITHFUL_RMS",
    "IdealDevice",
    "KINDS",
    "MAGNITUDE_MODES",
    "MAX_FENCES",
    "NotRealisableError",
    "PlateDevice",
    "VocabularyEntry",
    "Workspace",
    "cell_targets",
    "decompose",
    "describe_field",
    "device_names",
    "devices_dir",
    "exact_errors",
    "fence_segments",
    "load_device",
    "parse_device",
    "quantise",
    "rect_fraction_positive",
]

