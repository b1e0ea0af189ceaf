"""Warp kernels of the cell-sorted neighbour grid (fixed-radius search, every device).

The points are binned into cells of width ``w`` across (x, y) and ``w_z`` along z (m) in a periodic
table of nx × ny × nz buckets (cell (cx, cy, cz) = (floor(x / w), floor(y / w), floor(z / w_z))
wraps to bucket (cx mod nx, cy mod ny, cz mod nz), so
any point cloud fits; far-apart cells sharing a bucket only add candidates, every walk checks the
distance), numbered z-fastest: bucket index (bx·ny + by)·nz + bz. A counting sort puts the points
in bucket order: ``CellGrid.start`` (nx·ny·nz + 1,) holds the first sorted slot of every bucket
(the exclusive prefix sum of the bucket counts), ``order`` the point index of every slot and ``x``
the positions in slot order. The z cells of one column (cx + ox, cy + oy) are then *one contiguous
run of slots* (two where the column wraps in z): a query walks the (2k + 1)² columns within its
radius (k = radius / w cells per radius across, kz = radius / w_z along z), each trimmed to the
z cells the sphere's section reaches, instead of
27 hash-table cells of scattered indices (``wp.HashGrid``); the candidates' positions are read
in order, and compared branch-free by squared length.

Within a bucket the slots keep the points' index order on the CPU (its launches are sequential);
on CUDA the stable build (:func:`grid_gather_sorted`, after a radix sort of the bucket keys) does.
"""

import warp as wp


@wp.struct
class CellGrid:
    """A cell-sorted point set (see the module docstring) for queries of ``radius`` (m).

    ``inv_width`` = 1/w, ``inv_wz`` = 1/w_z (1/m); ``k``, ``kz``: cells per search radius across and
    along z (a query walks the columns within k cells, at most kz cells up and down); ``t2`` (m²):
    the float32 threshold with |d|² < t2 exactly when wp.length(d) < radius (sqrt is correctly
    rounded and monotone, so that set of squared lengths is a down-set; the host finds its bound),
    so the walks compare squared lengths and count what a length test would; table sizes nx, ny ≥
    2k + 1, nz ≥ 2kz + 1; ``start`` (nx·ny·nz + 1,) int32; ``order`` (n,) int32; ``x`` (n,) vec3 (m)."""

    radius: float
    inv_width: float
    inv_wz: float
    kz: int
    t2: float
    k: int
    nx: int
    ny: int
    nz: int
    start: wp.array(dtype=wp.int32)
    order: wp.array(dtype=wp.int32)
    x: wp.array(dtype=wp.vec3)


@wp.func
def wrap(c: int, n: int):
    m = c % n
    if m < 0:
        m += n
    return m


@wp.func
def scaled(g: CellGrid, p: wp.vec3):
    """p (m) in cell widths: (x / w, y / w, z / w_z)."""
    return wp.vec3(p[0] * g.inv_width, p[1] * g.inv_width, p[2] * g.inv_wz)


@wp.func
def cell_of(g: CellGrid, v: float):
    return int(wp.floor(v))


@wp.func
def bucket(g: CellGrid, p: wp.vec3):
    """Bucket index of the cell holding p (m)."""
    u = scaled(g, p)
    bx = wrap(cell_of(g, u[0]), g.nx)
    by = wrap(cell_of(g, u[1]), g.ny)
    bz = wrap(cell_of(g, u[2]), g.nz)
    return (bx * g.ny + by) * g.nz + bz


@wp.func
def wrap_near(b: int, n: int):
    """b wrapped into [0, n) for −n ≤ b < 2n (one compare instead of an integer division)."""
    if b < 0:
        return b + n
    if b >= n:
        return b - n
    return b


@wp.func
def slot_runs(g: CellGrid, base: int, bz: int, length: int):
    """Slot ranges (b0, e0, b1, e1) of the ``length`` buckets from z-bucket bz (in [0, nz)) up in
    the column starting at bucket ``base`` (the second range non-empty where they wrap past nz − 1)."""
    if bz + length <= g.nz:
        return wp.vec4i(g.start[base + bz], g.start[base + bz + length], 0, 0)
    return wp.vec4i(g.start[base + bz], g.start[base + g.nz], g.start[base], g.start[base + bz + length - g.nz])


@wp.func
def gap(u: float, c: int, o: int):
    """Distance (cell widths) from coordinate u (in cell widths, in cell c) to cell c + o."""
    if o > 0:
        return float(c + o) - u
    if o < 0:
        return u - float(c + o + 1)
    return 0.0


