"""Warp kernels of the airway acoustics: plane sections of a skin mesh and the 1-D vocal-tract tube.

All kernels of this module are defined here, before any launch (one compile). Kernels are pure
functions of their arrays; :mod:`warpskin.acoustics.areas` and :mod:`warpskin.acoustics.synth` launch
them. Everything is float32, SI units (m, m², s, Pa, kg).

``plane_triangle_segments``
    One thread per (plane, triangle): the segment where the triangle crosses the plane, written to
    a per-plane list (atomic slot counter), as in-plane coordinates (u0, v0, u1, v1) and the ids of
    the two mesh edges it joins (for chaining into contours).

``tube_run_buffer``
    One thread per voice: the whole audio buffer of a van den Doel & Ascher style tube (Webster's
    equation on a staggered grid with losses, yielding walls, lip radiation and the moving-wall term),
    optionally driven by an Ishizaka–Flanagan two-mass glottis. A single launch runs every sample of
    the buffer, because one launch per sample and term would cost ~10 µs each on the CPU backend
    (88 200 sub-steps per second of audio). Each physical term is its own ``wp.func`` below.
"""

import warp as wp

# ----------------------------------------------------------------------------------------------
# plane sections
# ----------------------------------------------------------------------------------------------


@wp.func
def _edge_point(xa: wp.vec3, xb: wp.vec3, da: float, db: float, ia: int, ib: int):
    """Crossing of edge (a, b) with the plane, computed in a canonical vertex order (lower id first)."""
    if ia < ib:
        t = da / (da - db)
        return xa + t * (xb - xa)
    t = db / (db - da)
    return xb + t * (xa - xb)


@wp.kernel
def plane_triangle_segments(
    points: wp.array(dtype=wp.vec3),
    faces: wp.array2d(dtype=wp.int32),
    face_edges: wp.array2d(dtype=wp.int32),
    centres: wp.array(dtype=wp.vec3),
    normals: wp.array(dtype=wp.vec3),
    axis_u: wp.array(dtype=wp.vec3),
    axis_v: wp.array(dtype=wp.vec3),
    capacity: int,
    count: wp.array(dtype=wp.int32),
    seg_uv: wp.array2d(dtype=wp.vec4),
    seg_edges: wp.array2d(dtype=wp.vec2i),
):
    """Segments of triangle ``t`` cut by plane ``p``; dim (planes, triangles).

    points (n,) vec3 m; faces, face_edges (m, 3) int32 (face_edges[t, k] = id of edge (f[k], f[k+1]));
    centres/normals/axis_u/axis_v (P,) vec3 (unit normal, in-plane unit axes). A vertex with signed
    distance ≥ 0 counts as above the plane (symbolic perturbation, so every crossing is an edge
    crossing and each cut triangle gives exactly one segment). The segment runs from the crossing of
    the edge going above→below (in the face's winding) to the one going below→above, so segments of a
    consistently wound mesh chain head to tail. Outputs: count (P,) int32 (may exceed ``capacity``,
    extra segments are dropped and the caller must grow the buffers), seg_uv (P, capacity) vec4
    (u0, v0, u1, v1) m in the plane frame, seg_edges (P, capacity) vec2i (start edge, end edge).
    """
    p, t = wp.tid()
    c = centres[p]
    n = normals[p]
    i0 = faces[t, 0]
    i1 = faces[t, 1]
    i2 = faces[t, 2]
    x0 = points[i0] - c
    x1 = points[i1] - c
    x2 = points[i2] - c
    d0 = wp.dot(x0, n)
    d1 = wp.dot(x1, n)
    d2 = wp.dot(x2, n)
    s0 = d0 >= 0.0
    s1 = d1 >= 0.0
    s2 = d2 >= 0.0
    if s0 == s1 and s1 == s2:
        return
    # the crossing going above -> below (start) and below -> above (end), edges in winding order
    start = wp.vec3(0.0)
    end = wp.vec3(0.0)
    e_start = int(-1)
    e_end = int(-1)
    if s0 != s1:
        q = _edge_point(x0, x1, d0, d1, i0, i1)
        if s0:
            start = q
            e_start = face_edges[t, 0]
        else:
            end = q
            e_end = face_edges[t, 0]
    if s1 != s2:
        q = _edge_point(x1, x2, d1, d2, i1, i2)
        if s1:
            start = q
            e_start = face_edges[t, 1]
        else:
            end = q
            e_end = face_edges[t, 1]
    if s2 != s0:
        q = _edge_point(x2, x0, d2, d0, i2, i0)
        if s2:
            start = q
            e_start = face_edges[t, 2]
        else:
            end = q
            e_end = face_edges[t, 2]
    slot = wp.atomic_add(count, p, 1)
    if slot < capacity:
        au = axis_u[p]
        av = axis_v[p]
        seg_uv[p, slot] = wp.vec4(wp.dot(start, au), wp.dot(start, av), wp.dot(end, au), wp.dot(end, av))
        seg_edges[p, slot] = wp.vec2i(e_start, e_end)


