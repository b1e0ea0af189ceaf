"""Skinning core: forward map vs a float64 NumPy reference, G vs finite differences, Gᵀ, rigid motion."""

import zlib

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from warpskin import InputError
from warpskin.skinning import Skin, make_skin_weights


# ----------------------------------------------------------------------------- float64 reference
def qmul(a, b):
    """Hamilton product of quaternions stored (x, y, z, w)."""
    av, aw = a[:3], a[3]
    bv, bw = b[:3], b[3]
    return np.concatenate([aw * bv + bw * av + np.cross(av, bv), [aw * bw - av @ bv]])


def qconj(q):
    return np.array([-q[0], -q[1], -q[2], q[3]])


def ref_positions(p0, W, T0, T, X, x, blending):
    """Reference skinning written from the formulas (Kavan et al. 2008 for dual quaternions)."""
    out = np.array(p0, dtype=np.float64)
    F = len(T0)
    for v in range(len(p0)):
        fr = [(m, w) for m, w in W[v] if m >= 0]
        pt = [(-1 - m, w) for m, w in W[v] if m < 0]
        for j, w in pt:
            out[v] += w * (x[j] - X[j])
        if not fr:
            continue
        Rk = [Rotation.from_quat(T[k, 3:]) * Rotation.from_quat(T0[k, 3:]).inv() for k in range(F)]
        if blending == "linear":
            for k, w in fr:
                moved = Rk[k].apply(p0[v] - T0[k, :3]) + T[k, :3]
                out[v] += w * (moved - p0[v])
        else:
            piv = max(fr, key=lambda t: t[1])[0]
            rpiv = Rk[piv].as_quat()
            real = np.zeros(4)
            dual = np.zeros(4)
            Wf = 0.0
            for k, w in fr:
                r = Rk[k].as_quat()
                t = T[k, :3] - Rk[k].apply(T0[k, :3])
                d = 0.5 * qmul(np.r_[t, 0.0], r)
                s = 1.0 if r @ rpiv >= 0 else -1.0
                real += s * w * r
                dual += s * w * d
                Wf += w
            n = np.linalg.norm(real)
            real, dual = real / n, dual / n
            # project the dual part orthogonal to the real part (unit dual quaternion)
            dual = dual - (real @ dual) * real
            t = 2.0 * qmul(dual, qconj(real))[:3]
            moved = Rotation.from_quat(real).apply(p0[v]) + t
            out[v] += Wf * (moved - p0[v])
    return out


def ref_dib(p0, W, T0, T, X, x, iterations=3):
    """Reference DIB in SE(3) matrix form (scipy logm/expm): B ← B expm(Σ (w/W) logm(B⁻¹ M_k)),
    started from the normalised linear dual-quaternion blend."""
    from scipy.linalg import expm, logm

    dlb = ref_positions(p0, W, T0, T, X, x, "dual-quaternion")
    pts = ref_positions(p0, [[(m, w) for m, w in c if m < 0] for c in W], T0, T, X, x, "linear")
    out = pts.copy()
    for v in range(len(p0)):
        fr = [(m, w) for m, w in W[v] if m >= 0]
        if not fr:
            continue
        Wf = sum(w for _, w in fr)
        M = {}
        for k, _ in fr:
            Rk = Rotation.from_quat(T[k, 3:]) * Rotation.from_quat(T0[k, 3:]).inv()
            Mk = np.eye(4)
            Mk[:3, :3] = Rk.as_matrix()
            Mk[:3, 3] = T[k, :3] - Rk.apply(T0[k, :3])
            M[k] = Mk
        # the DLB start as a matrix: rotation and translation of the normalised blend
        piv = max(fr, key=lambda t: t[1])[0]
        rp = Rotation.from_matrix(M[piv][:3, :3]).as_quat()
        real, dual = np.zeros(4), np.zeros(4)
        for k, w in fr:
            r = Rotation.from_matrix(M[k][:3, :3]).as_quat()
            s = 1.0 if r @ rp >= 0 else -1.0
            real += s * w * r
            dual += s * w * 0.5 * qmul(np.r_[M[k][:3, 3], 0.0], r)
        n = np.linalg.norm(real)
        real, dual = real / n, dual / n
        dual -= (real @ dual) * real
        B = np.eye(4)
        B[:3, :3] = Rotation.from_quat(real).as_matrix()
        B[:3, 3] = 2.0 * qmul(dual, qconj(real))[:3]
        for _ in range(iterations):
            xi = sum((w / Wf) * logm(np.linalg.solve(B, M[k])).real for k, w in fr)
            B = B @ expm(xi)
        out[v] += Wf * (B[:3, :3] @ p0[v] + B[:3, 3] - p0[v])
    return out, dlb


