"""Capping open meshes: closed results, consistent winding, and the airway's published volumes."""

import numpy as np
import pytest

from warpskin import MeshError
from warpskin.io.trimesh import TriMesh, boundary_loops, cap_holes, connected_components, flipped, read_obj
from warpskin.shapes import cylinder


def test_capping_an_open_cylinder_gives_its_analytic_volume():
    tube = cylinder(radius=0.05, length=0.2, segments=64, rings=5, capped=False)
    assert len(boundary_loops(tube.faces)) == 2
    closed = cap_holes(tube)
    assert closed.is_closed()
    area = 0.5 * 64 * 0.05**2 * np.sin(2 * np.pi / 64)  # the inscribed 64-gon
    assert closed.volume() == pytest.approx(area * 0.2, rel=1e-12)


def test_pinched_boundary_is_refused():
    # two triangles sharing only a vertex: that vertex has two outgoing boundary edges
    with pytest.raises(MeshError, match="pinched"):
        boundary_loops(np.array([[0, 1, 2], [0, 3, 4]]))


def test_capped_airway_encloses_the_volumes_the_data_readme_gives(wp, airway_data):
    from warpskin.geometry import points_inside

    m = read_obj(airway_data / "airway/badinairwaylips_morphed_n.obj")
    loops = boundary_loops(m.faces)
    assert sorted(len(l) for l in loops) == [99, 103, 115, 496]  # README 8.1
    c = cap_holes(m)
    assert c.is_closed()
    labels = connected_components(c.faces, len(c.points))
    main = np.argmax(np.bincount(labels))
    # README 8.1: the capped main component encloses 9,287 mm³ (normals into the lumen: negative),
    # the separate closed body 640 mm³
    assert TriMesh(c.points, c.faces[labels == main]).volume() * 1e9 == pytest.approx(-9287, abs=1)
    assert TriMesh(c.points, c.faces[labels != main]).volume() * 1e9 == pytest.approx(640, abs=1)
    # flipped, it is a container of the air (and a liquid): a centreline point of the pharynx is inside
    lumen = flipped(c)
    assert lumen.volume() > 0
    assert points_inside(lumen.points, lumen.faces, [[0.1208, 0.0, 0.1093]])[0]
    assert not points_inside(lumen.points, lumen.faces, [[0.0, 0.0, 0.0]])[0]
