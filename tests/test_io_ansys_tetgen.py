"""ANSYS and TetGen readers against small hand-written files with known geometry."""

import numpy as np
import pytest

from warpskin.errors import InputError, MeshError
from warpskin.io.ansys import read_ansys, read_ansys_nodes
from warpskin.io.tetgen import read_tetgen
from warpskin.io.volume import cell_volumes

# unit cube, VTK hex order: bottom quad counter-clockwise seen from the top
CUBE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)


def _write_nodes(path, pts, ids=None):
    ids = range(1, len(pts) + 1) if ids is None else ids
    path.write_text("".join(f"{k:6d} {p[0]:12.6f} {p[1]:12.6f} {p[2]:12.6f}\n" for k, p in zip(ids, pts)))


def _elem_line(nodes, eid, attrs=(1, 1, 1, 1, 0)):
    return "".join(f"{v:6d}" for v in list(nodes) + list(attrs)) + f"  {eid}\n"


def test_ansys_hex_cube_scale_and_ids(tmp_path):
    # node ids deliberately not 1..8, listed out of order
    ids = [10, 20, 30, 40, 50, 60, 70, 80]
    perm = [3, 0, 7, 1, 6, 2, 5, 4]
    _write_nodes(tmp_path / "m.node", CUBE[perm], [ids[i] for i in perm])
    (tmp_path / "m.elem").write_text(_elem_line(ids, 7, (2, 3, 4, 5, 0)))
    m = read_ansys(tmp_path / "m.node", scale=0.5)
    assert set(m.cells) == {"hexahedron"}
    h = m.hexes[0]
    np.testing.assert_allclose(m.points[h], 0.5 * CUBE)  # VTK order, scaled to metres
    assert m.cell_ids["hexahedron"].tolist() == [7]
    assert m.cell_attributes["hexahedron"].tolist() == [[2, 3, 4, 5, 0]]
    assert m.volumes("hexahedron")[0] == pytest.approx(0.125)
    assert m.node_index([30, 80]).tolist() == [m.id_to_index[30], m.id_to_index[80]]
    assert len(m.flipped) == 0
    with pytest.raises(InputError, match="unknown node id 99"):
        m.node_index([99])


def test_ansys_sheared_hex_volume(tmp_path):
    # a parallelepiped spanned by a, b, c has volume det[a b c]
    a, b, c = np.array([2.0, 0.1, 0]), np.array([0.3, 1.5, 0.2]), np.array([0.4, -0.2, 0.8])
    pts = np.array([0 * a, a, a + b, b, c, a + c, a + b + c, b + c])
    _write_nodes(tmp_path / "s.node", pts)
    (tmp_path / "s.elem").write_text(_elem_line(range(1, 9), 1))
    m = read_ansys(tmp_path / "s.node")
    assert m.total_volume() == pytest.approx(np.linalg.det(np.array([a, b, c])), rel=1e-12)


def test_ansys_degenerate_elements(tmp_path):
    # wedge I J K K M N O O, pyramid I J K L M M M M, tet I J K K M M M M
    pts = np.vstack([CUBE, [[0.5, 0.5, 2.0]]])
    _write_nodes(tmp_path / "d.node", pts)
    lines = _elem_line([1, 2, 3, 3, 5, 6, 7, 7], 1) + _elem_line([1, 2, 3, 4, 9, 9, 9, 9], 2)
    lines += _elem_line([1, 2, 3, 3, 9, 9, 9, 9], 3)
    (tmp_path / "d.elem").write_text(lines)
    m = read_ansys(tmp_path / "d.node")
    assert sorted(m.cells) == ["hexahedron", "pyramid", "tetra", "wedge"][1:]
    # analytic volumes: half cube; pyramid base 1 height 2 → 2/3; tet base 1/2 height 2 → 1/3
    assert m.volumes("wedge")[0] == pytest.approx(0.5)
    assert m.volumes("pyramid")[0] == pytest.approx(2.0 / 3.0)
    assert m.volumes("tetra")[0] == pytest.approx(1.0 / 3.0)
    # VTK wedge: (0,1,2) faces away from (3,4,5): right-hand normal of the base points -z here
    w = m.points[m.cells["wedge"][0]]
    n = np.cross(w[1] - w[0], w[2] - w[0])
    assert n[2] < 0 and np.allclose(w[3:] - w[:3], [0, 0, 1])
    assert len(m.flipped) == 0


def test_ansys_continuation_line(tmp_path):
    # a continuation line (fewer than 14 numbers) belongs to the element above; id 0 means no node
    _write_nodes(tmp_path / "c.node", CUBE)
    (tmp_path / "c.elem").write_text(_elem_line(range(1, 9), 4) + "     0     0     0     0\n" + _elem_line(range(1, 9), 5))
    m = read_ansys(tmp_path / "c.node")
    assert m.cell_ids["hexahedron"].tolist() == [4, 5]


