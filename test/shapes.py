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


def comet(seed, n=20):
    """A random n-vertex nonconvex 'comet': a noisy disk (radius ~1 mm) with a thin
    3.5 mm tail, so that its pivot is clearly off its centroid."""
    rng = np.random.default_rng(seed)
    a = np.sort(rng.uniform(0.35, 2 * math.pi - 0.35, n - 3))
    r = 1e-3 * rng.uniform(0.8, 1.2, n - 3)
    tail = np.array(
        [
            [1e-3 * math.cos(-0.25), 1e-3 * math.sin(-0.25)],
            [3.5e-3, rng.uniform(-2e-4, 2e-4)],
            [1e-3 * math.cos(0.25), 1e-3 * math.sin(0.25)],
        ]
    )
    return np.vstack([tail, np.column_stack([r * np.cos(a), r * np.sin(a)])])
