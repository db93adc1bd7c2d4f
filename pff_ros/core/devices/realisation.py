"""What realising a field on a device gives: the command, the realised field and honest
error figures (:class:`CompiledField`), or a refusal that names field and device
(:class:`NotRealisableError`)."""

from __future__ import annotations

import math
from dataclasses import dataclass
from dataclasses import field as dc_field

import numpy as np

from ..fields.fields import Field

#: Relative rms vector error (realised grid against the ideal field over the array) below
#: which a realisation counts as faithful: the grid is the field.
FAITHFUL_RMS = 1e-9


class NotRealisableError(ValueError):
    """The device cannot realise the field; the message names both and says why."""


@dataclass
class CompiledField:
    """Result of realising a field on a device (:meth:`DeviceProfile.compile`).

    Attributes
    ----------
    command : ndarray
        Actuator command tensor, values in [0, 1], shape ``device.unit_shape()``.
    labels : tuple
        Axis labels of ``command`` (``("row", "col", "direction")`` for pixel arrays,
        ``("row", "direction")`` for row arrays, ``("mode",)`` for plates).
    realised : Field
        The field the device produces (a GridField on arrays).
    scale : float
        The realised field approximates ``scale * field``.
    exact : bool
        Every control unit got exactly its target (no direction, granularity,
        saturation or quantisation error; only the array's discreteness remains).
    errors : dict
        ``realisation_rms``/``realisation_max``: command vs target (N/m^2);
        ``rms_vector_error``/``max_vector_error``: realised vs ideal over the array
        (N/m^2, includes discreteness); ``relative_rms``: rms over force per area;
        ``lifted_force_error``/``lifted_moment_error``: relative errors on the
        reference part; ``error_diffusion``: whether it was used.
    """

    device: object  # the DeviceProfile that realised it
    field: Field
    command: np.ndarray
    labels: tuple
    realised: Field
    scale: float = 1.0
    exact: bool = True
    nearest: bool = False
    errors: dict = dc_field(default_factory=dict)

    def analyse(self, part_radius, s=None):
        """The field analysis (potential, inward criterion, Lemma 4) of the realised field
        over the device area, for parts of ``part_radius``."""
        from ..analysis.analysis import analyse

        field = getattr(self.realised, "average", self.realised)  # a duty cycle: its mean
        return analyse(field, self.device.workspace, part_radius, s=s)

    def summary(self):
        return {
            "device": self.device.name,
            "field": self.field.to_json(),
            "labels": list(self.labels),
            "shape": list(self.command.shape),
            "scale": self.scale,
            "exact": self.exact,
            "nearest": self.nearest,
            "errors": self.errors,
        }


def exact_errors(**extra):
    """The error figures of an exact realisation (all zero), with ``extra`` entries."""
    return dict(rms_vector_error=0.0, max_vector_error=0.0, relative_rms=0.0, realisation_rms=0.0,
                realisation_max=0.0, **extra)


def describe_field(field: Field):
    """A field in a few words, for refusals (``squeeze field at 45.0 deg``)."""
    j = field.to_json()
    kind = j["type"]
    if kind in ("squeeze", "skewed"):
        return f"{kind} field at {math.degrees(j['angle']):.1f} deg"
    return f"{kind} field"