def random_case(rng, V=12, F=3, P=4, n_frame=3, n_point=2):
    p0 = rng.normal(size=(V, 3))
    T0 = np.concatenate([rng.normal(size=(F, 3)), Rotation.random(F, random_state=rng.integers(1 << 30)).as_quat()], 1)
    T = np.concatenate([rng.normal(size=(F, 3)), Rotation.random(F, random_state=rng.integers(1 << 30)).as_quat()], 1)
    # keep rotations within ~100° of the rest pose so blends are well away from the antipodal case
    for k in range(F):
        rv = Rotation.from_quat(T[k, 3:]).as_rotvec()
        rv *= min(1.0, 1.7 / max(np.linalg.norm(rv), 1e-9))
        T[k, 3:] = (Rotation.from_rotvec(rv) * Rotation.from_quat(T0[k, 3:])).as_quat()
    X = rng.normal(size=(P, 3))
    x = X + 0.3 * rng.normal(size=(P, 3))
    fv, fk, fw, pv, pj, pw = [], [], [], [], [], []
    for v in range(V):
        ks = rng.choice(F, size=min(n_frame, F), replace=False) if F else []
        js = rng.choice(P, size=min(n_point, P), replace=False) if P else []
        w = rng.uniform(0.1, 1.0, size=len(ks) + len(js))
        w /= w.sum()
        for a, k in enumerate(ks):
            fv.append(v), fk.append(k), fw.append(w[a])
        for b, j in enumerate(js):
            pv.append(v), pj.append(j), pw.append(w[len(ks) + b])
    weights = make_skin_weights(V, num_frames=F, num_points=P, frames=(fv, fk, fw), points=(pv, pj, pw))
    return p0, weights, T0, T, X, x


def conn_lists(weights):
    return [[(int(weights.master[c]), float(weights.weight[c])) for c in range(weights.start[v], weights.start[v + 1])] for v in range(weights.num_vertices)]


# the CPU's ("aos") and CUDA's ("soa") frame-table layouts both run here; dib reads neither
@pytest.mark.parametrize("blending,table", [("linear", "aos"), ("linear", "soa"), ("dual-quaternion", "aos"),
                                            ("dual-quaternion", "soa"), ("dib", None)])
@pytest.mark.parametrize("precision,tol", [("float64", 1e-12), ("float32", 2e-5)])
@pytest.mark.parametrize("kinds", [(3, 0), (0, 2), (2, 2)])
def test_forward_map_matches_reference(wp, blending, precision, tol, kinds, table):
    rng = np.random.default_rng(zlib.crc32(f"{blending}{kinds}".encode()))  # deterministic across runs
    p0, weights, T0, T, X, x = random_case(rng, n_frame=kinds[0], n_point=kinds[1])
    skin = Skin(p0, weights, frame_rest_poses=T0, point_rest_positions=X, blending=blending, precision=precision,
                frame_table=table)
    assert skin.frame_table == (table or "aos")
    got = skin.positions(T, x)
    if blending == "dib":
        want, _ = ref_dib(p0, conn_lists(weights), T0, T, X, x)
        tol = max(tol, 1e-10)  # scipy's logm/expm
    else:
        want = ref_positions(p0, conn_lists(weights), T0, T, X, x, blending)
    assert np.abs(got - want).max() <= tol * max(1.0, np.abs(want).max())
    # at the rest state the skin is at rest
    assert np.abs(skin.positions(T0, X) - p0).max() <= tol


# ----------------------------------------------------------------------------- Jacobian
def perturbed(T, x, dof, eps, F):
    """Masters moved by eps along one generalised DOF: frame (v, ω) world, or a point coordinate."""
    T = T.copy()
    x = x.copy()
    if dof < 6 * F:
        k, a = divmod(dof, 6)
        if a < 3:
            T[k, a] += eps
        else:
            rv = np.zeros(3)
            rv[a - 3] = eps
            T[k, 3:] = (Rotation.from_rotvec(rv) * Rotation.from_quat(T[k, 3:])).as_quat()
    else:
        j, a = divmod(dof - 6 * F, 3)
        x[j, a] += eps
    return T, x


