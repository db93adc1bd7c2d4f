"""Shared benchmark plumbing: timing, rows of (figure, target, measured, baseline)."""

from __future__ import annotations

import os
import platform
import time
from dataclasses import asdict, dataclass

os.environ.setdefault("ROS_AUTOMATIC_DISCOVERY_RANGE", "LOCALHOST")
os.environ.setdefault("ROS_DOMAIN_ID", str(20 + os.getpid() % 80))


def best_time(fn, repeat=3):
    """Best wall time (s) of ``repeat`` calls, and the last result."""
    best, out = float("inf"), None
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


@dataclass
class Row:
    """One benchmark figure: lower is better unless ``higher_is_better``."""

    issue: int
    figure: str
    unit: str
    target: float
    measured: float
    baseline: float | None = None
    baseline_name: str = ""
    higher_is_better: bool = False
    note: str = ""
    report_only: bool = False  # a figure to report beside a reference, not a target

    @property
    def passed(self):
        if self.report_only:
            return True
        return (
            self.measured >= self.target if self.higher_is_better else self.measured <= self.target
        )

    @property
    def ratio(self):
        """How many times better than the baseline (baseline / measured)."""
        if self.baseline is None or self.measured == 0:
            return None
        return (
            self.measured / self.baseline
            if self.higher_is_better
            else self.baseline / self.measured
        )

    def to_json(self):
        d = asdict(self)
        d.update(passed=self.passed, ratio=self.ratio)
        return d


def machine():
    import numpy
    import scipy
    import shapely

    info = {
        "python": platform.python_version(),
        "machine": platform.machine(),
        "cpus": os.cpu_count(),
        "numpy": numpy.__version__,
        "shapely": shapely.__version__,
        "scipy": scipy.__version__,
    }
    try:
        from importlib.metadata import version

        import rclpy  # noqa: F401

        info["rclpy"] = version("ros-jazzy-rclpy")
    except Exception:  # noqa: BLE001 - rclpy is optional for the core benchmarks
        pass
    return info
