"""STL/PLY readers and the dispatchers, against small files written here with known geometry."""

import struct

import numpy as np
import pytest

from warpskin.errors import InputError, MeshError
from warpskin.io.meshfiles import read_ply, read_stl, read_trimesh, read_volume_mesh

CUBE = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
# outward-wound quads of the unit cube
QUADS = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [1, 2, 6, 5], [2, 3, 7, 6], [3, 0, 4, 7]]
TRIS = [[q[0], q[i], q[i + 1]] for q in QUADS for i in (1, 2)]


def _tri_set(mesh):
    """Triangles as sets of rounded corner coordinates (independent of vertex numbering)."""
    return sorted(tuple(sorted(map(tuple, np.round(mesh.points[f], 9)))) for f in mesh.faces)


def _ref_set(points, tris, scale=1.0):
    P = np.asarray(points) * scale
    return sorted(tuple(sorted(map(tuple, np.round(P[t], 9)))) for t in tris)


def _stl_ascii(tris, pts):
    out = ["solid cube"]
    for t in tris:
        out += ["  facet normal 0 0 0", "    outer loop"] + [f"      vertex {pts[i][0]:.9g} {pts[i][1]:.9g} {pts[i][2]:.9g}" for i in t]
        out += ["    endloop", "  endfacet"]
    return "\n".join(out + ["endsolid cube", ""])


def _stl_binary(tris, pts):
    b = bytearray(b"solid but actually binary".ljust(80, b" ") + struct.pack("<I", len(tris)))
    for t in tris:
        b += struct.pack("<3f", 0, 0, 0) + b"".join(struct.pack("<3f", *pts[i]) for i in t) + struct.pack("<H", 0)
    return bytes(b)


def test_stl_ascii_and_binary_cube(tmp_path):
    (tmp_path / "a.stl").write_text(_stl_ascii(TRIS, CUBE))
    (tmp_path / "b.stl").write_bytes(_stl_binary(TRIS, CUBE))
    for fn in ("a.stl", "b.stl"):
        m = read_stl(tmp_path / fn, scale=2.0)
        assert len(m.points) == 8 and len(m.faces) == 12  # 36 corners merged into 8 vertices
        assert m.is_closed()
        assert m.volume() == pytest.approx(8.0)  # (2 m)³, positive: outward winding kept
        assert _tri_set(m) == _ref_set(CUBE, TRIS, 2.0)


def test_stl_round_trip_random_closed_mesh(tmp_path):
    # octahedron with random radii: a closed mesh whose volume we compute independently
    rng = np.random.default_rng(1)
    P = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    P *= rng.uniform(0.5, 2.0, (6, 1))
    T = [[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]]
    P32 = P.astype(np.float32).astype(np.float64)
    vol = sum(np.dot(P32[a], np.cross(P32[b], P32[c])) for a, b, c in T) / 6
    (tmp_path / "o.stl").write_bytes(_stl_binary(T, P))
    m = read_trimesh(tmp_path / "o.stl")
    assert m.volume() == pytest.approx(vol, rel=1e-12) and vol > 0
    assert _tri_set(m) == _ref_set(P32, T)


def test_stl_errors(tmp_path):
    p = tmp_path / "e.stl"
    p.write_text(_stl_ascii(TRIS, CUBE).replace("vertex 1 1 0", "vertex 1 one 0", 1))
    with pytest.raises(InputError, match=r"e.stl:\d+: non-numeric"):
        read_stl(p)
    bad = _stl_ascii(TRIS[:1], CUBE).splitlines()
    del bad[5]  # drop one vertex line
    p.write_text("\n".join(bad))
    with pytest.raises(InputError, match=r"e.stl:6: facet loop has 2 vertices"):
        read_stl(p)
    p.write_text(_stl_ascii(TRIS, CUBE).replace("endsolid cube", ""))
    with pytest.raises(InputError, match="file ends inside"):
        read_stl(p)
    p.write_bytes(_stl_binary(TRIS, CUBE)[:-7])
    with pytest.raises(InputError, match="neither an ASCII STL"):
        read_stl(p)
    p.write_bytes(_stl_binary([[0, 1, 1]] + TRIS, CUBE))
    with pytest.raises(MeshError, match="facet 0 has two identical corners"):
        read_stl(p)
    assert len(read_stl(p, drop_degenerate=True).faces) == 12


def _ply_header(fmt, nv, nf, extra_vertex_props=(), extra=""):
    h = ["ply", f"format {fmt} 1.0", "comment written by the test", f"element vertex {nv}",
         "property float x", "property float y", "property float z"]
    h += [f"property {t} {n}" for t, n in extra_vertex_props]
    h += [f"element face {nf}", "property list uchar int vertex_indices"] + ([extra] if extra else []) + ["end_header"]
    return "\n".join(h) + "\n"


def test_ply_ascii_quads(tmp_path):
    # quads are fan-triangulated; an extra vertex property and an extra element are skipped
    body = "".join(f"{p[0]} {p[1]} {p[2]} 7\n" for p in CUBE) + "".join("4 " + " ".join(map(str, q)) + "\n" for q in QUADS)
    body += "0 1\n"
    head = _ply_header("ascii", 8, 6, [("uchar", "red")]).replace(
        "end_header", "element edge 1\nproperty int vertex1\nproperty int vertex2\nend_header")
    (tmp_path / "q.ply").write_text(head + body)
    m = read_trimesh(tmp_path / "q.ply", scale=1e-3)
    assert len(m.faces) == 12 and m.is_closed()
    assert m.volume() == pytest.approx(1e-9)
    np.testing.assert_allclose(m.points, CUBE * 1e-3)
    assert _tri_set(m) == _ref_set(CUBE, TRIS, 1e-3)


