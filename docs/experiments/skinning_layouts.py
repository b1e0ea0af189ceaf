"""Layout experiment for 4-influence LBS and DQ skinning on a GPU (see docs/benchmarks.md): run
``python docs/experiments/skinning_layouts.py cuda:0 [V ...]``. Not part of the package or the tests."""
import sys, time
import numpy as np
import warp as wp

wp.init()
dev = wp.get_device(sys.argv[1] if len(sys.argv) > 1 else "cuda:0")
mat34 = wp.types.matrix(shape=(3, 4), dtype=float)
vec8 = wp.types.vector(8, float)
vec12 = wp.types.vector(12, float)


@wp.func
def lbs_pts(m: int, w: float, p: wp.vec3, x: wp.array(dtype=wp.vec3), X: wp.array(dtype=wp.vec3)):
    j = -1 - m
    return w * (x[j] - X[j])


@wp.kernel
def k_stream(p0: wp.array(dtype=wp.vec3), c4: wp.array(dtype=wp.vec4i), w4: wp.array(dtype=wp.vec4), out: wp.array(dtype=wp.vec3)):
    v = wp.tid()
    c = c4[v]
    w = w4[v]
    out[v] = p0[v] * (w[0] + w[1] + w[2] + w[3]) + wp.vec3(float(c[0] + c[1] + c[2] + c[3]))


@wp.kernel
def k_A(p0: wp.array(dtype=wp.vec3), c4: wp.array(dtype=wp.vec4i), w4: wp.array(dtype=wp.vec4),
        dR: wp.array(dtype=wp.mat33), dt: wp.array(dtype=wp.vec3), x: wp.array(dtype=wp.vec3), X: wp.array(dtype=wp.vec3),
        out: wp.array(dtype=wp.vec3)):
    v = wp.tid()
    p = p0[v]
    ms = c4[v]
    ws = w4[v]
    acc = p
    for k in range(4):
        m = ms[k]
        if m < 0:
            acc = acc + lbs_pts(m, ws[k], p, x, X)
        else:
            acc = acc + ws[k] * (dR[m] @ p + dt[m] - p)
    out[v] = acc


@wp.func
def m34_apply(M: mat34, p: wp.vec3):
    return wp.vec3(M[0, 0] * p[0] + M[0, 1] * p[1] + M[0, 2] * p[2] + M[0, 3],
                   M[1, 0] * p[0] + M[1, 1] * p[1] + M[1, 2] * p[2] + M[1, 3],
                   M[2, 0] * p[0] + M[2, 1] * p[1] + M[2, 2] * p[2] + M[2, 3])


@wp.kernel
def k_B(p0: wp.array(dtype=wp.vec3), c4: wp.array(dtype=wp.vec4i), w4: wp.array(dtype=wp.vec4),
        F34: wp.array(dtype=mat34), x: wp.array(dtype=wp.vec3), X: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3)):
    v = wp.tid()
    p = p0[v]
    ms = c4[v]
    ws = w4[v]
    acc = p
    for k in range(4):
        m = ms[k]
        if m < 0:
            acc = acc + lbs_pts(m, ws[k], p, x, X)
        else:
            acc = acc + ws[k] * (m34_apply(F34[m], p) - p)
    out[v] = acc


@wp.kernel
def k_B2(n: int, p0: wp.array(dtype=wp.vec3), c4: wp.array(dtype=wp.vec4i), w4: wp.array(dtype=wp.vec4),
         F34: wp.array(dtype=mat34), x: wp.array(dtype=wp.vec3), X: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3)):
    # two vertices per thread, the second half a grid away (coalesced)
    t = wp.tid()
    half = (n + 1) / 2
    for r in range(2):
        v = t + r * half
        if v < n:
            p = p0[v]
            ms = c4[v]
            ws = w4[v]
            acc = p
            for k in range(4):
                m = ms[k]
                if m < 0:
                    acc = acc + lbs_pts(m, ws[k], p, x, X)
                else:
                    acc = acc + ws[k] * (m34_apply(F34[m], p) - p)
            out[v] = acc


