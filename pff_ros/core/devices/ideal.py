"""The ideal device: any field, continuous in direction and magnitude, with no command
(what the paper's theory assumes; plans on it are the reference for real devices)."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .profile import DeviceProfile
from .realisation import CompiledField, exact_errors


@dataclass(frozen=True)
class IdealDevice(DeviceProfile):
    """Realises every field as it is: the realised field is the field.

    See Also
    --------
    DeviceProfile : the attributes every device has
    """

    kind = "ideal"
    realises_any_field = True

    def unit_shape(self):
        return (0,), ("field",)

    def compile(self, field, s=None, nearest=False, allow_scale=True, reference_part=None,
                tol=1e-9):
        return CompiledField(self, field, np.zeros((0,)), ("field",), field, 1.0, True, False,
                             exact_errors())

    def realise_exactly(self, fields, planning=False, realise_one=None):
        return list(fields), list(fields)

    def realised_from_command(self, command):
        raise ValueError(f"{self.name} takes no command: it realises fields directly")

    def _morph_obstacle(self):
        return None
