"""Skin self-contact (warpskin.skin_contact): two walls of one skin, on two bodies, kept apart by N G u ≥ 0."""

import numpy as np
import pytest

from warpskin import InputError
from warpskin.airway import self_crossings
from warpskin.coupling import CoupledSolver, ModelSkin
from warpskin.dynamics.model import ModelBuilder
from warpskin.io.trimesh import TriMesh
from warpskin.shapes import grid_box
from warpskin.skin_contact import SelfContactSolver, SkinSelfContact, rest_neighbourhoods
from warpskin.skinning import make_skin_weights


def plate(n, size, z, flip):
    """An n × n grid of squares (2 triangles each) of side ``size`` (m) at height z, normals ±z."""
    g = np.linspace(-size / 2, size / 2, n + 1)
    P = np.array([[x, y, z] for y in g for x in g])
    F = []
    for j in range(n):
        for i in range(n):
            a, b, c, d = j * (n + 1) + i, j * (n + 1) + i + 1, (j + 1) * (n + 1) + i, (j + 1) * (n + 1) + i + 1
            F += [[a, b, d], [a, d, c]]
    F = np.array(F)
    return P, (F[:, ::-1] if flip else F)


def two_walls(gap=0.004, offset=0.0013):
    """A lumen between two walls of one skin: the floor (normal +z, into the lumen) on a fixed body, the
    roof (z = gap, normal −z) 1.5 × as fine and shifted, on a 0.1 kg box that gravity pulls down."""
    b = ModelBuilder(gravity=(0.0, 0.0, -9.81))
    ground = b.add_body(kind="fixed", position=(0.0, 0.0, -0.01), name="ground")
    box_mesh = grid_box((0.02, 0.02, 0.02), (0.0, 0.0, 0.02 + gap), divisions=2)
    lid = b.add_body(mesh=box_mesh, density=1562.5, name="lid")  # grid_box half-widths: 6.4e-5 m³ → 0.1 kg
    model = b.finalize("cpu", scalar="float64")
    Pa, Fa = plate(6, 0.03, 0.0, flip=False)
    Pb, Fb = plate(9, 0.024, gap, flip=True)
    Pb[:, :2] += offset
    P = np.concatenate([Pa, Pb])
    F = np.concatenate([Fa, Fb + len(Pa)])
    V = len(P)
    frame = np.r_[np.zeros(len(Pa), int), np.ones(len(Pb), int)]
    w = make_skin_weights(V, num_frames=2, frames=(np.arange(V), frame, np.ones(V)))
    skin = ModelSkin(model, TriMesh(P, F, name="walls"), bodies=[ground, lid], weights=w, name="walls")
    return model, skin, lid


def test_rest_neighbourhoods_follow_the_surface_not_space():
    P, F = plate(4, 0.004, 0.0, False)  # 1 mm squares
    start, ids = rest_neighbourhoods(P, F, 1.05e-3)
    nb = ids[start[0]:start[1]]
    assert sorted(nb.tolist()) == [0, 1, 5]  # vertex 0's edge neighbours within 1.05 mm (its diagonal is 1.41)
    # a second plate 0.5 mm above is near in space but not along the surface
    P2 = np.concatenate([P, P + [0, 0, 5e-4]])
    F2 = np.concatenate([F, F + len(P)])
    start, ids = rest_neighbourhoods(P2, F2, 1.05e-3)
    assert sorted(ids[start[0]:start[1]].tolist()) == [0, 1, 5]


