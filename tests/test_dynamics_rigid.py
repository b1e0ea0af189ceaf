"""Rigid bodies, joints and attachments against conservation laws, analytic periods and geometry."""

import numpy as np
import pytest

from warpskin.errors import InputError
from warpskin.io.trimesh import TriMesh
from warpskin.dynamics.materials import LinearMaterial, NeoHookeanMaterial
from warpskin.dynamics.meshing import box_hex_mesh, box_tet_mesh
from warpskin.dynamics.model import ModelBuilder
from warpskin.dynamics.rigid import KinematicPath, mesh_mass_properties, quat_exp, quat_to_matrix
from warpskin.dynamics.solver import ImplicitEulerSolver


def box_trimesh(size, center=(0, 0, 0)):
    a, b, c = np.asarray(size) / 2
    p = np.array([[x, y, z] for x in (-a, a) for y in (-b, b) for z in (-c, c)]) + np.asarray(center)
    # vertex index = 4*ix + 2*iy + iz; outward-wound quads split into triangles
    quads = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]
    f = [[q[0], q[1], q[2]] for q in quads] + [[q[0], q[2], q[3]] for q in quads]
    return TriMesh(p, np.array(f), name="box")


def test_mass_properties_of_a_box_mesh_match_the_formulas():
    size = np.array([0.3, 0.2, 0.1])
    m, com, I = mesh_mass_properties(box_trimesh(size, (1.0, 2.0, -0.5)), 500.0)
    mass = 500.0 * size.prod()
    assert m == pytest.approx(mass, rel=1e-12)
    assert np.allclose(com, [1.0, 2.0, -0.5], atol=1e-12)
    Iref = mass / 12 * np.diag([size[1] ** 2 + size[2] ** 2, size[0] ** 2 + size[2] ** 2, size[0] ** 2 + size[1] ** 2])
    assert np.allclose(I, Iref, rtol=1e-10, atol=1e-14)


def _angular_momentum(state, inertia):
    R = quat_to_matrix(state.body_q[0, 3:])
    return R @ inertia @ R.T @ state.body_qd[0, 3:]


def test_torque_free_body_keeps_its_angular_momentum(wp):
    b = ModelBuilder(gravity=(0, 0, -9.81))
    I = np.diag([1.0, 2.0, 3.0])
    b.add_body(mass=2.0, inertia=I, position=(0, 0, 0), angular_velocity=(1.0, 0.5, 2.0), velocity=(0.1, 0, 0))
    model = b.finalize("cpu")
    s, c = model.state(), model.control()
    L0 = _angular_momentum(s, I)
    solver = ImplicitEulerSolver(model)
    for _ in range(1000):
        solver.step(s, s, c, 1e-3)
    assert np.linalg.norm(_angular_momentum(s, I) - L0) <= 1e-6 * np.linalg.norm(L0)
    assert s.body_qd[0, 2] == pytest.approx(-9.81, rel=1e-12)  # free fall of the COM
    # the body did tumble (not a trivial principal-axis spin)
    assert np.linalg.norm(s.body_qd[0, 3:] - model.bodies[0].omega) > 0.1


@pytest.mark.parametrize("kind", ["revolute", "spherical"])
def test_pendulum_small_amplitude_period(wp, kind):
    Lp, g, th = 1.0, 9.81, 0.05
    b = ModelBuilder(gravity=(0, 0, -g))
    b.add_body(mass=1.0, inertia=np.eye(3) * 1e-7, position=(Lp * np.sin(th), 0, -Lp * np.cos(th)))
    b.add_joint(kind, 0, -1, anchor=(0, 0, 0), axis=(0, 1, 0))
    model = b.finalize("cpu")
    s, c = model.state(), model.control()
    solver = ImplicitEulerSolver(model)
    h = 4e-3
    xs, ts, err = [], [], 0.0
    for _ in range(1150):
        solver.step(s, s, c, h)
        xs.append(s.body_q[0, 0])
        ts.append(s.time)
        err = max(err, abs(np.linalg.norm(s.body_q[0, :3]) - Lp))
    xs, ts = np.array(xs), np.array(ts)
    i = np.flatnonzero((xs[:-1] > 0) & (xs[1:] <= 0))
    tc = ts[i] + (ts[i + 1] - ts[i]) * xs[i] / (xs[i] - xs[i + 1])
    assert len(tc) >= 2
    period = np.diff(tc).mean()
    assert abs(period / (2 * np.pi * np.sqrt(Lp / g)) - 1) < 0.01
    assert err < 1e-9  # rod length kept by the position projection


