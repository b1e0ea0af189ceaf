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