# ----------------------------------------------------------------------------------------------
# 1-D tube (time domain)
# ----------------------------------------------------------------------------------------------

# tube parameter columns (per voice): see warpskin.acoustics.synth.TUBE_COLUMNS
T_RHO = 0
T_C = 1
T_LOSS = 2  # 2*sqrt(pi)*sqrt(omega_ref*rho*mu/2): viscous resistance per length is T_LOSS * A^-1.5
T_WALL_M = 3
T_WALL_B = 4
T_WALL_K = 5
T_WALL_ON = 6
T_RAD_ON = 7
T_MIC = 8  # rho / (2 pi r_mic): radiated pressure per unit dU/dt
T_MIN_AREA = 9

# two-mass glottis parameter columns (already scaled by Q): see warpskin.acoustics.glottis
G_ON = 0
G_PS = 1
G_AG0 = 2
G_LG = 3
G_M1 = 4
G_M2 = 5
G_D1 = 6
G_D2 = 7
G_K1 = 8
G_K2 = 9
G_KC = 10
G_ETAK = 11
G_H1 = 12
G_H2 = 13
G_ETAH = 14
G_Z1 = 15
G_Z2 = 16
G_Z1C = 17
G_Z2C = 18
G_RHO = 19
G_MU = 20
G_NSUB = 21

# glottis state columns: x1, x2, v1, v2, Ug
S_X1 = 0
S_X2 = 1
S_V1 = 2
S_V2 = 3
S_UG = 4


@wp.func
def _lerp(a: float, b: float, f: float):
    return a + (b - a) * f


@wp.func
def _area(area0: wp.array2d(dtype=float), area1: wp.array2d(dtype=float), v: int, i: int, f: float, amin: float):
    return wp.max(_lerp(area0[v, i], area1[v, i], f), amin)


@wp.func
def _spring(x: float, k: float, eta: float):
    return k * (x + eta * x * x * x)


