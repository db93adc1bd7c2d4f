"""Plan durations do not jump under floating-point noise (issue 24, section 3): a 1e-9
relative perturbation of the vertices, or float32 rounding, changes no step's duration by
more than 5 %, for push plans and for the squeeze plan of the 4 x 2 mm die (whose
centring step used to take 8.72 s, 502 s or 1,976 s by the noise).  Reference: the
unperturbed part's own plan."""

import numpy as np
import pytest

from pff_ros.core.devices import load_device
from pff_ros.core.geometry.library import load_part
from pff_ros.core.geometry.part import Part
from pff_ros.core.planning.families import squeeze_family
from pff_ros.core.planning.plan_context import DeviceContext, PlanOptions
from pff_ros.core.planning.push_plans import push_family

pytestmark = pytest.mark.slow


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


@pytest.mark.slow
@pytest.mark.parametrize("how", ["noise", "float32"])
def test_die_squeeze_durations_do_not_jump_under_rounding(how, rng):
    ctx = DeviceContext(load_device("microcilia"))
    part = load_part("chip_4x2mm")
    opts = PlanOptions(verify=False)
    base = squeeze_family(part, ctx, opts)
    a = np.array([s.duration for s in base.steps])
    for _ in range(2 if how == "noise" else 1):
        other = squeeze_family(_perturbed(part, how, rng), ctx, opts)
        b = np.array([s.duration for s in other.steps])
        assert len(a) == len(b) and np.all(np.abs(b - a) <= 0.05 * a), (a, b)
    # and the sizing is what metadata.durations says: 99.9 % of 2,000 uniform starts
    meta = base.metadata["durations"]
    assert meta["sample"] >= 2000 and meta["success_share"] == pytest.approx(0.999)
    assert all(w > 0 for w in meta["worst_case"])
