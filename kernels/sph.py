"""Warp kernels of the SPH liquid (one Warp module; every kernel is defined before any launch).

Conventions: positions in m, velocities in m/s, densities in kg/m³, pressures in Pa, accelerations
in m/s². ``H`` is the kernel *support radius* (m): W(r) = 0 for r ≥ H. ``kind`` selects the kernel:
0 = cubic spline (Monaghan; in support-radius form W = 8/(πH³)·{6q³−6q²+1, 2(1−q)³}), 1 = Wendland C2
(W = 21/(2πH³)·(1−q)⁴(1+4q)), q = r/H. The fluid terms do not walk a grid:
once per sub-step ``build_neighbor_lists`` (``kernels/neighbor_lists.py``, from the cell-sorted grids of
``kernels/neighbors.py``) writes each fluid particle's fluid and wall neighbours into a
``NeighborList``, and the terms loop over those lists. The wall volumes, the wall forces and the
probes still walk a ``wp.HashGrid`` (cell width H; it returns whole cells and hash collisions, so
those walks check the distance themselves).

Periodic domains: ``shifts`` (k,) vec3 are the image offsets to try for every query point (just
(0,0,0) for a non-periodic domain; the 3ᵈ combinations of 0, ±L along the d periodic axes otherwise).
A neighbour j of i under shift s has the separation x_i + s − x_j.

Boundary particles (Akinci et al. 2012) carry ψ_b = ρ0·V_b, V_b = 1/Σ_k W_bk over boundary neighbours.
"""

import warp as wp

from .neighbor_lists import (  # noqa: F401  (the lists' kernels, re-exported for the solvers)
    NeighborList, build_neighbor_lists, build_neighbor_lists_half, build_neighbor_lists_tiled, finish_half_lists,
    fluid_neighbor, lists_stale, max_displacement, separation, wall_neighbor,
)

PI = wp.constant(3.14159265358979)


# --------------------------------------------------------------------------------------------------
# smoothing kernels
# --------------------------------------------------------------------------------------------------
@wp.func
def kernel_w(r: float, H: float, kind: int):
    """Kernel value W(r) (1/m³) for support radius H (m)."""
    q = r / H
    if q >= 1.0:
        return 0.0
    if kind == 1:
        a = 1.0 - q
        return 21.0 / (2.0 * PI * H * H * H) * a * a * a * a * (1.0 + 4.0 * q)
    k = 8.0 / (PI * H * H * H)
    if q <= 0.5:
        return k * (6.0 * q * q * q - 6.0 * q * q + 1.0)
    b = 1.0 - q
    return k * 2.0 * b * b * b


@wp.func
def kernel_dw(r: float, H: float, kind: int):
    """Radial derivative dW/dr (1/m⁴) for support radius H (m); ≤ 0."""
    q = r / H
    if q >= 1.0:
        return 0.0
    if kind == 1:
        a = 1.0 - q
        return 21.0 / (2.0 * PI * H * H * H) * (-20.0 * q * a * a * a) / H
    k = 8.0 / (PI * H * H * H)
    if q <= 0.5:
        return k * (18.0 * q * q - 12.0 * q) / H
    b = 1.0 - q
    return k * (-6.0 * b * b) / H


@wp.func
def kernel_grad(d: wp.vec3, r: float, H: float, kind: int):
    """∇_i W(|d|) with d = x_i − x_j, r = |d| (1/m⁴)."""
    if r < 1.0e-12 * H:
        return wp.vec3(0.0)
    return d * (kernel_dw(r, H, kind) / r)