@pytest.mark.parametrize("blending", ["linear", "dual-quaternion", "dib"])
def test_jacobian_equals_finite_differences(wp, blending):
    rng = np.random.default_rng({"linear": 7, "dual-quaternion": 8, "dib": 9}[blending])
    p0, weights, T0, T, X, x = random_case(rng, V=10, F=3, P=3, n_frame=3, n_point=2)
    skin = Skin(p0, weights, frame_rest_poses=T0, point_rest_positions=X, blending=blending, precision="float64")
    G = skin.jacobian(T, x).toarray()
    F = len(T)
    eps = 1e-6
    G_fd = np.zeros_like(G)
    for dof in range(G.shape[1]):
        Tp, xp = perturbed(T, x, dof, eps, F)
        Tm, xm = perturbed(T, x, dof, -eps, F)
        G_fd[:, dof] = (skin.positions(Tp, xp) - skin.positions(Tm, xm)).reshape(-1) / (2 * eps)
    rel = np.abs(G - G_fd).max() / np.abs(G_fd).max()
    assert rel <= 1e-6, rel
    # the velocity kernel is G u
    u = rng.normal(size=G.shape[1])
    vel = skin.velocities(T, u[: 6 * F].reshape(F, 6), x, u[6 * F :].reshape(-1, 3))
    assert np.allclose(vel.reshape(-1), G @ u, rtol=1e-12, atol=1e-12)


@pytest.mark.parametrize("blending", ["linear", "dual-quaternion", "dib"])
@pytest.mark.parametrize("precision,copies", [("float64", 1), ("float32", 1), ("float32", 7)])
def test_scatter_is_transpose_and_virtual_work(wp, blending, precision, copies):
    rng = np.random.default_rng(11)
    p0, weights, T0, T, X, x = random_case(rng, V=20, F=4, P=5, n_frame=3, n_point=2)
    skin = Skin(p0, weights, frame_rest_poses=T0, point_rest_positions=X, blending=blending, precision=precision)
    skin.scatter_copies = copies  # the privatised path that CUDA uses
    G = skin.jacobian(T, x)
    f = rng.normal(size=(20, 3))
    wrench, pf = skin.scatter_forces(f, T, x)
    fm = np.concatenate([wrench.reshape(-1), pf.reshape(-1)])
    tol = 1e-12 if precision == "float64" else 1e-5
    assert np.allclose(fm, G.T @ f.reshape(-1), rtol=tol, atol=tol * np.abs(fm).max())
    u = rng.normal(size=G.shape[1])
    lhs = f.reshape(-1) @ (G @ u)
    assert abs(lhs - fm @ u) <= tol * 10 * (abs(lhs) + 1)


# ----------------------------------------------------------------------------- invariances
def random_rigid(rng):
    return Rotation.from_rotvec(rng.normal(size=3) * 0.8), rng.normal(size=3)


def apply_rigid(Rm, t, T):
    T = T.copy()
    T[:, :3] = Rm.apply(T[:, :3]) + t
    T[:, 3:] = (Rm * Rotation.from_quat(T[:, 3:])).as_quat()
    return T


@pytest.mark.parametrize("blending", ["linear", "dual-quaternion", "dib"])
def test_common_rigid_motion_moves_skin_rigidly(wp, blending):
    """Frames and element-embedded points moved by one rigid motion move the skin rigidly."""
    rng = np.random.default_rng(3)
    V, F = 15, 3
    p0 = rng.normal(size=(V, 3))
    T0 = np.concatenate([rng.normal(size=(F, 3)), Rotation.random(F, random_state=5).as_quat()], 1)
    tet = rng.normal(size=(4, 3))
    if np.linalg.det(np.stack([tet[1] - tet[0], tet[2] - tet[0], tet[3] - tet[0]])) < 0:
        tet[[1, 2]] = tet[[2, 1]]
    from warpskin.skinning import tet_coords

    N = tet_coords(np.repeat(tet[None], V, 0), p0)
    wf = rng.uniform(0.2, 1.0, size=(V, F))
    we = rng.uniform(0.2, 1.0, size=V)
    s = wf.sum(1) + we
    wf /= s[:, None]
    we /= s
    vv, kk = np.meshgrid(np.arange(V), np.arange(F), indexing="ij")
    weights = make_skin_weights(
        V, num_frames=F, num_points=4, frames=(vv.ravel(), kk.ravel(), wf.ravel()), elements=(np.arange(V), np.tile(np.arange(4), (V, 1)), N, we)
    )
    skin = Skin(p0, weights, frame_rest_poses=T0, point_rest_positions=tet, blending=blending, precision="float64")
    Rm, t = random_rigid(rng)
    got = skin.positions(apply_rigid(Rm, t, T0), Rm.apply(tet) + t)
    assert np.abs(got - (Rm.apply(p0) + t)).max() < 1e-10


