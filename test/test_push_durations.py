"""Push-plan durations do not jump under floating-point noise (issue 24, section 3): a
1e-9 relative perturbation of the vertices, or float32 rounding, changes no step's
duration by more than 5 %.  Reference: the unperturbed part's own plan."""

import numpy as np
import pytest

from pff_ros.core.devices import load_device
from pff_ros.core.library import load_part
from pff_ros.core.part import Part
from pff_ros.core.plan_context import DeviceContext, PlanOptions
from pff_ros.core.push_plans import push_family


def _perturbed(part, how, rng):
    polys = []
    for poly in part.pads:
        ext = np.asarray(poly.exterior.coords)[:-1]
        if how == "noise":
            ext = ext * (1 + 1e-9 * rng.standard_normal(ext.shape))
        else:
            ext = ext.astype(np.float32).astype(float)
        polys.append(ext)
    return Part(polys, name=part.name)


@pytest.mark.slow
@pytest.mark.parametrize("how", ["noise", "float32"])
def test_push_durations_do_not_jump_under_rounding(how, rng):
    """Issue 24: a 1e-9 relative perturbation of the vertices, or float32 rounding,
    changes no step's duration by more than 5 %."""
    ctx = DeviceContext(load_device("microcilia"))
    part = load_part("triangle")
    opts = PlanOptions(verify=False)
    base = push_family(part, ctx, opts)
    other = push_family(_perturbed(part, how, rng), ctx, opts)
    a = np.array([s.duration for s in base.steps])
    b = np.array([s.duration for s in other.steps])
    assert len(a) == len(b) and np.all(np.abs(b - a) <= 0.05 * a), (a, b)
