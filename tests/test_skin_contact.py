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