# --------------------------------------------------------------------------------------------------
# neighbour search (tests and benchmarks)
# --------------------------------------------------------------------------------------------------
@wp.kernel
def count_neighbors(
    grid: wp.uint64,
    points: wp.array(dtype=wp.vec3),
    queries: wp.array(dtype=wp.vec3),
    radius: float,
    shifts: wp.array(dtype=wp.vec3),
    counts: wp.array(dtype=wp.int32),
):
    """counts[i] = number of (point j, shift s) with |queries[i] + s − points[j]| < radius."""
    i = wp.tid()
    xi = queries[i]
    c = int(0)
    for s in range(shifts.shape[0]):
        xs = xi + shifts[s]
        q = wp.hash_grid_query(grid, xs, radius)
        j = int(0)
        while wp.hash_grid_query_next(q, j):
            if wp.length(xs - points[j]) < radius:
                c += 1
    counts[i] = c


@wp.kernel
def list_neighbors(
    grid: wp.uint64,
    points: wp.array(dtype=wp.vec3),
    queries: wp.array(dtype=wp.vec3),
    radius: float,
    shifts: wp.array(dtype=wp.vec3),
    offsets: wp.array(dtype=wp.int32),
    ids: wp.array(dtype=wp.int32),
):
    """Fill ids[offsets[i]:offsets[i+1]] with the neighbour indices counted by count_neighbors."""
    i = wp.tid()
    xi = queries[i]
    c = offsets[i]
    for s in range(shifts.shape[0]):
        xs = xi + shifts[s]
        q = wp.hash_grid_query(grid, xs, radius)
        j = int(0)
        while wp.hash_grid_query_next(q, j):
            if wp.length(xs - points[j]) < radius:
                ids[c] = j
                c += 1


# --------------------------------------------------------------------------------------------------
# boundary particles bound to a triangle mesh
# --------------------------------------------------------------------------------------------------
@wp.kernel
def interpolate_points(
    p_begin: wp.array(dtype=wp.vec3),
    p_end: wp.array(dtype=wp.vec3),
    step: wp.array(dtype=wp.int32),
    substeps: wp.array(dtype=wp.int32),
    inv_duration: wp.array(dtype=float),
    points: wp.array(dtype=wp.vec3),
    velocities: wp.array(dtype=wp.vec3),
):
    """Mesh vertices (m) at the end of sub-step step[0] of substeps[0], i.e. at time fraction
    s = (step + 1) / substeps of a linear move p_begin → p_end lasting 1/inv_duration[0] s, and their
    velocity (m/s). step[0] = −1 gives the start (s = 0). The counts live on the device so that one
    captured CUDA graph serves every sub-step and every sub-step count."""
    i = wp.tid()
    s = float(step[0] + 1) / float(substeps[0])
    a = p_begin[i]
    b = p_end[i]
    points[i] = a + (b - a) * s
    velocities[i] = (b - a) * inv_duration[0]


@wp.kernel
def next_substep(step: wp.array(dtype=wp.int32)):
    """Advance the device-side sub-step counter by one (launched with dim 1)."""
    step[0] = step[0] + 1


@wp.kernel
def boundary_from_mesh(
    mesh_points: wp.array(dtype=wp.vec3),
    mesh_velocities: wp.array(dtype=wp.vec3),
    faces: wp.array(dtype=wp.int32),
    bface: wp.array(dtype=wp.int32),
    bbary: wp.array(dtype=wp.vec3),
    offset: int,
    xb: wp.array(dtype=wp.vec3),
    vb: wp.array(dtype=wp.vec3),
):
    """Boundary particle b (global index offset + b) at barycentric bbary[b] of face bface[b]."""
    b = wp.tid()
    f = bface[b]
    w = bbary[b]
    i0 = faces[3 * f]
    i1 = faces[3 * f + 1]
    i2 = faces[3 * f + 2]
    xb[offset + b] = w[0] * mesh_points[i0] + w[1] * mesh_points[i1] + w[2] * mesh_points[i2]
    vb[offset + b] = w[0] * mesh_velocities[i0] + w[1] * mesh_velocities[i1] + w[2] * mesh_velocities[i2]