def test_self_contact_holds_the_roof_on_the_floor_with_its_weight(wp):
    model, skin, lid = two_walls()
    faces = skin.mesh.faces
    sc = SkinSelfContact(skin, lumen_side=1, margin=1.5e-3)
    ctl = model.control()
    dt = 0.01
    # without self-contact the roof falls through the floor
    free = CoupledSolver(model, skins=[skin])
    st = model.state()
    for _ in range(10):
        free.step(st, st, ctl, dt)
    assert skin.positions(st.node_q, st.body_q)[49:, 2].max() < -0.01  # (parallel walls pass without crossing edges)
    solver = SelfContactSolver(model, skins=[skin], self_contacts=[sc])
    st = model.state()
    for _ in range(60):
        solver.step(st, st, ctl, dt)
    P = skin.positions(st.node_q, st.body_q)
    # the roof rests one skin thickness (0.15 mm) above the floor
    assert self_crossings(P, faces) == 0 and P[49:, 2] == pytest.approx(sc.thickness, abs=2e-6)
    c = solver.last_contacts
    weight = model.bodies[lid].mass * 9.81
    assert model.bodies[lid].mass == pytest.approx(0.1)
    # only the roof's vertices over the floor touch (the floor's vertices see the roof's faces too)
    assert len(c["gap"]) >= 25 and c["gap"].min() > -2e-6
    # the contact impulses on the lid balance its weight (the floor's side acts on the fixed body)
    assert np.abs(st.body_qd[lid]).max() < 1e-3
    lam = c["impulse"] / dt
    n = c["normal"]
    roof = c["vertex"] >= 49
    total = (lam[:, None] * n)[roof].sum(0) - (lam[:, None] * n)[~roof].sum(0)
    assert total[2] == pytest.approx(weight, rel=1e-3)


def test_a_single_wall_has_no_self_contact(wp):
    model, skin, lid = two_walls()
    floor = skin.mesh.faces[:72]
    sc = SkinSelfContact(skin, floor, lumen_side=1, margin=5e-3)
    c = sc.detect(skin.mesh.points)
    assert len(c["vertex"]) == 0  # its own neighbours are excluded, and a flat wall never faces itself


def test_self_contact_bad_input(wp):
    model, skin, lid = two_walls()
    with pytest.raises(InputError, match="lumen_side"):
        SkinSelfContact(skin, lumen_side=0)
    with pytest.raises(InputError, match="faces"):
        SkinSelfContact(skin, np.array([[0, 1, 10_000]]))
    with pytest.raises(InputError, match="frictionless"):
        SelfContactSolver(model, skins=[skin], self_contacts=[SkinSelfContact(skin)], friction=0.3)


def corrugated(n_lines, pitch, height, length, z, along_x, down, segments=1):
    """A corrugated sheet: lines of ``segments`` + 1 vertices (length ``length`` m), ``pitch`` m apart,
    at heights alternating z (crests) and z ∓ height (valleys; below when ``down``), crest lines along
    x (``along_x``) or along y; consecutive lines joined by 2 triangles a segment. Points, faces."""
    P, F = [], []
    m = segments + 1
    for k in range(n_lines):
        c = (k - (n_lines - 1) / 2) * pitch
        zz = z if k % 2 else z + (-height if down else height)
        for e in np.linspace(-length / 2, length / 2, m):
            P.append([e, c, zz] if along_x else [c, e, zz])
    for k in range(n_lines - 1):
        for i in range(segments):
            a, b, c, d = m * k + i, m * k + i + 1, m * (k + 1) + i, m * (k + 1) + i + 1
            F += [[a, b, d], [a, d, c]]
    return np.array(P, float), np.array(F)


def crossed_crests(gap=0.004, segments=1):
    """Two corrugated walls of one skin whose crest lines cross: the floor's crests along x (z = 0), the
    roof's along y (z = gap), 4 crossings at (±3, ±3) mm; every vertex is ≥ 6 mm from the other wall
    (the crests are 24 mm long, the sheets 12 mm wide). Floor on a fixed body, roof on a 0.1 kg box."""
    b = ModelBuilder(gravity=(0.0, 0.0, -9.81))
    ground = b.add_body(kind="fixed", position=(0.0, 0.0, -0.01), name="ground")
    box_mesh = grid_box((0.02, 0.02, 0.02), (0.0, 0.0, 0.02 + gap), divisions=2)
    lid = b.add_body(mesh=box_mesh, density=1562.5, name="lid")
    model = b.finalize("cpu", scalar="float64")
    Pa, Fa = corrugated(5, 0.003, 0.003, 0.024, 0.0, along_x=True, down=True, segments=segments)
    Pb, Fb = corrugated(5, 0.003, 0.003, 0.024, gap, along_x=False, down=False, segments=segments)
    P = np.concatenate([Pa, Pb])
    F = np.concatenate([Fa, Fb + len(Pa)])
    V = len(P)
    frame = np.r_[np.zeros(len(Pa), int), np.ones(len(Pb), int)]
    w = make_skin_weights(V, num_frames=2, frames=(np.arange(V), frame, np.ones(V)))
    skin = ModelSkin(model, TriMesh(P, F, name="crests"), bodies=[ground, lid], weights=w, name="crests")
    return model, skin, lid, len(Pa)


