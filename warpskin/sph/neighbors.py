"""Fixed-radius neighbour search on a ``wp.HashGrid`` (cell width = search radius, distances checked),
optionally periodic along some axes."""

from __future__ import annotations

import itertools

import numpy as np

from ..errors import InputError


def periodic_shifts(period=None) -> np.ndarray:
    """Image offsets (k, 3) (m) to try for each query: all combinations of 0, ±L on the axes whose
    period L > 0; just [(0, 0, 0)] for a non-periodic domain."""
    if period is None:
        return np.zeros((1, 3), np.float32)
    period = np.asarray(period, dtype=np.float64)
    if period.shape != (3,) or (period < 0).any():
        raise InputError(f"period must be 3 numbers ≥ 0 (0 = not periodic), got {period!r}")
    choices = [(0.0, -period[k], period[k]) if period[k] > 0 else (0.0,) for k in range(3)]
    return np.array(list(itertools.product(*choices)), dtype=np.float32)


def grid_dim(n: int) -> int:
    """Hash-table size per axis for n points (the table is periodic; this only sizes it)."""
    return 32 if n < 4000 else 64 if n < 100_000 else 128


class NeighborGrid:
    """A hash grid over ``points`` (a wp.array of vec3) for queries of radius ``radius`` (m).

    ``build()`` re-bins the current content of ``points``; ``counts(queries)`` and ``lists(queries)``
    return, for each query point, the number / indices of points strictly nearer than ``radius``
    (a query point that is also in ``points`` finds itself)."""

    def __init__(self, points, radius: float, *, period=None, device=None):
        from ..device import init_warp

        self.wp = wp = init_warp()
        if not radius > 0:
            raise InputError(f"NeighborGrid: radius must be positive (got {radius})")
        self.device = wp.get_device(device) if device is not None else points.device
        self.points = points
        self.radius = float(radius)
        d = grid_dim(len(points))
        self.grid = wp.HashGrid(d, d, d, device=self.device)
        self.grid.reserve(max(1, len(points)))
        self.shifts = wp.array(periodic_shifts(period), dtype=wp.vec3, device=self.device)

    def build(self):
        self.grid.build(self.points, self.radius)

    def counts(self, queries, out=None):
        """Neighbour count per query (wp.array of int32; written into ``out`` if given)."""
        wp = self.wp
        from ..kernels import sph as K

        if out is None:
            out = wp.zeros(len(queries), dtype=wp.int32, device=self.device)
        wp.launch(
            K.count_neighbors, dim=len(queries),
            inputs=[self.grid.id, self.points, queries, self.radius, self.shifts], outputs=[out], device=self.device,
        )
        return out

    def lists(self, queries):
        """CSR neighbour lists: (offsets (nq+1,) int64 NumPy, ids (offsets[-1],) int32 NumPy)."""
        wp = self.wp
        from ..kernels import sph as K

        c = self.counts(queries).numpy()
        offsets = np.zeros(len(c) + 1, np.int64)
        np.cumsum(c, out=offsets[1:])
        ids = wp.zeros(max(1, int(offsets[-1])), dtype=wp.int32, device=self.device)
        off = wp.array(offsets[:-1].astype(np.int32), dtype=wp.int32, device=self.device)
        wp.launch(
            K.list_neighbors, dim=len(queries),
            inputs=[self.grid.id, self.points, queries, self.radius, self.shifts, off], outputs=[ids],
            device=self.device,
        )
        return offsets, ids.numpy()[: offsets[-1]]