@wp.func
def two_mass_substep(
    gp: wp.array2d(dtype=float), gs: wp.array2d(dtype=float), v: int, p1: float, a1: float, dt: float
):
    """One sub-step of the Ishizaka–Flanagan two-mass model; updates gs[v] and returns Ug (m³/s).

    p1: acoustic pressure at the tract inlet (Pa); a1: tract inlet area (m²); dt (s).
    """
    x1 = gs[v, S_X1]
    x2 = gs[v, S_X2]
    v1 = gs[v, S_V1]
    v2 = gs[v, S_V2]
    ug = gs[v, S_UG]
    ps = gp[v, G_PS]
    ag0 = gp[v, G_AG0]
    lg = gp[v, G_LG]
    d1 = gp[v, G_D1]
    d2 = gp[v, G_D2]
    rho = gp[v, G_RHO]
    mu = gp[v, G_MU]
    ag1 = ag0 + 2.0 * lg * x1
    ag2 = ag0 + 2.0 * lg * x2
    f1 = float(0.0)
    f2 = float(0.0)
    ug_new = float(0.0)
    if ag1 > 0.0 and ag2 > 0.0:
        l1 = rho * d1 / ag1
        l2 = rho * d2 / ag2
        rv1 = 12.0 * mu * lg * lg * d1 / (ag1 * ag1 * ag1)
        rv2 = 12.0 * mu * lg * lg * d2 / (ag2 * ag2 * ag2)
        r21 = ag2 / a1
        rkin = 0.5 * rho * wp.abs(ug) * (0.37 / (ag1 * ag1) + (1.0 - 2.0 * r21 * (1.0 - r21)) / (ag2 * ag2))
        lt = l1 + l2
        ug_new = (lt * ug / dt + ps - p1) / (lt / dt + rkin + rv1 + rv2)
        dug = (ug_new - ug) / dt
        pm1 = ps - 1.37 * 0.5 * rho * (ug_new / ag1) * (ug_new / ag1) - 0.5 * (rv1 * ug_new + l1 * dug)
        pm2 = (
            pm1
            - 0.5 * (rv1 + rv2) * ug_new
            - 0.5 * lt * dug
            - 0.5 * rho * ug_new * ug_new * (1.0 / (ag2 * ag2) - 1.0 / (ag1 * ag1))
        )
        f1 = pm1 * lg * d1
        f2 = pm2 * lg * d2
    elif ag1 <= 0.0:
        f1 = ps * lg * d1
        f2 = p1 * lg * d2
    else:
        f1 = ps * lg * d1
        f2 = ps * lg * d2
    k1 = gp[v, G_K1]
    k2 = gp[v, G_K2]
    m1 = gp[v, G_M1]
    m2 = gp[v, G_M2]
    kc = gp[v, G_KC]
    s1 = _spring(x1, k1, gp[v, G_ETAK])
    s2 = _spring(x2, k2, gp[v, G_ETAK])
    z1 = gp[v, G_Z1]
    z2 = gp[v, G_Z2]
    xc = -ag0 / (2.0 * lg)  # displacement at which a mass closes the glottis
    if x1 < xc:
        s1 = s1 + _spring(x1 - xc, gp[v, G_H1], gp[v, G_ETAH])
        z1 = gp[v, G_Z1C]
    if x2 < xc:
        s2 = s2 + _spring(x2 - xc, gp[v, G_H2], gp[v, G_ETAH])
        z2 = gp[v, G_Z2C]
    r1 = 2.0 * z1 * wp.sqrt(m1 * k1)
    r2 = 2.0 * z2 * wp.sqrt(m2 * k2)
    a1m = (f1 - r1 * v1 - s1 - kc * (x1 - x2)) / m1
    a2m = (f2 - r2 * v2 - s2 - kc * (x2 - x1)) / m2
    v1 = v1 + dt * a1m
    v2 = v2 + dt * a2m
    gs[v, S_X1] = x1 + dt * v1
    gs[v, S_X2] = x2 + dt * v2
    gs[v, S_V1] = v1
    gs[v, S_V2] = v2
    gs[v, S_UG] = ug_new
    return ug_new


@wp.func
def loss_per_length(tp: wp.array2d(dtype=float), v: int, a: float):
    """Viscous resistance per unit length (Pa·s/m⁴) of a tube of area a (m²): (S/A²)√(ω_ref ρ μ / 2)."""
    return tp[v, T_LOSS] / (a * wp.sqrt(a))


@wp.func
def momentum_face(u: float, dp: float, a_l: float, a_r: float, h: float, tp: wp.array2d(dtype=float), v: int, dt: float):
    """New volume velocity (m³/s) at an interior face: inertance of two half cells, implicit loss."""
    m = 0.5 * tp[v, T_RHO] * h * (1.0 / a_l + 1.0 / a_r)
    r = 0.5 * h * (loss_per_length(tp, v, a_l) + loss_per_length(tp, v, a_r))
    return (m * u + dt * dp) / (m + dt * r)


@wp.func
def wall_velocity(w: float, y: float, p: float, tp: wp.array2d(dtype=float), v: int, dt: float):
    """New normal wall velocity (m/s) of a yielding wall (mass M, damping B, stiffness K per area)."""
    mw = tp[v, T_WALL_M]
    return (w + dt / mw * (p - tp[v, T_WALL_K] * y)) / (1.0 + dt * tp[v, T_WALL_B] / mw)


@wp.func
def continuity_cell(
    p: float, u_in: float, u_out: float, a_old: float, a_new: float, wall_v: float, h: float, rc2: float, dt: float
):
    """New pressure (Pa) of a cell: d(A p)/dt/(ρc²) = (U_in − U_out)/h − C·w − dA/dt (moving wall)."""
    circ = 2.0 * wp.sqrt(wp.pi * a_new)
    return (a_old * p + rc2 * dt * ((u_in - u_out) / h - circ * wall_v) - rc2 * (a_new - a_old)) / a_new


