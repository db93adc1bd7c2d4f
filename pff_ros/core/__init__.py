"""The ROS-free science core of pff_ros: parts, fields and their lifted forces, devices,
dynamics and contact, planners, strategies and the runs made of them.  The nodes, the
``pff`` command line and the pictures are thin layers over it.

Needs numpy, shapely 2 and scipy (integrators, quadrature), PyYAML (device profiles and
the part library), jsonschema (strategy and part files; jsonschema-rs, where installed,
checks them first and faster), pymunk (contact between parts and with walls: batches,
pushes), numba where installed (the integration kernels and the actuator grids' cell
sum compiled, bitwise the numpy forms, which run without it) and, only for
``catalogue`` and distributed Monte Carlo, Dask.  Never rclpy or matplotlib.

Where things are: one subpackage per layer, each importing only from the layers above
it in this list (a lint test keeps it so):

- :mod:`.formats`: files anyone could have written (schema, JSON paths, resources)
- :mod:`.geometry`: parts, exact integrals (compiled with numba where installed), the part
  library, workspaces and fences
- :mod:`.fields`: fields and lifted forces, actuator grids, layouts, nodal lines, JSON
- :mod:`.physics`: free-part dynamics, contacts (pymunk), push functions
- :mod:`.analysis`: equilibria, turn and squeeze functions, guarantees, Goldberg
- :mod:`.devices`: device types, the field compiler's entry points, duty cycles
- :mod:`.run`: strategies, execution, verification, robustness, run control, batch,
  parking and row-packing runs
- :mod:`.planning`: the planner, its family registry and families, durations, batch,
  feeder, parked-layout and row-packing planning, the batch layout choice, sorters
- :mod:`.scale`: catalogues on Dask workers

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
    "Part": "geometry.part",
    "load_part": "geometry.library",
    "Field": "fields.fields",
    "Constant": "fields.fields",
    "Squeeze": "fields.fields",
    "Skewed": "fields.fields",
    "Radial": "fields.fields",
    "CoarseRadial": "fields.fields",
    "LinearRadial": "fields.fields",
    "Elliptic": "fields.fields",
    "Nodal": "fields.fields",
    "Sum": "fields.fields",
    "unbalanced_squeeze": "fields.fields",
    "Scaled": "fields.fields",
    "Morph": "fields.fields",
    "Wrench": "fields.fields",
    "Tiled": "fields.layouts",
    "Zoned": "fields.layouts",
    "GridField": "fields.grid",
    "field_from_json": "fields.field_json",
    "DeviceProfile": "devices",
    "IdealDevice": "devices",
    "ArrayDevice": "devices",
    "PlateDevice": "devices",
    "load_device": "devices",
    "compile_field": "devices.compiler",
    "NotRealisableError": "devices",
    "Dynamics": "physics.dynamics",
    "simulate": "physics.dynamics",
    "ContactWorld": "physics.contact",
    "squeeze_analysis": "analysis.equilibria",
    "unbalanced_squeeze_function": "analysis.equilibria",
    "plan": "planning.planner",
    "PlanResult": "planning.planner",
    "PlanOptions": "planning.plan_context",
    "PlanningError": "planning.plan_context",
    "FAMILIES": "planning.registry",
    "Strategy": "run.strategy",
    "Step": "run.strategy",
    "Prediction": "run.strategy",
    "execute": "run.execution",
    "verify": "run.verification",
    "plan_batch": "planning.batch",
    "run_batch": "run.batches",
    "plan_parking": "planning.parking",
    "run_parking": "run.parking",
    "plan_row_packing": "planning.row_packing",
    "run_row_packing": "run.row_packing",
    "row_packing_from_strategy": "run.row_packing",
    "packing_capacity": "planning.row_packing",
    "plan_batch_layout": "planning.batch_layout",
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