@wp.kernel
def k_C(p0: wp.array(dtype=wp.vec3), c4: wp.array(dtype=wp.vec4i), w4: wp.array(dtype=wp.vec4),
        dT: wp.array(dtype=wp.transform), x: wp.array(dtype=wp.vec3), X: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3)):
    v = wp.tid()
    p = p0[v]
    ms = c4[v]
    ws = w4[v]
    acc = p
    for k in range(4):
        m = ms[k]
        if m < 0:
            acc = acc + lbs_pts(m, ws[k], p, x, X)
        else:
            acc = acc + ws[k] * (wp.transform_point(dT[m], p) - p)
    out[v] = acc


@wp.kernel
def k_D(p0: wp.array(dtype=wp.vec3), c4: wp.array(dtype=wp.vec4i), w4: wp.array(dtype=wp.vec4),
        pose: wp.array(dtype=wp.transform), rest_inv: wp.array(dtype=wp.transform), x: wp.array(dtype=wp.vec3),
        X: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3)):
    # fused: no delta kernel, T (T0^-1 p0) per connection
    v = wp.tid()
    p = p0[v]
    ms = c4[v]
    ws = w4[v]
    acc = p
    for k in range(4):
        m = ms[k]
        if m < 0:
            acc = acc + lbs_pts(m, ws[k], p, x, X)
        else:
            acc = acc + ws[k] * (wp.transform_point(pose[m], wp.transform_point(rest_inv[m], p)) - p)
    out[v] = acc


@wp.kernel
def k_deltas(pose: wp.array(dtype=wp.transform), rest: wp.array(dtype=wp.transform), dR: wp.array(dtype=wp.mat33),
             dt: wp.array(dtype=wp.vec3), F34: wp.array(dtype=mat34), qr: wp.array(dtype=wp.quat), qd: wp.array(dtype=wp.quat),
             Q8: wp.array(dtype=vec8)):
    k = wp.tid()
    d = pose[k] * wp.transform_inverse(rest[k])
    r = wp.transform_get_rotation(d)
    t = wp.transform_get_translation(d)
    R = wp.quat_to_matrix(r)
    dR[k] = R
    dt[k] = t
    F34[k] = mat34(R[0, 0], R[0, 1], R[0, 2], t[0], R[1, 0], R[1, 1], R[1, 2], t[1], R[2, 0], R[2, 1], R[2, 2], t[2])
    dd = 0.5 * wp.quat(t[0], t[1], t[2], 0.0) * r
    qr[k] = r
    qd[k] = dd
    Q8[k] = vec8(r[0], r[1], r[2], r[3], dd[0], dd[1], dd[2], dd[3])


@wp.func
def qdot(a: wp.quat, b: wp.quat):
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2] + a[3] * b[3]


@wp.func
def dq_apply(r: wp.quat, d: wp.quat, p: wp.vec3):
    n2 = qdot(r, r)
    rc = wp.quat(-r[0], -r[1], -r[2], r[3])
    a = r * wp.quat(p[0], p[1], p[2], 0.0) * rc
    b = d * rc
    return (wp.vec3(a[0], a[1], a[2]) + 2.0 * wp.vec3(b[0], b[1], b[2])) / n2


@wp.kernel
def k_Q0(p0: wp.array(dtype=wp.vec3), c4: wp.array(dtype=wp.vec4i), w4: wp.array(dtype=wp.vec4),
         qr: wp.array(dtype=wp.quat), qd: wp.array(dtype=wp.quat), x: wp.array(dtype=wp.vec3), X: wp.array(dtype=wp.vec3),
         out: wp.array(dtype=wp.vec3)):
    v = wp.tid()
    p = p0[v]
    ms = c4[v]
    ws = w4[v]
    acc = p
    r = wp.quat(0.0, 0.0, 0.0, 0.0)
    d = wp.quat(0.0, 0.0, 0.0, 0.0)
    W = float(0.0)
    piv = wp.quat(0.0, 0.0, 0.0, 1.0)
    have = int(0)
    for k in range(4):
        m = ms[k]
        w = ws[k]
        if m < 0:
            acc = acc + lbs_pts(m, w, p, x, X)
        else:
            q = qr[m]
            if have == 0:
                piv = q
                have = 1
            s = w
            if qdot(q, piv) < 0.0:
                s = -w
            r = r + s * q
            d = d + s * qd[m]
            W = W + w
    if W > 1.0e-20:
        acc = acc + W * (dq_apply(r, d, p) - p)
    out[v] = acc