@pytest.mark.parametrize("blending", ["linear", "dual-quaternion", "dib"])
def test_weight_one_follows_its_master(wp, blending):
    rng = np.random.default_rng(4)
    V, F = 8, 2
    p0 = rng.normal(size=(V, 3))
    T0 = np.concatenate([rng.normal(size=(F, 3)), Rotation.random(F, random_state=2).as_quat()], 1)
    owner = np.arange(V) % F
    weights = make_skin_weights(V, num_frames=F, frames=(np.arange(V), owner, np.ones(V)))
    skin = Skin(p0, weights, frame_rest_poses=T0, blending=blending, precision="float64")
    T = T0.copy()
    motions = [random_rigid(rng) for _ in range(F)]
    for k, (Rm, t) in enumerate(motions):
        T[k : k + 1] = apply_rigid(Rm, t, T0[k : k + 1])
    got = skin.positions(T)
    for v in range(V):
        Rm, t = motions[owner[v]]
        assert np.allclose(got[v], Rm.apply(p0[v]) + t, atol=1e-10)


def test_point_connection_is_a_displacement(wp):
    """A displacement (point) connection follows its master's translation exactly (eq. 4)."""
    p0 = np.array([[0.0, 0.0, 0.0], [1.0, 2.0, 3.0]])
    X = np.array([[5.0, 5.0, 5.0]])
    weights = make_skin_weights(2, num_points=1, points=([0, 1], [0, 0], [1.0, 0.25]))
    skin = Skin(p0, weights, point_rest_positions=X, precision="float64")
    d = np.array([0.1, -0.2, 0.3])
    got = skin.positions(points=X + d)
    assert np.allclose(got, p0 + np.array([[1.0], [0.25]]) * d)


# ----------------------------------------------------------------------------- bad input
def test_bad_weights_and_indices_raise_clear_errors(wp):
    with pytest.raises(InputError, match="negative"):
        make_skin_weights(2, num_frames=1, frames=([0, 1], [0, 0], [1.0, -0.5]))
    with pytest.raises(InputError, match="not finite"):
        make_skin_weights(2, num_frames=1, frames=([0, 1], [0, 0], [1.0, np.nan]))
    with pytest.raises(InputError, match="frame index 3"):
        make_skin_weights(2, num_frames=2, frames=([0, 1], [0, 3], [1.0, 1.0]))
    with pytest.raises(InputError, match="vertex index 5"):
        make_skin_weights(2, num_points=1, points=([0, 5], [0, 0], [1.0, 1.0]))
    with pytest.raises(InputError, match="sum to"):
        make_skin_weights(1, num_frames=2, frames=([0, 0], [0, 1], [0.7, 0.7]))
    w = make_skin_weights(1, num_frames=2, frames=([0, 0], [0, 1], [0.7, 0.7]), normalize=True)
    assert np.isclose(w.weight.sum() + w.base_weight.sum(), 1.0)
    ok = make_skin_weights(1, num_frames=1, frames=([0], [0], [1.0]))
    with pytest.raises(InputError, match="not unit length"):
        Skin(np.zeros((1, 3)), ok, frame_rest_poses=[[0, 0, 0, 0, 0, 0, 2.0]])
    with pytest.raises(InputError, match="frame_rest_poses has 2 frames"):
        Skin(np.zeros((1, 3)), ok, frame_rest_poses=np.tile([0, 0, 0, 0, 0, 0, 1.0], (2, 1)))
    with pytest.raises(InputError, match="blending"):
        Skin(np.zeros((1, 3)), ok, frame_rest_poses=[[0, 0, 0, 0, 0, 0, 1.0]], blending="spline")
    skin = Skin(np.zeros((1, 3)), ok, frame_rest_poses=[[0, 0, 0, 0, 0, 0, 1.0]])
    with pytest.raises(InputError, match="NaN"):
        skin.positions([[np.nan, 0, 0, 0, 0, 0, 1.0]])


