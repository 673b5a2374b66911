"""The kernel's lookup tables (:mod:`linbtf.render.tables`), in NumPy alone (no Mitsuba needed).

Every grid cell's candidate list holds the triangle scipy finds, the nearest
hull edge and the true nearest direction of random queries; the mip pyramid
averages 2 x 2 blocks.
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial import Delaunay

import linbtf
from linbtf.render.directions import pair_interpolator, project
from linbtf.render.tables import (
    EXTENT,
    GRID,
    LocateGrid,
    NearestGrid,
    mip_pyramid,
    segment_distance,
)


def _cell(p):
    side = 2 * EXTENT / GRID
    ix = np.clip(np.floor((p[:, 0] + EXTENT) / side), 0, GRID - 1).astype(int)
    iy = np.clip(np.floor((p[:, 1] + EXTENT) / side), 0, GRID - 1).astype(int)
    return ix + GRID * iy


def _random_hemisphere(rng, q, zmin=0.02):
    v = rng.normal(size=(q, 3))
    v[:, 2] = np.abs(v[:, 2]) + zmin
    return v / np.linalg.norm(v, axis=1, keepdims=True)


@pytest.mark.parametrize("preset", ["ubo2003", "dome1"])
def test_locate_grid_lists_the_triangle_and_nearest_edge_of_every_query(preset):
    hemi = pair_interpolator(linbtf.sampling.preset(preset)).lights[0]
    grid = LocateGrid(hemi)
    rng = np.random.default_rng(1)
    p = project(_random_hemisphere(rng, 20000, zmin=0.0))
    cell = _cell(p)
    simplex = Delaunay(hemi.points).find_simplex(p)
    inside = simplex >= 0
    for q in np.flatnonzero(inside)[:5000]:
        c = cell[q]
        assert simplex[q] in grid.tri_items[grid.tri_start[c] : grid.tri_start[c + 1]]
    # Outside the hull: the nearest hull edge (brute force) is a candidate of the cell.
    a, b = hemi.points[hemi.hull[:, 0]], hemi.points[hemi.hull[:, 1]]
    out = np.flatnonzero(~inside)
    assert len(out) > 100
    d = segment_distance(p[out], a, b)
    for q, best in zip(out, np.argmin(d, axis=1)):
        c = cell[q]
        assert best in grid.edge_items[grid.edge_start[c] : grid.edge_start[c + 1]]
    # The lists stay short: the point of the grid.
    assert np.diff(grid.tri_start).max() <= 16
    # Negative control: a grid that lists only the first triangle of each cell misses queries.
    first = grid.tri_items[grid.tri_start[:-1].clip(max=len(grid.tri_items) - 1)]
    hit = (first[cell[inside]] == simplex[inside]).mean()
    assert hit < 0.9
    # The candidates covering most of their cell come first, so the kernel's search stops at the first one for
    # most queries; in scipy's order (the lists unsorted) it does so for far fewer.
    assert hit > 0.7
    unsorted = [
        np.flatnonzero(np.isin(np.arange(len(grid.vertices)), grid.tri_items[a:b]))
        for a, b in zip(grid.tri_start[:-1], grid.tri_start[1:])
    ]
    first_unsorted = np.array([x[0] if len(x) else 0 for x in unsorted])
    assert (first_unsorted[cell[inside]] == simplex[inside]).mean() < hit - 0.3


def test_nearest_grid_lists_the_nearest_direction():
    s = linbtf.sampling.dome1()
    dirs = pair_interpolator(s).views.directions
    grid = NearestGrid(dirs)
    rng = np.random.default_rng(2)
    q = _random_hemisphere(rng, 20000, zmin=0.0)
    cell = _cell(project(q))
    best = np.argmax(q @ dirs.T, axis=1)
    for i in range(len(q)):
        c = cell[i]
        assert best[i] in grid.items[grid.start[c] : grid.start[c + 1]]
    assert np.diff(grid.start).max() < len(dirs) // 4


def test_mip_pyramid_averages_blocks():
    rng = np.random.default_rng(0)
    X = rng.normal(size=(6 * 4, 3))
    levels = mip_pyramid(X, (6, 4))
    assert [lv.shape[0] for lv in levels] == [24, 6, 2, 1]
    np.testing.assert_allclose(levels[1][0], X.reshape(6, 4, 3)[:2, :2].mean(axis=(0, 1)))
    # An odd height wraps around (the texture tiles): level 2 row 1 averages level-1 rows 2 and 0.
    l1 = levels[1].reshape(3, 2, 3)
    np.testing.assert_allclose(levels[2].reshape(2, 1, 3)[1, 0], 0.5 * (l1[2] + l1[0]).mean(axis=0))
    np.testing.assert_allclose(levels[-1][0], levels[2].mean(axis=0))
