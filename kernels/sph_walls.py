"""Warp kernels of the SPH walls: Akinci et al. 2012 boundary particles bound to a triangle mesh
(positions, velocities, volumes ψ_b = γρ0 / Σ_k W_bk) and the two-way coupling's fluid forces on
the wall particles, scattered to the mesh vertices. Units as in ``kernels/sph.py``."""

import warp as wp

from .smoothing import kernel_grad, kernel_w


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
