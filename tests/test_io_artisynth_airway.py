"""Rigid meshes, airway skin, centreline, soft palate, postures, probes and segment forces of the
ArtiSynth airway data, against the values its README documents (computed there independently)."""

import numpy as np
import pytest

from warpskin.errors import InputError
from warpskin.io import artisynth as A


@pytest.fixture(scope="module")
def rigid(airway_data):
    return A.load_rigid_meshes(airway_data)


def _centroid(m):
    p, f = m.points, m.faces
    a, b, c = p[f[:, 0]], p[f[:, 1]], p[f[:, 2]]
    v = np.einsum("ij,ij->i", a, np.cross(b, c)) / 6
    return (v[:, None] * (a + b + c) / 4).sum(0) / v.sum()


# README section 6 table: vertices, triangles, boundary edges
RIGID = {"jaw": (6155, 12306, 0), "hyoid": (672, 1338, 6), "maxilla": (7039, 13841, 235),
         "palate": (1257, 2366, 148), "pharynx": (1370, 2630, 106), "face": (4852, 9720, 0)}


def test_rigid_mesh_counts(rigid):
    for name, (nv, nf, nb) in RIGID.items():
        m = rigid[name].mesh
        assert (len(m.points), len(m.faces), len(m.boundary_edges())) == (nv, nf, nb), name
    assert rigid["jaw"].mesh.volume() * 1e9 == pytest.approx(57954, abs=1)
    assert rigid["face"].mesh.volume() * 1e9 == pytest.approx(677914, abs=1)
    # non-jaw bodies stay at file coordinates × 1 (metres): maxilla bounding box
    np.testing.assert_allclose(rigid["maxilla"].mesh.points.min(0) * 1e3, [50.8, -61.7, 102.1], atol=0.05)


def test_jaw_rest_pose(airway_data, rigid):
    jaw = rigid["jaw"]
    assert np.allclose(jaw.rotation @ jaw.rotation.T, np.eye(3), atol=1e-6)
    assert np.degrees(np.arcsin(jaw.rotation[0, 2])) == pytest.approx(1.6314, abs=1e-3)
    # 'tongue' pose: the jaw-attached tongue nodes move with it from node file (+2 mm) to rest file
    t = A.load_tongue(airway_data)
    P = t.node_file_points[t.jaw_nodes] + A.TONGUE_NODE_SHIFT
    Q = t.rest_points[t.jaw_nodes]
    assert np.abs(P @ jaw.rotation.T + jaw.translation - Q).max() < 2e-7  # metres (0.2 µm)
    # 'code' pose: the mesh centre of mass goes to p = (98.6508, 0, 87.5041) mm
    code = A.load_rigid_meshes(airway_data, ["jaw"], jaw_pose="code")["jaw"].mesh
    np.testing.assert_allclose(_centroid(code) * 1e3, [98.6508, 0, 87.5041], atol=2e-3)
    # the two differ by the uniform shift (0.595, 0.049, 0.437) mm
    np.testing.assert_allclose((code.points - jaw.mesh.points).mean(0) * 1e3, [0.595, 0.049, 0.437], atol=1e-3)
    with pytest.raises(InputError, match="jaw_pose"):
        A.load_rigid_meshes(airway_data, ["jaw"], jaw_pose="other")
    with pytest.raises(InputError, match="unknown rigid mesh"):
        A.load_rigid_meshes(airway_data, ["cranium"])


def test_airway_skin(airway_data):
    m = A.load_airway_skin(airway_data)
    assert (len(m.points), len(m.faces), len(m.boundary_edges())) == (8064, 15315, 813)
    np.testing.assert_allclose(m.points.min(0) * 1e3, [34.0, -25.6, 40.6], atol=0.06)
    np.testing.assert_allclose(m.points.max(0) * 1e3, [144.5, 25.6, 123.2], atol=0.06)