@wp.kernel
def mark_walls_near_fluid(
    bgrid: wp.uint64,
    xb: wp.array(dtype=wp.vec3),
    x: wp.array(dtype=wp.vec3),
    reach: float,
    shifts: wp.array(dtype=wp.vec3),
    near_fluid: wp.array(dtype=wp.int32),
):
    """near_fluid[b] = 1 for every boundary particle b within ``reach`` (m) of fluid particle i (one
    thread per fluid particle: the liquid is usually far smaller than its walls)."""
    i = wp.tid()
    for s in range(shifts.shape[0]):
        xs = x[i] + shifts[s]
        q = wp.hash_grid_query(bgrid, xs, reach)
        b = int(0)
        while wp.hash_grid_query_next(q, b):
            if wp.length(xs - xb[b]) < reach:
                near_fluid[b] = 1


@wp.kernel
def boundary_psi(
    bgrid: wp.uint64,
    xb: wp.array(dtype=wp.vec3),
    rho0: float,
    H: float,
    kind: int,
    shifts: wp.array(dtype=wp.vec3),
    near_fluid: wp.array(dtype=wp.int32),
    only_near_fluid: int,
    psi: wp.array(dtype=float),
):
    """ψ_b = rho0 / Σ_k W(x_b − x_k) over boundary particles k (kg); Akinci et al. 2012 eq. 4 (the caller
    passes γ·ρ0, see warpskin.sph.params.wall_density_scale).

    only_near_fluid = 1 updates only the boundary particles flagged in ``near_fluid`` (by
    :func:`mark_walls_near_fluid`): the others' ψ is read by nothing — every use (density, the wall
    pressure and viscous terms, the wall forces) sums over pairs nearer than H — and stays as it was
    until liquid comes near."""
    b = wp.hash_grid_point_id(bgrid, wp.tid())  # threads in grid-cell order
    if only_near_fluid != 0:
        if near_fluid[b] == 0:
            return
    xi = xb[b]
    w = float(0.0)
    for s in range(shifts.shape[0]):
        xs = xi + shifts[s]
        q = wp.hash_grid_query(bgrid, xs, H)
        k = int(0)
        while wp.hash_grid_query_next(q, k):
            w += kernel_w(wp.length(xs - xb[k]), H, kind)
    psi[b] = rho0 / w


# --------------------------------------------------------------------------------------------------
# fluid terms
# --------------------------------------------------------------------------------------------------
@wp.kernel
def fluid_density(
    nl: NeighborList,
    x: wp.array(dtype=wp.vec3),
    mass: float,
    xb: wp.array(dtype=wp.vec3),
    psi: wp.array(dtype=float),
    H: float,
    kind: int,
    rho: wp.array(dtype=float),
):
    """ρ_i = m W(0) + Σ_j m W_ij + Σ_b ψ_b W_ib (kg/m³) over the neighbour lists."""
    t = wp.tid()
    i = nl.order[t]
    xi = x[i]
    r_ = mass * kernel_w(0.0, H, kind)
    for k in range(nl.fluid_count[t]):
        j = fluid_neighbor(nl, t, k)
        r_ += mass * kernel_w(wp.length(separation(xi, x[j], nl.period)), H, kind)
    for k in range(nl.wall_count[t]):
        b = wall_neighbor(nl, t, k)
        r_ += psi[b] * kernel_w(wp.length(separation(xi, xb[b], nl.period)), H, kind)
    rho[i] = r_


@wp.kernel
def tait_pressure(
    rho: wp.array(dtype=float),
    rho0: float,
    stiffness: float,
    gamma: float,
    clamp_negative: int,
    p: wp.array(dtype=float),
):
    """Tait equation p = B((ρ/ρ0)^γ − 1) (Pa), B = ``stiffness`` = c0²ρ0/γ; p ≥ 0 if clamp_negative."""
    i = wp.tid()
    pi = stiffness * (wp.pow(rho[i] / rho0, gamma) - 1.0)
    if clamp_negative != 0:
        pi = wp.max(pi, 0.0)
    p[i] = pi


@wp.func
def pressure_pair(mass: float, di: float, dj: float, d: wp.vec3, r: float, H: float, kind: int):
    """Pressure acceleration on i from fluid neighbour j: −m (p_i/ρ_i² + p_j/ρ_j²) ∇W_ij (m/s²)."""
    return -mass * (di + dj) * kernel_grad(d, r, H, kind)


