"""Skinning throughput: linear, dual-quaternion, point and mixed skinning and the Gᵀ scatter.

Every vertex has 4 influences. Each case is timed on the Warp device (graph-captured on CUDA) and
beside it a vectorised NumPy implementation of the same work, in the same process. Effective GB/s
counts the bytes of every array the kernel reads or writes once (a lower bound of the traffic).
"""

from __future__ import annotations

import json
import sys

import numpy as np

from ._common import add_common_arguments, best_time, machine_info, peak_bandwidth, print_results

CASES = ("linear", "dual-quaternion", "dib", "point", "mixed", "scatter")


def add_arguments(parser):
    add_common_arguments(parser)
    parser.add_argument("--vertices", type=float, nargs="+", default=None, help="vertex counts (default 1e4 1e5, and 1e6 on CUDA)")
    parser.add_argument("--frames", type=int, default=64, help="number of rigid frames (default %(default)s)")
    parser.add_argument("--cases", nargs="+", choices=CASES, default=list(CASES))
    parser.add_argument("--no-numpy", action="store_true", help="skip the NumPy reference")
    parser.add_argument("--numpy-max", type=float, default=4e6, help="skip the NumPy reference above this many vertices (default %(default)g)")


def make_problem(V: int, F: int, case: str, seed: int = 0):
    """Random skin of V vertices with 4 influences each; returns (p0, idx (V,4), w (V,4), T0, T, X, x)."""
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(seed)
    P = max(4, V // 4)
    p0 = rng.uniform(-1, 1, size=(V, 3))
    w = rng.uniform(0.1, 1.0, size=(V, 4))
    w /= w.sum(1, keepdims=True)
    # four distinct masters per vertex
    fidx = (rng.integers(0, F, size=(V, 1)) + np.arange(4) * max(1, F // 4)) % F
    pidx = (rng.integers(0, P, size=(V, 1)) + np.arange(4) * (P // 4)) % P
    if case in ("linear", "dual-quaternion", "dib", "scatter"):
        master = fidx
    elif case == "point":
        master = -1 - pidx
    else:  # mixed: two frames and two points
        master = np.concatenate([fidx[:, :2], -1 - pidx[:, 2:]], axis=1)
    T0 = np.concatenate([rng.uniform(-1, 1, (F, 3)), Rotation.random(F, random_state=1).as_quat()], 1)
    T = np.concatenate([rng.uniform(-1, 1, (F, 3)), (Rotation.from_rotvec(rng.normal(size=(F, 3)) * 0.5) * Rotation.from_quat(T0[:, 3:])).as_quat()], 1)
    X = rng.uniform(-1, 1, size=(P, 3))
    x = X + 0.05 * rng.normal(size=(P, 3))
    return p0, master, w, T0, T, X, x


def csr_weights(master, w, F: int, P: int):
    """:class:`SkinWeights` of a problem whose vertices have 4 distinct masters each (``master`` (V, 4):
    frame k ≥ 0 or point −1 − j; ``w`` (V, 4) summing to 1), in the order ``make_skin_weights`` gives:
    per vertex, frames first by decreasing weight, then points. O(V), for the benchmark's large sizes."""
    from ..skinning.weights import SkinWeights

    V = len(master)
    order = np.argsort((master < 0) * 2.0 + (1.0 - w), axis=1, kind="stable")
    m = np.take_along_axis(master, order, 1).ravel().astype(np.int32)
    ww = np.take_along_axis(w, order, 1).ravel()
    start = np.arange(0, 4 * V + 1, 4, dtype=np.int64)
    if start[-1] > np.iinfo(np.int32).max:
        raise ValueError(f"{V} vertices × 4 connections overflow the int32 offsets")
    return SkinWeights(num_vertices=V, num_frames=int(F), num_points=int(P), start=start.astype(np.int32), master=m,
                       weight=ww, base_weight=np.zeros(V), sources={"frames": int((m >= 0).sum()), "points": int((m < 0).sum()),
                                                               "elements": 0})


# ----------------------------------------------------------------------------- NumPy reference
def _qmul(a, b):
    av, aw = a[..., :3], a[..., 3:]
    bv, bw = b[..., :3], b[..., 3:]
    return np.concatenate([aw * bv + bw * av + np.cross(av, bv), aw * bw - np.sum(av * bv, -1, keepdims=True)], -1)


def numpy_deltas(T0, T):
    from scipy.spatial.transform import Rotation

    r = (Rotation.from_quat(T[:, 3:]) * Rotation.from_quat(T0[:, 3:]).inv())
    dR = r.as_matrix()
    t = T[:, :3] - r.apply(T0[:, :3])
    rq = r.as_quat()
    d = 0.5 * _qmul(np.concatenate([t, np.zeros((len(t), 1))], 1), rq)
    return dR, t, rq, d


def numpy_skin(case, p0, master, w, deltas, X, x):
    dR, t, rq, dq = deltas
    out = p0.copy()
    fr = master >= 0
    k = np.where(fr, master, 0)
    j = np.where(fr, 0, -1 - master)
    pw = np.where(fr, 0.0, w)
    out += np.einsum("vc,vci->vi", pw, x[j] - X[j])
    if case == "dib":
        return out + _numpy_dib(p0, np.where(fr, w, 0.0), rq[k], dq[k])
    if case == "dual-quaternion":
        fw = np.where(fr, w, 0.0)
        rk = rq[k]
        piv = rk[np.arange(len(p0)), np.argmax(fw, 1)]
        s = np.where(np.sum(rk * piv[:, None], -1) < 0, -fw, fw)
        r = np.einsum("vc,vcq->vq", s, rk)
        d = np.einsum("vc,vcq->vq", s, dq[k])
        m = np.sum(r * r, 1, keepdims=True)
        rc = r * [-1, -1, -1, 1]
        P = np.concatenate([p0, np.zeros((len(p0), 1))], 1)
        moved = (_qmul(_qmul(r, P), rc)[:, :3] + 2 * _qmul(d, rc)[:, :3]) / m
        out += fw.sum(1, keepdims=True) * (moved - p0)
    else:
        fw = np.where(fr, w, 0.0)
        moved = np.einsum("vcij,vj->vci", dR[k], p0) + t[k]
        out += np.einsum("vc,vci->vi", fw, moved - p0[:, None])
    return out


def _dq_exp(a, b):
    th2 = np.sum(a * a, -1, keepdims=True)
    th = np.sqrt(th2)
    small = th2 < 1e-12
    ths = np.where(small, 1.0, th)
    s = np.where(small, 1 - th2 / 6, np.sin(ths) / ths)
    g = np.where(small, -1 / 3 + th2 / 30, (np.cos(ths) - np.sin(ths) / ths) / ths**2)
    c = np.where(small, 1 - th2 / 2, np.cos(ths))
    ab = np.sum(a * b, -1, keepdims=True)
    return np.concatenate([s * a, c], -1), np.concatenate([s * b + g * ab * a, -s * ab], -1)


def _dq_log(r, d):
    rv = r[..., :3]
    n2 = np.sum(rv * rv, -1, keepdims=True)
    small = n2 < 1e-12
    n = np.where(small, 1.0, np.sqrt(n2))
    th = np.arctan2(n, r[..., 3:])
    a = np.where(small, rv, rv * th / n)
    ths = np.where(small, 1.0, th)
    s = np.where(small, 1 - n2 / 6, np.sin(ths) / ths)
    g = np.where(small, -1 / 3 + n2 / 30, (np.cos(ths) - np.sin(ths) / ths) / ths**2)
    ab = -d[..., 3:] / s
    return a, (d[..., :3] - g * ab * a) / s


def _numpy_dib(p0, fw, rk, dk, iterations=3):
    """Vectorised iterative dual-quaternion blend (the frame part W (b(p0) − p0)), as the kernel does."""
    conj = np.array([-1.0, -1.0, -1.0, 1.0])
    W = fw.sum(1, keepdims=True)
    piv = rk[:, :1]
    s = np.where(np.sum(rk * piv, -1) < 0, -fw, fw)
    r = np.einsum("vc,vcq->vq", s, rk)
    d = np.einsum("vc,vcq->vq", s, dk)
    n = np.linalg.norm(r, axis=1, keepdims=True)
    rb, db = r / n, d / n
    db = db - np.sum(rb * db, 1, keepdims=True) * rb
    for _ in range(iterations):
        sg = np.where(np.sum(rk * rb[:, None], -1, keepdims=True) < 0, -1.0, 1.0)
        q, e = sg * rk, sg * dk
        er = _qmul(rb[:, None] * conj, q)
        ed = _qmul(rb[:, None] * conj, e) + _qmul(db[:, None] * conj, q)
        la, lb = _dq_log(er, ed)
        wn = (fw / W)[..., None]
        xr, xd = _dq_exp((wn * la).sum(1), (wn * lb).sum(1))
        rb, db = _qmul(rb, xr), _qmul(rb, xd) + _qmul(db, xr)
    P = np.concatenate([p0, np.zeros((len(p0), 1))], 1)
    moved = _qmul(_qmul(rb, P), rb * conj)[:, :3] + 2 * _qmul(db, rb * conj)[:, :3]
    return W * (moved - p0)


def numpy_scatter(p0, master, w, deltas, T, f, F):
    dR, t, _, _ = deltas
    k = master
    l = np.einsum("vcij,vj->vci", dR[k], p0) + t[k] - T[k, :3]
    force = w[..., None] * f[:, None, :]
    torque = np.cross(l, force)
    out = np.zeros((F, 6))
    for a in range(3):
        out[:, a] = np.bincount(k.ravel(), force[..., a].ravel(), minlength=F)
        out[:, 3 + a] = np.bincount(k.ravel(), torque[..., a].ravel(), minlength=F)
    return out


# ----------------------------------------------------------------------------- Warp
def bytes_moved(case, V, F, P, nc, csr=False):
    """Bytes the kernel must read or write at least once: per vertex p0 and the output (or the
    force input of the scatter), the CSR offsets only when the kernel reads them (``csr``; a fixed
    stride of 4 does not), per connection a master index and a weight, and the master tables."""
    per_vertex = 12 + 12 + (4 if csr else 0)
    conn = nc * (4 + 4)
    masters = F * (28 + 28) + (P * 24 if case in ("point", "mixed") else 0)  # poses and rest poses
    if case == "scatter":
        masters += F * 24
    return V * per_vertex + conn + masters


def run_case(case, V, F, device, repeat, with_numpy):
    import warp as wp

    from ..skinning import Skin, make_skin_weights

    p0, master, w, T0, T, X, x = make_problem(V, F, case)
    m = master.ravel()
    P = len(X)
    if V <= 2_000_000:  # the public, validating constructor
        vv = np.repeat(np.arange(V), 4)
        wf = w.ravel()
        fr = m >= 0
        weights = make_skin_weights(
            V, num_frames=F, num_points=P, frames=(vv[fr], m[fr], wf[fr]), points=(vv[~fr], -1 - m[~fr], wf[~fr]) if (~fr).any() else None
        )
    else:  # millions of vertices: the same CSR tables built directly (make_skin_weights' sort costs minutes here)
        weights = csr_weights(master, w, F, P)
    blending = case if case in ("dual-quaternion", "dib") else "linear"
    skin = Skin(p0, weights, frame_rest_poses=T0, point_rest_positions=X, blending=blending, device=device)
    skin.set_masters(T, x)
    out = wp.zeros(V, dtype=wp.vec3, device=skin.device)
    sync = lambda: wp.synchronize_device(skin.device)  # noqa: E731
    if case == "scatter":
        f = np.random.default_rng(5).normal(size=(V, 3))
        fw = wp.zeros(F, dtype=wp.types.vector(6, wp.float32), device=skin.device)
        pf = wp.zeros(max(P, 1), dtype=wp.vec3, device=skin.device)
        fd = wp.array(f.astype(np.float32), dtype=wp.vec3, device=skin.device)

        def work():
            fw.zero_()
            skin.launch_scatter(fd, fw, pf)
    else:

        def work():
            skin.launch_frame_deltas()
            skin.launch_positions(out)

    reps = repeat or (20 if skin.device.is_cuda else max(3, int(2e6 // V)))
    if skin.device.is_cuda:
        work()
        with wp.ScopedCapture(device=skin.device) as cap:
            for _ in range(10):
                work()
        t = best_time(lambda: wp.capture_launch(cap.graph), repeat=reps, sync=sync) / 10
        t_kernel = None
        if case != "scatter":  # the skinning kernel alone, without the per-frame delta update
            with wp.ScopedCapture(device=skin.device) as cap1:
                for _ in range(10):
                    skin.launch_positions(out)
            t_kernel = best_time(lambda: wp.capture_launch(cap1.graph), repeat=reps, sync=sync) / 10
    else:
        t = best_time(work, repeat=reps, sync=sync)
        t_kernel = None
    # check the result against NumPy (correctness guard for the benchmark itself)
    deltas = numpy_deltas(T0, T)
    row = {"case": case, "vertices": V, "warp_ms": 1e3 * t, "Mvert/s": V / t / 1e6}
    nb = bytes_moved(case, V, F, P, len(m), csr=skin._stride == 0)
    row["GB/s"] = nb / t / 1e9
    peak = peak_bandwidth(skin.device)
    if peak:
        row["bw_frac"] = nb / t / peak
        if t_kernel:
            row["kernel_ms"] = 1e3 * t_kernel
            row["kernel_bw_frac"] = nb / t_kernel / peak
    if with_numpy:
        if case == "scatter":
            ref = lambda: numpy_scatter(p0, master, w, deltas, T, f, F)  # noqa: E731
        else:
            ref = lambda: numpy_skin(case, p0, master, w, deltas, X, x)  # noqa: E731
        tn = best_time(lambda: (numpy_deltas(T0, T), ref()), repeat=2 if V >= 1e6 else 3)
        got = fw.numpy()[:F] if case == "scatter" else out.numpy()
        want = ref()
        err = np.abs(got - want).max() / max(np.abs(want).max(), 1e-30)
        row.update({"numpy_ms": 1e3 * tn, "speedup": tn / t, "rel_err": err})
    return row


def main(args) -> int:
    from ..device import init_warp, resolve_device
    from ..errors import InputError

    if args.frames < 4:
        raise InputError(f"--frames must be at least 4 (4 distinct influences per vertex), got {args.frames}")

    init_warp()
    device = resolve_device(args.device)
    sizes = args.vertices or ([1e4, 1e5, 1e6] if device.is_cuda else [1e4, 1e5])
    rows = []
    for V in sizes:
        for case in args.cases:
            with_numpy = not args.no_numpy and V <= args.numpy_max
            rows.append(run_case(case, int(V), args.frames, device, args.repeat, with_numpy))
            if args.json:  # progress for machine runs: a run cut off by a time limit keeps its rows on stderr
                print(json.dumps(rows[-1]), file=sys.stderr, flush=True)
    print_results("skinning (4 influences per vertex)", rows, machine_info(device), as_json=args.json)
    return 0
