"""Warp kernels of the per-sub-step neighbour lists of the SPH fluid particles (built from the
cell-sorted grids of ``kernels/neighbors.py``, read by every fluid term in ``kernels/sph.py`` and
``kernels/dfsph.py``).

Rows are in the fluid grid's slot (cell) order: row r belongs to particle ``order[r]``, so
consecutive threads walk rows of nearby particles. Distances in m; a pair is listed when its
separation is below the grids' radius (the same float32 test as ``wp.length(d) < radius``).
"""

import warp as wp

from .neighbors import CellGrid, bucket_coords, cell_coords, column_runs, reach_cells, scaled


@wp.struct
class NeighborList:
    """Fluid and wall neighbour lists of the n fluid particles, one row per particle in the fluid
    grid's slot order: row r belongs to particle ``order[r]``. Slot k of row r of the fluid list is
    ``fluid[r * f_row + k * f_slot]`` (CUDA: f_row = 1, f_slot = n, so a warp reads one contiguous
    run per slot; CPU: f_row = capacity, f_slot = 1), likewise for the wall list; entries are
    particle indices. Counts are clamped to the capacities; the true largest counts go to a
    separate ``peak`` array. ``period`` (m) gives the minimum-image separation on periodic axes
    (0 = not periodic)."""

    order: wp.array(dtype=wp.int32)
    fluid: wp.array(dtype=wp.int32)
    fluid_count: wp.array(dtype=wp.int32)
    wall: wp.array(dtype=wp.int32)
    wall_count: wp.array(dtype=wp.int32)
    f_row: int
    f_slot: int
    f_cap: int
    w_row: int
    w_slot: int
    w_cap: int
    period: wp.vec3


@wp.func
def separation(xi: wp.vec3, xj: wp.vec3, period: wp.vec3):
    """x_i − x_j (m), as the nearest periodic image on the axes with period L > 0 (needs L > 2H)."""
    d = xi - xj
    for k in range(3):
        if period[k] > 0.0:
            d[k] = d[k] - period[k] * wp.round(d[k] / period[k])
    return d


@wp.func
def fluid_neighbor(nl: NeighborList, r: int, k: int):
    return nl.fluid[r * nl.f_row + k * nl.f_slot]


@wp.func
def wall_neighbor(nl: NeighborList, r: int, k: int):
    return nl.wall[r * nl.w_row + k * nl.w_slot]


@wp.func
def list_run(nl: NeighborList, g: CellGrid, xs: wp.vec3, b: int, e: int, skip: int, r: int, k: int, write: int,
             wall: int):
    """Count the slots s in [b, e) of grid g, s ≠ skip, with |xs − x_s| below the grid's radius;
    with write = 1, store their particle indices in row r of the wall (wall = 1) or fluid list
    from slot k on (slots past the capacity are only counted). Returns k + the count."""
    s = b
    while s < e:
        if s != skip:
            if wp.length_sq(xs - g.x[s]) < g.t2:
                if write != 0:
                    if wall != 0:
                        if k < nl.w_cap:
                            nl.wall[r * nl.w_row + k * nl.w_slot] = g.order[s]
                    elif k < nl.f_cap:
                        nl.fluid[r * nl.f_row + k * nl.f_slot] = g.order[s]
                k += 1
        s += 1
    return k


@wp.func
def list_column(nl: NeighborList, g: CellGrid, xs: wp.vec3, ox: int, oy: int, skip: int, r: int, k: int,
                write: int, wall: int):
    """list_run over column (ox, oy) of the columns around xs in grid g."""
    u = scaled(g, xs)
    c3 = cell_coords(g, u)
    runs = column_runs(g, u, c3, bucket_coords(g, c3), ox, oy, reach_cells(g, u), 0)
    k = list_run(nl, g, xs, runs[0], runs[1], skip, r, k, write, wall)
    return list_run(nl, g, xs, runs[2], runs[3], skip, r, k, write, wall)