@pytest.mark.parametrize("fmt,order", [("binary_little_endian", "<"), ("binary_big_endian", ">")])
def test_ply_binary_mixed_polygons(tmp_path, fmt, order):
    # the top quad stays a quad; the other faces are written as triangles (mixed list lengths)
    polys = [QUADS[1]] + [t for t in TRIS if not set(t) <= set(QUADS[1])]
    head = _ply_header(fmt, 8, len(polys), [("double", "nx")])
    b = bytearray(head.encode())
    for p in CUBE:
        b += struct.pack(order + "3fd", *p, 0.5)
    for q in polys:
        b += struct.pack(order + "B", len(q)) + struct.pack(order + f"{len(q)}i", *q)
    (tmp_path / "b.ply").write_bytes(bytes(b))
    m = read_ply(tmp_path / "b.ply")
    assert len(m.faces) == 12 and m.is_closed() and m.volume() == pytest.approx(1.0)
    # uniform triangles take the vectorised path; same answer
    b = bytearray(_ply_header(fmt, 8, 12).encode())
    for p in CUBE:
        b += struct.pack(order + "3f", *p)
    for t in TRIS:
        b += struct.pack(order + "B3i", 3, *t)
    (tmp_path / "t.ply").write_bytes(bytes(b))
    m2 = read_ply(tmp_path / "t.ply")
    assert np.array_equal(m2.faces, np.array(TRIS)) and m2.volume() == pytest.approx(1.0)


def test_ply_errors(tmp_path):
    p = tmp_path / "e.ply"
    body = "".join(f"{v[0]} {v[1]} {v[2]}\n" for v in CUBE) + "".join("3 " + " ".join(map(str, t)) + "\n" for t in TRIS)
    p.write_text(_ply_header("ascii", 8, 12) + body.replace("3 0 1 5", "3 0 1 9"))
    with pytest.raises(InputError, match="outside 0..7"):
        read_ply(p)
    p.write_text(_ply_header("ascii", 8, 12) + body.replace("3 0 1 5", "3 0 1"))
    with pytest.raises(InputError, match=r"e.ply:\d+: malformed 'face' row"):
        read_ply(p)
    lines = (_ply_header("ascii", 8, 12) + body).splitlines()
    bad_line = next(i for i, s in enumerate(lines, 1) if s == "1.0 1.0 0.0")
    lines[bad_line - 1] = "1 1"
    p.write_text("\n".join(lines) + "\n")
    with pytest.raises(InputError, match=rf"e.ply:{bad_line}: malformed 'vertex' row"):
        read_ply(p)
    p.write_text(_ply_header("ascii", 8, 13) + body)
    with pytest.raises(InputError, match="file ends inside element 'face'"):
        read_ply(p)
    p.write_text(_ply_header("ascii", 8, 12).replace("ascii", "binary_middle_endian") + body)
    with pytest.raises(InputError, match=r"e.ply:2: unsupported PLY format"):
        read_ply(p)
    p.write_bytes(_ply_header("binary_little_endian", 8, 12).encode() + b"\0" * 20)
    with pytest.raises(InputError, match="file ends inside element 'vertex'"):
        read_ply(p)
    p.write_text("not a ply\n")
    with pytest.raises(InputError, match="not a PLY file"):
        read_ply(p)
    with pytest.raises(InputError, match="unknown triangle-mesh extension"):
        read_trimesh(tmp_path / "x.off")


def test_read_volume_mesh_dispatch(tmp_path):
    (tmp_path / "t.node").write_text("4 3 0 0\n1 0 0 0\n2 1 0 0\n3 0 1 0\n4 0 0 1\n")
    (tmp_path / "t.ele").write_text("1 4 0\n1 1 2 3 4\n")
    for fn in ("t.node", "t.ele"):
        m = read_volume_mesh(tmp_path / fn, scale=2.0)
        assert m.total_volume() == pytest.approx(8.0 / 6.0)
    (tmp_path / "u.node").write_text("1 0 0 0\n")
    with pytest.raises(InputError, match="neither"):
        read_volume_mesh(tmp_path / "u.node")


def test_read_volume_mesh_meshio(tmp_path):
    meshio = pytest.importorskip("meshio")
    cells = [("hexahedron", np.array([[0, 1, 2, 3, 4, 5, 6, 7]])), ("triangle", np.array([[0, 1, 2]])),
             ("tetra", np.array([[0, 2, 1, 4]]))]  # second cell inverted on purpose
    meshio.write(tmp_path / "c.vtu", meshio.Mesh(CUBE * 1000, cells))
    m = read_volume_mesh(tmp_path / "c.vtu", scale=1e-3)
    assert m.volumes("hexahedron")[0] == pytest.approx(1.0)
    assert m.volumes("tetra")[0] == pytest.approx(1 / 6) and m.flipped.tolist() == [2]
    with pytest.raises(InputError, match="meshio could not read"):
        (tmp_path / "bad.vtu").write_text("garbage")
        read_volume_mesh(tmp_path / "bad.vtu")
