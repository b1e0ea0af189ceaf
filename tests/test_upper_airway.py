"""The upper airway of AirwaySkinDemo: the soft palate's blend, prescribed nodes, the masters and
ArtiSynth's weights, skin self-crossings."""

import struct

import numpy as np
import pytest

from warpskin import InputError
from warpskin.airway import DEMO_BLEND, BlendCurve, read_blend_curve, self_crossings


def test_demo_blend_is_artisynths_cubic_through_1_0_1():
    # maspack's cubic on [0, 0.5]: tangents −2 (one-sided) and 0 ((1 − 1)/1) → b = (1 − s)²(1 + s)
    for t in (0.0, 0.1, 0.25, 0.4, 0.5):
        s = t / 0.5
        assert DEMO_BLEND.at(t) == pytest.approx((1 - s) ** 2 * (1 + s), abs=1e-12)
        assert DEMO_BLEND.at(1.0 - t) == pytest.approx(DEMO_BLEND.at(t), abs=1e-12)  # symmetric
    assert DEMO_BLEND.at(-1.0) == 1.0 and DEMO_BLEND.at(2.0) == 1.0  # held outside the knots
    lin = BlendCurve([0, 1], [0.2, 0.6], "linear")
    assert lin.at(0.25) == pytest.approx(0.3) and BlendCurve([0, 1], [0.2, 0.6], "step").at(0.99) == 0.2


def test_blend_bad_input_names_the_knot_or_time(tmp_path):
    with pytest.raises(InputError, match=r"b = 1.2 at knot 1 \(t = 0.5 s\) is outside \[0, 1\]"):
        BlendCurve([0, 0.5, 1], [1, 1.2, 1])
    with pytest.raises(InputError, match="cubic interpolation reaches b = 1.0"):
        BlendCurve([0, 0.1, 0.9, 1.0], [0, 1, 1, 0])  # overshoots between the two 1s
    with pytest.raises(InputError, match="knot 2"):
        BlendCurve([0, 0.5, 0.5], [0, 0, 0], "linear")
    p = tmp_path / "blend"
    p.write_text("0.0 1.0 1.0\nCubic 1 explicit\n0.0 0.0\n0.5 1.0\n1.0 0.0\n")
    b = read_blend_curve(p)
    assert b.at(0.5) == 1.0 and b.interpolation == "cubic" and str(p) in b.source
    p.write_text("0.0 1.0 1.0\nLinear 1 explicit\n0.0 0.0\n0.5 1.5\n")
    with pytest.raises(InputError, match=f"{p}: blend b = 1.5 at knot 1"):
        read_blend_curve(p)
    p.write_text("0.0 1.0 1.0\nLinear 2 explicit\n0.0 0.0 1.0\n")
    with pytest.raises(InputError, match=f"{p}:2: a blend probe has 1 value"):
        read_blend_curve(p)


def test_prescribed_nodes_move_a_dynamic_fem_through_contact(wp):
    """A kinematic tet (4 prescribed nodes, no mass) moves at 0.1 m/s into a free FEM cube's vertex:
    the contact row carries the kinematic side's velocity (c = N ū), so the vertex is pushed ahead
    of the tet instead of being run over."""
    from warpskin.coupling import Collidable, CoupledSolver, fem_collidable
    from warpskin.dynamics.materials import CorotatedLinearMaterial
    from warpskin.dynamics.meshing import box_tet_mesh
    from warpskin.dynamics.model import ModelBuilder
    from warpskin.prescribed import PrescribedNodes

    b = ModelBuilder(gravity=(0, 0, 0))
    nodes, tets = box_tet_mesh((1, 1, 1), (0.01, 0.01, 0.01))
    cube = b.add_fem(nodes, tets, CorotatedLinearMaterial(E=5e3, nu=0.3), density=1000.0)
    # the tool's −x face (x = 0.0121 m) covers the cube's corner node (0.01, 0.01, 0.01) seen along x
    tip = np.array([[0.0, -3, -3], [0.0, 6, -3], [0.0, -3, 6], [4, 0, 0]]) * 1e-3 + [0.0121, 0.01, 0.01]
    kin = b.add_kinematic_nodes(tip, name="tool")
    model = b.finalize()
    v = np.array([-0.1, 0.0, 0.0])
    path = PrescribedNodes(kin.nodes(), lambda t: tip + t * v, name="tool")
    from warpskin.skinning.distance_weights import fem_closed_surface

    tool = Collidable("tool", "fem", fem_closed_surface(np.array([[0, 1, 2, 3]])), nodes=kin.nodes())
    solver = CoupledSolver(model, contact_pairs=[(fem_collidable(model, cube), tool)], prescribed=[path], margin=2e-3)
    st = model.state()
    corner = int(np.argmin(np.linalg.norm(nodes - 0.01, axis=1)))
    for k in range(40):
        solver.step(st, st, model.control(), 2.5e-3)
    assert st.node_q[kin.nodes()] == pytest.approx(tip + 0.1 * v, abs=1e-12)  # exactly on its path
    assert st.node_qd[kin.nodes()] == pytest.approx(np.tile(v, (4, 1)), abs=1e-9)
    # the tool's face is now at x = 0.0021 m: the corner was pushed ahead of it, not run over
    assert st.node_q[corner, 0] < 0.0021 + 2e-4
    assert st.node_q[corner, 0] > 0.0021 - 2e-3
    with pytest.raises(InputError, match="is not fixed in the model"):
        CoupledSolver(model, prescribed=[PrescribedNodes(cube.nodes([0]), lambda t: np.zeros((1, 3)))])