def test_dib_converges_to_the_screw_average(wp):
    """Three DIB iterations come far closer to the fixed point Σ w log(B⁻¹ M_k) = 0 (12 iterations of
    the reference) than the linear dual-quaternion blend they start from."""
    from scipy.linalg import logm

    rng = np.random.default_rng(12)
    p0, weights, T0, T, X, x = random_case(rng, V=8, F=3, P=2, n_frame=3, n_point=0)
    W = conn_lists(weights)
    three, dlb = ref_dib(p0, W, T0, T, X, x, iterations=3)
    many, _ = ref_dib(p0, W, T0, T, X, x, iterations=12)
    got = Skin(p0, weights, frame_rest_poses=T0, point_rest_positions=X, blending="dib", precision="float64").positions(T, x)
    assert np.abs(got - three).max() < 1e-10
    err3, err0 = np.abs(got - many).max(), np.abs(dlb - many).max()
    print(f"DIB distance to the fixed point: DLB start {err0:.3g} m, after 3 iterations {err3:.3g} m")
    assert err3 < 1e-3 * np.abs(many).max() and err0 > 10 * err3
    with pytest.raises(InputError, match="at most 8 frames"):
        w9 = make_skin_weights(1, num_frames=9, frames=(np.zeros(9, int), np.arange(9), np.full(9, 1 / 9)))
        Skin(np.zeros((1, 3)), w9, frame_rest_poses=np.tile([0, 0, 0, 0, 0, 0, 1.0], (9, 1)), blending="dib")


# ----------------------------------------------------------------------------- markers
def test_skin_markers_jacobian_and_forces(wp):
    from warpskin.skinning import SkinMarkers

    rng = np.random.default_rng(21)
    p0, weights, T0, T, X, x = random_case(rng, V=12, F=3, P=4, n_frame=2, n_point=2)
    faces = np.array([[0, 1, 2], [3, 4, 5], [6, 7, 8], [9, 10, 11]])
    skin = Skin(p0, weights, frame_rest_poses=T0, point_rest_positions=X, faces=faces, blending="dual-quaternion", precision="float64")
    bary = rng.dirichlet([1, 1, 1], size=5)
    markers = SkinMarkers(skin, [0, 1, 3, 2, 0], bary)
    xs = skin.positions(T, x)
    m = markers.positions(xs)
    assert np.allclose(m[0], bary[0] @ xs[[0, 1, 2]])
    Gm = markers.jacobian(T, x).toarray()
    # finite differences of the marker positions
    F = len(T)
    eps = 1e-6
    for dof in range(Gm.shape[1]):
        Tp, xp = perturbed(T, x, dof, eps, F)
        Tm, xm = perturbed(T, x, dof, -eps, F)
        fd = (markers.positions(skin.positions(Tp, xp)) - markers.positions(skin.positions(Tm, xm))).reshape(-1) / (2 * eps)
        assert np.allclose(Gm[:, dof], fd, atol=1e-7 * max(1, np.abs(fd).max()))
    f = rng.normal(size=(5, 3))
    wrench, pf = markers.scatter_forces(f, T, x)
    assert np.allclose(np.concatenate([wrench.ravel(), pf.ravel()]), Gm.T @ f.ravel(), atol=1e-12)
    with pytest.raises(InputError, match="marker 0"):
        SkinMarkers(skin, [9], [[0.5, 0.5, 0.5]])


@pytest.mark.parametrize("blending", ["dual-quaternion", "dib"])
def test_negligible_frame_weight_does_not_break_dual_quaternions(wp, blending):
    """A frame weight of 1e-33 (its |q̂|² underflows in float32) must act as no frame, not as NaN."""
    p0 = np.array([[0.1, 0.2, 0.3]])
    X = np.array([[0.0, 0.0, 0.0]])
    w = make_skin_weights(1, num_frames=1, num_points=1, frames=([0], [0], [1e-33]), points=([0], [0], [1.0 - 1e-33]))
    skin = Skin(p0, w, frame_rest_poses=[[0, 0, 0, 0, 0, 0, 1.0]], point_rest_positions=X, blending=blending)
    T = np.array([[0.5, 0, 0, 0, 0, np.sin(0.5), np.cos(0.5)]])
    x = skin.positions(T, X + 0.01)
    assert np.allclose(x, p0 + 0.01, atol=1e-6)
    assert np.isfinite(skin.jacobian(T, X + 0.01).toarray()).all()


def test_unknown_frame_table_layout_is_refused(wp):
    rng = np.random.default_rng(3)
    p0, weights, T0, T, X, x = random_case(rng)
    with pytest.raises(InputError, match="frame_table"):
        Skin(p0, weights, frame_rest_poses=T0, point_rest_positions=X, frame_table="columns")
