"""Test shapes shared by the test modules."""
import math

import numpy as np


def regular_polygon(n, radius=1e-3, phase=0.0, center=(0.0, 0.0)):
    a = phase + np.arange(n) * 2 * math.pi / n
    return np.column_stack([center[0] + radius * np.cos(a), center[1] + radius * np.sin(a)])


def random_polygon(rng, n=20, r_min=0.4e-3, r_max=1.2e-3):
    """A random simple (star-shaped, generally nonconvex) polygon."""
    ang = np.sort(rng.uniform(0, 2 * math.pi, n))
    r = rng.uniform(r_min, r_max, n)
    return np.column_stack([r * np.cos(ang), r * np.sin(ang)])
