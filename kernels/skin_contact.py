"""Skin self-contact detection: vertices of a skin near non-adjacent triangles of the same skin."""

import warp as wp


@wp.func
def _closest_bary(p: wp.vec3, a: wp.vec3, b: wp.vec3, c: wp.vec3):
    """Barycentric weights (of a, b, c) of the point of triangle abc nearest p (Ericson, RTCD 5.1.5)."""
    ab = b - a
    ac = c - a
    ap = p - a
    d1 = wp.dot(ab, ap)
    d2 = wp.dot(ac, ap)
    if d1 <= 0.0 and d2 <= 0.0:
        return wp.vec3(1.0, 0.0, 0.0)
    bp = p - b
    d3 = wp.dot(ab, bp)
    d4 = wp.dot(ac, bp)
    if d3 >= 0.0 and d4 <= d3:
        return wp.vec3(0.0, 1.0, 0.0)
    vc = d1 * d4 - d3 * d2
    if vc <= 0.0 and d1 >= 0.0 and d3 <= 0.0:
        v = d1 / (d1 - d3)
        return wp.vec3(1.0 - v, v, 0.0)
    cp = p - c
    d5 = wp.dot(ab, cp)
    d6 = wp.dot(ac, cp)
    if d6 >= 0.0 and d5 <= d6:
        return wp.vec3(0.0, 0.0, 1.0)
    vb = d5 * d2 - d1 * d6
    if vb <= 0.0 and d2 >= 0.0 and d6 <= 0.0:
        w = d2 / (d2 - d6)
        return wp.vec3(1.0 - w, 0.0, w)
    va = d3 * d6 - d5 * d4
    if va <= 0.0 and (d4 - d3) >= 0.0 and (d5 - d6) >= 0.0:
        w = (d4 - d3) / ((d4 - d3) + (d5 - d6))
        return wp.vec3(0.0, 1.0 - w, w)
    den = 1.0 / (va + vb + vc)
    v = vb * den
    w = vc * den
    return wp.vec3(1.0 - v - w, v, w)


@wp.func
def _excluded(j: int, excl: wp.array(dtype=wp.int32), lo: int, hi: int):
    """Is vertex j in the sorted slice excl[lo:hi]? (binary search)"""
    a = lo
    b = hi
    while a < b:
        m = (a + b) // 2
        x = excl[m]
        if x == j:
            return True
        if x < j:
            a = m + 1
        else:
            b = m
    return False


@wp.kernel
def skin_self_contacts(
    mesh: wp.uint64,
    points: wp.array(dtype=wp.vec3),
    rest: wp.array(dtype=wp.vec3),
    faces: wp.array(dtype=wp.int32, ndim=2),
    vertex_normals: wp.array(dtype=wp.vec3),
    excl_start: wp.array(dtype=wp.int32),
    excl: wp.array(dtype=wp.int32),
    margin: float,
    side: float,
    max_dot: float,
    rest_behind: float,
    capacity: int,
    count: wp.array(dtype=wp.int32),
    vertex: wp.array(dtype=wp.int32),
    face: wp.array(dtype=wp.int32),
    bary: wp.array(dtype=wp.vec3),
    normal: wp.array(dtype=wp.vec3),
    gap: wp.array(dtype=float),
):
    """For skin vertex i: the nearest triangle within ``margin`` (m) that has none of its vertices in
    i's exclusion list (its neighbourhood on the rest surface, ``excl[excl_start[i]:excl_start[i+1]]``,
    sorted), faces i's part (its normal, turned to the lumen by ``side`` = ±1, makes a dot product
    < ``max_dot`` with i's vertex normal turned the same way) and did not have i behind it at rest
    (a rest point behind the triangle's plane and within ``rest_behind`` m: two walls of a thin
    septum, not a fold). Stores the triangle, the barycentric weights of its nearest point, the unit
    normal toward the lumen side and the signed gap (m, < 0 when i has passed through)."""
    i = wp.tid()
    p = points[i]
    nv = side * vertex_normals[i]
    lo = excl_start[i]
    hi = excl_start[i + 1]
    ext = wp.vec3(margin, margin, margin)
    q = wp.mesh_query_aabb(mesh, p - ext, p + ext)
    f = int(0)
    best = margin
    bf = int(-1)
    bb = wp.vec3(0.0, 0.0, 0.0)
    bn = wp.vec3(0.0, 0.0, 0.0)
    bg = float(0.0)
    while wp.mesh_query_aabb_next(q, f):
        i0 = faces[f, 0]
        i1 = faces[f, 1]
        i2 = faces[f, 2]
        if _excluded(i0, excl, lo, hi) or _excluded(i1, excl, lo, hi) or _excluded(i2, excl, lo, hi):
            continue
        p0 = points[i0]
        p1 = points[i1]
        p2 = points[i2]
        nf = wp.cross(p1 - p0, p2 - p0)
        ln = wp.length(nf)
        if ln <= 0.0:
            continue
        nf = side * nf / ln
        if wp.dot(nf, nv) >= max_dot:
            continue
        w = _closest_bary(p, p0, p1, p2)
        c = w[0] * p0 + w[1] * p1 + w[2] * p2
        d = wp.length(p - c)
        if d >= best:
            continue
        r0 = rest[i0]
        r1 = rest[i1]
        r2 = rest[i2]
        nr = side * wp.cross(r1 - r0, r2 - r0)
        rc = w[0] * r0 + w[1] * r1 + w[2] * r2
        rd = rest[i] - rc
        if wp.dot(rd, nr) < 0.0 and wp.length(rd) < rest_behind:
            continue
        best = d
        bf = f
        bb = w
        bn = nf
        bg = wp.dot(p - c, nf)
    if bf >= 0:
        k = wp.atomic_add(count, 0, 1)
        if k < capacity:
            vertex[k] = i
            face[k] = bf
            bary[k] = bb
            normal[k] = bn
            gap[k] = bg


