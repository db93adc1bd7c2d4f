"""Test configuration.  DDS discovery must stay on loopback with a domain of our own:
set both before anything can call rclpy.init()."""

import os

os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
# one domain per pytest-xdist worker (gw0, gw1, ...), offset from the one the caller chose,
# so that nodes of parallel tests never see each other (domain ids 0-101 are safe)
_base = int(os.environ.get("ROS_DOMAIN_ID", str(40 + os.getpid() % 40)))
_worker = os.environ.get("PYTEST_XDIST_WORKER", "gw0")
os.environ["ROS_DOMAIN_ID"] = str((_base + int(_worker[2:] or 0)) % 100)
os.environ.setdefault("MPLBACKEND", "Agg")
# measured batch capacities are cached on disk: a cache of this run's own (scripts/test.sh
# makes one shared by the xdist workers), never the user's
# capacity searches run in the test process: the suite's two workers already fill two
# cores, and a Dask pool beside them only competes (pff_ros.core.scale.distributed)
os.environ.setdefault("PFF_JOBS", "1")
if "PFF_CACHE_DIR" not in os.environ:
    import tempfile

    os.environ["PFF_CACHE_DIR"] = tempfile.mkdtemp(prefix="pff_test_cache_")

import math  # noqa: E402

import numpy as np  # noqa: E402
import pytest  # noqa: E402
from shapes import regular_polygon  # noqa: E402

from pff_ros.core.geometry.part import Part  # noqa: E402


@pytest.fixture
def rng():
    return np.random.default_rng(12345)


@pytest.fixture
def square():
    return Part([regular_polygon(4, math.sqrt(2) * 1e-3, math.pi / 4)], name="square")


@pytest.fixture
def l_part():
    return Part(
        [[[0, 0], [3e-3, 0], [3e-3, 1e-3], [1e-3, 1e-3], [1e-3, 2e-3], [0, 2e-3]]], name="L"
    )


def pytest_collection_modifyitems(config, items):
    """Tests that share a module- or class-scoped fixture (a planned strategy, a colcon
    build) run on one pytest-xdist worker, so it is made once (``--dist loadgroup`` in
    scripts/test.sh); every other test goes to whichever worker is free.  A test that
    names its group (``pytest.mark.xdist_group``) keeps it."""
    for item in items:
        if item.get_closest_marker("xdist_group") is not None:
            continue
        info = getattr(item, "_fixtureinfo", None)
        if info is None:
            continue
        shared = any(d.scope in ("module", "class", "package")
                     for defs in info.name2fixturedefs.values() for d in defs)
        if shared:
            item.add_marker(pytest.mark.xdist_group(item.module.__name__))