def brute_force_edge_pairs(P, F, rest, side, margin, exclude, max_dot, min_sin, rest_behind):
    """Float64 reference: every pair of edges (a < b) whose infinite lines' closest points lie inside
    both, closer than margin, not excluded along the rest surface, facing, not near-parallel, not a
    rest septum. {(a, b): (s, t, signed distance)} with the sign from the edges' lumen-side normals,
    and the pairs within 1e-9 of a threshold (ambiguous in float32)."""
    from scipy.sparse.csgraph import dijkstra

    E = sorted({tuple(sorted((int(f[i]), int(f[(i + 1) % 3])))) for f in F for i in range(3)})
    V = len(P)
    W = np.zeros((V, V))
    for i, j in E:
        W[i, j] = W[j, i] = np.linalg.norm(rest[i] - rest[j])
    D = dijkstra(W, limit=exclude)

    def normals(X):
        n = np.zeros_like(X)
        for f in F:
            c = np.cross(X[f[1]] - X[f[0]], X[f[2]] - X[f[0]])
            n[f] += c
        n /= np.linalg.norm(n, axis=1, keepdims=True)
        return {e: side * (n[e[0]] + n[e[1]]) / np.linalg.norm(n[e[0]] + n[e[1]]) for e in E}

    nc, nr = normals(P), normals(rest)

    def closest(X, ea, eb):
        d1, d2 = X[ea[1]] - X[ea[0]], X[eb[1]] - X[eb[0]]
        s, t = np.linalg.solve(np.array([[d1 @ d1, -(d1 @ d2)], [d1 @ d2, -(d2 @ d2)]]),
                               np.array([-(d1 @ (X[ea[0]] - X[eb[0]])), -(d2 @ (X[ea[0]] - X[eb[0]]))]))
        return s, t, (X[ea[0]] + s * d1) - (X[eb[0]] + t * d2), d1, d2

    out, amb = {}, set()
    for ia, ea in enumerate(E):
        for ib in range(ia + 1, len(E)):
            eb = E[ib]
            if any(np.isfinite(D[u, v]) for u in ea for v in eb):
                continue
            dot = nc[ea] @ nc[eb]
            s, t, dv, d1, d2 = closest(P, ea, eb)
            sin = np.linalg.norm(np.cross(d1, d2)) / (np.linalg.norm(d1) * np.linalg.norm(d2))
            if sin <= min_sin:
                continue
            dist = np.linalg.norm(dv)
            rs, rt = s, t
            rd1, rd2 = rest[ea[1]] - rest[ea[0]], rest[eb[1]] - rest[eb[0]]
            rv = (rest[ea[0]] + rs * rd1) - (rest[eb[0]] + rt * rd2)
            ncr = np.cross(rd1, rd2)
            ncr *= np.sign(ncr @ (nr[eb] - nr[ea]))
            septum = rv @ ncr < 0 and np.linalg.norm(rv) < rest_behind
            ok = dot < max_dot and 0 < s < 1 and 0 < t < 1 and dist < margin and not septum
            near = (abs(dot - max_dot) < 1e-6 or min(abs(s), abs(1 - s), abs(t), abs(1 - t)) < 1e-6
                    or abs(dist - margin) < 1e-9 or sin - min_sin < 1e-6)
            if near:
                amb.add((ia, ib))
            if ok:
                sign = np.sign(dv @ (nc[eb] - nc[ea]))
                out[(ia, ib)] = (s, t, sign * dist)
    return E, out, amb


