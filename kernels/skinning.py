"""Skinning kernels: skin positions, velocities, Jacobian blocks and the Gᵀ force scatter.

A skin vertex v has a rest position p0 and connections c in ``start[v]:start[v+1]``. A connection's
master ``conn[c]`` is a frame index k when ``conn[c] >= 0`` and the point index j = -1 - conn[c]
otherwise (FEM nodes and particles; element embeddings are expanded into point connections with the
shape-function values folded into the weights). With weights w the vertex is

    x = p0 + Σ_frames w_k (ΔT_k p0 − p0) + Σ_points w_j (x_j − X_j)          (linear blending)
    x = p0 + W ((q̂/‖q̂‖)(p0) − p0)     + Σ_points w_j (x_j − X_j)          (dual quaternions)

with ΔT_k = T_k T0_k⁻¹, q̂ = Σ w_k σ_k dq(ΔT_k) made sign-consistent against the vertex's largest-
weight frame (σ_k = ±1) and W = Σ_frames w_k. A frame's generalised velocity is (v, ω): v the world
velocity of its origin, ω the world angular velocity. Quaternions are (x, y, z, w).

Kernels are built per scalar type (float32 for simulation, float64 for finite-difference checks)
by :func:`skinning_kernels`; each scalar type is one Warp module.
"""


import functools
from typing import Any

import warp as wp

BLEND_LINEAR = 0
BLEND_DUAL_QUATERNION = 1
BLEND_DIB = 2
#: the iterative dual-quaternion blend (DIB) takes a fixed number of iterations (ArtiSynth: 3) over at
#: most this many frame connections per vertex, as static loops, so that Warp's reverse mode
#: differentiates it exactly (dynamic loops with loop-carried state are not differentiable in Warp)
DIB_ITERATIONS = 3
DIB_MAX_FRAMES = 8


