"""Push plans over ROS (issue 24): the three nodes on microcilia bring an asymmetric part
from a random start to its one predicted pose (a file of its own, so that pytest-xdist
runs it beside the push-plan science)."""

import numpy as np
import pytest

pytestmark = [pytest.mark.ros, pytest.mark.slow]


@pytest.mark.slow
@pytest.mark.ros
def test_three_nodes_bring_an_asymmetric_part_to_its_one_pose_over_dds():
    """Issue 24 over ROS: planner, field compiler and simulated array (contacts with the
    rim) on microcilia; the part starts at a seeded random pose and ends at the single
    predicted pose."""
    from pff_ros.core.run.strategy import pose_errors
    from pff_ros.nodes.bringup import Bringup

    # bringup's default 5x: at 40x the pipeline's latency (a tick is 0.4 s of simulated
    # time) left the pushed L 0.12 mm short of its corner on a loaded machine
    with Bringup(part="l_shape", parts=1, seed=5) as b:
        strategy, starts, final, trajectory = b.run_once()
    assert strategy.family == "push" and len(strategy.predicted.poses) == 1
    dpos, dang = pose_errors(strategy.part, final, strategy.predicted)
    assert np.all(dpos <= strategy.predicted.position_tol), dpos
    assert np.all(dang <= strategy.predicted.angle_tol), dang
    assert len(trajectory) > 10