@pytest.mark.parametrize("seed", [0, 1])
def test_edge_edge_detection_matches_a_float64_brute_force(wp, seed):
    model, skin, lid, na = crossed_crests(segments=3)
    rest = skin.mesh.points
    F = skin.mesh.faces
    sc = SkinSelfContact(skin, lumen_side=1, margin=1.5e-3)
    rng = np.random.default_rng(seed)
    P = rest.copy()
    P[na:, 2] -= 0.0035  # the roof's crests 0.5 mm above the floor's, everything jittered by up to 0.4 mm
    P += rng.uniform(-4e-4, 4e-4, P.shape)
    c = sc.detect_edges(P)
    E, ref, amb = brute_force_edge_pairs(P, F, rest, 1.0, sc.margin, sc.exclude, sc.max_dot, sc.min_sin, sc.rest_behind)
    assert [tuple(e) for e in sc.edges] == E
    got = {(int(a), int(b)): k for k, (a, b) in enumerate(zip(c["edge_a"], c["edge_b"]))}
    assert len(ref) >= 10  # a real test: many pairs, of crossing crests and of the jittered flanks
    assert set(got) - amb == set(ref) - amb
    for key in set(got) & set(ref):
        k = got[key]
        s, t, g = ref[key]
        assert c["s"][k] == pytest.approx(s, abs=1e-9) and c["t"][k] == pytest.approx(t, abs=1e-9)
        # the normal is the exact direction of the closest points: gap + thickness = signed distance
        assert c["gap"][k] + sc.thickness == pytest.approx(g, abs=1e-12)


def test_edge_edge_row_is_the_gap_gradient(wp):
    """N u = dg/dε along a twist u of the roof's body (central differences on the exact gap)."""
    from warpskin.dynamics.rigid import quat_exp, quat_mul
    from warpskin.skin_contact import edge_normals, edge_pair_geometry, edge_rows

    model, skin, lid, na = crossed_crests(segments=2)
    sc = SkinSelfContact(skin, lumen_side=1, margin=1.5e-3)
    st = model.state()
    bq = st.body_q.copy()
    bq[lid, 2] -= 0.0033
    bq[lid, 3:] = quat_mul(quat_exp(np.array([0.05, -0.03, 0.08])), bq[lid, 3:])  # a generic pose
    x = st.node_q
    ndof = 3 * model.node_count + 6 * model.body_count
    P = skin.positions(x, bq)
    c = sc.detect_edges(P)
    assert len(c["s"]) >= 4
    N = edge_rows(skin.jacobian(x, bq, ndof), sc.edges, c)
    pairs = np.stack([c["edge_a"], c["edge_b"]], 1)
    u = np.zeros(ndof)
    d = 3 * model.node_count + 6 * lid + np.arange(6)
    u[d] = [0.3, -0.2, 0.5, 4.0, -3.0, 2.0]  # v (m/s) of the body origin, ω (rad/s), world

    def gaps(eps):
        q = bq.copy()
        q[lid, :3] += eps * u[d[:3]]
        q[lid, 3:] = quat_mul(quat_exp(eps * u[d[3:]]), bq[lid, 3:])
        Q = skin.positions(x, q)
        return edge_pair_geometry(Q, sc.edges, pairs, edge_normals(Q, sc.faces, sc.edges, sc.side))[3]

    eps = 1e-6
    fd = (gaps(eps) - gaps(-eps)) / (2 * eps)
    assert np.abs(N @ u).max() > 1e-2
    np.testing.assert_allclose(N @ u, fd, rtol=1e-6, atol=1e-8)