@wp.func
def column_runs(g: CellGrid, u: wp.vec3, c: wp.vec3i, b: wp.vec3i, ox: int, oy: int, ru: float, from_cell: int):
    """Slot ranges (b0, e0, b1, e1) of the column (c_x + ox, c_y + oy) that can hold a point within
    ``ru`` cell widths of u (u = position / w, c = floor(u), b = c's bucket coordinates): the z
    cells that the sphere's section reaches (at most k below to k above), empty when the column is
    beyond ``ru``; ``from_cell`` = 1 starts at the query's own z cell (the half shell's own column)."""
    gx = gap(u[0], c[0], ox)
    gy = gap(u[1], c[1], oy)
    rho2 = gx * gx + gy * gy
    r2 = ru * ru
    if rho2 >= r2:
        return wp.vec4i(0, 0, 0, 0)
    hz = wp.sqrt(r2 - rho2) * (g.inv_wz / g.inv_width)  # the section's half height in z cells
    z0 = wp.max(int(wp.floor(u[2] - hz)), c[2] - g.kz)
    z1 = wp.min(int(wp.floor(u[2] + hz)), c[2] + g.kz)
    if from_cell != 0:
        z0 = c[2]
    base = (wrap_near(b[0] + ox, g.nx) * g.ny + wrap_near(b[1] + oy, g.ny)) * g.nz
    return slot_runs(g, base, wrap_near(b[2] + z0 - c[2], g.nz), z1 - z0 + 1)


@wp.func
def reach_cells(g: CellGrid, u: wp.vec3):
    """The search radius in cell widths with a margin for the rounding of u (so that trimming the
    columns never drops a point that the distance test would keep)."""
    a = wp.abs(u[0]) + wp.abs(u[1]) + wp.abs(u[2]) + 1.0
    return g.radius * g.inv_width * 1.00001 + 1.0e-6 * a


@wp.func
def cell_coords(g: CellGrid, u: wp.vec3):
    """Cell of the scaled position u."""
    return wp.vec3i(cell_of(g, u[0]), cell_of(g, u[1]), cell_of(g, u[2]))


@wp.func
def bucket_coords(g: CellGrid, c: wp.vec3i):
    return wp.vec3i(wrap(c[0], g.nx), wrap(c[1], g.ny), wrap(c[2], g.nz))


@wp.func
def count_run(g: CellGrid, xs: wp.vec3, t2: float, b: int, e: int):
    """Number of slots k in [b, e) with |xs − x_k|² < t2 (see :data:`CellGrid.t2`)."""
    c = int(0)
    k = b
    while k < e:  # (a while loop compiles tighter than range(), which also handles negative steps)
        c += wp.where(wp.length_sq(xs - g.x[k]) < t2, 1, 0)  # branch-free: about a third are hits
        k += 1
    return c


@wp.func
def count_around(g: CellGrid, xs: wp.vec3):
    """Number of grid points nearer than g.radius to xs (m)."""
    u = scaled(g, xs)
    c3 = cell_coords(g, u)
    b3 = bucket_coords(g, c3)
    ru = reach_cells(g, u)
    c = int(0)
    for ox in range(-g.k, g.k + 1):
        for oy in range(-g.k, g.k + 1):
            r = column_runs(g, u, c3, b3, ox, oy, ru, 0)
            c += count_run(g, xs, g.t2, r[0], r[1]) + count_run(g, xs, g.t2, r[2], r[3])
    return c


# --------------------------------------------------------------------------------------------------
# build: bin, count, (scan on the host side of the launch sequence), scatter
# --------------------------------------------------------------------------------------------------
@wp.kernel
def grid_bin(g: CellGrid, points: wp.array(dtype=wp.vec3), key: wp.array(dtype=wp.int32),
             rank: wp.array(dtype=wp.int32), counts: wp.array(dtype=wp.int32)):
    """key[i] = bucket of point i; rank[i] = its place among the bucket's points; counts[b] += 1
    (counts zeroed before, size nx·ny·nz + 1)."""
    i = wp.tid()
    b = bucket(g, points[i])
    key[i] = b
    rank[i] = wp.atomic_add(counts, b, 1)


@wp.kernel
def grid_scatter(g: CellGrid, points: wp.array(dtype=wp.vec3), key: wp.array(dtype=wp.int32),
                 rank: wp.array(dtype=wp.int32)):
    """Slot of point i = start[key[i]] + rank[i] (the CPU's counting sort; on CUDA the ranks, from
    atomics, are in no fixed order: :func:`grid_gather_sorted` is the stable build)."""
    i = wp.tid()
    s = g.start[key[i]] + rank[i]
    g.order[s] = i
    g.x[s] = points[i]


