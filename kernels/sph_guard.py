"""Warp kernels of the SPH position guard: particles kept on the liquid's side of a closed wall
mesh (closest point and its pseudo-normal; no-slip or free-slip), the leak counter (winding
number), recapture of escaped particles and signed distances. Positions in m, velocities in m/s."""

import warp as wp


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