def test_crossing_crests_are_held_apart_by_edge_edge_rows(wp):
    """Crest lines that cross: no vertex comes near a triangle of the other wall, so only edge–edge
    rows hold the roof; without them it falls through, with them it rests on the 4 crossings."""
    model, skin, lid, na = crossed_crests()
    ctl = model.control()
    dt = 0.004
    crest_z = lambda P: P[na:, 2].min()  # noqa: E731  (the roof's crests; the floor's are at z = 0)
    runs = {}
    for ee in (False, True):
        sc = SkinSelfContact(skin, lumen_side=1, margin=1.5e-3, edge_edge=ee)
        solver = SelfContactSolver(model, skins=[skin], self_contacts=[sc])
        st = model.state()
        vt_rows = 0
        for _ in range(100):
            solver.step(st, st, ctl, dt)
            vt_rows = max(vt_rows, solver.last_self_contacts[sc.name])
        runs[ee] = (skin.positions(st.node_q, st.body_q), solver, st, vt_rows, sc)
    P, _, _, vt, _ = runs[False]
    assert vt == 0 and crest_z(P) < -0.01  # vertex–triangle rows never see it: the roof passed through
    P, solver, st, vt, sc = runs[True]
    assert vt == 0 and crest_z(P) == pytest.approx(sc.thickness, abs=2e-6)  # resting one thickness above
    c = solver.last_contacts
    assert np.abs(st.body_qd[lid]).max() < 1e-3
    lam = c["impulse"] / dt
    weight = model.bodies[lid].mass * 9.81
    # edge–edge rows act on the roof (edge b, the roof's edges come after the floor's) along n = −z
    roof = sc.edges[c["face"], 0] >= na
    assert roof.all() and (c["impulse"] > 0).sum() >= 4
    assert -(lam[:, None] * c["normal"]).sum(0)[2] == pytest.approx(weight, rel=1e-3)


def test_an_indefinite_step_matrix_is_a_clear_error_naming_its_cause(wp):
    """Run C's failure: a compressed FEM's tangent stiffness K is indefinite; the trapezoidal step matrix
    A = M + θh(αM + βK) + θ²h²K stays positive definite with β = 0 but not with β K damping, and then a
    contact's N A⁻¹ Nᵀ has a negative eigenvalue: the contact LCP must refuse (PGS would diverge to inf)
    and say that the stiffness-proportional damping made A indefinite."""
    from warpskin.coupling import body_collidable, fem_collidable
    from warpskin.dynamics.materials import NeoHookeanMaterial
    from warpskin.dynamics.meshing import box_hex_mesh
    from warpskin.errors import SimulationError
    from warpskin.shapes import box

    def block(beta):
        b = ModelBuilder(gravity=(0.0, 0.0, -9.81))
        table_mesh = box((0.2, 0.2, 0.02), (0.0, 0.0, -0.02))
        table = b.add_body(kind="fixed", position=(0.0, 0.0, -0.02), name="table")
        X, E = box_hex_mesh((2, 2, 2), (0.04, 0.04, 0.04), origin=(-0.02, -0.02, 0.0003))
        fem = b.add_fem(X, E, NeoHookeanMaterial(mu=2e4, kappa=2e5), density=1000.0, rayleigh=(0.0, beta), name="block")
        model = b.finalize("cpu", scalar="float64")
        solver = CoupledSolver(model, contact_pairs=[(fem_collidable(model, fem), body_collidable(model, table, table_mesh))],
                               margin=1e-3, integrator="trapezoidal")
        st = model.state()
        st.node_q[:, 2] = 0.0003 + 0.85 * (st.node_q[:, 2] - 0.0003)  # compressed to 85 % in z: K is indefinite
        grab = {}
        make = solver._make_solver

        def spy(A, *a):
            grab["A"] = A
            return make(A, *a)
        solver._make_solver = spy
        return model, solver, st, grab

    model, solver, st, grab = block(0.0)
    solver.step(st, st, model.control(), 0.005)  # A = M + θ²h²K is still positive definite: the step runs
    assert np.linalg.eigvalsh(grab["A"].toarray())[0] > 0 and np.isfinite(st.node_q).all()
    model, solver, st, grab = block(0.1)
    with pytest.raises(SimulationError, match=r"not positive definite.*negative in .*stiffness damping θhβK") as e:
        solver.step(st, st, model.control(), 0.005)
    assert np.linalg.eigvalsh(grab["A"].toarray())[0] < 0  # the premise, checked independently
    # the split of yᵀ A y is its eigenvalue: mass + θ²h²K + θhβK parts sum to the reported eigenvalue
    import re

    msg = str(e.value)
    ev = float(re.search(r"eigenvalue (\S+) <", msg).group(1))
    parts = [float(v) for v in re.findall(r"(-?[\d.]+(?:e[+-]?\d+)?) \(", msg.split("yᵀ A y = ")[1].split(": negative")[0])]
    assert len(parts) == 4 and sum(parts) == pytest.approx(ev, rel=0.02)