@wp.func
def list_around(nl: NeighborList, g: CellGrid, xs: wp.vec3, skip: int, r: int, k: int, wall: int):
    """list_run over every column within the radius of xs (writing)."""
    u = scaled(g, xs)
    c3 = cell_coords(g, u)
    b3 = bucket_coords(g, c3)
    ru = reach_cells(g, u)
    for ox in range(-g.k, g.k + 1):
        for oy in range(-g.k, g.k + 1):
            runs = column_runs(g, u, c3, b3, ox, oy, ru, 0)
            k = list_run(nl, g, xs, runs[0], runs[1], skip, r, k, 1, wall)
            k = list_run(nl, g, xs, runs[2], runs[3], skip, r, k, 1, wall)
    return k


@wp.func
def store_counts(nl: NeighborList, r: int, nf: int, nw: int, peak: wp.array(dtype=wp.int32)):
    nl.fluid_count[r] = wp.min(nf, nl.f_cap)
    nl.wall_count[r] = wp.min(nw, nl.w_cap)
    wp.atomic_max(peak, 0, nf)
    wp.atomic_max(peak, 1, nw)


@wp.kernel
def build_neighbor_lists(
    nl: NeighborList,
    fgrid: CellGrid,
    bgrid: CellGrid,
    nb: int,
    shifts: wp.array(dtype=wp.vec3),
    peak: wp.array(dtype=wp.int32),
):
    """Row r (fluid slot r): the fluid particles j ≠ i and the boundary particles b with
    |x_i + s − x_j| < radius (m) under some image shift s (both grids built on the current
    positions, with the list radius). Only the first f_cap / w_cap are stored; peak[0], peak[1] =
    max over rows of the true counts. One thread per row (the CPU's build)."""
    r = wp.tid()
    cf = int(0)
    cb = int(0)
    for s in range(shifts.shape[0]):
        xs = fgrid.x[r] + shifts[s]
        cf = list_around(nl, fgrid, xs, r, r, cf, 0)
        if nb > 0:
            cb = list_around(nl, bgrid, xs, -1, r, cb, 1)
    store_counts(nl, r, cf, cb, peak)


@wp.func
def half_run(nl: NeighborList, g: CellGrid, xs: wp.vec3, b: int, e: int, r: int, i: int):
    """Each slot s in [b, e) of the fluid grid nearer to xs (row r, particle i) than the radius
    goes into both rows: its particle into row r and i into row s, at the rows' running counts
    (``fluid_count``, zeroed before; slots past the capacity are only counted)."""
    s = b
    while s < e:
        if wp.length_sq(xs - g.x[s]) < g.t2:
            a = wp.atomic_add(nl.fluid_count, r, 1)
            if a < nl.f_cap:
                nl.fluid[r * nl.f_row + a * nl.f_slot] = g.order[s]
            a = wp.atomic_add(nl.fluid_count, s, 1)
            if a < nl.f_cap:
                nl.fluid[s * nl.f_row + a * nl.f_slot] = i
        s += 1


@wp.kernel
def build_neighbor_lists_half(
    nl: NeighborList,
    fgrid: CellGrid,
    bgrid: CellGrid,
    nb: int,
    peak: wp.array(dtype=wp.int32),
):
    """The lists of :func:`build_neighbor_lists` for a non-periodic domain, each fluid pair examined
    once (half shell: the columns (ox, oy) after (0, 0), and in the own column the slots after this
    one) and written into both rows; the wall lists as there. ``fluid_count`` must be zeroed
    before, and :func:`finish_half_lists` run after (it clamps the counts and takes the peak).
    The CPU's build: on CUDA the rows' order would depend on the threads' timing."""
    r = wp.tid()
    g = fgrid
    xs = g.x[r]
    i = g.order[r]
    u = scaled(g, xs)
    c3 = cell_coords(g, u)
    b3 = bucket_coords(g, c3)
    ru = reach_cells(g, u)
    runs = column_runs(g, u, c3, b3, 0, 0, ru, 1)
    half_run(nl, g, xs, r + 1, runs[1], r, i)
    half_run(nl, g, xs, runs[2], runs[3], r, i)
    for oy in range(1, g.k + 1):
        runs = column_runs(g, u, c3, b3, 0, oy, ru, 0)
        half_run(nl, g, xs, runs[0], runs[1], r, i)
        half_run(nl, g, xs, runs[2], runs[3], r, i)
    for ox in range(1, g.k + 1):
        for oy in range(-g.k, g.k + 1):
            runs = column_runs(g, u, c3, b3, ox, oy, ru, 0)
            half_run(nl, g, xs, runs[0], runs[1], r, i)
            half_run(nl, g, xs, runs[2], runs[3], r, i)
    cb = int(0)
    if nb > 0:
        cb = list_around(nl, bgrid, xs, -1, r, cb, 1)
    nl.wall_count[r] = wp.min(cb, nl.w_cap)
    wp.atomic_max(peak, 1, cb)