@wp.func
def pressure_wall(psi_b: float, dib: float, d: wp.vec3, r: float, H: float, kind: int):
    """Pressure acceleration on i from boundary particle b: −ψ_b κ (p_i/ρ_i²) ∇W_ib (Akinci et al. 2012)."""
    return -psi_b * dib * kernel_grad(d, r, H, kind)


@wp.func
def viscous_pair(c_mass: float, ri: float, rj: float, eta2: float, d: wp.vec3, r: float, vij: wp.vec3, H: float,
                 kind: int):
    """Morris viscous acceleration on i from j, c_mass = m (μ_i + μ_j) (or ψ_b (μ + μ_w), rj = ρ0 for a wall)."""
    return c_mass * wp.dot(d, kernel_grad(d, r, H, kind)) / (ri * rj * (r * r + eta2)) * vij


@wp.kernel
def viscosity_accel(
    nl: NeighborList,
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    mass: float,
    mu: float,
    xb: wp.array(dtype=wp.vec3),
    vb: wp.array(dtype=wp.vec3),
    psi: wp.array(dtype=float),
    mu_wall: float,
    rho0: float,
    H: float,
    kind: int,
    a: wp.array(dtype=wp.vec3),
):
    """Morris et al. 1997 laminar viscosity, added to a (m/s²):

    a_i += Σ_j m (μ+μ)(x_ij·∇W_ij) v_ij / (ρ_i ρ_j (r² + 0.01h²)) + Σ_b ψ_b (μ+μ_w)(x_ib·∇W_ib) v_ib / (ρ_i ρ0 (r² + 0.01h²)),

    μ the dynamic viscosity (Pa·s), h = H/2, v_b the wall velocity; μ_w = 0 gives a free-slip wall."""
    t = wp.tid()
    i = nl.order[t]
    xi = x[i]
    vi = v[i]
    ri = rho[i]
    eta2 = 0.01 * 0.25 * H * H
    acc = wp.vec3(0.0)
    for k in range(nl.fluid_count[t]):
        j = fluid_neighbor(nl, t, k)
        d = separation(xi, x[j], nl.period)
        r = wp.length(d)
        acc += viscous_pair(mass * (mu + mu), ri, rho[j], eta2, d, r, vi - v[j], H, kind)
    if mu_wall > 0.0:
        for k in range(nl.wall_count[t]):
            b = wall_neighbor(nl, t, k)
            d = separation(xi, xb[b], nl.period)
            r = wp.length(d)
            acc += viscous_pair(psi[b] * (mu + mu_wall), ri, rho0, eta2, d, r, vi - vb[b], H, kind)
    a[i] = a[i] + acc


@wp.kernel
def pressure_viscosity_accel(
    nl: NeighborList,
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    p: wp.array(dtype=float),
    mass: float,
    mu: float,
    xb: wp.array(dtype=wp.vec3),
    vb: wp.array(dtype=wp.vec3),
    psi: wp.array(dtype=float),
    kappa: float,
    mu_wall: float,
    rho0: float,
    H: float,
    kind: int,
    a: wp.array(dtype=wp.vec3),
):
    """Pressure and viscous accelerations in one pass over the neighbours; overwrites a (m/s²):

    a_i = −Σ_j m (p_i/ρ_i² + p_j/ρ_j²) ∇W_ij − κ Σ_b ψ_b (p_i/ρ_i²) ∇W_ib + (the Morris terms of
    :func:`viscosity_accel`, bit for bit). The boundary pressure term is Akinci et al. 2012's (the
    wall takes the fluid particle's own pressure). μ = 0 and μ_wall = 0 skip the viscous terms."""
    t = wp.tid()
    i = nl.order[t]
    xi = x[i]
    vi = v[i]
    ri = rho[i]
    di = p[i] / (ri * ri)
    dib = kappa * di
    eta2 = 0.01 * 0.25 * H * H
    acc_p = wp.vec3(0.0)
    acc_v = wp.vec3(0.0)
    for k in range(nl.fluid_count[t]):
        j = fluid_neighbor(nl, t, k)
        d = separation(xi, x[j], nl.period)
        r = wp.length(d)
        rj = rho[j]
        acc_p += pressure_pair(mass, di, p[j] / (rj * rj), d, r, H, kind)
        if mu > 0.0:
            acc_v += viscous_pair(mass * (mu + mu), ri, rj, eta2, d, r, vi - v[j], H, kind)
    for k in range(nl.wall_count[t]):
        b = wall_neighbor(nl, t, k)
        d = separation(xi, xb[b], nl.period)
        r = wp.length(d)
        acc_p += pressure_wall(psi[b], dib, d, r, H, kind)
        if mu_wall > 0.0:
            acc_v += viscous_pair(psi[b] * (mu + mu_wall), ri, rho0, eta2, d, r, vi - vb[b], H, kind)
    a[i] = acc_p + acc_v


