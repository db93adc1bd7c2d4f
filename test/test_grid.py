"""Actuator-grid fields: exact cell integrals against shapely, convergence to the
continuous field, and nothing outside the array."""

import math

import numpy as np
import pytest
from shapely.geometry import box
from shapes import random_polygon, regular_polygon

from pff_ros.core.fields import grid as grid_module
from pff_ros.core.fields.fields import Radial, Squeeze
from pff_ros.core.fields.grid import GridField
from pff_ros.core.geometry.part import Part


def shapely_cells(grid, part, pose):
    geom = part.world_geometry(pose)
    area = np.zeros((grid.rows, grid.cols))
    mx, my = np.zeros_like(area), np.zeros_like(area)
    (x0, y0), (px, py) = grid.origin, grid.pitch
    for i in range(grid.rows):
        for j in range(grid.cols):
            piece = geom.intersection(
                box(x0 + j * px, y0 + i * py, x0 + (j + 1) * px, y0 + (i + 1) * py)
            )
            if piece.area > 0:
                area[i, j] = piece.area
                mx[i, j], my[i, j] = piece.centroid.x * piece.area, piece.centroid.y * piece.area
    return area, mx, my


def assert_lifts_like_shapely_cells(grid, part, poses):
    """The grid's lift at each pose equals the sum over cells of force times shapely's
    intersection area (and its moment about the centroid)."""
    w = grid.lift(part, poses)
    for k_pose, pose in enumerate(poses):
        area, mx, my = shapely_cells(grid, part, pose)
        pc = part.centroid_world([pose])[0]
        f = (area[..., None] * grid.forces).sum((0, 1))
        m = ((mx - pc[0] * area) * grid.forces[..., 1]
             - (my - pc[1] * area) * grid.forces[..., 0]).sum()
        np.testing.assert_allclose(w.force[k_pose], f, rtol=1e-9, atol=1e-15)
        assert w.moment[k_pose] == pytest.approx(m, rel=1e-9, abs=1e-19)


def test_cell_pieces_are_exact(rng):
    outer = random_polygon(rng, 40, 0.6e-3, 1.6e-3)
    part = Part(
        [[outer, regular_polygon(5, 0.2e-3)], regular_polygon(4, 0.3e-3, center=(2.6e-3, 0))]
    )
    grid = GridField((-2e-3, -2.1e-3), (0.23e-3, 0.31e-3), rng.normal(size=(14, 22, 2)))
    pose = np.array([0.4e-3, 0.1e-3, 0.7])
    got = grid.cell_pieces(part, pose)
    ref = shapely_cells(grid, part, pose)
    for g, r in zip(got, ref):
        np.testing.assert_allclose(g, r, atol=1e-12 * np.abs(r).max())
    w = grid.lift(part, [pose])
    f = (ref[0][..., None] * grid.forces).sum((0, 1))
    pc = part.centroid_world([pose])[0]
    m = (
        (ref[1] - pc[0] * ref[0]) * grid.forces[..., 1]
        - (ref[2] - pc[1] * ref[0]) * grid.forces[..., 0]
    ).sum()
    np.testing.assert_allclose(w.force[0], f, rtol=1e-10)
    assert w.moment[0] == pytest.approx(m, rel=1e-9)


def _halves_forces(axis, k, f_a, f_b, shape=(32, 30)):
    forces = np.empty(shape + (2,))
    forces[...] = f_b
    if axis == "columns":
        forces[:, :k] = f_a
    else:
        forces[:k] = f_a
    return forces