def test_hinge_keeps_its_axis(wp):
    """A spinning, gravity-loaded bar on a revolute joint about y: the hinge axis points stay put."""
    b = ModelBuilder(gravity=(0, 0, -9.81))
    b.add_body(mesh=box_trimesh((0.4, 0.05, 0.05), (0.2, 0, 0)), density=1000.0, angular_velocity=(0, 3.0, 0))
    b.add_joint("revolute", 0, -1, anchor=(0, 0, 0), axis=(0, 1, 0))
    model = b.finalize("cpu")
    s, c = model.state(), model.control()
    solver = ImplicitEulerSolver(model)
    a0 = np.array([0, 0.1, 0]) - model.bodies[0].position  # a second point on the axis, body frame at rest
    worst = 0.0
    for _ in range(500):
        solver.step(s, s, c, 2e-3)
        for p_local, p_world in ((-model.bodies[0].position, np.zeros(3)), (a0, np.array([0, 0.1, 0]))):
            worst = max(worst, np.linalg.norm(s.body_point(0, p_local) - p_world))
    assert worst < 1e-6
    assert abs(s.body_qd[0, 3]) < 1e-9 and abs(s.body_qd[0, 5]) < 1e-9  # ω stays along the axis


def test_planar_and_fixed_joints(wp):
    b = ModelBuilder(gravity=(0, 0, -9.81))
    b.add_body(mass=1.0, inertia=np.eye(3) * 0.01, position=(0, 0, 0), velocity=(1, 1, 0), angular_velocity=(2, 1, 3))
    b.add_joint("planar", 0, -1, anchor=(0, 0, 0), axis=(0, 0, 1))
    b.add_body(mass=1.0, inertia=np.diag([0.01, 0.02, 0.03]), position=(1, 0, 0), angular_velocity=(0, 0, 1))
    b.add_body(mass=2.0, inertia=np.diag([0.02, 0.02, 0.02]), position=(1.5, 0, 0))
    b.add_joint("fixed", 2, 1, anchor=(1.25, 0, 0))
    model = b.finalize("cpu")
    s, c = model.state(), model.control()
    solver = ImplicitEulerSolver(model)
    for _ in range(200):
        solver.step(s, s, c, 5e-3)
    assert abs(s.body_q[0, 2]) < 1e-9  # stays in the plane z = 0 (gravity is normal to it)
    assert np.linalg.norm(quat_to_matrix(s.body_q[0, 3:])[:, 2] - [0, 0, 1]) < 1e-9
    # the welded pair moves as one body: relative pose unchanged
    R1, R2 = quat_to_matrix(s.body_q[1, 3:]), quat_to_matrix(s.body_q[2, 3:])
    assert np.linalg.norm(R1.T @ R2 - np.eye(3)) < 1e-8
    assert np.linalg.norm(R1.T @ (s.body_q[2, :3] - s.body_q[1, :3]) - [0.5, 0, 0]) < 1e-8
    assert s.body_q[1, 2] == pytest.approx(-0.5 * 9.81 * s.time ** 2, rel=0.01)  # falls freely together


def test_fem_block_hung_from_a_rigid_body_moves_with_it(wp):
    X, el = box_tet_mesh((2, 2, 3), (0.1, 0.1, 0.15), origin=(-0.05, -0.05, -0.15))
    b = ModelBuilder(gravity=(0, 0, -9.81))
    fem = b.add_fem(X, el, NeoHookeanMaterial(mu=2e4, kappa=2e5), density=1000.0, rayleigh=(1.0, 0.0))
    body = b.add_body(mesh=box_trimesh((0.2, 0.2, 0.02), (0, 0, 0.01)), density=1000.0,
                      angular_velocity=(0.5, 0.3, 1.0), velocity=(0.2, 0, 0.5))
    top = np.flatnonzero(X[:, 2] > -1e-9)
    b.attach_nodes_to_body(fem.nodes(top), body)
    model = b.finalize("cpu")
    s, c = model.state(), model.control()
    local = (X[top] - model.bodies[0].position) @ quat_to_matrix(model.bodies[0].quat)
    solver = ImplicitEulerSolver(model)
    for _ in range(100):
        solver.step(s, s, c, 5e-3)
    on_body = s.body_q[0, :3] + local @ quat_to_matrix(s.body_q[0, 3:]).T
    assert np.abs(s.node_q[top] - on_body).max() < 1e-6
    assert s.body_q[0, 2] < -0.1  # body + block fell
    bottom = np.flatnonzero(X[:, 2] < -0.15 + 1e-9)
    assert np.all(np.linalg.norm(s.node_q[bottom] - s.body_q[0, :3], axis=1) < 0.25)  # block still hangs from it