@wp.kernel
def k_Q1(p0: wp.array(dtype=wp.vec3), c4: wp.array(dtype=wp.vec4i), w4: wp.array(dtype=wp.vec4),
         Q8: wp.array(dtype=vec8), x: wp.array(dtype=wp.vec3), X: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3)):
    v = wp.tid()
    p = p0[v]
    ms = c4[v]
    ws = w4[v]
    acc = p
    r = wp.quat(0.0, 0.0, 0.0, 0.0)
    d = wp.quat(0.0, 0.0, 0.0, 0.0)
    W = float(0.0)
    piv = wp.quat(0.0, 0.0, 0.0, 1.0)
    have = int(0)
    for k in range(4):
        m = ms[k]
        w = ws[k]
        if m < 0:
            acc = acc + lbs_pts(m, w, p, x, X)
        else:
            e = Q8[m]
            q = wp.quat(e[0], e[1], e[2], e[3])
            if have == 0:
                piv = q
                have = 1
            s = w
            if qdot(q, piv) < 0.0:
                s = -w
            r = r + s * q
            d = d + s * wp.quat(e[4], e[5], e[6], e[7])
            W = W + w
    if W > 1.0e-20:
        acc = acc + W * (dq_apply(r, d, p) - p)
    out[v] = acc


@wp.kernel
def k_Q2(p0: wp.array(dtype=wp.vec3), c4: wp.array(dtype=wp.vec4i), w4: wp.array(dtype=wp.vec4),
         pose: wp.array(dtype=wp.transform), rest_inv: wp.array(dtype=wp.transform), x: wp.array(dtype=wp.vec3),
         X: wp.array(dtype=wp.vec3), out: wp.array(dtype=wp.vec3)):
    # fused: the dual quaternion of ΔT from the pose and the rest inverse, per connection
    v = wp.tid()
    p = p0[v]
    ms = c4[v]
    ws = w4[v]
    acc = p
    r = wp.quat(0.0, 0.0, 0.0, 0.0)
    d = wp.quat(0.0, 0.0, 0.0, 0.0)
    W = float(0.0)
    piv = wp.quat(0.0, 0.0, 0.0, 1.0)
    have = int(0)
    for k in range(4):
        m = ms[k]
        w = ws[k]
        if m < 0:
            acc = acc + lbs_pts(m, w, p, x, X)
        else:
            T = pose[m] * rest_inv[m]
            q = wp.transform_get_rotation(T)
            t = wp.transform_get_translation(T)
            if have == 0:
                piv = q
                have = 1
            s = w
            if qdot(q, piv) < 0.0:
                s = -w
            r = r + s * q
            d = d + (0.5 * s) * (wp.quat(t[0], t[1], t[2], 0.0) * q)
            W = W + w
    if W > 1.0e-20:
        acc = acc + W * (dq_apply(r, d, p) - p)
    out[v] = acc


FMAX = 64
BD = 256


@wp.kernel
def k_T(n: int, p0: wp.array(dtype=wp.vec3), c4: wp.array(dtype=wp.vec4i), w4: wp.array(dtype=wp.vec4),
        F12: wp.array(dtype=vec12), out: wp.array(dtype=wp.vec3)):
    # frame data staged in shared memory by the block, gathered from there
    blk, lane = wp.tid()
    t = wp.tile_load(F12, shape=FMAX, storage="shared")
    v = blk * wp.block_dim() + lane
    if v < n:
        p = p0[v]
        ms = c4[v]
        ws = w4[v]
        acc = p
        for k in range(4):
            M = wp.tile_extract(t, ms[k])
            q = wp.vec3(M[0] * p[0] + M[1] * p[1] + M[2] * p[2] + M[3],
                        M[4] * p[0] + M[5] * p[1] + M[6] * p[2] + M[7],
                        M[8] * p[0] + M[9] * p[1] + M[10] * p[2] + M[11])
            acc = acc + ws[k] * (q - p)
        out[v] = acc