@pytest.mark.parametrize("axis, k", [("columns", 4), ("rows", 7), ("rows", 0)])
def test_a_grid_split_by_one_cell_line_lifts_like_its_cells(axis, k, rng, l_part):
    """A grid of one force on each side of a cell line (a squeeze along pixel edges; k 0:
    one force everywhere, a push) takes a closed form: it must equal the cell-by-cell
    sum of shapely's intersections, on the grid and hanging over its edge."""
    grid = GridField((-4.5e-3, -4.8e-3), (0.3e-3, 0.3e-3),
                     _halves_forces(axis, k, [0.7, -1.1], [-0.4, 0.9]))
    poses = np.column_stack([rng.uniform(-0.5e-3, 0.5e-3, (5, 2)), rng.uniform(0, 6.3, 5)])
    # hanging over the left edge, the top edge, and over the bottom-right corner
    poses = np.vstack([poses, [-4.4e-3, 0.0, 0.4], [0.0, 4.5e-3, 1.0], [3.9e-3, -4.5e-3, 4.0]])
    x0, y0, x1, y1 = grid.extent
    on = [box(x0, y0, x1, y1).contains(l_part.world_geometry(p)) for p in poses]
    assert on == [True] * 5 + [False] * 3
    assert_lifts_like_shapely_cells(grid, l_part, poses)


def _separable_forces(x_changes, y_changes, shape=(32, 30), seed=5):
    """x forces that change only at the given columns and y forces only at the rows."""
    rng = np.random.default_rng(seed)
    fx = np.repeat(rng.normal(size=len(x_changes) + 1), np.diff([0, *x_changes, shape[1]]))
    fy = np.repeat(rng.normal(size=len(y_changes) + 1), np.diff([0, *y_changes, shape[0]]))
    forces = np.empty(shape + (2,))
    forces[..., 0] = fx[None, :]
    forces[..., 1] = fy[:, None]
    return forces


@pytest.mark.parametrize("x_changes, y_changes", [
    ((15,), (16,)),  # a coarse radial field: one line each way
    ((4, 8, 12, 16, 20, 24), (4, 8, 12, 16, 20, 24, 28)),  # a trap array of them
    ((), (9, 21)),  # y forces only
])
def test_a_separable_grid_lifts_like_its_cells(x_changes, y_changes, rng, l_part,
                                               monkeypatch):
    """x forces set by the column and y forces by the row take half-plane integrals at
    each line where a force changes: equal to the cell-by-cell sum of shapely's
    intersections, on the grid and hanging over its edge (the trap lattice's 13 lines
    are over the default limit, where cell sums are cheaper: raised here)."""
    monkeypatch.setattr(grid_module, "MAX_SEPARABLE_LINES", 64)
    grid = GridField((-4.5e-3, -4.8e-3), (0.3e-3, 0.3e-3),
                     _separable_forces(x_changes, y_changes))
    assert grid._separable is not None  # the closed form is what this test checks
    poses = np.column_stack([rng.uniform(-1.5e-3, 1.5e-3, (6, 2)), rng.uniform(0, 6.3, 6)])
    poses = np.vstack([poses, [-4.4e-3, 0.0, 0.4], [3.9e-3, -4.5e-3, 4.0]])
    assert_lifts_like_shapely_cells(grid, l_part, poses)


def test_a_grid_that_is_not_separable_takes_the_cell_sum(l_part):
    forces = _separable_forces((15,), (16,))
    forces[3, 2, 0] += 0.5  # one cell's x force differs from its column's
    assert GridField((-4.5e-3, -4.8e-3), (0.3e-3, 0.3e-3), forces)._separable is None


def test_part_off_the_array_feels_only_the_cells_under_it(l_part):
    grid = GridField((0.0, 0.0), 0.25e-3, np.tile([1.0, 0.5], (8, 8, 1)))
    pose = np.array([-1e-3, 1e-3, 0.3])  # hangs over the left edge
    covered = l_part.world_geometry(pose).intersection(box(*grid.extent)).area
    assert 0 < covered < l_part.mass.area
    np.testing.assert_allclose(
        grid.lift(l_part, [pose]).force[0], covered * np.array([1.0, 0.5]), rtol=1e-10
    )
    far = np.array([1.0, 1.0, 0.0])
    np.testing.assert_array_equal(grid.lift(l_part, [far]).force[0], [0.0, 0.0])