@functools.cache
def skinning_kernels(scalar=wp.float32):
    """Return a namespace of the skinning kernels for ``scalar`` (``wp.float32`` or ``wp.float64``)."""
    vec3 = wp.types.vector(3, scalar)
    vec6 = wp.types.vector(6, scalar)
    quat = wp.types.quaternion(scalar)
    mat33 = wp.types.matrix((3, 3), scalar)
    transform = wp.types.transformation(scalar)
    module = f"warpskin_kernels_skinning_{scalar.__name__}"
    zero = scalar(0.0)
    # a vertex's total dual-quaternion frame weight below this is treated as no frame at all
    # (|q̂|² ≈ W² must stay representable in float32)
    wmin = scalar(1.0e-12)
    half = scalar(0.5)
    two = scalar(2.0)

    @wp.func(module=module)
    def pure(a: vec3) -> quat:
        return quat(a[0], a[1], a[2], zero)

    @wp.func(module=module)
    def conj(q: quat) -> quat:
        return quat(-q[0], -q[1], -q[2], q[3])

    @wp.func(module=module)
    def qvec(q: quat) -> vec3:
        return vec3(q[0], q[1], q[2])

    @wp.func(module=module)
    def qdot(a: quat, b: quat) -> scalar:
        return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]

    @wp.func(module=module)
    def dq_apply(r: quat, d: quat, p: vec3) -> vec3:
        # rigid transform of p by the (unnormalised) dual quaternion (r, d): (r p r* + 2 d r*) / |r|²
        m = qdot(r, r)
        return (qvec(r * pure(p) * conj(r)) + two * qvec(d * conj(r))) / m

    @wp.func(module=module)
    def dq_apply_dir(r: quat, d: quat, p: vec3, x: vec3, dr: quat, dd: quat) -> vec3:
        # directional derivative of dq_apply(r, d, p) along (dr, dd); x = dq_apply(r, d, p)
        m = qdot(r, r)
        P = pure(p)
        dn = qvec(dr * P * conj(r) + r * P * conj(dr)) + two * qvec(dd * conj(r) + d * conj(dr))
        return (dn - two * qdot(r, dr) * x) / m

    @wp.func(module=module)
    def blend_dq(
        v: int,
        start: wp.array(dtype=wp.int32),
        conn: wp.array(dtype=wp.int32),
        weight: wp.array(dtype=scalar),
        dq_r: wp.array(dtype=quat),
        dq_d: wp.array(dtype=quat),
    ):
        # sign-consistent weighted sum of the frames' delta dual quaternions. Connections are sorted
        # (frames first, by decreasing weight), so the first frame is the largest-weight pivot.
        r = quat(zero, zero, zero, zero)
        d = quat(zero, zero, zero, zero)
        W = zero
        pivot = quat(zero, zero, zero, scalar(1.0))
        have_pivot = int(0)
        for c in range(start[v], start[v + 1]):
            m = conn[c]
            if m >= 0:
                q = dq_r[m]
                if have_pivot == 0:
                    pivot = q
                    have_pivot = 1
                w = weight[c]
                s = w
                if qdot(q, pivot) < zero:
                    s = -w
                r = r + s * q
                d = d + s * dq_d[m]
                W = W + w
        return r, d, W, pivot

    @wp.func(module=module)
    def dq_frame_block(
        r: quat, d: quat, W: scalar, p: vec3, x: vec3, ws: scalar, rk: quat, dtk: vec3, ck: vec3
    ):
        # 3x6 block (lin, ang) of the DQ frame part W (x(r, d) − p) for one frame with signed weight ws.
        # dr_k = ½ (ω, 0) r_k ; dt_k = v + c_k × ω ; dd_k = ½ (dt_k, 0) r_k + ½ (t_k, 0) dr_k
        zq = quat(zero, zero, zero, zero)
        e0 = vec3(scalar(1.0), zero, zero)
        e1 = vec3(zero, scalar(1.0), zero)
        e2 = vec3(zero, zero, scalar(1.0))
        s = W * ws * half
        l0 = dq_apply_dir(r, d, p, x, zq, s * pure(e0) * rk)
        l1 = dq_apply_dir(r, d, p, x, zq, s * pure(e1) * rk)
        l2 = dq_apply_dir(r, d, p, x, zq, s * pure(e2) * rk)
        dr0 = half * pure(e0) * rk
        dr1 = half * pure(e1) * rk
        dr2 = half * pure(e2) * rk
        T = pure(dtk)
        a0 = dq_apply_dir(r, d, p, x, W * ws * dr0, W * ws * (half * pure(wp.cross(ck, e0)) * rk + half * T * dr0))
        a1 = dq_apply_dir(r, d, p, x, W * ws * dr1, W * ws * (half * pure(wp.cross(ck, e1)) * rk + half * T * dr1))
        a2 = dq_apply_dir(r, d, p, x, W * ws * dr2, W * ws * (half * pure(wp.cross(ck, e2)) * rk + half * T * dr2))
        return wp.matrix_from_cols(l0, l1, l2), wp.matrix_from_cols(a0, a1, a2)

    @wp.func(module=module)
    def skew(a: vec3) -> mat33:
        return mat33(zero, -a[2], a[1], a[2], zero, -a[0], -a[1], a[0], zero)

    mat34 = wp.types.matrix((3, 4), scalar)
    vec8 = wp.types.vector(8, scalar)

    # The frame tables have one layout per device (same kernels, overloaded accessors):
    # CUDA: structure of arrays, (12, F) / (8, F) — a warp gathering its 32 vertices' frames at random
    #   pays one L1 pass per distinct cache line a load touches, and a row spans F·4 bytes (two lines
    #   for 64 frames) where an array of mat33 spans F·36 (see docs/benchmarks.md);
    # CPU: arrays of mat34 [ΔR | Δt] / vec8 (r, d) — one frame's entries side by side (the 2-D
    #   indexing costs the CPU 1.5x on linear skinning, and its L1 holds the table either way).
    @wp.func(module=module)
    def store_lbs(T: wp.array2d(dtype=scalar), k: int, R: mat33, t: vec3):
        for i in range(3):
            for j in range(3):
                T[3 * i + j, k] = R[i, j]
            T[9 + i, k] = t[i]

    @wp.func(module=module)
    def store_lbs(T: wp.array(dtype=mat34), k: int, R: mat33, t: vec3):
        T[k] = mat34(R[0, 0], R[0, 1], R[0, 2], t[0], R[1, 0], R[1, 1], R[1, 2], t[1], R[2, 0], R[2, 1], R[2, 2], t[2])

    @wp.func(module=module)
    def store_dq(Q: wp.array2d(dtype=scalar), k: int, r: quat, d: quat):
        for c in range(4):
            Q[c, k] = r[c]
            Q[4 + c, k] = d[c]

    @wp.func(module=module)
    def store_dq(Q: wp.array(dtype=vec8), k: int, r: quat, d: quat):
        Q[k] = vec8(r[0], r[1], r[2], r[3], d[0], d[1], d[2], d[3])

    @wp.func(module=module)
    def lbs_apply(T: wp.array2d(dtype=scalar), m: int, p: vec3):
        # ΔT_m p from column m of the (12, F) table [ΔR row-major | Δt]
        return vec3(T[0, m] * p[0] + T[1, m] * p[1] + T[2, m] * p[2] + T[9, m],
                    T[3, m] * p[0] + T[4, m] * p[1] + T[5, m] * p[2] + T[10, m],
                    T[6, m] * p[0] + T[7, m] * p[1] + T[8, m] * p[2] + T[11, m])

    @wp.func(module=module)
    def lbs_apply(T: wp.array(dtype=mat34), m: int, p: vec3):
        M = T[m]
        return vec3(M[0, 0] * p[0] + M[0, 1] * p[1] + M[0, 2] * p[2] + M[0, 3],
                    M[1, 0] * p[0] + M[1, 1] * p[1] + M[1, 2] * p[2] + M[1, 3],
                    M[2, 0] * p[0] + M[2, 1] * p[1] + M[2, 2] * p[2] + M[2, 3])

    @wp.func(module=module)
    def dq_entry(Q: wp.array2d(dtype=scalar), m: int):
        return quat(Q[0, m], Q[1, m], Q[2, m], Q[3, m]), quat(Q[4, m], Q[5, m], Q[6, m], Q[7, m])

    @wp.func(module=module)
    def dq_entry(Q: wp.array(dtype=vec8), m: int):
        e = Q[m]
        return quat(e[0], e[1], e[2], e[3]), quat(e[4], e[5], e[6], e[7])

    @wp.kernel(module=module)
    def frame_deltas(
        pose: wp.array(dtype=transform),
        rest_pose: wp.array(dtype=transform),
        dR: wp.array(dtype=mat33),
        dt: wp.array(dtype=vec3),
        dq_r: wp.array(dtype=quat),
        dq_d: wp.array(dtype=quat),
        lbs_tab: Any,
        dq_tab: Any,
    ):
        """ΔT_k = T_k T0_k⁻¹ of each frame as a rotation matrix, a translation and a dual quaternion,
        and the same in the two tables the position kernels read (``lbs_tab`` [ΔR | Δt], ``dq_tab``
        (r, d); layout per device, see above)."""
        k = wp.tid()
        q = wp.transform_get_rotation(pose[k])
        q0 = wp.transform_get_rotation(rest_pose[k])
        r = q * conj(q0) / qdot(q0, q0)
        r = r / wp.sqrt(qdot(r, r))
        t = wp.transform_get_translation(pose[k]) - wp.quat_rotate(r, wp.transform_get_translation(rest_pose[k]))
        dR[k] = wp.quat_to_matrix(r)
        dt[k] = t
        dq_r[k] = r
        d = half * pure(t) * r
        dq_d[k] = d
        store_lbs(lbs_tab, k, wp.quat_to_matrix(r), t)
        store_dq(dq_tab, k, r, d)

    @wp.func(module=module)
    def conn_range(v: int, stride: int, start: wp.array(dtype=wp.int32)):
        # connections of vertex v: a fixed stride when every vertex has the same count, else CSR
        c0 = v * stride
        c1 = c0 + stride
        if stride == 0:
            c0 = start[v]
            c1 = start[v + 1]
        return c0, c1

    @wp.func(module=module)
    def lbs_term(
        m: wp.int32,
        w: scalar,
        p: vec3,
        T: Any,
        x_pts: wp.array(dtype=vec3),
        X_pts: wp.array(dtype=vec3),
    ):
        # one connection's displacement with linear blending: w (ΔT p0 − p0) or w (x_j − X_j)
        if m < 0:
            j = -1 - m
            return w * (x_pts[j] - X_pts[j])
        return w * (lbs_apply(T, m, p) - p)

    @wp.func(module=module)
    def dq_term(
        m: wp.int32,
        w: scalar,
        acc: vec3,
        r: quat,
        d: quat,
        W: scalar,
        pivot: quat,
        have_pivot: int,
        Q: Any,
        x_pts: wp.array(dtype=vec3),
        X_pts: wp.array(dtype=vec3),
    ):
        # one connection of the dual-quaternion pass: a point adds its displacement to acc, a frame
        # its sign-consistent dual quaternion to (r, d); the first frame met is the sign pivot
        if m < 0:
            j = -1 - m
            return acc + w * (x_pts[j] - X_pts[j]), r, d, W, pivot, have_pivot
        q, e = dq_entry(Q, m)
        piv = pivot
        if have_pivot == 0:
            piv = q
        s = w
        if qdot(q, piv) < zero:
            s = -w
        return acc, r + s * q, d + s * e, W + w, piv, 1

    @wp.func(module=module)
    def dq_finish(p: vec3, acc: vec3, r: quat, d: quat, W: scalar):
        if W > wmin:
            return acc + W * (dq_apply(r, d, p) - p)
        return acc

    @wp.kernel(module=module)
    def skin_positions_linear(
        stride: int,
        p0: wp.array(dtype=vec3),
        start: wp.array(dtype=wp.int32),
        conn: wp.array(dtype=wp.int32),
        weight: wp.array(dtype=scalar),
        lbs_tab: Any,
        x_pts: wp.array(dtype=vec3),
        X_pts: wp.array(dtype=vec3),
        out: wp.array(dtype=vec3),
    ):
        """Skin vertex positions with linear frame blending (eq. 3 of Stavness et al. 2014).

        ``stride`` > 0 says every vertex has exactly that many connections (``start`` is then not
        read, which saves a dependent load per vertex); 0 uses the CSR offsets.
        """
        v = wp.tid()
        c0, c1 = conn_range(v, stride, start)
        p = p0[v]
        acc = p
        for c in range(c0, c1):
            acc = acc + lbs_term(conn[c], weight[c], p, lbs_tab, x_pts, X_pts)
        out[v] = acc

    vec4 = wp.types.vector(4, scalar)

    @wp.kernel(module=module)
    def skin_positions_linear4(
        p0: wp.array(dtype=vec3),
        conn4: wp.array(dtype=wp.vec4i),
        weight4: wp.array(dtype=vec4),
        lbs_tab: Any,
        x_pts: wp.array(dtype=vec3),
        X_pts: wp.array(dtype=vec3),
        out: wp.array(dtype=vec3),
    ):
        """Linear blending for skins with exactly 4 connections per vertex, read as one vec4i of
        masters and one vec4 of weights per vertex (two 16-byte loads instead of eight 4-byte ones)."""
        v = wp.tid()
        p = p0[v]
        ms = conn4[v]
        ws = weight4[v]
        acc = p
        for k in range(4):
            acc = acc + lbs_term(ms[k], ws[k], p, lbs_tab, x_pts, X_pts)
        out[v] = acc

    @wp.kernel(module=module)
    def skin_positions_dq(
        stride: int,
        p0: wp.array(dtype=vec3),
        start: wp.array(dtype=wp.int32),
        conn: wp.array(dtype=wp.int32),
        weight: wp.array(dtype=scalar),
        dq_tab: Any,
        x_pts: wp.array(dtype=vec3),
        X_pts: wp.array(dtype=vec3),
        out: wp.array(dtype=vec3),
    ):
        """Skin vertex positions with dual-quaternion frame blending, in one pass over the connections
        (points and frames together: two passes measured 17 % slower)."""
        v = wp.tid()
        c0, c1 = conn_range(v, stride, start)
        p = p0[v]
        acc = p
        r = quat(zero, zero, zero, zero)
        d = quat(zero, zero, zero, zero)
        W = zero
        pivot = quat(zero, zero, zero, scalar(1.0))
        have = int(0)
        for c in range(c0, c1):
            acc, r, d, W, pivot, have = dq_term(conn[c], weight[c], acc, r, d, W, pivot, have, dq_tab, x_pts, X_pts)
        out[v] = dq_finish(p, acc, r, d, W)

    @wp.kernel(module=module)
    def skin_positions_dq4(
        p0: wp.array(dtype=vec3),
        conn4: wp.array(dtype=wp.vec4i),
        weight4: wp.array(dtype=vec4),
        dq_tab: Any,
        x_pts: wp.array(dtype=vec3),
        X_pts: wp.array(dtype=vec3),
        out: wp.array(dtype=vec3),
    ):
        """Dual-quaternion blending for skins with exactly 4 connections per vertex (vec4 loads)."""
        v = wp.tid()
        ms = conn4[v]
        ws = weight4[v]
        p = p0[v]
        acc = p
        r = quat(zero, zero, zero, zero)
        d = quat(zero, zero, zero, zero)
        W = zero
        pivot = quat(zero, zero, zero, scalar(1.0))
        have = int(0)
        for k in range(4):
            acc, r, d, W, pivot, have = dq_term(ms[k], ws[k], acc, r, d, W, pivot, have, dq_tab, x_pts, X_pts)
        out[v] = dq_finish(p, acc, r, d, W)

    @wp.func(module=module)
    def dq_exp(a: vec3, b: vec3):
        # exp of the dual vector (a, b): real part (sin|a| â, cos|a|), dual part its derivative along b
        th2 = wp.dot(a, a)
        s = scalar(1.0)
        g = scalar(-1.0 / 3.0)
        c = scalar(1.0)
        if th2 > scalar(1.0e-12):
            th = wp.sqrt(th2)
            c = wp.cos(th)
            s = wp.sin(th) / th
            g = (c - s) / th2
        else:  # series: sin θ/θ and (cos θ − sin θ/θ)/θ²
            s = scalar(1.0) - th2 / scalar(6.0)
            g = scalar(-1.0 / 3.0) + th2 / scalar(30.0)
            c = scalar(1.0) - half * th2
        ab = wp.dot(a, b)
        dv = s * b + g * ab * a
        return quat(s * a[0], s * a[1], s * a[2], c), quat(dv[0], dv[1], dv[2], -s * ab)

    @wp.func(module=module)
    def dq_log(r: quat, d: quat):
        # log of a unit dual quaternion with r[3] >= 0: the dual vector (a, b) with dq_exp(a, b) = (r, d)
        rv = qvec(r)
        n2 = wp.dot(rv, rv)
        a = rv
        s = scalar(1.0)
        g = scalar(-1.0 / 3.0)
        if n2 > scalar(1.0e-12):
            n = wp.sqrt(n2)
            th = wp.atan2(n, r[3])
            a = rv * (th / n)
            s = wp.sin(th) / th
            g = (wp.cos(th) - s) / (th * th)
        else:
            s = scalar(1.0) - n2 / scalar(6.0)
            g = scalar(-1.0 / 3.0) + n2 / scalar(30.0)
        ab = -d[3] / s
        return a, (qvec(d) - g * ab * a) / s

    @wp.func(module=module)
    def twisted_delta(rk: quat, tk: vec3, ck: vec3, du: vec6):
        # a frame's delta dual quaternion after the world twist du = (v, ω), to first order in du
        # (exact for derivatives at du = 0): r' = r + ½ (ω, 0) r, t' = t + v + c × ω, d' = ½ (t', 0) r'
        w = vec3(du[3], du[4], du[5])
        r = rk + half * pure(w) * rk
        t = tk + vec3(du[0], du[1], du[2]) + wp.cross(ck, w)
        return r, half * pure(t) * r

    @wp.kernel(module=module)
    def skin_positions_dib(
        p0: wp.array(dtype=vec3),
        start: wp.array(dtype=wp.int32),
        conn: wp.array(dtype=wp.int32),
        weight: wp.array(dtype=scalar),
        dq_r: wp.array(dtype=quat),
        dt: wp.array(dtype=vec3),
        pose: wp.array(dtype=transform),
        x_pts: wp.array(dtype=vec3),
        X_pts: wp.array(dtype=vec3),
        twist: wp.array(dtype=vec6),
        out: wp.array(dtype=vec3),
    ):
        """Skin positions with the iterative dual-quaternion blend (DIB, Kavan et al. 2008):
        b ← b exp(Σ_k (w_k/W) log(b* q_k)), started from the linear blend, DIB_ITERATIONS times.

        ``twist`` (C,) holds a per-connection world twist (v, ω) applied to that connection's frame
        (zero for plain positions); Warp's reverse mode through this kernel gives the exact blocks
        of G. Connections are sorted frames first, and a vertex has at most DIB_MAX_FRAMES frame
        connections (checked by the caller); the frame loops are static so that they differentiate.
        """
        v = wp.tid()
        p = p0[v]
        c0 = start[v]
        c1 = start[v + 1]
        acc = p
        for c in range(c0, c1):  # point connections: no twist, nothing to differentiate
            m = conn[c]
            if m < 0:
                j = -1 - m
                acc = acc + weight[c] * (x_pts[j] - X_pts[j])
        r = quat(zero, zero, zero, zero)
        d = quat(zero, zero, zero, zero)
        W = zero
        pivot = quat(zero, zero, zero, scalar(1.0))
        have = int(0)
        for k in range(DIB_MAX_FRAMES):
            c = wp.min(c0 + k, c1 - 1)
            m = conn[c]
            if c0 + k < c1 and m >= 0:
                rk, dk = twisted_delta(dq_r[m], dt[m], wp.transform_get_translation(pose[m]) - dt[m], twist[c])
                if have == 0:
                    pivot = rk
                    have = 1
                s = weight[c]
                if qdot(rk, pivot) < zero:
                    s = -s
                r = r + s * rk
                d = d + s * dk
                W = W + weight[c]
        if W > wmin:
            n = wp.sqrt(qdot(r, r))
            rb = r / n
            db = d / n
            db = db - qdot(rb, db) * rb
            for it in range(DIB_ITERATIONS):
                xa = vec3(zero)
                xb = vec3(zero)
                for k in range(DIB_MAX_FRAMES):
                    c = wp.min(c0 + k, c1 - 1)
                    m = conn[c]
                    if c0 + k < c1 and m >= 0:
                        rk, dk = twisted_delta(dq_r[m], dt[m], wp.transform_get_translation(pose[m]) - dt[m], twist[c])
                        if qdot(rk, rb) < zero:
                            rk = -rk
                            dk = -dk
                        la, lb = dq_log(conj(rb) * rk, conj(rb) * dk + conj(db) * rk)
                        xa = xa + (weight[c] / W) * la
                        xb = xb + (weight[c] / W) * lb
                er, ed = dq_exp(xa, xb)
                rn = rb * er
                db = rb * ed + db * er
                rb = rn
            acc = acc + W * (qvec(rb * pure(p) * conj(rb)) + two * qvec(db * conj(rb)) - p)
        out[v] = acc

    @wp.func(module=module)
    def conn_block(
        mode: int,
        c: int,
        p: vec3,
        conn: wp.array(dtype=wp.int32),
        weight: wp.array(dtype=scalar),
        dR: wp.array(dtype=mat33),
        dt: wp.array(dtype=vec3),
        dq_r: wp.array(dtype=quat),
        pose: wp.array(dtype=transform),
        r: quat,
        d: quat,
        W: scalar,
        x: vec3,
        pivot: quat,
    ):
        # 3x6 block (lin, ang) of G for connection c; for a point connection lin = w I, ang = 0
        m = conn[c]
        w = weight[c]
        lin = mat33(zero)
        ang = mat33(zero)
        if m < 0:
            lin = w * wp.identity(3, scalar)
        elif mode == 0:
            l = dR[m] @ p + dt[m] - wp.transform_get_translation(pose[m])
            lin = w * wp.identity(3, scalar)
            ang = -w * skew(l)
        else:
            ws = w
            if qdot(dq_r[m], pivot) < zero:
                ws = -w
            if W > wmin:
                ck = wp.transform_get_translation(pose[m]) - dt[m]
                lin, ang = dq_frame_block(r, d, W, p, x, ws, dq_r[m], dt[m], ck)
        return lin, ang

    @wp.func(module=module)
    def dq_context(
        mode: int,
        v: int,
        p: vec3,
        start: wp.array(dtype=wp.int32),
        conn: wp.array(dtype=wp.int32),
        weight: wp.array(dtype=scalar),
        dq_r: wp.array(dtype=quat),
        dq_d: wp.array(dtype=quat),
    ):
        # blended DQ (r, d), frame weight W, transformed point x and the sign pivot of vertex v
        r = quat(zero, zero, zero, scalar(1.0))
        d = quat(zero, zero, zero, zero)
        W = zero
        x = p
        pivot = quat(zero, zero, zero, scalar(1.0))
        if mode == 1:
            r, d, W, pivot = blend_dq(v, start, conn, weight, dq_r, dq_d)
            if W > wmin:
                x = dq_apply(r, d, p)
        return r, d, W, x, pivot

    @wp.kernel(module=module)
    def skin_blocks(
        mode: int,
        p0: wp.array(dtype=vec3),
        start: wp.array(dtype=wp.int32),
        conn: wp.array(dtype=wp.int32),
        weight: wp.array(dtype=scalar),
        dR: wp.array(dtype=mat33),
        dt: wp.array(dtype=vec3),
        dq_r: wp.array(dtype=quat),
        dq_d: wp.array(dtype=quat),
        pose: wp.array(dtype=transform),
        block_lin: wp.array(dtype=mat33),
        block_ang: wp.array(dtype=mat33),
    ):
        """Per-connection 3x6 blocks of the velocity Jacobian G (eq. 2): ẋ_v = Σ_c [lin, ang]_c u_m(c)."""
        v = wp.tid()
        p = p0[v]
        r, d, W, x, pivot = dq_context(mode, v, p, start, conn, weight, dq_r, dq_d)
        for c in range(start[v], start[v + 1]):
            lin, ang = conn_block(mode, c, p, conn, weight, dR, dt, dq_r, pose, r, d, W, x, pivot)
            block_lin[c] = lin
            block_ang[c] = ang

    @wp.kernel(module=module)
    def skin_velocities(
        mode: int,
        p0: wp.array(dtype=vec3),
        start: wp.array(dtype=wp.int32),
        conn: wp.array(dtype=wp.int32),
        weight: wp.array(dtype=scalar),
        dR: wp.array(dtype=mat33),
        dt: wp.array(dtype=vec3),
        dq_r: wp.array(dtype=quat),
        dq_d: wp.array(dtype=quat),
        pose: wp.array(dtype=transform),
        frame_vel: wp.array(dtype=vec6),
        point_vel: wp.array(dtype=vec3),
        out: wp.array(dtype=vec3),
    ):
        """Skin vertex velocities ẋ = G u from frame velocities (v, ω) and point velocities."""
        v = wp.tid()
        p = p0[v]
        r, d, W, x, pivot = dq_context(mode, v, p, start, conn, weight, dq_r, dq_d)
        acc = vec3(zero)
        for c in range(start[v], start[v + 1]):
            lin, ang = conn_block(mode, c, p, conn, weight, dR, dt, dq_r, pose, r, d, W, x, pivot)
            m = conn[c]
            if m < 0:
                acc = acc + lin @ point_vel[-1 - m]
            else:
                u = frame_vel[m]
                acc = acc + lin @ vec3(u[0], u[1], u[2]) + ang @ vec3(u[3], u[4], u[5])
        out[v] = acc

    @wp.kernel(module=module)
    def skin_scatter(
        mode: int,
        p0: wp.array(dtype=vec3),
        start: wp.array(dtype=wp.int32),
        conn: wp.array(dtype=wp.int32),
        weight: wp.array(dtype=scalar),
        dR: wp.array(dtype=mat33),
        dt: wp.array(dtype=vec3),
        dq_r: wp.array(dtype=quat),
        dq_d: wp.array(dtype=quat),
        pose: wp.array(dtype=transform),
        force: wp.array(dtype=vec3),
        copies: int,
        frame_wrench: wp.array(dtype=vec6),
        point_force: wp.array(dtype=vec3),
    ):
        """Force scatter f_m += Gᵀ f_a (eq. 8): skin-vertex forces to frame wrenches (f, τ) and point forces.

        ``frame_wrench`` holds ``copies`` private copies of the F wrenches (vertex v adds to copy
        v % copies), which spreads atomic contention on GPUs; :func:`sum_copies` reduces them.
        """
        v = wp.tid()
        p = p0[v]
        f = force[v]
        r, d, W, x, pivot = dq_context(mode, v, p, start, conn, weight, dq_r, dq_d)
        for c in range(start[v], start[v + 1]):
            lin, ang = conn_block(mode, c, p, conn, weight, dR, dt, dq_r, pose, r, d, W, x, pivot)
            m = conn[c]
            if m < 0:
                wp.atomic_add(point_force, -1 - m, wp.transpose(lin) @ f)
            else:
                fl = wp.transpose(lin) @ f
                fa = wp.transpose(ang) @ f
                F = frame_wrench.shape[0] / copies
                wp.atomic_add(frame_wrench, (v % copies) * F + m, vec6(fl[0], fl[1], fl[2], fa[0], fa[1], fa[2]))

    @wp.kernel(module=module)
    def sum_copies(copies: int, partial: wp.array(dtype=vec6), out: wp.array(dtype=vec6)):
        """out[k] += Σ_c partial[c F + k] over the private copies of the frame wrenches."""
        k = wp.tid()
        F = out.shape[0]
        acc = vec6(zero)
        for c in range(copies):
            acc = acc + partial[c * F + k]
        out[k] = out[k] + acc

    # the two table layouts (CUDA: structure of arrays; CPU: arrays of structs), declared explicitly
    soa = {"lbs_tab": wp.array2d(dtype=scalar), "dq_tab": wp.array2d(dtype=scalar)}
    aos = {"lbs_tab": wp.array(dtype=mat34), "dq_tab": wp.array(dtype=vec8)}
    for layout in (soa, aos):
        wp.overload(frame_deltas, layout)
        for kern, arg in ((skin_positions_linear, "lbs_tab"), (skin_positions_linear4, "lbs_tab"),
                          (skin_positions_dq, "dq_tab"), (skin_positions_dq4, "dq_tab")):
            wp.overload(kern, {arg: layout[arg]})

    class K:
        pass

    K.mat34, K.vec8 = mat34, vec8

    K.scalar = scalar
    K.vec3, K.vec6, K.quat, K.mat33, K.transform = vec3, vec6, quat, mat33, transform
    K.frame_deltas = frame_deltas
    K.skin_positions_linear = skin_positions_linear
    K.skin_positions_linear4 = skin_positions_linear4
    K.vec4 = vec4
    K.skin_positions_dq = skin_positions_dq
    K.skin_positions_dq4 = skin_positions_dq4
    K.skin_positions_dib = skin_positions_dib
    K.skin_blocks = skin_blocks
    K.skin_velocities = skin_velocities
    K.skin_scatter = skin_scatter
    K.sum_copies = sum_copies
    return K
