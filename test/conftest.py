"""Test configuration.  DDS discovery must stay on loopback with a domain of our own:
set both before anything can call rclpy.init()."""
import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
os.environ.setdefault("ROS_DOMAIN_ID", str(40 + os.getpid() % 50))
os.environ.setdefault("MPLBACKEND", "Agg")

import math  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402

from pff_ros.core.part import Part  # noqa: E402


from shapes import regular_polygon  # noqa: E402


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def square():
    return Part([regular_polygon(4, math.sqrt(2) * 1e-3, math.pi / 4)], name="square")


@pytest.fixture
def l_part():
    return Part([[[0, 0], [3e-3, 0], [3e-3, 1e-3], [1e-3, 1e-3], [1e-3, 2e-3], [0, 2e-3]]], name="L")