@wp.kernel
def tube_run_buffer(
    area0: wp.array2d(dtype=float),
    area1: wp.array2d(dtype=float),
    length: wp.array(dtype=float),
    tp: wp.array2d(dtype=float),
    gp: wp.array2d(dtype=float),
    source: wp.array2d(dtype=float),
    n_samples: int,
    substeps: int,
    dt: float,
    pres: wp.array2d(dtype=float),
    flow: wp.array2d(dtype=float),
    wall_y: wp.array2d(dtype=float),
    wall_v: wp.array2d(dtype=float),
    lip: wp.array2d(dtype=float),
    gs: wp.array2d(dtype=float),
    out_ulip: wp.array2d(dtype=float),
    out_ug: wp.array2d(dtype=float),
    out_p: wp.array2d(dtype=float),
):
    """Advance voice ``v`` by ``n_samples`` audio samples of ``substeps`` steps of ``dt`` seconds each.

    area0/area1 (V, M) m²: cell areas at the buffer's start and end (linear in time between);
    length (V,) m; tp (V, 10) tube and gp (V, 22) glottis parameters (column constants above);
    source (V, n) m³/s: inlet volume velocity per sample, used when gp[v, G_ON] == 0.
    State (updated): pres (V, M) Pa at cell centres, flow (V, M+1) m³/s at faces (0 glottis, M lips),
    wall_y/wall_v (V, M) m and m/s, lip (V, 2) = (radiation inductance flow, lip flow at the last
    sample), gs (V, 5) glottis state. Outputs per sample: out_ulip (V, n) lip flow m³/s,
    out_ug (V, n) glottal flow m³/s, out_p (V, n) radiated pressure Pa at the microphone distance.
    """
    v = wp.tid()
    m_cells = area0.shape[1]
    h = length[v] / float(m_cells)
    rho = tp[v, T_RHO]
    c = tp[v, T_C]
    rc2 = rho * c * c
    amin = tp[v, T_MIN_AREA]
    wall_on = tp[v, T_WALL_ON] > 0.0
    rad_on = tp[v, T_RAD_ON] > 0.0
    glottis_on = gp[v, G_ON] > 0.0
    nsub_g = int(gp[v, G_NSUB])
    total = float(n_samples * substeps)
    k = int(0)
    for n in range(n_samples):
        for s in range(substeps):
            fa = float(k) / total
            fb = float(k + 1) / total
            k = k + 1
            # source: glottal flow into face 0
            ug = source[v, n]
            if glottis_on:
                a_in = _area(area0, area1, v, 0, fa, amin)
                dtg = dt / float(nsub_g)
                for j in range(nsub_g):
                    ug = two_mass_substep(gp, gs, v, pres[v, 0], a_in, dtg)
            flow[v, 0] = ug
            # momentum at interior faces
            a_l = _area(area0, area1, v, 0, fa, amin)
            for i in range(1, m_cells):
                a_r = _area(area0, area1, v, i, fa, amin)
                flow[v, i] = momentum_face(flow[v, i], pres[v, i - 1] - pres[v, i], a_l, a_r, h, tp, v, dt)
                a_l = a_r
            # lip face: half-cell inertance, then a parallel R-L piston-in-baffle load
            a_e = a_l
            m_e = 0.5 * rho * h / a_e
            r_e = 0.5 * h * loss_per_length(tp, v, a_e)
            u_old = flow[v, m_cells]
            p_end = pres[v, m_cells - 1]
            if rad_on:
                l_r = 8.0 * rho / (3.0 * wp.pi * wp.sqrt(wp.pi * a_e))
                r_r = 128.0 * rho * c / (9.0 * wp.pi * wp.pi * a_e)
                g = r_r / (1.0 + r_r * dt / l_r)
                u_l = lip[v, 0]
                u_new = (m_e * u_old + dt * (p_end + g * u_l)) / (m_e + dt * (r_e + g))
                lip[v, 0] = u_l + dt * g * (u_new - u_l) / l_r
                flow[v, m_cells] = u_new
            else:
                flow[v, m_cells] = (m_e * u_old + dt * p_end) / (m_e + dt * r_e)
            # walls and continuity
            for i in range(m_cells):
                w = float(0.0)
                if wall_on:
                    w = wall_velocity(wall_v[v, i], wall_y[v, i], pres[v, i], tp, v, dt)
                    wall_v[v, i] = w
                    wall_y[v, i] = wall_y[v, i] + dt * w
                a_old = _area(area0, area1, v, i, fa, amin)
                a_new = _area(area0, area1, v, i, fb, amin)
                pres[v, i] = continuity_cell(pres[v, i], flow[v, i], flow[v, i + 1], a_old, a_new, w, h, rc2, dt)
        u_lip = flow[v, m_cells]
        out_ulip[v, n] = u_lip
        out_ug[v, n] = flow[v, 0]
        out_p[v, n] = tp[v, T_MIC] * (u_lip - lip[v, 1]) / (dt * float(substeps))
        lip[v, 1] = u_lip