def test_ansys_mirrored_element_is_flipped(tmp_path):
    _write_nodes(tmp_path / "f.node", CUBE)
    (tmp_path / "f.elem").write_text(_elem_line([4, 3, 2, 1, 8, 7, 6, 5], 5))
    m = read_ansys(tmp_path / "f.node")
    assert m.flipped.tolist() == [5]
    assert m.volumes("hexahedron")[0] == pytest.approx(1.0)
    m2 = read_ansys(tmp_path / "f.node", orient=False)
    assert m2.volumes("hexahedron")[0] == pytest.approx(-1.0)
    with pytest.raises(MeshError, match="element id 5"):
        m2.require_positive_volumes()


def test_ansys_bad_input(tmp_path):
    _write_nodes(tmp_path / "b.node", CUBE)
    e = tmp_path / "b.elem"
    e.write_text(_elem_line([1, 2, 3, 4, 5, 6, 7, 42], 3))
    with pytest.raises(InputError, match=r"b.elem:1: element 3: unknown node id 42"):
        read_ansys(tmp_path / "b.node")
    e.write_text("   1   2   3   4   5   6   7   8   1   1   1   1\n")
    with pytest.raises(InputError, match=r"b.elem:1: expected 14 integers"):
        read_ansys(tmp_path / "b.node")
    e.write_text(_elem_line(range(1, 9), 1) + _elem_line(range(1, 9), 1))
    with pytest.raises(InputError, match=r"b.elem:2: element 1: element id repeats"):
        read_ansys(tmp_path / "b.node")
    # a continuation line gives a 20-node (quadratic) element: refused clearly
    e.write_text(_elem_line(range(1, 9), 1) + "".join(f"{v:6d}" for v in [1, 2, 3, 4, 5, 6, 7, 8, 1, 2, 3, 4]) + "\n")
    with pytest.raises(InputError, match="quadratic"):
        read_ansys(tmp_path / "b.node")
    e.write_text(_elem_line([1, 1, 3, 4, 5, 6, 6, 8], 1))
    with pytest.raises(InputError, match="do not form a wedge"):
        read_ansys(tmp_path / "b.node")
    e.write_text(_elem_line([1, 2, 3, 4, 5, 6, 7, 8], 1).replace(" 5", " x"))
    with pytest.raises(InputError, match=r"b.elem:1: non-integer"):
        read_ansys(tmp_path / "b.node")
    # flat (zero-volume) hex
    flat = CUBE.copy()
    flat[4:, 2] = 0.0
    _write_nodes(tmp_path / "z.node", flat)
    (tmp_path / "z.elem").write_text(_elem_line(range(1, 9), 9))
    with pytest.raises(MeshError, match="element id 9"):
        read_ansys(tmp_path / "z.node")
    (tmp_path / "n.node").write_text("1 0 0 0\n2 1.0 x 0\n")
    with pytest.raises(InputError, match=r"n.node:2: non-numeric"):
        read_ansys_nodes(tmp_path / "n.node")
    (tmp_path / "n.node").write_text("1 0 0 0\n1 1 0 0\n")
    with pytest.raises(InputError, match=r"n.node:2: node id 1 repeats"):
        read_ansys_nodes(tmp_path / "n.node")
    (tmp_path / "n.node").write_text("1 0 0\n")
    with pytest.raises(InputError, match=r"n.node:1: expected 'id x y z'"):
        read_ansys_nodes(tmp_path / "n.node")
    with pytest.raises(InputError, match="no such file"):
        read_ansys(tmp_path / "missing.node")


def _cube_tets():
    # Kuhn decomposition of the unit cube into 6 positive tets around the 0-6 diagonal
    return [[0, 1, 2, 6], [0, 2, 3, 6], [0, 3, 7, 6], [0, 7, 4, 6], [0, 4, 5, 6], [0, 5, 1, 6]]


@pytest.mark.parametrize("base", [0, 1])
def test_tetgen_cube(tmp_path, base):
    node = [f"8 3 1 1  # points dim attrs markers"]
    for i, p in enumerate(CUBE):
        node.append(f"{i + base} {p[0] * 1000} {p[1] * 1000} {p[2] * 1000} {i * 0.5} {i % 2}")
    (tmp_path / "c.node").write_text("\n".join(node) + "\n# Generated by hand\n")
    tets = _cube_tets()
    tets[2] = [tets[2][0], tets[2][2], tets[2][1], tets[2][3]]  # one mirrored tet
    ele = ["6 4 1"] + [f"{j + base} " + " ".join(str(v + base) for v in t) + f" {j}" for j, t in enumerate(tets)]
    (tmp_path / "c.ele").write_text("\n".join(ele) + "\n")
    m = read_tetgen(tmp_path / "c", scale=1e-3)
    np.testing.assert_allclose(m.points, CUBE)
    assert m.node_ids.tolist() == list(range(base, base + 8))
    assert m.point_attributes[:, 0].tolist() == [i * 0.5 for i in range(8)]
    assert m.point_markers.tolist() == [i % 2 for i in range(8)]
    assert m.flipped.tolist() == [2 + base]
    v = m.volumes("tetra")
    assert (v > 0).all() and v.sum() == pytest.approx(1.0)
    assert m.cell_attributes["tetra"][:, 0].tolist() == list(range(6))
    # same result when the .ele path is given
    m2 = read_tetgen(tmp_path / "c.ele", scale=1e-3)
    assert np.array_equal(m2.tets, m.tets)


