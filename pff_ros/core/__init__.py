"""The ROS-free science core of pff_ros: parts, fields and their lifted forces, devices,
dynamics and contact, planners, strategies and the runs made of them.  The nodes, the
``pff`` command line and the pictures are thin layers over it.

Needs numpy, shapely 2 and scipy (integrators, quadrature), PyYAML (device profiles and
the part library), jsonschema (strategy and part files), pymunk (contact between parts
and with walls: batches, pushes) and, only for ``catalogue`` and distributed Monte Carlo,
Dask.  Never rclpy or matplotlib.

Where things are (see the README's table for every module):

- geometry of parts: :mod:`.part`, :mod:`.integrals`, :mod:`.library`
- fields: :mod:`.fields`, :mod:`.grid` (actuator grids), :mod:`.layouts` (tiled and
  zoned), :mod:`.nodal` (the plate), :mod:`.duty` (duty cycles), :mod:`.field_json`
- physics: :mod:`.dynamics` (free parts), :mod:`.contact` (pymunk), :mod:`.pushing`
- analysis: :mod:`.equilibria`, :mod:`.analysis`, :mod:`.goldberg`, :mod:`.orienting`
- devices: :mod:`.devices` (types), :mod:`.compiler` (entry points, wire layout)
- planning: :mod:`.planner`, :mod:`.registry`, :mod:`.plan_context`, :mod:`.families`,
  :mod:`.push_plans`, :mod:`.partial`, :mod:`.grammar`, :mod:`.durations`
- running: :mod:`.execution`, :mod:`.run_control`, :mod:`.verification`,
  :mod:`.robustness`, :mod:`.sorting`, :mod:`.samples` (runs for pictures)
- many parts and machines: :mod:`.batch`, :mod:`.catalogue`, :mod:`.distributed`

The names below are the public API, imported on first use (``from pff_ros.core import
plan`` loads the planner, not pymunk).

Examples
--------
>>> from pff_ros.core import load_part, plan
>>> result = plan(load_part("chip_4x2mm"), device="ideal")  # doctest: +SKIP
>>> len(result.strategy.predicted.poses)  # doctest: +SKIP
1
"""

from __future__ import annotations

import importlib

#: public name -> the module that defines it
_EXPORTS = {
    "Part": "part",
    "load_part": "library",
    "Field": "fields",
    "Constant": "fields",
    "Squeeze": "fields",
    "Skewed": "fields",
    "Radial": "fields",
    "CoarseRadial": "fields",
    "LinearRadial": "fields",
    "Elliptic": "fields",
    "Nodal": "fields",
    "Sum": "fields",
    "Scaled": "fields",
    "Morph": "fields",
    "Wrench": "fields",
    "Tiled": "layouts",
    "Zoned": "layouts",
    "GridField": "grid",
    "field_from_json": "field_json",
    "DeviceProfile": "devices",
    "IdealDevice": "devices",
    "ArrayDevice": "devices",
    "PlateDevice": "devices",
    "load_device": "devices",
    "compile_field": "compiler",
    "NotRealisableError": "devices",
    "Dynamics": "dynamics",
    "simulate": "dynamics",
    "ContactWorld": "contact",
    "squeeze_analysis": "equilibria",
    "plan": "planner",
    "PlanResult": "planner",
    "PlanOptions": "plan_context",
    "PlanningError": "plan_context",
    "FAMILIES": "registry",
    "Strategy": "strategy",
    "Step": "strategy",
    "Prediction": "strategy",
    "execute": "execution",
    "verify": "verification",
    "plan_batch": "batch",
    "run_batch": "batch",
}

__all__ = sorted(_EXPORTS)


def __getattr__(name):
    module = _EXPORTS.get(name)
    if module is None:
        raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{module}", __name__), name)
    globals()[name] = value  # the next lookup is an ordinary one
    return value


def __dir__():
    return sorted(set(globals()) | set(__all__))