@wp.kernel
def k_TQ(n: int, p0: wp.array(dtype=wp.vec3), c4: wp.array(dtype=wp.vec4i), w4: wp.array(dtype=wp.vec4),
         Q8: wp.array(dtype=vec8), out: wp.array(dtype=wp.vec3)):
    blk, lane = wp.tid()
    t = wp.tile_load(Q8, shape=FMAX, storage="shared")
    v = blk * wp.block_dim() + lane
    if v < n:
        p = p0[v]
        ms = c4[v]
        ws = w4[v]
        r = wp.quat(0.0, 0.0, 0.0, 0.0)
        d = wp.quat(0.0, 0.0, 0.0, 0.0)
        W = float(0.0)
        piv = wp.quat(0.0, 0.0, 0.0, 1.0)
        for k in range(4):
            e = wp.tile_extract(t, ms[k])
            q = wp.quat(e[0], e[1], e[2], e[3])
            if k == 0:
                piv = q
            s = ws[k]
            if qdot(q, piv) < 0.0:
                s = -ws[k]
            r = r + s * q
            d = d + s * wp.quat(e[4], e[5], e[6], e[7])
            W = W + ws[k]
        out[v] = p + W * (dq_apply(r, d, p) - p)


@wp.kernel
def k_S12(p0: wp.array(dtype=wp.vec3), c4: wp.array(dtype=wp.vec4i), w4: wp.array(dtype=wp.vec4),
          S: wp.array2d(dtype=float), out: wp.array(dtype=wp.vec3)):
    # frame data as structure of arrays: S[c, m], 12 rows (R row-major, then t)
    v = wp.tid()
    p = p0[v]
    ms = c4[v]
    ws = w4[v]
    acc = p
    for k in range(4):
        m = ms[k]
        q = wp.vec3(S[0, m] * p[0] + S[1, m] * p[1] + S[2, m] * p[2] + S[9, m],
                    S[3, m] * p[0] + S[4, m] * p[1] + S[5, m] * p[2] + S[10, m],
                    S[6, m] * p[0] + S[7, m] * p[1] + S[8, m] * p[2] + S[11, m])
        acc = acc + ws[k] * (q - p)
    out[v] = acc


@wp.kernel
def k_S7(p0: wp.array(dtype=wp.vec3), c4: wp.array(dtype=wp.vec4i), w4: wp.array(dtype=wp.vec4),
         S: wp.array2d(dtype=float), out: wp.array(dtype=wp.vec3)):
    # SoA transforms: rows qx qy qz qw tx ty tz
    v = wp.tid()
    p = p0[v]
    ms = c4[v]
    ws = w4[v]
    acc = p
    for k in range(4):
        m = ms[k]
        r = wp.quat(S[0, m], S[1, m], S[2, m], S[3, m])
        q = wp.quat_rotate(r, p) + wp.vec3(S[4, m], S[5, m], S[6, m])
        acc = acc + ws[k] * (q - p)
    out[v] = acc


@wp.kernel
def k_SQ8(p0: wp.array(dtype=wp.vec3), c4: wp.array(dtype=wp.vec4i), w4: wp.array(dtype=wp.vec4),
          S: wp.array2d(dtype=float), out: wp.array(dtype=wp.vec3)):
    # SoA dual quaternions: rows r (4) then d (4)
    v = wp.tid()
    p = p0[v]
    ms = c4[v]
    ws = w4[v]
    r = wp.quat(0.0, 0.0, 0.0, 0.0)
    d = wp.quat(0.0, 0.0, 0.0, 0.0)
    W = float(0.0)
    piv = wp.quat(0.0, 0.0, 0.0, 1.0)
    for k in range(4):
        m = ms[k]
        q = wp.quat(S[0, m], S[1, m], S[2, m], S[3, m])
        if k == 0:
            piv = q
        s = ws[k]
        if qdot(q, piv) < 0.0:
            s = -ws[k]
        r = r + s * q
        d = d + s * wp.quat(S[4, m], S[5, m], S[6, m], S[7, m])
        W = W + ws[k]
    out[v] = p + W * (dq_apply(r, d, p) - p)