def test_posture_files_with_different_node_counts_are_named(tmp_path, airway_data):
    import shutil

    for sub in ("softpalate",):
        shutil.copytree(airway_data / sub, tmp_path / sub)
    n = 10
    ints = [0x1234, n, 1, 1, 0, 0]
    data = struct.pack(">i", len(ints)) + struct.pack(f">{len(ints)}i", *ints)
    data += struct.pack(">i", 6 * n + 2) + struct.pack(f">{6 * n + 2}d", *([0.0] * (6 * n) + [1.0, 1.0]))
    (tmp_path / "softpalate/sp_down_noattach.bin").write_bytes(data)
    from warpskin.io.artisynth_airway import load_soft_palate

    with pytest.raises(InputError, match=r"sp_down_noattach.bin: 10 posture nodes, but .*sp_up_noattach.bin has 4433"):
        load_soft_palate(tmp_path)


def test_self_crossings_of_two_piercing_triangles():
    P = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [0.5, 0.5, -1], [0.5, 0.5, 1], [0.5, 3, 0]], float) * 1e-2
    F = np.array([[0, 1, 2], [3, 4, 5]])
    # the edge 3-4 pierces triangle 0, and A's edge 1-2 crosses triangle 1 at (0.5, 1.5, 0)
    assert self_crossings(P, F) == 2
    assert self_crossings(P + np.array([[0, 0, 0]] * 3 + [[0, 0, 0.02]] * 3), F) == 0


def test_skin_crossings_counts_those_under_the_palate_by_edge_midpoint():
    from warpskin.airway import skin_crossings

    P = np.array([[0, 0, 0], [2, 0, 0], [0, 2, 0], [0.5, 0.5, -1], [0.5, 0.5, 1], [0.5, 3, 0]], float) * 1e-3
    F = np.array([[0, 1, 2], [3, 4, 5]])
    # the piercing edge 3-4 has its midpoint at (0.5, 0.5, 0) mm + the offset; edge 1-2's at (1, 1, 0) mm
    assert skin_crossings(P + [0.080, 0, 0.110], F) == (2, 2)
    assert skin_crossings(P + [0.0604, 0, 0.110], F) == (2, 0)  # both midpoints at x < 65 mm
    assert skin_crossings(P + [0.0643, 0, 0.110], F) == (2, 1)  # only 1-2's (x = 65.3 mm; 3-4's 64.8 mm)
    assert skin_crossings(P + [0.080, 0, 0.0995], F) == (2, 0)  # below z = 100 mm


# ----- the real data ------------------------------------------------------------------------------

@pytest.fixture(scope="module")
def upper(airway_data):
    from warpskin.airway import build_upper_airway

    return build_upper_airway(airway_data)


def _tri_distance(p, A, B, C):
    """Distance from p (3,) to the nearest of the triangles (A, B, C each (k, 3)), float64 NumPy."""
    ab, ac, ap = B - A, C - A, p - A
    # the plane projection where it falls inside the triangle, else the nearest of 201 samples per
    # edge (≤ 0.5 % of an edge: well within the weight tolerance below)
    n = np.cross(ab, ac)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    q = p - np.einsum("ki,ki->k", ap, n)[:, None] * n
    v0, v1, v2 = ab, ac, q - A
    d00, d01, d11 = (v0 * v0).sum(1), (v0 * v1).sum(1), (v1 * v1).sum(1)
    d20, d21 = (v2 * v0).sum(1), (v2 * v1).sum(1)
    den = d00 * d11 - d01 * d01
    v = (d11 * d20 - d01 * d21) / den
    w = (d00 * d21 - d01 * d20) / den
    inside = (v >= 0) & (w >= 0) & (v + w <= 1)
    best = np.where(inside, np.linalg.norm(p - q, axis=1), np.inf)
    s = np.linspace(0, 1, 201)[:, None, None]
    for a, b in ((A, B), (B, C), (C, A)):
        e = a[None] + s * (b - a)[None]
        best = np.minimum(best, np.linalg.norm(e - p, axis=2).min(0))
    return best.min()


