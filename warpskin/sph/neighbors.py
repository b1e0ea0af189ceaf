"""Fixed-radius neighbour search on a cell-sorted grid (cell width = search radius, distances checked;
``kernels/neighbors.py``), optionally periodic along some axes, and the solvers' per-sub-step lists."""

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


def sqrt_threshold(radius: float) -> float:
    """The float32 t with fl(√s) < radius ⇔ s < t for every float32 s ≥ 0 (correctly rounded √ is
    monotone, so {s : fl(√s) < r} is {s < t}; t is the least s with fl(√s) ≥ r), as a float (m²)."""
    r = np.float32(radius)
    t = np.float32(r) * np.float32(r)
    while np.sqrt(t) >= r:  # walk down while √t already reaches r
        t = np.nextafter(t, np.float32(0))
    while np.sqrt(t) < r:  # then up to the first s whose √ reaches r
        t = np.nextafter(t, np.float32(np.inf))
    return float(t)


def grid_dim(n: int) -> int:
    """wp.HashGrid table size per axis for n points (the table is periodic; this only sizes it)."""
    return 32 if n < 4000 else 64 if n < 100_000 else 128


def table_dim(n: int, k: int) -> int:
    """Cell-grid bucket table size along x and y for n points: about 4n buckets of the cell width
    in all (a cloud wider than the table only shares buckets: more candidates, the same answers),
    at least 2k + 1, at most 128 (z gets as many cells per radius more)."""
    return int(min(128, max(2 * k + 1, np.ceil((4.0 * max(n, 1)) ** (1.0 / 3.0)))))