@wp.func
def _edge_excluded(a0: int, a1: int, j: int, excl_start: wp.array(dtype=wp.int32), excl: wp.array(dtype=wp.int32)):
    """Is vertex j within the rest-surface neighbourhood of vertex a0 or of vertex a1?"""
    return _excluded(j, excl, excl_start[a0], excl_start[a0 + 1]) or _excluded(j, excl, excl_start[a1], excl_start[a1 + 1])


@wp.kernel
def skin_edge_edge_contacts(
    bvh: wp.uint64,
    points: wp.array(dtype=wp.vec3),
    rest: wp.array(dtype=wp.vec3),
    edges: wp.array(dtype=wp.int32, ndim=2),
    edge_normals: wp.array(dtype=wp.vec3),
    rest_edge_normals: wp.array(dtype=wp.vec3),
    excl_start: wp.array(dtype=wp.int32),
    excl: wp.array(dtype=wp.int32),
    margin: float,
    max_dot: float,
    min_sin: float,
    rest_behind: float,
    capacity: int,
    count: wp.array(dtype=wp.int32),
    edge_a: wp.array(dtype=wp.int32),
    edge_b: wp.array(dtype=wp.int32),
):
    """For skin edge i (vertices a0, a1): every edge j > i (b0, b1; found in the BVH of the edges'
    boxes, queried with edge i's box grown by ``margin`` m) whose closest points to edge i lie
    inside both edges (0 < s, t < 1 on the infinite lines: an endpoint case is a vertex–triangle or
    vertex–edge contact) and are closer than ``margin``, that is of another part of the skin (neither
    b0 nor b1 in the rest-surface neighbourhood of a0 or a1, ``excl``), faces edge i (the edges'
    lumen-side normals ``edge_normals`` make a dot product < ``max_dot``), is not near-parallel to it
    (|e_i × e_j| ≥ ``min_sin`` |e_i| |e_j|) and did not have edge i behind it at rest (the pair's
    closest-point vector at rest, within ``rest_behind`` m, against the rest separation normal: two
    walls of a thin septum). Stores the pairs (i, j) (as many as ``capacity``; ``count`` counts them
    all); the geometry is recomputed in float64 on the host."""
    i = wp.tid()
    a0 = edges[i, 0]
    a1 = edges[i, 1]
    pa = points[a0]
    d1 = points[a1] - pa
    na = edge_normals[i]
    ext = wp.vec3(margin, margin, margin)
    q = wp.bvh_query_aabb(bvh, wp.min(pa, pa + d1) - ext, wp.max(pa, pa + d1) + ext)
    j = int(0)
    while wp.bvh_query_next(q, j):
        if j <= i:
            continue
        b0 = edges[j, 0]
        b1 = edges[j, 1]
        if _edge_excluded(a0, a1, b0, excl_start, excl) or _edge_excluded(a0, a1, b1, excl_start, excl):
            continue
        nb = edge_normals[j]
        if wp.dot(na, nb) >= max_dot:
            continue
        pb = points[b0]
        d2 = points[b1] - pb
        cr = wp.cross(d1, d2)
        aa = wp.dot(d1, d1)
        ee = wp.dot(d2, d2)
        lc = wp.length(cr)
        if lc <= min_sin * wp.sqrt(aa * ee):
            continue
        r = pa - pb
        bb = wp.dot(d1, d2)
        c = wp.dot(d1, r)
        f = wp.dot(d2, r)
        den = aa * ee - bb * bb
        s = (bb * f - c * ee) / den
        t = (aa * f - bb * c) / den
        if s <= 0.0 or s >= 1.0 or t <= 0.0 or t >= 1.0:
            continue
        dv = (pa + s * d1) - (pb + t * d2)
        if wp.length(dv) >= margin:
            continue
        # the rest configuration at the same s, t
        ra = rest[a0]
        rd1 = rest[a1] - ra
        rb = rest[b0]
        rd2 = rest[b1] - rb
        rv = (ra + s * rd1) - (rb + t * rd2)
        nr = wp.cross(rd1, rd2)
        if wp.dot(nr, rest_edge_normals[j] - rest_edge_normals[i]) < 0.0:
            nr = -nr
        if wp.dot(rv, nr) < 0.0 and wp.length(rv) < rest_behind:
            continue
        k = wp.atomic_add(count, 0, 1)
        if k < capacity:
            edge_a[k] = i
            edge_b[k] = j