@wp.kernel
def xsph_velocity(
    nl: NeighborList,
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    mass: float,
    eps: float,
    H: float,
    kind: int,
    v_adv: wp.array(dtype=wp.vec3),
):
    """XSPH (Monaghan 1989) advection velocity v̂_i = v_i + ε Σ_j 2m/(ρ_i+ρ_j) (v_j − v_i) W_ij (m/s)."""
    t = wp.tid()
    i = nl.order[t]
    xi = x[i]
    vi = v[i]
    dv = wp.vec3(0.0)
    for k in range(nl.fluid_count[t]):
        j = fluid_neighbor(nl, t, k)
        r = wp.length(separation(xi, x[j], nl.period))
        dv += (2.0 * mass / (rho[i] + rho[j]) * kernel_w(r, H, kind)) * (v[j] - vi)
    v_adv[i] = vi + eps * dv


@wp.kernel
def integrate_velocity(
    v: wp.array(dtype=wp.vec3),
    a: wp.array(dtype=wp.vec3),
    gravity: wp.vec3,
    damping: float,
    dt: wp.array(dtype=float),
):
    """v ← (v + dt (a + g)) / (1 + ζ dt) (symplectic Euler, first half; ζ (1/s) an optional
    implicit velocity damping used only to settle an initial state, 0 for physical runs)."""
    i = wp.tid()
    h = dt[0]
    v[i] = (v[i] + h * (a[i] + gravity)) / (1.0 + damping * h)


@wp.kernel
def probe_pressure(
    fgrid: wp.uint64,
    x: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    p: wp.array(dtype=float),
    mass: float,
    H: float,
    kind: int,
    shifts: wp.array(dtype=wp.vec3),
    probes: wp.array(dtype=wp.vec3),
    out: wp.array(dtype=float),
):
    """Shepard-normalised SPH interpolation of the pressure (Pa) at probe points (m):
    p(y) = Σ_j (m/ρ_j) p_j W(y − x_j) / Σ_j (m/ρ_j) W(y − x_j); 0 where no particle is within H."""
    k = wp.tid()
    y = probes[k]
    num = float(0.0)
    den = float(0.0)
    for s in range(shifts.shape[0]):
        ys = y + shifts[s]
        q = wp.hash_grid_query(fgrid, ys, H)
        j = int(0)
        while wp.hash_grid_query_next(q, j):
            w = mass / rho[j] * kernel_w(wp.length(ys - x[j]), H, kind)
            num += w * p[j]
            den += w
    r = float(0.0)
    if den > 0.0:
        r = num / den
    out[k] = r


@wp.kernel
def integrate_position(
    x: wp.array(dtype=wp.vec3),
    v_adv: wp.array(dtype=wp.vec3),
    dt: wp.array(dtype=float),
    lo: wp.vec3,
    period: wp.vec3,
):
    """x ← x + dt v̂, then wrapped into [lo, lo + L) on the axes with period L > 0 (m)."""
    i = wp.tid()
    y = x[i] + dt[0] * v_adv[i]
    for k in range(3):
        if period[k] > 0.0:
            t = (y[k] - lo[k]) / period[k]
            y[k] = y[k] - wp.floor(t) * period[k]
    x[i] = y


