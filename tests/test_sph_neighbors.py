"""The cell-sorted neighbour grid (kernels/neighbors.py): counts and pair sets against
scipy's cKDTree (float64) on clouds that wrap the bucket table, for every build and walk
variant (counting sort / stable radix sort, full / half shell, cells per radius)."""

import numpy as np
import pytest

from warpskin.errors import InputError
from warpskin.sph import NeighborGrid
from warpskin.sph.neighbors import sqrt_threshold


def cloud(n, extent, rng):
    """n points uniform in a box of ``extent`` (m) with a corner at negative coordinates."""
    return (rng.uniform(0.0, 1.0, (n, 3)) * np.asarray(extent) - 0.3 * np.asarray(extent)).astype(np.float32)


def kdtree_answers(x, radius):
    from scipy.spatial import cKDTree

    xd = x.astype(np.float64)
    tree = cKDTree(xd)
    counts = tree.query_ball_point(xd, radius * (1 - 1e-7), return_length=True)
    pairs = tree.query_pairs(radius * (1 - 1e-7), output_type="ndarray")
    return counts, {(int(a), int(b)) for a, b in pairs}


def ambiguous_pairs(x, radius):
    """Pairs whose float64 separation is within 1e-6 relative of the radius (float32 ties)."""
    from scipy.spatial import cKDTree

    xd = x.astype(np.float64)
    tree = cKDTree(xd)
    out = tree.query_pairs(radius * (1 + 1e-6), output_type="ndarray")
    d = np.linalg.norm(xd[out[:, 0]] - xd[out[:, 1]], axis=1)
    return {(int(a), int(b)) for (a, b), r in zip(out, d) if abs(r - radius) < 1e-6 * radius}


@pytest.mark.parametrize("variant", [
    dict(), dict(stable=True), dict(half_shell=False), dict(cells_per_radius=2, z_cells_per_radius=2),
    dict(cells_per_radius=1, z_cells_per_radius=1), dict(stable=True, half_shell=False, z_cells_per_radius=3),
])
def test_counts_and_pairs_equal_kdtree_on_a_wrapping_table(wp, variant):
    """Counts (half shell and full) and the pair sets of lists() equal cKDTree's, on a cloud four
    times the bucket table's reach along x and z (so buckets hold far-apart cells and the columns
    wrap past the table's edges) and on a compact one."""
    rng = np.random.default_rng(11)
    radius = 0.004
    for extent in ((4 * 32 * radius, 0.02, 4 * 64 * radius), (0.05, 0.04, 0.03)):
        x = cloud(6000, extent, rng)
        pts = wp.array(x, dtype=wp.vec3)
        grid = NeighborGrid(pts, radius, **variant)
        grid.build()
        want_counts, want_pairs = kdtree_answers(x, radius)
        tie = ambiguous_pairs(x, radius)
        tied = {i for p in tie for i in p}
        got = grid.counts(pts).numpy()
        ok = np.ones(len(x), bool)
        ok[list(tied)] = False
        np.testing.assert_array_equal(got[ok], want_counts[ok])
        offsets, ids = grid.lists(pts)
        row = np.repeat(np.arange(len(x)), np.diff(offsets))
        got_pairs = {(int(a), int(b)) for a, b in zip(row, ids) if a < b}
        assert len(ids) == len(set(zip(row.tolist(), ids.tolist()))), "a pair listed twice"
        assert got_pairs - tie == want_pairs - tie
        assert len(want_pairs) > 10 * len(x) or extent[0] > 0.1  # the compact cloud is dense


def test_query_points_other_than_the_grid(wp):
    """Queries that are not the grid's points (full shell) against cKDTree counts."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(3)
    x = cloud(3000, (0.06, 0.05, 0.04), rng)
    q = cloud(500, (0.08, 0.06, 0.05), rng)
    grid = NeighborGrid(wp.array(x, dtype=wp.vec3), 0.005)
    grid.build()
    got = grid.counts(wp.array(q, dtype=wp.vec3)).numpy()
    want = cKDTree(x.astype(np.float64)).query_ball_point(q.astype(np.float64), 0.005 * (1 - 1e-7), return_length=True)
    assert np.abs(got - want).max() <= 1 and (got != want).sum() <= 2  # float32 ties only
    assert want.sum() > 2000


def test_sqrt_threshold_is_the_length_test():
    """|d|² < t2 ⇔ fl(√|d|²) < r for every float32 near the threshold."""
    for r in (0.002, 0.0114, 1.0, 3.7e-4):
        t = np.float32(sqrt_threshold(r))
        s = t
        for _ in range(50):
            s = np.nextafter(s, np.float32(0))
        for _ in range(100):
            assert (s < t) == (np.sqrt(s) < np.float32(r)), (r, s)
            s = np.nextafter(s, np.float32(np.inf))


def test_bad_grid_parameters(wp):
    pts = wp.zeros(4, dtype=wp.vec3)
    with pytest.raises(InputError, match="radius must be positive"):
        NeighborGrid(pts, 0.0)
    with pytest.raises(InputError, match="cells_per_radius"):
        NeighborGrid(pts, 0.01, cells_per_radius=0)
