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


class NeighborLists:
    """Per-sub-step neighbour lists of n fluid particles (see ``kernels.sph.NeighborList``): the
    fluid particles and the wall (boundary) particles within ``radius`` (m) of each.

    ``build(x, xb, nb, shifts)`` fills them from the two hash grids (both built on the current
    positions). Capacities (neighbours per particle) start from the seeded state's counts with
    head-room and grow between outer steps (:meth:`grow_if_needed`) when the largest count comes
    near them; a count above the capacity within one outer step is reported by :meth:`overflow`
    (the solver raises it as an error),
    never a silently truncated sum. ``fixed`` capacities (fluid, wall) switch the growth off.
    The rows are laid out for the device: slot-major on CUDA (coalesced), row-major on the CPU."""

    #: head-room over the largest count seen, and the smallest capacity
    HEADROOM = 1.5
    MIN_CAPACITY = 16

    def __init__(self, fgrid: NeighborGrid, bgrid: NeighborGrid, n: int, radius: float, *, period=None,
                 capacity=None, slot_major: bool | None = None, tiled: bool | None = None):
        from ..device import init_warp
        from ..kernels import sph as K

        self.wp = wp = init_warp()
        self.K = K
        self.fgrid, self.bgrid = fgrid, bgrid
        self.device = fgrid.device
        self.n = int(n)
        self.radius = float(radius)
        if not (fgrid.radius == self.radius == bgrid.radius):
            raise InputError(f"NeighborLists: both grids need cell width = the list radius {radius} m "
                             f"(got {fgrid.radius}, {bgrid.radius})")
        self.period = wp.vec3(*(np.zeros(3) if period is None else np.asarray(period, dtype=np.float64)))
        self.peak = wp.zeros(2, dtype=wp.int32, device=self.device)
        #: slot-major rows (coalesced on CUDA, the default there) or row-major (the CPU default)
        self.slot_major = self.device.is_cuda if slot_major is None else bool(slot_major)
        #: build with one thread block per row (``build_neighbor_lists_tiled``, the CUDA default:
        #: a thread per row leaves a small liquid latency-bound) or one thread per row (the CPU's)
        self.tiled = self.device.is_cuda if tiled is None else bool(tiled)
        self.fixed = capacity is not None
        if capacity is not None:
            cap = tuple(int(c) for c in capacity)
            if len(cap) != 2 or min(cap) < 1:
                raise InputError(f"max_neighbors must be two capacities ≥ 1 (fluid, wall), got {capacity!r}")
        else:
            cap = (0, 0)
        self._allocate(*cap)

    def _allocate(self, f_cap: int, w_cap: int):
        wp = self.wp
        dev = self.device
        n = self.n
        nl = self.K.NeighborList()
        nl.grid = self.fgrid.grid.id
        nl.fluid = wp.zeros(max(1, n * f_cap), dtype=wp.int32, device=dev)
        nl.wall = wp.zeros(max(1, n * w_cap), dtype=wp.int32, device=dev)
        nl.fluid_count = wp.zeros(n, dtype=wp.int32, device=dev)
        nl.wall_count = wp.zeros(n, dtype=wp.int32, device=dev)
        nl.f_row, nl.f_slot = (1, n) if self.slot_major else (f_cap, 1)
        nl.w_row, nl.w_slot = (1, n) if self.slot_major else (w_cap, 1)
        nl.f_cap, nl.w_cap = int(f_cap), int(w_cap)
        nl.period = self.period
        self.lists = nl
        self.capacity = (int(f_cap), int(w_cap))

    def build(self, x, xb, nb: int, shifts, block_dim: int = 256):
        """Fill the lists from the fluid grid (over x) and the wall grid (over xb, nb particles)."""
        self.lists.grid = self.fgrid.grid.id
        args = dict(inputs=[self.lists, x, self.bgrid.grid.id, xb, int(nb), self.radius, shifts], outputs=[self.peak],
                    device=self.device)
        if self.tiled:
            self.wp.launch_tiled(self.K.build_neighbor_lists_tiled, dim=[self.n], block_dim=32, **args)
        else:
            self.wp.launch(self.K.build_neighbor_lists, dim=self.n, block_dim=block_dim, **args)

    def csr(self, which: str = "fluid"):
        """The last build's ``which`` ("fluid" or "wall") lists by particle index, as CSR NumPy arrays
        (offsets (n+1,) int64, ids (offsets[-1],) int32), each particle's ids in stored order."""
        wp = self.wp
        if which not in ("fluid", "wall"):
            raise InputError(f"csr: which must be 'fluid' or 'wall', got {which!r}")
        nl = self.lists
        rows = wp.zeros(self.n, dtype=wp.int32, device=self.device)
        wp.launch(self.K.neighbor_list_rows, dim=self.n, inputs=[nl.grid], outputs=[rows], device=self.device)
        rows = rows.numpy()
        if which == "fluid":
            flat, count, row, slot = nl.fluid.numpy(), nl.fluid_count.numpy(), nl.f_row, nl.f_slot
        else:
            flat, count, row, slot = nl.wall.numpy(), nl.wall_count.numpy(), nl.w_row, nl.w_slot
        c = np.zeros(self.n, np.int64)
        c[rows] = count
        offsets = np.zeros(self.n + 1, np.int64)
        np.cumsum(c, out=offsets[1:])
        ids = np.zeros(offsets[-1], np.int32)
        for r, i in enumerate(rows):
            k = np.arange(count[r])
            ids[offsets[i]:offsets[i + 1]] = flat[r * row + k * slot]
        return offsets, ids

    def peaks(self) -> tuple[int, int]:
        """Largest (fluid, wall) neighbour counts of the builds since the last reset (host read)."""
        f, w = self.peak.numpy().tolist()
        return int(f), int(w)

    def reset_peaks(self):
        self.peak.zero_()

    def overflow(self) -> str | None:
        """A description of the lists that overflowed since the last reset, or None."""
        f, w = self.peaks()
        cf, cw = self.capacity
        bad = [f"{what}: a particle had {c} neighbours, capacity {cap}"
               for what, c, cap in (("fluid", f, cf), ("wall", w, cw)) if c > cap]
        return "; ".join(bad) or None

    def grow_if_needed(self, wall_floor: int = 0) -> bool:
        """Re-allocate with head-room when a largest count exceeds 1/HEADROOM of its capacity (or
        on the first call); ``wall_floor``: the most wall particles any wall particle has within the
        radius (a fluid particle at the wall sees about as many), so that the wall lists are sized
        for liquid that has not reached a wall yet. Returns True if the lists changed (captured
        graphs must then be dropped)."""
        if self.fixed:
            return False
        f, w = self.peaks()
        w = max(w, int(wall_floor))
        cf, cw = self.capacity
        if f * self.HEADROOM <= cf and w * self.HEADROOM <= cw:
            return False
        new = tuple(max(self.MIN_CAPACITY, c, int(np.ceil(self.HEADROOM * m)) + 4) for m, c in ((f, cf), (w, cw)))
        self._allocate(*new)
        return True