@wp.kernel
def mesh_guard(
    mesh: wp.uint64,
    keep_inside: int,
    margin: float,
    max_dist: float,
    no_slip: int,
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    hits: wp.array(dtype=wp.int32),
):
    """Position-level guard: a particle on the wrong side of the wall, or nearer than ``margin`` (m),
    is put back to ``margin`` on the fluid side of the closest point and given the wall velocity
    (no_slip) or loses its velocity component into the wall relative to the wall (slip).

    keep_inside = 1: the fluid belongs inside the mesh (a container); 0: outside (an obstacle).
    Only particles within ``max_dist`` (m) of the wall are looked at; the side comes from the
    angle-weighted pseudo-normal at the closest point (exact for a closed, consistently oriented
    mesh, edges and corners included, and local: it costs one closest-point query, where the
    winding number visits the whole mesh — 1.6 of the 2.7 ms of a bolus sub-step on an H100).
    The leak counter keeps the winding number. hits[0] counts the corrected particles."""
    i = wp.tid()
    xi = x[i]
    q = wp.mesh_query_point_sign_normal(mesh, xi, max_dist)
    if q.result:
        cp = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        n = wp.mesh_eval_face_normal(mesh, q.face)  # outward for an outward-oriented mesh
        side = 1.0
        if keep_inside == 0:
            side = -1.0
            n = -n
        dist = wp.length(xi - cp)
        sd = dist  # signed distance, > 0 on the wrong side of the wall
        if q.sign < 0.0:
            sd = -dist
        sd = sd * side
        if sd > -margin:
            x[i] = cp - n * margin
            vw = wp.mesh_eval_velocity(mesh, q.face, q.u, q.v)
            vi = v[i]
            if no_slip != 0:
                v[i] = vw
            else:
                vn = wp.dot(vi - vw, n)
                if vn > 0.0:
                    v[i] = vi - vn * n
            wp.atomic_add(hits, 0, 1)


@wp.kernel
def count_outside(
    mesh: wp.uint64,
    keep_inside: int,
    max_dist: float,
    x: wp.array(dtype=wp.vec3),
    outside: wp.array(dtype=wp.int32),
    count: wp.array(dtype=wp.int32),
):
    """Leak test: outside[i] = 1 if particle i is on the wrong side of the closed mesh; count[0] sums them."""
    i = wp.tid()
    q = wp.mesh_query_point_sign_winding_number(mesh, x[i], max_dist)
    bad = int(0)
    if q.result:
        if keep_inside != 0 and q.sign >= 0.0:
            bad = 1
        if keep_inside == 0 and q.sign < 0.0:
            bad = 1
    elif keep_inside != 0:
        bad = 1
    outside[i] = bad
    if bad != 0:
        wp.atomic_add(count, 0, 1)


@wp.kernel
def recapture_particles(
    mesh: wp.uint64,
    keep_inside: int,
    margin: float,
    outside: wp.array(dtype=wp.int32),
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
):
    """Particles flagged in ``outside`` (by :func:`count_outside`) go to ``margin`` (m) on the fluid
    side of their closest mesh point, with the wall's velocity there."""
    i = wp.tid()
    if outside[i] == 0:
        return
    q = wp.mesh_query_point_no_sign(mesh, x[i], 1.0e6)
    if q.result:
        cp = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        n = wp.mesh_eval_face_normal(mesh, q.face)
        if keep_inside == 0:
            n = -n
        x[i] = cp - n * margin
        v[i] = wp.mesh_eval_velocity(mesh, q.face, q.u, q.v)


