"""Warp kernels of the SPH liquid's fluid terms (density, Tait pressure, pressure and viscous
accelerations, XSPH, integration, probes); the smoothing kernels, lists, walls and guard live in
``smoothing.py``, ``neighbor_lists.py``, ``sph_walls.py`` and ``sph_guard.py`` and are re-exported here.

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

from .smoothing import PI, kernel_dw, kernel_grad, kernel_w  # noqa: F401
from .neighbor_lists import (  # noqa: F401  (the lists' kernels, re-exported for the solvers)
    NeighborList, build_neighbor_lists, build_neighbor_lists_half, build_neighbor_lists_tiled, finish_half_lists,
    fluid_neighbor, lists_stale, max_displacement, separation, wall_neighbor,
)
from .sph_guard import count_outside, mesh_guard, recapture_particles, signed_distance  # noqa: F401
from .sph_walls import (  # noqa: F401
    boundary_from_mesh, boundary_psi, interpolate_points, mark_walls_near_fluid, next_substep, scatter_to_vertices,
    wall_forces,
)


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
    k = int(0)
    while k < nl.fluid_count[t]:  # (compiles tighter than range())
        j = fluid_neighbor(nl, t, k)
        r_ += mass * kernel_w(wp.length(separation(xi, x[j], nl.period)), H, kind)
        k += 1
    k = int(0)
    while k < nl.wall_count[t]:
        b = wall_neighbor(nl, t, k)
        r_ += psi[b] * kernel_w(wp.length(separation(xi, xb[b], nl.period)), H, kind)
        k += 1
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
    k = int(0)
    while k < nl.fluid_count[t]:
        j = fluid_neighbor(nl, t, k)
        d = separation(xi, x[j], nl.period)
        r = wp.length(d)
        acc += viscous_pair(mass * (mu + mu), ri, rho[j], eta2, d, r, vi - v[j], H, kind)
        k += 1
    if mu_wall > 0.0:
        k = int(0)
        while k < nl.wall_count[t]:
            b = wall_neighbor(nl, t, k)
            d = separation(xi, xb[b], nl.period)
            r = wp.length(d)
            acc += viscous_pair(psi[b] * (mu + mu_wall), ri, rho0, eta2, d, r, vi - vb[b], H, kind)
            k += 1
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
    k = int(0)
    while k < nl.fluid_count[t]:
        j = fluid_neighbor(nl, t, k)
        d = separation(xi, x[j], nl.period)
        r = wp.length(d)
        rj = rho[j]
        acc_p += pressure_pair(mass, di, p[j] / (rj * rj), d, r, H, kind)
        if mu > 0.0:
            acc_v += viscous_pair(mass * (mu + mu), ri, rj, eta2, d, r, vi - v[j], H, kind)
        k += 1
    k = int(0)
    while k < nl.wall_count[t]:
        b = wall_neighbor(nl, t, k)
        d = separation(xi, xb[b], nl.period)
        r = wp.length(d)
        acc_p += pressure_wall(psi[b], dib, d, r, H, kind)
        if mu_wall > 0.0:
            acc_v += viscous_pair(psi[b] * (mu + mu_wall), ri, rho0, eta2, d, r, vi - vb[b], H, kind)
        k += 1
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
    k = int(0)
    while k < nl.fluid_count[t]:
        j = fluid_neighbor(nl, t, k)
        r = wp.length(separation(xi, x[j], nl.period))
        dv += (2.0 * mass / (rho[i] + rho[j]) * kernel_w(r, H, kind)) * (v[j] - vi)
        k += 1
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