def test_centreline_and_planes():
    c = A.airway_centreline()
    assert c.shape == (11, 3) and (c[:, 1] == 0).all()
    seg = np.linalg.norm(np.diff(c, axis=0), axis=1)
    assert seg.sum() * 1e3 == pytest.approx(147.769, abs=1e-3)
    np.testing.assert_allclose(np.concatenate([[0], np.cumsum(seg)]) / seg.sum(),
                               [0, 0.07621, 0.16559, 0.26856, 0.40776, 0.52610, 0.60842, 0.72547, 0.79758,
                                0.87224, 1], atol=1e-5)
    s, centres, normals, k = A.centreline_planes()
    # README 8.3 table rows: (i, centre x, centre z, normal x, normal z, segment)
    for i, cx, cz, nx, nz, sg in [(0, 50.6, 97.7, 0.7903, 0.6127, 0), (6, 91.523, 117.595, 0.9990, -0.0438, 3),
                                  (12, 131.044, 97.798, 0.4221, -0.9066, 6), (16, 138.667, 68.080, 0.0770, -0.9970, 8),
                                  (19, 136.040, 44.996, -0.1573, -0.9875, 9)]:
        assert centres[i, [0, 2]] * 1e3 == pytest.approx([cx, cz], abs=1e-3)
        assert normals[i, [0, 2]] == pytest.approx([nx, nz], abs=1e-4)
        assert k[i] == sg
    phi = np.degrees(np.arctan2(normals[:, 0], normals[:, 2]))
    assert phi[17] == pytest.approx(-170.95, abs=0.01)
    with pytest.raises(InputError):
        A.centreline_planes(np.zeros((3, 3)))


def test_soft_palate(airway_data):
    sp = A.load_soft_palate(airway_data)
    assert len(sp.mesh.points) == 4419 and sp.mesh.tets.shape == (14828, 4)
    assert len(sp.mesh.flipped) == 0  # all tets positive as written
    assert sp.mesh.total_volume() * 1e9 == pytest.approx(17212, abs=1)
    np.testing.assert_allclose(sp.mesh.points.min(0)[[0, 2]] * 1e3, [101.8, 82.4], atol=0.05)
    assert sp.up.shape == sp.down.shape == (4433, 3)
    up = sp.up[:4419] * 1e3
    np.testing.assert_allclose([up[:, 0].min(), up[:, 0].max(), up[:, 2].min(), up[:, 2].max()],
                               [107.0, 138.6, 80.0, 133.2], atol=0.05)
    d = np.linalg.norm(sp.up - sp.down, axis=1) * 1e3
    assert d.mean() == pytest.approx(5.13, abs=0.01) and d.max() == pytest.approx(7.85, abs=0.01)
    np.testing.assert_allclose(sp.blend(0.25), 0.75 * sp.up + 0.25 * sp.down)
    # the 14 extra nodes are used by no tet
    assert sp.mesh.tets.max() == 4418
    _, vu = A.read_posture_bin(airway_data / "softpalate" / "sp_up_noattach.bin")
    _, vd = A.read_posture_bin(airway_data / "softpalate" / "sp_down_noattach.bin")
    assert np.array_equal(vu, vd)
    assert np.abs(vu).max() * 1e3 == pytest.approx(613.2, abs=0.1)  # mm/s, largest component


def test_posture_bin_format(tmp_path):
    import struct

    pos = np.arange(12.0).reshape(2, 6)
    ints = [0x1234, 2, 1, 1, 0, 5]
    raw = struct.pack(">i", len(ints)) + struct.pack(f">{len(ints)}i", *ints)
    raw += struct.pack(">i", 14) + struct.pack(">14d", *pos.ravel(), 1.0, 1.0)
    p = tmp_path / "s.bin"
    p.write_bytes(raw)
    x, v = A.read_posture_bin(p)
    np.testing.assert_allclose(x, pos[:, :3] * 1e-3)
    np.testing.assert_allclose(v, pos[:, 3:] * 1e-3)
    p.write_bytes(raw[:-8])
    with pytest.raises(InputError, match="sizes zsize=6, dsize=14"):
        A.read_posture_bin(p)
    p.write_bytes(struct.pack(">i", 6) + struct.pack(">6i", 7, 2, 1, 1, 0, 5) + raw[28:])
    with pytest.raises(InputError, match="expected 4660"):
        A.read_posture_bin(p)