@wp.kernel
def signed_distance(mesh: wp.uint64, x: wp.array(dtype=wp.vec3), max_dist: float, out: wp.array(dtype=float)):
    """out[i] = signed distance (m) of x[i] to the closed mesh, < 0 inside; +max_dist if none is nearer."""
    i = wp.tid()
    q = wp.mesh_query_point_sign_winding_number(mesh, x[i], max_dist)
    d = max_dist
    if q.result:
        d = wp.length(x[i] - wp.mesh_eval_position(mesh, q.face, q.u, q.v))
        if q.sign < 0.0:
            d = -d
    out[i] = d


@wp.kernel
def max_speed(v: wp.array(dtype=wp.vec3), out: wp.array(dtype=float)):
    """out[0] = max(out[0], |v_i|) (m/s)."""
    i = wp.tid()
    wp.atomic_max(out, 0, wp.length(v[i]))


@wp.kernel
def find_nonfinite(x: wp.array(dtype=wp.vec3), v: wp.array(dtype=wp.vec3), first: wp.array(dtype=wp.int32)):
    """first[0] = smallest index whose position or velocity is not finite (initialise to n)."""
    i = wp.tid()
    xi = x[i]
    vi = v[i]
    s = xi[0] + xi[1] + xi[2] + vi[0] + vi[1] + vi[2]
    if not wp.isfinite(s):
        wp.atomic_min(first, 0, i)


# --------------------------------------------------------------------------------------------------
# two-way coupling: fluid forces on the wall
# --------------------------------------------------------------------------------------------------
@wp.kernel
def wall_forces(
    bgrid: wp.uint64,
    xb: wp.array(dtype=wp.vec3),
    vb: wp.array(dtype=wp.vec3),
    psi: wp.array(dtype=float),
    x: wp.array(dtype=wp.vec3),
    v: wp.array(dtype=wp.vec3),
    rho: wp.array(dtype=float),
    p: wp.array(dtype=float),
    fgrid: wp.uint64,
    mass: float,
    mu: float,
    mu_wall: float,
    rho0: float,
    kappa: float,
    H: float,
    kind: int,
    shifts: wp.array(dtype=wp.vec3),
    fb: wp.array(dtype=wp.vec3),
):
    """Force (N) of the fluid on boundary particle b: minus the sum of the boundary pressure and
    viscous forces that b exerts on its fluid neighbours (the same pair terms as pressure_viscosity_accel and
    viscosity_accel), so that fluid + wall momentum is conserved."""
    b = wp.tid()
    xbb = xb[b]
    eta2 = 0.01 * 0.25 * H * H
    f = wp.vec3(0.0)
    for s in range(shifts.shape[0]):
        xs = xbb - shifts[s]
        q = wp.hash_grid_query(fgrid, xs, H)
        i = int(0)
        while wp.hash_grid_query_next(q, i):
            d = x[i] - xs  # x_i − x_b
            r = wp.length(d)
            if r < H:
                g = kernel_grad(d, r, H, kind)
                pi = p[i]
                ri = rho[i]
                # force on fluid particle i from b (pressure), times −1
                f += mass * psi[b] * kappa * pi / (ri * ri) * g
                if mu_wall > 0.0:
                    c = psi[b] * (mu + mu_wall) * wp.dot(d, g) / (ri * rho0 * (r * r + eta2))
                    f -= mass * c * (v[i] - vb[b])
    fb[b] = f


@wp.kernel
def scatter_to_vertices(
    faces: wp.array(dtype=wp.int32),
    bface: wp.array(dtype=wp.int32),
    bbary: wp.array(dtype=wp.vec3),
    fb: wp.array(dtype=wp.vec3),
    offset: int,
    fv: wp.array(dtype=wp.vec3),
):
    """Vertex forces fv (N) += barycentric shares of the boundary particle forces fb[offset + b]."""
    b = wp.tid()
    f = bface[b]
    w = bbary[b]
    fk = fb[offset + b]
    wp.atomic_add(fv, faces[3 * f], w[0] * fk)
    wp.atomic_add(fv, faces[3 * f + 1], w[1] * fk)
    wp.atomic_add(fv, faces[3 * f + 2], w[2] * fk)