def test_tetgen_bad_input(tmp_path):
    (tmp_path / "t.node").write_text("4 3 0 0\n0 0 0 0\n1 1 0 0\n2 0 1 0\n3 0 0 1\n")
    ele = tmp_path / "t.ele"
    ele.write_text("1 4 0\n0 0 1 2 7\n")
    with pytest.raises(InputError, match=r"t.ele:2: tet 0 refers to unknown node 7"):
        read_tetgen(tmp_path / "t")
    ele.write_text("1 4 0\n0 0 1 2\n")
    with pytest.raises(InputError, match=r"t.ele:2: expected 5 columns"):
        read_tetgen(tmp_path / "t")
    ele.write_text("2 4 0\n0 0 1 2 3\n")
    with pytest.raises(InputError, match="announces 2 tets"):
        read_tetgen(tmp_path / "t")
    ele.write_text("1 10 0\n0 0 1 2 3 0 0 0 0 0 0\n")
    with pytest.raises(InputError, match="10-node"):
        read_tetgen(tmp_path / "t")
    ele.write_text("1 4 0\n0 0 1 2 2\n")
    with pytest.raises(InputError, match="repeats a node"):
        read_tetgen(tmp_path / "t")
    ele.write_text("1 4 0\n0 0 1 2 3\n")
    (tmp_path / "t.node").write_text("4 3 0 0\n0 0 0 0\n1 1 0 0\n3 0 1 0\n4 0 0 1\n")
    with pytest.raises(InputError, match=r"t.node:4: point index 3 out of sequence"):
        read_tetgen(tmp_path / "t")
    (tmp_path / "t.node").write_text("4 3 0 0\n0 0 0 0\n1 1 0 0\n2 0 1 0\n3 0 0 x\n")
    with pytest.raises(InputError, match=r"t.node:5: non-numeric"):
        read_tetgen(tmp_path / "t")
    (tmp_path / "t.node").write_text("4 3 0 0\n0 0 0 0\n1 1 0 0\n2 0 1 0\n3 0 1e-300 0\n")
    ele.write_text("1 4 0\n0 0 1 2 3\n")
    with pytest.raises(MeshError, match="zero volume"):
        read_tetgen(tmp_path / "t")


def test_cell_volume_decompositions_agree_with_hex_split():
    # a prism (wedge) and its mirror: volume = base area × height for a right prism with shear
    rng = np.random.default_rng(0)
    base = np.array([[0, 0, 0], [2, 0, 0], [0, 1, 0]], float)
    shift = np.array([0.3, -0.2, 1.5])
    w = np.vstack([base[[0, 2, 1]], base[[0, 2, 1]] + shift])  # VTK order: base faces away from top
    assert cell_volumes(w, np.arange(6)[None], "wedge")[0] == pytest.approx(1.0 * 1.5)
    R, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    R *= np.sign(np.linalg.det(R))
    assert cell_volumes(w @ R.T, np.arange(6)[None], "wedge")[0] == pytest.approx(1.5)


def test_trilinear_hex_volume_of_warped_cube():
    # lift node 6 of the unit cube by h: x = X + h·ξη ζ e_z on [0,1]³, det J = 1 + h ξ η → V = 1 + h/4
    from warpskin.io.volume import hex_jacobian_dets, hex_volumes, hex_volumes_trilinear

    h = 0.6
    P = CUBE.copy()
    P[6, 2] += h
    H = np.arange(8)[None]
    assert hex_volumes_trilinear(P, H)[0] == pytest.approx(1 + h / 4, rel=1e-13)
    # renumbering the same element (start from another corner) leaves the exact volume unchanged,
    # but changes the 6-tet value (different diagonal)
    H2 = np.array([[1, 2, 3, 0, 5, 6, 7, 4]])
    assert hex_volumes_trilinear(P, H2)[0] == pytest.approx(1 + h / 4, rel=1e-13)
    assert abs(hex_volumes(P, H)[0] - hex_volumes(P, H2)[0]) > 1e-3
    assert (hex_jacobian_dets(P, H) > 0).all()