@wp.kernel
def grid_gather_sorted(g: CellGrid, points: wp.array(dtype=wp.vec3), sorted_index: wp.array(dtype=wp.int32)):
    """Slot s holds point sorted_index[s] (the values of a stable key sort by bucket)."""
    s = wp.tid()
    i = sorted_index[s]
    g.order[s] = i
    g.x[s] = points[i]


# --------------------------------------------------------------------------------------------------
# queries (tests and benchmarks; the solvers' lists are in kernels/sph.py)
# --------------------------------------------------------------------------------------------------
@wp.kernel
def grid_count(g: CellGrid, queries: wp.array(dtype=wp.vec3), shifts: wp.array(dtype=wp.vec3),
               counts: wp.array(dtype=wp.int32)):
    """counts[i] = number of (point j, shift s) with |queries[i] + s − x_j| < g.radius (every pair
    seen from both sides: the device build)."""
    i = wp.tid()
    c = int(0)
    for s in range(shifts.shape[0]):
        c += count_around(g, queries[i] + shifts[s])
    counts[i] = c


@wp.func
def count_run_both(g: CellGrid, xs: wp.vec3, t2: float, b: int, e: int, slot_counts: wp.array(dtype=wp.int32)):
    """count_run, adding 1 to slot_counts[k] of every slot found."""
    c = int(0)
    k = b
    while k < e:
        h = wp.where(wp.length_sq(xs - g.x[k]) < t2, 1, 0)  # branch-free (a plain add on the CPU)
        c += h
        wp.atomic_add(slot_counts, k, h)
        k += 1
    return c


@wp.kernel
def grid_count_self_half(g: CellGrid, slot_counts: wp.array(dtype=wp.int32)):
    """The grid's own points as queries, non-periodic, each pair examined once (half shell): the
    columns (ox, oy) after (0, 0) in (ox, oy) order, and in the own column the slots after this one
    (the buckets above it, wrapped like the table); a pair found adds 1 to both slots' counts
    (slot_counts zeroed before; each point also counts itself)."""
    t = wp.tid()
    xs = g.x[t]
    u = scaled(g, xs)
    c3 = cell_coords(g, u)
    b3 = bucket_coords(g, c3)
    ru = reach_cells(g, u)
    r = column_runs(g, u, c3, b3, 0, 0, ru, 1)
    c = 1 + count_run_both(g, xs, g.t2, t + 1, r[1], slot_counts) + count_run_both(g, xs, g.t2, r[2], r[3], slot_counts)
    for oy in range(1, g.k + 1):
        r = column_runs(g, u, c3, b3, 0, oy, ru, 0)
        c += count_run_both(g, xs, g.t2, r[0], r[1], slot_counts) + count_run_both(g, xs, g.t2, r[2], r[3], slot_counts)
    for ox in range(1, g.k + 1):
        for oy in range(-g.k, g.k + 1):
            r = column_runs(g, u, c3, b3, ox, oy, ru, 0)
            c += count_run_both(g, xs, g.t2, r[0], r[1], slot_counts) + count_run_both(g, xs, g.t2, r[2], r[3], slot_counts)
    wp.atomic_add(slot_counts, t, c)


@wp.kernel
def grid_unsort_counts(g: CellGrid, slot_counts: wp.array(dtype=wp.int32), counts: wp.array(dtype=wp.int32)):
    """counts[order[s]] = slot_counts[s]."""
    s = wp.tid()
    counts[g.order[s]] = slot_counts[s]


@wp.kernel
def grid_list(g: CellGrid, queries: wp.array(dtype=wp.vec3), shifts: wp.array(dtype=wp.vec3),
              offsets: wp.array(dtype=wp.int32), ids: wp.array(dtype=wp.int32)):
    """ids[offsets[i]:…] = the point indices counted by :func:`grid_count`, in slot order."""
    i = wp.tid()
    c = offsets[i]
    for s in range(shifts.shape[0]):
        xs = queries[i] + shifts[s]
        u = scaled(g, xs)
        c3 = cell_coords(g, u)
        b3 = bucket_coords(g, c3)
        ru = reach_cells(g, u)
        for ox in range(-g.k, g.k + 1):
            for oy in range(-g.k, g.k + 1):
                r = column_runs(g, u, c3, b3, ox, oy, ru, 0)
                for k in range(r[0], r[1]):
                    if wp.length_sq(xs - g.x[k]) < g.t2:
                        ids[c] = g.order[k]
                        c += 1
                for k in range(r[2], r[3]):
                    if wp.length_sq(xs - g.x[k]) < g.t2:
                        ids[c] = g.order[k]
                        c += 1


@wp.kernel
def iota(out: wp.array(dtype=wp.int32)):
    i = wp.tid()
    out[i] = i