@pytest.mark.parametrize("field", [Squeeze(0.5, (0.1e-3, 0.2e-3)), Radial((0.05e-3, -0.1e-3))])
def test_grid_converges_to_continuous_field(field, l_part):
    poses = np.array([[-1e-3, -0.8e-3, 0.2], [-1.5e-3, -0.5e-3, 1.3]])
    exact = field.lift(l_part, poses)
    errors = []
    for cells in (16, 64, 256):
        pitch = 8e-3 / cells
        grid = GridField.sample(field, (-4e-3, -4e-3), pitch, (cells, cells))
        w = grid.lift(l_part, poses)
        errors.append(np.abs(w.force - exact.force).max() / l_part.mass.area)
    assert errors[0] > errors[1] > errors[2]
    assert errors[2] < 0.02


def test_grid_batch_equals_single_poses(rng, l_part):
    grid = GridField((-3e-3, -3e-3), 0.2e-3, rng.normal(size=(30, 30, 2)))
    poses = np.column_stack([rng.uniform(-1e-3, 1e-3, (6, 2)), rng.uniform(0, 2 * math.pi, 6)])
    batch = grid.lift(l_part, poses)
    for k, pose in enumerate(poses):
        one = grid.lift(l_part, [pose])
        np.testing.assert_allclose(batch.force[k], one.force[0], rtol=1e-12)
        assert batch.moment[k] == pytest.approx(one.moment[0], rel=1e-12)


def test_grid_rejects_bad_shapes():
    with pytest.raises(ValueError, match="shape"):
        GridField((0, 0), 1.0, np.zeros((3, 3)))
    with pytest.raises(ValueError, match="pitch"):
        GridField((0, 0), 0.0, np.zeros((3, 3, 2)))
    with pytest.raises(ValueError, match="non-finite"):
        GridField((0, 0), 1.0, np.full((3, 3, 2), np.nan))


def test_the_compiled_cell_sum_is_bitwise_the_numpy_one(rng):
    """The compiled loop (numba) runs the numpy form's arithmetic in its order: the same
    sums to the last bit, on a part with a hole and a second island at poses on, across
    and off the grid's edges; an edge crossing more lines than the loop holds takes the
    numpy form."""
    pytest.importorskip("numba")
    from pff_ros.core.geometry import compiled, integrals

    assert integrals.compiled() is compiled  # the grid uses it
    outer = random_polygon(rng, 40, 0.6e-3, 1.6e-3)
    part = Part(
        [[outer, regular_polygon(5, 0.2e-3)], regular_polygon(4, 0.3e-3, center=(2.6e-3, 0))]
    )
    grid = GridField((-2e-3, -2.1e-3), (0.23e-3, 0.31e-3), rng.normal(size=(14, 22, 2)))
    n = 400
    poses = np.column_stack([rng.uniform(-5e-3, 6e-3, n), rng.uniform(-5e-3, 5e-3, n),
                             rng.uniform(0, 2 * math.pi, n)])
    poses[:4, :2] = [(0.0, 0.0), (-2e-3, -2.1e-3), (grid.cols * 0.23e-3 - 2e-3, 0.0),
                     (0.0, 14 * 0.31e-3 - 2.1e-3)]  # on a grid corner and edges
    loop = grid._cell_sums(part, poses)
    numpy_form = grid._cell_sums_numpy(grid._cell_units(part, poses), n)
    assert any(np.abs(c).max() > 0 for c in loop)
    for c, f in zip(loop, numpy_form):
        np.testing.assert_array_equal(c, f)
    # a 1,200-column grid under a bar 600 columns long: more crossings than the loop holds
    wide = GridField((0.0, 0.0), (1e-5, 1e-3), rng.normal(size=(2, 1200, 2)))
    bar = Part([[(0.0, 0.0), (6e-3, 0.0), (6e-3, 1e-3), (0.0, 1e-3)]])
    pose = np.array([[3e-3, 0.6e-3, 0.01]])
    u = wide._cell_units(bar, pose)
    assert compiled.cell_sums(u, 4, wide.rows, wide.cols, wide._table) is None
    for c, f in zip(wide._cell_sums(bar, pose), wide._cell_sums_numpy(u, 1)):
        np.testing.assert_array_equal(c, f)