def test_probes(airway_data, tmp_path):
    ex = A.read_numeric_probe(airway_data / "probes" / "computedExcitations")
    assert (ex.start, ex.stop, ex.interpolation) == (0.0, 1.0, "Linear")
    assert ex.values.shape == (101, 26)
    np.testing.assert_allclose(ex.times, np.arange(101) * 0.01, atol=1e-9)
    np.testing.assert_allclose(ex.values.max(0)[:11], [0.498, 0.285, 0.211, 0.165, 0.022, 0.421, 0, 0.176, 0.917,
                                                       0.358, 0.131], atol=6e-4)
    assert set(np.nonzero(ex.values[:, 11:].max(0))[0] + 11) == {16, 25}
    tp = A.read_numeric_probe(airway_data / "probes" / "invTargetPos", value_scale=1e-3)
    np.testing.assert_allclose(tp.times, [0, 0.068, 0.22, 0.30, 0.40, 1.0])
    np.testing.assert_allclose(tp.sample(0.0)[0] * 1e3, [61.362, 0, 101.463, 81.471, 0, 111.359, 127.499, 0, 96.292],
                               atol=1e-3)
    np.testing.assert_allclose(tp.values[0], tp.values[-1])
    p = tmp_path / "p"
    p.write_text("0 1 1\nLinear 2 explicit\n0.0 1 2\n0.5 3\n")
    with pytest.raises(InputError, match=r"p:4: 2 numbers; expected time \+ 2 values"):
        A.read_numeric_probe(p)
    p.write_text("0 1 1\nLinear 1 explicit\n0.5 1\n0.5 3\n")
    with pytest.raises(InputError, match=r"p:4: knot times must increase"):
        A.read_numeric_probe(p)


def test_segment_max_forces(airway_data):
    t = A.load_tongue(airway_data)
    forces, fallback = A.segment_max_forces(t)
    counts = {b.name: int(fb.sum()) for b, fb in zip(t.bundles, fallback) if fb.any()}
    assert counts == {"GGP_L": 2, "GGP_R": 2, "STY_L": 9, "STY_R": 9, "SL": 6}  # README 4.6
    for b, f in zip(t.bundles, forces):
        assert (f > 0).all() and len(f) == len(b.segments)
        peak = sum(f[b.segment_fascicle == j].max() for j in range(len(b.fascicles)))
        assert peak == pytest.approx(b.max_force, rel=1e-12)
    # the rest posture is slightly asymmetric, but the node-file geometry is mirror-symmetric
    # about y = 0 (to ~1 µm), so there the _L and _R bundles get the same forces — with exact
    # (trilinear) element volumes; the 6-tet split of a mirrored, renumbered warped hex differs
    P = t.node_file_points
    assert np.abs(np.sort(P[:, 1]) + np.sort(P[:, 1])[::-1]).max() < 1e-6
    sym, _ = A.segment_max_forces(t, P)
    for i in range(0, 20, 2):
        np.testing.assert_allclose(sym[i], sym[i + 1], rtol=5e-3)
    tets, _ = A.segment_max_forces(t, P, volume_method="tets")
    assert max(np.abs(tets[i] / tets[i + 1] - 1).max() for i in range(0, 20, 2)) > 0.05
    # STY: the last segment of each fascicle (to the styloid) is a fallback one
    sty = t.bundles[6]
    last = np.r_[np.nonzero(np.diff(sty.segment_fascicle))[0], len(sty.segments) - 1]
    assert fallback[6][last].all()