@wp.kernel
def finish_half_lists(nl: NeighborList, peak: wp.array(dtype=wp.int32)):
    """peak[0] = max(peak[0], the true fluid count of row r); the stored count clamped to f_cap."""
    r = wp.tid()
    c = nl.fluid_count[r]
    wp.atomic_max(peak, 0, c)
    nl.fluid_count[r] = wp.min(c, nl.f_cap)


@wp.kernel
def build_neighbor_lists_tiled(
    nl: NeighborList,
    fgrid: CellGrid,
    bgrid: CellGrid,
    nb: int,
    shifts: wp.array(dtype=wp.vec3),
    peak: wp.array(dtype=wp.int32),
):
    """The lists of :func:`build_neighbor_lists`, one thread block per row (CUDA's build): the lanes
    share out the grid columns around the particle (times the image shifts), count their
    candidates, take their offsets from a block-wide exclusive scan, and write them (a second walk
    of their columns), so a row is filled in column order whatever the block size (the CPU runs
    blocks of one lane). Launch with ``wp.launch_tiled``. Both grids need the same k."""
    r, lane = wp.tid()
    lanes = wp.block_dim()
    side = 2 * fgrid.k + 1
    per_shift = side * side
    cells = per_shift * shifts.shape[0]
    cf = int(0)
    cb = int(0)
    c = lane
    while c < cells:
        xs = fgrid.x[r] + shifts[c // per_shift]
        col = c % per_shift
        ox = col // side - fgrid.k
        oy = col % side - fgrid.k
        cf = list_column(nl, fgrid, xs, ox, oy, r, r, cf, 0, 0)
        if nb > 0:
            cb = list_column(nl, bgrid, xs, ox, oy, -1, r, cb, 0, 1)
        c += lanes
    tf = wp.tile(cf)
    tb = wp.tile(cb)
    kf = wp.untile(wp.tile_scan_exclusive(tf))
    kb = wp.untile(wp.tile_scan_exclusive(tb))
    nf = wp.tile_sum(tf)[0]
    nw = wp.tile_sum(tb)[0]
    c = lane
    while c < cells:
        xs = fgrid.x[r] + shifts[c // per_shift]
        col = c % per_shift
        ox = col // side - fgrid.k
        oy = col % side - fgrid.k
        kf = list_column(nl, fgrid, xs, ox, oy, r, r, kf, 1, 0)
        if nb > 0:
            kb = list_column(nl, bgrid, xs, ox, oy, -1, r, kb, 1, 1)
        c += lanes
    if lane == 0:
        store_counts(nl, r, nf, nw, peak)


@wp.kernel
def max_displacement(x: wp.array(dtype=wp.vec3), x_ref: wp.array(dtype=wp.vec3), slot: int,
                     out: wp.array(dtype=float)):
    """out[slot] = max(out[slot], |x_i − x_ref_i|) (m): how far points moved since the lists were built."""
    i = wp.tid()
    wp.atomic_max(out, slot, wp.length(x[i] - x_ref[i]))


@wp.kernel
def lists_stale(moved: wp.array(dtype=float), skin: float, rebuild: wp.array(dtype=wp.int32)):
    """rebuild[0] = 1 (kept if already set) once lists built with radius H + skin can miss a pair
    nearer than H: a fluid pair can close by 2·max fluid move, a fluid–wall pair by max fluid move
    + max wall move (moved[0], moved[1], m). Launched with dim 1."""
    a = moved[0]
    if a + wp.max(a, moved[1]) >= skin:
        rebuild[0] = 1