def test_upper_airway_has_airwayskindemos_masters_and_weights(upper, airway_data):
    ua = upper
    assert ua.masters == ["tongue", "softpalate", "maxilla", "jaw", "palate", "face"]
    assert ua.model.node_count == 948 + 4433 and len(ua.palate_nodes) == 4433
    w = ua.skins["airway"].skin.weights
    from warpskin.skinning.weights import point_weight_sums

    assert np.abs(w.frame_weight_matrix().sum(1) + point_weight_sums(w) - 1).max() < 1e-9
    # ArtiSynth's inverse-square rule, checked on a few vertices by brute-force distances (float64)
    from warpskin.skinning.distance_weights import fem_surface

    surfaces = [(ua.model.node_rest, fem_surface(ua.tongue.tongue.hexes)),
                (ua.palate.up, fem_surface(ua.palate.mesh.cells["tetra"]))] + \
               [(r.mesh.points, r.mesh.faces) for r in ua.frames.values()]
    Wf = w.frame_weight_matrix()
    v_all = np.repeat(np.arange(w.num_vertices), np.diff(w.start))
    for v in (100, 2500, 5000, 7000):
        p = ua.skin_mesh.points[v]
        d = np.array([_tri_distance(p, X[F[:, 0]], X[F[:, 1]], X[F[:, 2]]) for X, F in surfaces])
        ws = np.where(d == d.min(), 1.0, d.min() ** 2 / d**2)
        ws /= ws.sum()
        sel = (v_all == v) & (w.master < 0)
        node = -1 - w.master[sel]
        got = [w.weight[sel][node < 948].sum(), w.weight[sel][node >= 948].sum(), *Wf[v]]
        assert np.array(got) == pytest.approx(ws, abs=2e-4)


def test_the_soft_palate_moves_the_skin_and_starts_down(upper):
    ua = upper
    st = ua.state()
    assert st.node_q[ua.palate_nodes] == pytest.approx(ua.palate.down)  # b(0) = 1
    assert ua.model.node_rest[ua.palate_nodes] == pytest.approx(ua.palate.up)  # rest: up
    w = ua.skins["airway"].skin.weights
    v_all = np.repeat(np.arange(w.num_vertices), np.diff(w.start))
    on_palate = np.bincount(v_all[w.master < -948], weights=w.weight[w.master < -948], minlength=w.num_vertices)
    moved = np.linalg.norm(st.skin_points["airway"] - ua.skin_mesh.points, axis=1)
    follow = on_palate > 0.9
    assert follow.sum() > 50
    # a vertex ≥ 90 % on the palate moves about as far as the palate's surface does (0.3–7.9 mm up → down)
    assert 1e-3 < np.median(moved[follow]) < 8e-3
    far = on_palate < 1e-3
    assert np.median(moved[far]) < 1e-4
    # the rest skin folds nowhere but once (the data); the palate's jump to "down" at t = 0 folds it a little
    assert self_crossings(ua.skin_mesh.points, ua.skin_mesh.faces) == 1


def test_artisynth_start_moves_only_the_attached_tongue_nodes(upper):
    """start='artisynth': the 59 jaw + 56 hyoid tongue nodes where ArtiSynth's attachments put them
    (at most 0.74 mm off rest), every other node (tongue and soft palate) as in the rest start."""
    from warpskin.dynamics.tongue import artisynth_initial_positions
    from warpskin.errors import InputError

    ua = upper
    sr, sa = ua.state(), ua.state(start="artisynth")
    d = np.linalg.norm(sa.node_q - sr.node_q, axis=1)
    assert (d > 1e-9).sum() == 59 + 56 and 0.7e-3 < d.max() < 0.8e-3
    n = len(ua.tongue.tongue.rest_points)
    np.testing.assert_allclose(sa.node_q[:n], artisynth_initial_positions(ua.tongue.tongue), atol=0)
    np.testing.assert_array_equal(sa.node_q[ua.palate_nodes], sr.node_q[ua.palate_nodes])
    with pytest.raises(InputError, match="start"):
        ua.state(start="posture")


def test_docs_airway_example_runs(wp, airway_data, monkeypatch):
    import re
    from pathlib import Path

    root = Path(__file__).resolve().parents[1]
    code = re.search(r"```python\n(.*?)```", (root / "docs/airway.md").read_text(encoding="utf-8"), re.S).group(1)
    code = code.replace('"../shared/data/artisynth-airway"', repr(str(airway_data)))
    scope = {}
    exec(compile(code, "docs/airway.md", "exec"), scope)
    assert len(scope["solver"].contact_pairs) == 4 and scope["state"].skin_points["airway"].shape == (8064, 3)