@wp.kernel
def k_soa(dT: wp.array(dtype=wp.transform), F34: wp.array(dtype=mat34), qr: wp.array(dtype=wp.quat), qd: wp.array(dtype=wp.quat),
          S7: wp.array2d(dtype=float), S12: wp.array2d(dtype=float), S8: wp.array2d(dtype=float)):
    k = wp.tid()
    T = dT[k]
    for c in range(4):
        S7[c, k] = T[3 + c]
    for c in range(3):
        S7[4 + c, k] = T[c]
    M = F34[k]
    for i in range(3):
        for j in range(3):
            S12[i * 3 + j, k] = M[i, j]
        S12[9 + i, k] = M[i, 3]
    a = qr[k]
    b = qd[k]
    for c in range(4):
        S8[c, k] = a[c]
        S8[4 + c, k] = b[c]


def timeit(fn, reps=30):
    fn()
    wp.synchronize_device(dev)
    if dev.is_cpu:
        t0 = time.perf_counter(); fn(); return time.perf_counter() - t0
    with wp.ScopedCapture(device=dev) as cap:
        for _ in range(10):
            fn()
    g = cap.graph
    wp.capture_launch(g)
    wp.synchronize_device(dev)
    best = 1e9
    for _ in range(reps):
        t0 = time.perf_counter()
        wp.capture_launch(g)
        wp.synchronize_device(dev)
        best = min(best, time.perf_counter() - t0)
    return best / 10