class NeighborGrid:
    """A cell-sorted grid over ``points`` (a wp.array of n vec3, m) for queries of radius ``radius``
    (m), in cells of width radius / ``cells_per_radius`` across and radius / ``z_cells_per_radius``
    along z (see ``kernels.neighbors``: a query walks
    the columns of cells within the radius, each a contiguous run of sorted positions trimmed to
    the sphere's section).

    ``build()`` re-bins the current content of ``points``; ``counts(queries)`` and ``lists(queries)``
    return, for each query point, the number / indices of points strictly nearer than ``radius``
    (a query point that is also in ``points`` finds itself), under every image shift of ``period``.

    ``stable``: sort with a stable radix sort (bucket order, then point index: the CUDA default, so
    results are reproducible there) instead of the counting sort's atomic ranks (in index order on
    the CPU, whose launches are sequential: the CPU default). ``half_shell``: ``counts(points)``
    of the grid's own points, non-periodic, examines each pair once (the CPU default; CUDA counts
    every pair from both sides, without atomics). ``hash_grid``: also keep a ``wp.HashGrid``
    (``self.grid``) built with it, for the kernels that walk one (wall volumes, wall forces, probes)."""

    def __init__(self, points, radius: float, *, period=None, device=None, stable: bool | None = None,
                 half_shell: bool | None = None, hash_grid: bool = True, cells_per_radius: int = 1,
                 z_cells_per_radius: int = 2):
        from ..device import init_warp
        from ..kernels import neighbors as KN

        self.wp = wp = init_warp()
        self.KN = KN
        if not radius > 0:
            raise InputError(f"NeighborGrid: radius must be positive (got {radius})")
        self.device = wp.get_device(device) if device is not None else points.device
        self.points = points
        self.n = n = len(points)
        self.radius = float(radius)
        self.periodic = period is not None and bool(np.any(np.asarray(period, dtype=np.float64) > 0))
        self.k, self.kz = int(cells_per_radius), int(z_cells_per_radius)
        if self.k < 1 or self.kz < 1:
            raise InputError(f"NeighborGrid: cells_per_radius and z_cells_per_radius must be ≥ 1 "
                             f"(got {cells_per_radius}, {z_cells_per_radius})")
        d = table_dim(n, self.k)
        self.dims = (d, d, max(d * self.kz // self.k, 2 * self.kz + 1))
        self.stable = self.device.is_cuda if stable is None else bool(stable)
        self.half_shell = (not self.device.is_cuda) if half_shell is None else bool(half_shell)
        dev = self.device
        g = KN.CellGrid()
        g.radius = self.radius
        g.inv_width = self.k / self.radius
        g.inv_wz = self.kz / self.radius
        g.t2 = sqrt_threshold(self.radius)
        g.k, g.kz = self.k, self.kz
        g.nx, g.ny, g.nz = self.dims
        ncell = int(np.prod(self.dims))
        g.start = wp.zeros(ncell + 1, dtype=wp.int32, device=dev)
        g.order = wp.zeros(max(1, n), dtype=wp.int32, device=dev)
        g.x = wp.zeros(max(1, n), dtype=wp.vec3, device=dev)
        self.cells = g
        self._bucket_counts = wp.zeros(ncell + 1, dtype=wp.int32, device=dev)
        self._rank = wp.zeros(max(1, n), dtype=wp.int32, device=dev)
        self._end_bit = max(1, int(ncell).bit_length())
        if self.stable:  # radix-sort scratch: keys and values need 2n entries
            self._key = wp.zeros(max(2, 2 * n), dtype=wp.int32, device=dev)
            self._value = wp.zeros(max(2, 2 * n), dtype=wp.int32, device=dev)
        else:
            self._key = wp.zeros(max(1, n), dtype=wp.int32, device=dev)
        self._scan_temp = None
        if dev.is_cuda:  # a caller-owned scan buffer keeps the build capturable in a CUDA graph
            size = wp.utils.array_scan_temp_storage_size(ncell + 1, wp.int32, device=dev)
            self._scan_temp = wp.zeros(max(1, size), dtype=wp.uint8, device=dev)
        self._slot_counts = None
        self.grid = None
        if hash_grid:
            self.ensure_hash_grid()
        self.shifts = wp.array(periodic_shifts(period), dtype=wp.vec3, device=dev)

    def ensure_hash_grid(self):
        """Keep a ``wp.HashGrid`` (``self.grid``) from now on, built by every :meth:`build`."""
        if self.grid is None:
            dh = grid_dim(self.n)
            self.grid = self.wp.HashGrid(dh, dh, dh, device=self.device)
            self.grid.reserve(max(1, self.n))

    def build(self):
        """Bin the current ``points`` (and rebuild the hash grid, if kept)."""
        wp, KN, g, n, dev = self.wp, self.KN, self.cells, self.n, self.device
        if n:
            self._bucket_counts.zero_()
            wp.launch(KN.grid_bin, dim=n, inputs=[g, self.points], outputs=[self._key, self._rank, self._bucket_counts],
                      device=dev)
            if self._scan_temp is not None:
                wp.utils.array_scan(self._bucket_counts, g.start, inclusive=False, temp_storage=self._scan_temp)
            else:
                wp.utils.array_scan(self._bucket_counts, g.start, inclusive=False)
            if self.stable:
                wp.launch(KN.iota, dim=n, outputs=[self._value], device=dev)
                wp.utils.radix_sort_pairs(self._key, self._value, n, end_bit=self._end_bit)
                wp.launch(KN.grid_gather_sorted, dim=n, inputs=[g, self.points, self._value], device=dev)
            else:
                wp.launch(KN.grid_scatter, dim=n, inputs=[g, self.points, self._key, self._rank], device=dev)
        if self.grid is not None:
            self.grid.build(self.points, self.radius)

    def counts(self, queries, out=None):
        """Neighbour count per query (wp.array of int32; written into ``out`` if given)."""
        wp, KN, dev = self.wp, self.KN, self.device
        if out is None:
            out = wp.zeros(len(queries), dtype=wp.int32, device=dev)
        if len(queries) == 0:
            return out
        if self.half_shell and queries is self.points and not self.periodic:
            if self._slot_counts is None:
                self._slot_counts = wp.zeros(max(1, self.n), dtype=wp.int32, device=dev)
            self._slot_counts.zero_()
            wp.launch(KN.grid_count_self_half, dim=self.n, inputs=[self.cells],
                      outputs=[self._slot_counts], device=dev)
            wp.launch(KN.grid_unsort_counts, dim=self.n, inputs=[self.cells, self._slot_counts], outputs=[out],
                      device=dev)
        else:
            wp.launch(KN.grid_count, dim=len(queries), inputs=[self.cells, queries, self.shifts],
                      outputs=[out], device=dev)
        return out

    def lists(self, queries):
        """CSR neighbour lists: (offsets (nq+1,) int64 NumPy, ids (offsets[-1],) int32 NumPy), each
        query's ids in slot order."""
        wp, KN, dev = self.wp, self.KN, self.device
        c = np.zeros(len(queries), np.int32)
        if len(queries):
            cw = wp.zeros(len(queries), dtype=wp.int32, device=dev)
            wp.launch(KN.grid_count, dim=len(queries), inputs=[self.cells, queries, self.shifts],
                      outputs=[cw], device=dev)
            c = cw.numpy()
        offsets = np.zeros(len(c) + 1, np.int64)
        np.cumsum(c, out=offsets[1:])
        ids = wp.zeros(max(1, int(offsets[-1])), dtype=wp.int32, device=dev)
        if len(queries):
            off = wp.array(offsets[:-1].astype(np.int32), dtype=wp.int32, device=dev)
            wp.launch(KN.grid_list, dim=len(queries), inputs=[self.cells, queries, self.shifts, off],
                      outputs=[ids], device=dev)
        return offsets, ids.numpy()[: offsets[-1]]

    def hash_grid_counts(self, queries, out=None):
        """The same counts from a walk of the ``wp.HashGrid`` (the previous search; kept for
        comparison in the benchmark)."""
        wp = self.wp
        from ..kernels import sph as K

        if self.grid is None:
            raise InputError("NeighborGrid.hash_grid_counts: this grid was made with hash_grid=False")
        if out is None:
            out = wp.zeros(len(queries), dtype=wp.int32, device=self.device)
        wp.launch(K.count_neighbors, dim=len(queries),
                  inputs=[self.grid.id, self.points, queries, self.radius, self.shifts], outputs=[out],
                  device=self.device)
        return out


class NeighborLists:
    """Per-sub-step neighbour lists of n fluid particles (see ``kernels.neighbor_lists.NeighborList``):
    the fluid particles and the wall (boundary) particles within ``radius`` (m) of each.

    ``build(x, xb, nb, shifts)`` fills them from the two cell grids (both built on the current
    positions; rows in the fluid grid's slot order). Capacities (neighbours per particle) start from the seeded state's counts with
    head-room and grow between outer steps (:meth:`grow_if_needed`) when the largest count comes
    near them; a count above the capacity within one outer step is reported by :meth:`overflow`
    (the solver raises it as an error),
    never a silently truncated sum. ``fixed`` capacities (fluid, wall) switch the growth off.
    The rows are laid out for the device: slot-major on CUDA (coalesced), row-major on the CPU."""

    #: head-room over the largest count seen, and the smallest capacity
    HEADROOM = 1.5
    MIN_CAPACITY = 16

    def __init__(self, fgrid: NeighborGrid, bgrid: NeighborGrid, n: int, radius: float, *, period=None,
                 capacity=None, slot_major: bool | None = None, tiled: bool | None = None,
                 half_shell: bool | None = None):
        from ..device import init_warp
        from ..kernels import sph as K

        self.wp = wp = init_warp()
        self.K = K
        self.fgrid, self.bgrid = fgrid, bgrid
        self.device = fgrid.device
        self.n = int(n)
        self.radius = float(radius)
        if not (fgrid.radius == self.radius == bgrid.radius) or fgrid.k != bgrid.k:
            raise InputError(f"NeighborLists: both grids need radius = the list radius {radius} m and the same "
                             f"cells per radius (got {fgrid.radius}, {bgrid.radius}; {fgrid.k}, {bgrid.k})")
        self.period = wp.vec3(*(np.zeros(3) if period is None else np.asarray(period, dtype=np.float64)))
        self.peak = wp.zeros(2, dtype=wp.int32, device=self.device)
        #: slot-major rows (coalesced on CUDA, the default there) or row-major (the CPU default)
        self.slot_major = self.device.is_cuda if slot_major is None else bool(slot_major)
        #: build with one thread block per row (``build_neighbor_lists_tiled``, the CUDA default:
        #: a thread per row leaves a small liquid latency-bound) or one thread per row (the CPU's)
        self.tiled = self.device.is_cuda if tiled is None else bool(tiled)
        periodic = period is not None and bool(np.any(np.asarray(period, dtype=np.float64) > 0))
        #: (thread per row, non-periodic) examine each fluid pair once and write it into both rows
        #: (``build_neighbor_lists_half``, the CPU default; a row's order is then the threads' order,
        #: fixed on the CPU only)
        self.half_shell = (not self.device.is_cuda and not periodic) if half_shell is None else bool(half_shell)
        if self.half_shell and (periodic or self.tiled):
            raise InputError("NeighborLists: the half-shell build needs a non-periodic domain and tiled=False")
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
        nl.order = self.fgrid.cells.order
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
        """Fill the lists from the fluid grid (built on x) and the wall grid (built on xb, nb particles)."""
        self.lists.order = self.fgrid.cells.order
        args = dict(inputs=[self.lists, self.fgrid.cells, self.bgrid.cells, int(nb), shifts], outputs=[self.peak],
                    device=self.device)
        if self.tiled:
            self.wp.launch_tiled(self.K.build_neighbor_lists_tiled, dim=[self.n], block_dim=32, **args)
        elif self.half_shell:
            self.lists.fluid_count.zero_()
            self.wp.launch(self.K.build_neighbor_lists_half, dim=self.n, block_dim=block_dim,
                           inputs=[self.lists, self.fgrid.cells, self.bgrid.cells, int(nb)], outputs=[self.peak],
                           device=self.device)
            self.wp.launch(self.K.finish_half_lists, dim=self.n, block_dim=block_dim, inputs=[self.lists],
                           outputs=[self.peak], device=self.device)
        else:
            self.wp.launch(self.K.build_neighbor_lists, dim=self.n, block_dim=block_dim, **args)

    def csr(self, which: str = "fluid"):
        """The last build's ``which`` ("fluid" or "wall") lists by particle index, as CSR NumPy arrays
        (offsets (n+1,) int64, ids (offsets[-1],) int32), each particle's ids in stored order."""
        wp = self.wp
        if which not in ("fluid", "wall"):
            raise InputError(f"csr: which must be 'fluid' or 'wall', got {which!r}")
        nl = self.lists
        rows = nl.order.numpy()[: self.n]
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