def test_kinematic_body_drives_attached_nodes_and_embedded_nodes_follow_their_element(wp):
    Xa, ela = box_hex_mesh((2, 1, 1), (0.2, 0.1, 0.1))
    Xb = np.array([[0.05, 0.05, 0.05], [0.15, 0.02, 0.08], [0.05, 0.08, 0.02], [0.12, 0.07, 0.06]])
    b = ModelBuilder(gravity=(0, 0, -9.81))
    fa = b.add_fem(Xa, ela, LinearMaterial(1e5, 0.3), density=1000.0, rayleigh=(5, 0))
    fb = b.add_fem(Xb, np.array([[0, 1, 2, 3]]), LinearMaterial(1e5, 0.3), density=1000.0)
    spin = lambda t: ((0.1 * t, 0.0, 0.0), quat_exp(np.array([0, 0, 0.5 * t])))  # noqa: E731
    k = b.add_body(kind="kinematic", path=KinematicPath(spin), position=(0, 0, 0))
    left = np.flatnonzero(Xa[:, 0] < 1e-9)
    b.attach_nodes_to_body(fa.nodes(left), k)
    b.attach_nodes_to_fem(fb.nodes(), fa)
    model = b.finalize("cpu", scalar="float64")
    s = model.state()
    solver = ImplicitEulerSolver(model)
    for _ in range(50):
        solver.step(s, s, model.control(), 0.01)
    p, q = spin(s.time)
    assert np.abs(s.node_q[left] - (np.asarray(p) + Xa[left] @ quat_to_matrix(q).T)).max() < 1e-9
    for nd in fb.nodes():
        _, _, masters, N = model.attachments[nd]
        assert np.linalg.norm(s.node_q[nd] - N @ s.node_q[masters]) < 1e-9
    assert np.abs(s.node_q[fb.nodes()] - Xb).max() > 1e-3  # they did move


def test_bad_rigid_input():
    b = ModelBuilder()
    with pytest.raises(InputError, match="mass"):
        b.add_body(mass=-1.0, inertia=np.eye(3))
    with pytest.raises(InputError, match="path"):
        b.add_body(kind="kinematic", mass=1.0, inertia=np.eye(3))
    with pytest.raises(InputError, match="unknown body"):
        b.add_joint("revolute", 3, anchor=(0, 0, 0))
    with pytest.raises(InputError, match="joint kind"):
        b.add_body(mass=1.0, inertia=np.eye(3))
        b.add_joint("slider", 0, anchor=(0, 0, 0))
    open_mesh = TriMesh(np.eye(3), np.array([[0, 1, 2]]), name="tri")
    with pytest.raises(InputError, match="closed"):
        b.add_body(mesh=open_mesh, density=1000.0)


def test_revolute_limit_stops_a_falling_pendulum(wp):
    """A horizontal pendulum released under gravity swings down to a 0.6 rad stop and rests on it."""
    b = ModelBuilder(gravity=(0, 0, -9.81))
    b.add_body(mass=1.0, inertia=np.eye(3) * 1e-4, position=(0.5, 0, 0))
    b.add_joint("revolute", 0, -1, anchor=(0, 0, 0), axis=(0, -1, 0), limits=(-0.6, 0.6))
    model = b.finalize("cpu")
    s = model.state()
    solver = ImplicitEulerSolver(model)
    worst = 0.0
    for _ in range(400):
        solver.step(s, s, model.control(), 2e-3)
        worst = max(worst, np.arctan2(-s.body_q[0, 2], s.body_q[0, 0]))
    angle = np.arctan2(-s.body_q[0, 2], s.body_q[0, 0])  # rotation about -y takes +x towards -z
    assert worst < 0.6 + 1e-6
    assert angle == pytest.approx(0.6, abs=1e-6)
    assert np.linalg.norm(s.body_q[0, :3]) == pytest.approx(0.5, abs=1e-9)
    assert abs(s.body_qd[0, 4]) < 1e-6  # at rest on the stop
    with pytest.raises(InputError, match="limits"):
        b.add_joint("spherical", 0, -1, anchor=(0, 0, 0), limits=(-1, 1))
