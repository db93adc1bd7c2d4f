"""Vibratory plates (§7): a finite vocabulary of nodal-line fields, one mode at a time.
A nodal line attracts a part onto it and leaves it free along it."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .profile import DeviceProfile
from .realisation import CompiledField, NotRealisableError, describe_field, exact_errors


@dataclass(frozen=True)
class PlateDevice(DeviceProfile):
    """A plate realises only the fields of its ``vocabulary`` (one command per mode).

    See Also
    --------
    DeviceProfile : the attributes every device has
    """

    kind = "plate"

    def unit_shape(self):
        return (len(self.vocabulary),), ("mode",)

    def partial_reason(self):
        return (
            f"{self.name}'s nodal lines attract a part onto a line and leave it free along "
            "it, so no field of its vocabulary fixes the position along the line"
        )

    def _morph_obstacle(self):
        return "a plate realises only its vocabulary"

    def _mode_command(self, i):
        cmd = np.zeros(len(self.vocabulary))
        cmd[i] = 1.0
        return cmd

    def compile(self, field, s=None, nearest=False, allow_scale=True, reference_part=None,
                tol=1e-9):
        """The vocabulary field that ``field`` is; with ``nearest``, the one closest to it
        in rms over the plate (a 41 x 33 lattice)."""
        mine = field.to_json()
        for i, entry in enumerate(self.vocabulary):
            if entry.field.to_json() == mine:
                return CompiledField(self, field, self._mode_command(i), ("mode",), entry.field,
                                     1.0, True, False, exact_errors(mode=entry.name))
        names = ", ".join(v.name for v in self.vocabulary)
        ws = self.workspace
        xs = np.linspace(ws.xmin, ws.xmax, 41)
        ys = np.linspace(ws.ymin, ws.ymax, 33)
        pts = np.stack(np.meshgrid(xs, ys), -1)
        target = field(pts, s)
        errs = [
            float(np.sqrt((np.hypot(*np.moveaxis(v.field(pts) - target, -1, 0)) ** 2).mean()))
            for v in self.vocabulary
        ]
        if not nearest:
            raise NotRealisableError(
                f"{describe_field(field)} is not in {self.name}'s vocabulary ({names}); "
                "a plate realises only its vocabulary"
            )
        i = int(np.argmin(errs))
        entry = self.vocabulary[i]
        vec = np.hypot(*np.moveaxis(entry.field(pts) - target, -1, 0))
        return CompiledField(
            self, field, self._mode_command(i), ("mode",), entry.field, 1.0, False, True,
            {
                "rms_vector_error": errs[i],
                "max_vector_error": float(vec.max()),
                "relative_rms": errs[i] / self.force_per_area,
                "mode": entry.name,
                "approximations": [f"nearest vocabulary field {entry.name}"],
            },
        )

    def realised_from_command(self, command):
        """The vocabulary field of the strongest mode (None when every mode is off)."""
        command = np.asarray(command, dtype=float)
        i = int(np.argmax(command)) if command.size else 0
        return None if not command.size or command[i] <= 0 else self.vocabulary[i].field

    def summary(self):
        return {**super().summary(), "vocabulary": [v.name for v in self.vocabulary]}
