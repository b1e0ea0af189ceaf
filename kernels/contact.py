"""Contact detection kernels: vertex–face penetration against closed triangle meshes (Warp BVH)."""

import warp as wp


@wp.kernel
def vertex_face_contacts(
    mesh: wp.uint64,
    points: wp.array(dtype=wp.vec3),
    margin: float,
    capacity: int,
    count: wp.array(dtype=wp.int32),
    vertex: wp.array(dtype=wp.int32),
    face: wp.array(dtype=wp.int32),
    bary: wp.array(dtype=wp.vec3),
    normal: wp.array(dtype=wp.vec3),
    gap: wp.array(dtype=float),
):
    """Record vertices closer than ``margin`` (m) to, or inside, a closed outward-wound mesh.

    For each such vertex: the closest face, the barycentric weights of its three vertices, the face's
    outward unit normal and the signed gap (m, negative when penetrating). Contacts beyond
    ``capacity`` are counted but not stored.
    """
    i = wp.tid()
    p = points[i]
    # the closest face within the margin (a BVH search pruned to the margin: cheap) and, only if there
    # is one, the point's side by the winding number
    q = wp.mesh_query_point_sign_winding_number(mesh, p, margin)
    if not q.result:
        # farther than the margin from the surface: a contact only if inside. Three rays' crossing
        # parities vote (cheap); a point they call inside is confirmed by the winding number over the
        # whole mesh (the unbounded query, as for every point before this pruning)
        votes = int(0)
        if wp.mesh_query_ray_count_intersections(mesh, p, wp.vec3(0.5773503, 0.5773503, 0.5773503)) % 2 == 1:
            votes += 1
        if wp.mesh_query_ray_count_intersections(mesh, p, wp.vec3(-0.7071068, 0.3826834, -0.5946035)) % 2 == 1:
            votes += 1
        if wp.mesh_query_ray_count_intersections(mesh, p, wp.vec3(0.2672612, -0.8017837, 0.5345225)) % 2 == 1:
            votes += 1
        if votes >= 2:
            q = wp.mesh_query_point_sign_winding_number(mesh, p, margin + 1.0e3)
    if q.result:
        c = wp.mesh_eval_position(mesh, q.face, q.u, q.v)
        d = wp.length(p - c)
        g = d
        if q.sign < 0.0:
            g = -d
        if g < margin:
            k = wp.atomic_add(count, 0, 1)
            if k < capacity:
                vertex[k] = i
                face[k] = q.face
                bary[k] = wp.vec3(q.u, q.v, 1.0 - q.u - q.v)
                normal[k] = wp.mesh_eval_face_normal(mesh, q.face)
                gap[k] = g


@wp.kernel
def pgs_solve(
    D: wp.array2d(dtype=wp.float64),
    w0: wp.array(dtype=wp.float64),
    normal_of: wp.array(dtype=wp.int32),
    mu: wp.float64,
    iterations: int,
    tol: wp.float64,
    lam: wp.array(dtype=wp.float64),
    sweeps: wp.array(dtype=wp.int32),
):
    """Projected Gauss–Seidel for the contact complementarity problem, in one thread.

    Rows with ``normal_of[i] < 0`` are normal contacts: 0 ≤ λ_i ⊥ (D λ + w0)_i ≥ 0. The others are
    friction rows of the normal row ``normal_of[i]``: |λ_i| ≤ μ λ_n, with (D λ + w0)_i = 0 inside the
    bound (sticking) — Coulomb's law with a pyramidal cone. D (n, n) is the Schur complement
    (symmetric positive semi-definite, maybe singular: a tiny diagonal floor keeps each update
    defined). λ holds the warm start on entry. Stops when no λ changes by more than ``tol`` relative
    to max |λ|; ``sweeps[0]`` receives the number of sweeps made.
    """
    n = w0.shape[0]
    dmax = wp.float64(0.0)
    for i in range(n):
        dmax = wp.max(dmax, wp.abs(D[i, i]))
    floor = wp.max(dmax * wp.float64(1.0e-12), wp.float64(1.0e-300))
    done = int(0)
    for it in range(iterations):
        if done == 0:
            change = wp.float64(0.0)
            lmax = wp.float64(0.0)
            for i in range(n):
                wi = w0[i]
                for j in range(n):
                    wi = wi + D[i, j] * lam[j]
                new = lam[i] - wi / wp.max(D[i, i], floor)
                k = normal_of[i]
                if k < 0:
                    new = wp.max(wp.float64(0.0), new)
                else:
                    bound = mu * lam[k]
                    new = wp.clamp(new, -bound, bound)
                change = wp.max(change, wp.abs(new - lam[i]))
                lam[i] = new
                lmax = wp.max(lmax, wp.abs(new))
            sweeps[0] = it + 1
            if change <= tol * wp.max(wp.float64(1.0), lmax):
                done = 1