PEAK = 3.35e12
F = 64
for V in ([int(float(a)) for a in sys.argv[2:]] or [1_000_000, 4_194_304]):
    rng = np.random.default_rng(0)
    p0 = wp.array(rng.uniform(-1, 1, (V, 3)).astype(np.float32), dtype=wp.vec3, device=dev)
    fidx = ((rng.integers(0, F, size=(V, 1)) + np.arange(4) * (F // 4)) % F).astype(np.int32)
    c4 = wp.array(fidx, dtype=wp.vec4i, device=dev)
    w = rng.uniform(0.1, 1, (V, 4)); w /= w.sum(1, keepdims=True)
    w4 = wp.array(w.astype(np.float32), dtype=wp.vec4, device=dev)
    out = wp.zeros(V, dtype=wp.vec3, device=dev)
    from scipy.spatial.transform import Rotation
    T0 = np.concatenate([rng.uniform(-1, 1, (F, 3)), Rotation.random(F, random_state=1).as_quat()], 1)
    T = np.concatenate([rng.uniform(-1, 1, (F, 3)), Rotation.random(F, random_state=2).as_quat()], 1)
    pose = wp.array(T.astype(np.float32), dtype=wp.transform, device=dev)
    rest = wp.array(T0.astype(np.float32), dtype=wp.transform, device=dev)
    r0 = Rotation.from_quat(T0[:, 3:]).inv()
    rinv = np.concatenate([-r0.apply(T0[:, :3]), r0.as_quat()], 1)
    rest_inv = wp.array(rinv.astype(np.float32), dtype=wp.transform, device=dev)
    dR = wp.zeros(F, dtype=wp.mat33, device=dev); dt = wp.zeros(F, dtype=wp.vec3, device=dev)
    F34 = wp.zeros(F, dtype=mat34, device=dev); F12 = wp.zeros(F, dtype=vec12, device=dev); qr = wp.zeros(F, dtype=wp.quat, device=dev)
    qd = wp.zeros(F, dtype=wp.quat, device=dev); Q8 = wp.zeros(F, dtype=vec8, device=dev)
    dT = wp.zeros(F, dtype=wp.transform, device=dev)
    xs = wp.zeros(4, dtype=wp.vec3, device=dev)
    deltas = lambda: wp.launch(k_deltas, F, inputs=[pose, rest, dR, dt, F34, qr, qd, Q8], device=dev)
    deltas()
    F12.assign(F34.numpy().reshape(F, 12))
    d_np = np.concatenate([F34.numpy()[:, :, 3], Rotation.from_matrix(F34.numpy()[:, :, :3].astype(np.float64)).as_quat()], 1)
    dT.assign(d_np.astype(np.float32))
    S7 = wp.zeros((7, F), dtype=float, device=dev); S12 = wp.zeros((12, F), dtype=float, device=dev); S8 = wp.zeros((8, F), dtype=float, device=dev)
    wp.launch(k_soa, F, inputs=[dT, F34, qr, qd, S7, S12, S8], device=dev)
    nb = V * 56
    bd = 1 if dev.is_cpu else BD
    res = {}
    cases = {
        "copy vec3 (24 B/v)": (lambda: wp.copy(out, p0), V * 24),
        "stream 56 B/v": (lambda: wp.launch(k_stream, V, inputs=[p0, c4, w4, out], device=dev), nb),
        "A lbs dR+dt": (lambda: wp.launch(k_A, V, inputs=[p0, c4, w4, dR, dt, xs, xs, out], device=dev), nb),
        "A+deltas": (lambda: (deltas(), wp.launch(k_A, V, inputs=[p0, c4, w4, dR, dt, xs, xs, out], device=dev)), nb),
        "B lbs mat34": (lambda: wp.launch(k_B, V, inputs=[p0, c4, w4, F34, xs, xs, out], device=dev), nb),
        "B+deltas": (lambda: (deltas(), wp.launch(k_B, V, inputs=[p0, c4, w4, F34, xs, xs, out], device=dev)), nb),
        "B bd128": (lambda: wp.launch(k_B, V, inputs=[p0, c4, w4, F34, xs, xs, out], device=dev, block_dim=128), nb),
        "B bd512": (lambda: wp.launch(k_B, V, inputs=[p0, c4, w4, F34, xs, xs, out], device=dev, block_dim=512), nb),
        "B2 2v/thread": (lambda: wp.launch(k_B2, (V + 1) // 2, inputs=[V, p0, c4, w4, F34, xs, xs, out], device=dev), nb),
        "C lbs transform": (lambda: wp.launch(k_C, V, inputs=[p0, c4, w4, dT, xs, xs, out], device=dev), nb),
        "D lbs fused": (lambda: wp.launch(k_D, V, inputs=[p0, c4, w4, pose, rest_inv, xs, xs, out], device=dev), nb),
        "Q0 dq 2 quats": (lambda: wp.launch(k_Q0, V, inputs=[p0, c4, w4, qr, qd, xs, xs, out], device=dev), nb),
        "Q0+deltas": (lambda: (deltas(), wp.launch(k_Q0, V, inputs=[p0, c4, w4, qr, qd, xs, xs, out], device=dev)), nb),
        "Q1 dq vec8": (lambda: wp.launch(k_Q1, V, inputs=[p0, c4, w4, Q8, xs, xs, out], device=dev), nb),
        "Q1+deltas": (lambda: (deltas(), wp.launch(k_Q1, V, inputs=[p0, c4, w4, Q8, xs, xs, out], device=dev)), nb),
        "T lbs shared mat34": (lambda: wp.launch_tiled(k_T, dim=[(V + bd - 1) // bd], inputs=[V, p0, c4, w4, F12, out], device=dev, block_dim=bd), nb),
        "T+deltas": (lambda: (deltas(), wp.launch_tiled(k_T, dim=[(V + bd - 1) // bd], inputs=[V, p0, c4, w4, F12, out], device=dev, block_dim=bd)), nb),
        "TQ dq shared vec8": (lambda: wp.launch_tiled(k_TQ, dim=[(V + bd - 1) // bd], inputs=[V, p0, c4, w4, Q8, out], device=dev, block_dim=bd), nb),
        "TQ+deltas": (lambda: (deltas(), wp.launch_tiled(k_TQ, dim=[(V + bd - 1) // bd], inputs=[V, p0, c4, w4, Q8, out], device=dev, block_dim=bd)), nb),
        "S12 lbs SoA matrix": (lambda: wp.launch(k_S12, V, inputs=[p0, c4, w4, S12, out], device=dev), nb),
        "S12+deltas": (lambda: (deltas(), wp.launch(k_S12, V, inputs=[p0, c4, w4, S12, out], device=dev)), nb),
        "S7 lbs SoA quat": (lambda: wp.launch(k_S7, V, inputs=[p0, c4, w4, S7, out], device=dev), nb),
        "S7+deltas": (lambda: (deltas(), wp.launch(k_S7, V, inputs=[p0, c4, w4, S7, out], device=dev)), nb),
        "S7 bd128": (lambda: wp.launch(k_S7, V, inputs=[p0, c4, w4, S7, out], device=dev, block_dim=128), nb),
        "SQ8 dq SoA": (lambda: wp.launch(k_SQ8, V, inputs=[p0, c4, w4, S8, out], device=dev), nb),
        "SQ8+deltas": (lambda: (deltas(), wp.launch(k_SQ8, V, inputs=[p0, c4, w4, S8, out], device=dev)), nb),
        "C+deltas": (lambda: (deltas(), wp.launch(k_C, V, inputs=[p0, c4, w4, dT, xs, xs, out], device=dev)), nb),
        "Q2 dq fused": (lambda: wp.launch(k_Q2, V, inputs=[p0, c4, w4, pose, rest_inv, xs, xs, out], device=dev), nb),
    }
    # correctness of the fused/packed variants against A / Q0
    outs = {}
    for name in ["A lbs dR+dt", "B lbs mat34", "B2 2v/thread", "D lbs fused", "Q0 dq 2 quats", "Q1 dq vec8", "Q2 dq fused", "T lbs shared mat34", "TQ dq shared vec8", "S12 lbs SoA matrix", "S7 lbs SoA quat", "SQ8 dq SoA", "C lbs transform"]:
        cases[name][0](); outs[name] = out.numpy().copy()
    print(f"V={V}: |B-A|={np.abs(outs['B lbs mat34']-outs['A lbs dR+dt']).max():.2e} |B2-A|={np.abs(outs['B2 2v/thread']-outs['A lbs dR+dt']).max():.2e}"
          f" |D-A|={np.abs(outs['D lbs fused']-outs['A lbs dR+dt']).max():.2e} |Q1-Q0|={np.abs(outs['Q1 dq vec8']-outs['Q0 dq 2 quats']).max():.2e}"
          f" |Q2-Q0|={np.abs(outs['Q2 dq fused']-outs['Q0 dq 2 quats']).max():.2e}"
          f" |T-A|={np.abs(outs['T lbs shared mat34']-outs['A lbs dR+dt']).max():.2e} |TQ-Q0|={np.abs(outs['TQ dq shared vec8']-outs['Q0 dq 2 quats']).max():.2e}"
          f" |S12-A|={np.abs(outs['S12 lbs SoA matrix']-outs['A lbs dR+dt']).max():.2e} |S7-A|={np.abs(outs['S7 lbs SoA quat']-outs['A lbs dR+dt']).max():.2e}"
          f" |C-A|={np.abs(outs['C lbs transform']-outs['A lbs dR+dt']).max():.2e} |SQ8-Q0|={np.abs(outs['SQ8 dq SoA']-outs['Q0 dq 2 quats']).max():.2e}")
    for rnd in range(2):
        for name, (fn, b) in cases.items():
            t = timeit(fn)
            res.setdefault(name, []).append(t)
    for name, (fn, b) in cases.items():
        t = min(res[name])
        print(f"V={V:>8} {name:22s} {t*1e6:8.2f} us  {b/t/1e9:7.1f} GB/s  frac {b/t/PEAK:.3f}  (runs: {', '.join(f'{x*1e6:.1f}' for x in res[name])})")
    sys.stdout.flush()
