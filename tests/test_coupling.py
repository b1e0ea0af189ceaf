"""Two-way skin coupling (Gᵀ forces in the implicit step) and contact on skinned meshes."""

import numpy as np
import pytest

from warpskin import InputError
from warpskin.coupling import CoupledSolver, ModelSkin, body_collidable, skin_collidable
from warpskin.dynamics.materials import NeoHookeanMaterial
from warpskin.dynamics.meshing import box_hex_mesh
from warpskin.dynamics.model import ModelBuilder
from warpskin.dynamics.solver import ImplicitEulerSolver
from warpskin.shapes import box, grid_box, icosphere
from warpskin.skinning import make_skin_weights


def figure2_model(gravity=(0.0, 0.0, 0.0)):
    """A rigid box at x < 0 and a hex FEM block at x > 0, a skin slab spanning both (Figure 2)."""
    b = ModelBuilder(gravity=gravity)
    body_mesh = box((0.05, 0.05, 0.05), (-0.06, 0.0, 0.0))
    body = b.add_body(mesh=body_mesh, density=1000.0, name="bone")
    X, E = box_hex_mesh((2, 1, 1), (0.1, 0.1, 0.1), origin=(0.01, -0.05, -0.05))
    fem = b.add_fem(X, E, NeoHookeanMaterial(mu=3e4, kappa=3e5), density=1000.0, name="flesh")
    model = b.finalize("cpu", scalar="float64")
    skin_mesh = grid_box((0.11, 0.055, 0.055), (0.0, 0.0, 0.0), divisions=3)
    skin = ModelSkin(model, skin_mesh, bodies=[body], body_meshes=[body_mesh], fems=[fem], max_influences=2, name="skin")
    return model, skin, body, fem


def total_momentum(model, state):
    p = (model.node_mass[:, None] * state.node_qd).sum(0)
    for i, bd in enumerate(model.bodies):
        if bd.kind == "dynamic":
            p = p + bd.mass * state.body_qd[i, :3]
    return p


def test_skin_forces_reach_masters_through_GT_and_move_both(wp):
    model, skin, body, fem = figure2_model()
    s0 = model.state()
    f = np.zeros((skin.skin.num_vertices, 3))
    top = np.nonzero(skin.mesh.points[:, 2] > 0.05)[0]
    f[top] = [0.0, 0.0, -0.5]  # press down on the top of the skin
    gf = skin.generalized_forces(f, s0.node_q, s0.body_q, model.dof_count)
    J = skin.jacobian(s0.node_q, s0.body_q, model.dof_count)
    assert np.allclose(gf, J.T @ f.ravel(), atol=1e-12)
    # total force is preserved: Σ f = Σ node forces + body force
    n3 = 3 * model.node_count
    assert np.allclose(gf[:n3].reshape(-1, 3).sum(0) + gf[n3 : n3 + 3], f.sum(0), atol=1e-12)

    solver = CoupledSolver(model, skins=[skin])
    ctl = model.control()
    ctl.skin_forces = {"skin": f}
    a, b2 = model.state(), model.state()
    ctl_direct = model.control()
    ref = ImplicitEulerSolver(model)
    for _ in range(5):
        # the same motion from applying Gᵀ f (at the start of each step) directly as generalised forces
        ctl_direct.generalized_forces = skin.generalized_forces(f, b2.node_q, b2.body_q, model.dof_count)
        CoupledSolver.step(solver, a, a, ctl, 0.01)
        _step_with_generalized(ref, b2, ctl_direct, 0.01, model)
    assert np.allclose(a.node_q, b2.node_q, atol=1e-12) and np.allclose(a.body_q, b2.body_q, atol=1e-12)
    # the push moves both masters down, and momentum equals the applied impulse
    assert a.body_qd[body, 2] < 0 and a.node_qd[:, 2].mean() < 0
    assert np.allclose(total_momentum(model, a), 5 * 0.01 * f.sum(0), rtol=1e-9, atol=1e-12)
    assert set(a.skin_points) == {"skin"} and a.skin_points["skin"].shape == (skin.skin.num_vertices, 3)


def _step_with_generalized(ref, state, control, dt, model):
    """The plain solver, which adds control.generalized_forces itself (issue 17: it used to ignore them)."""
    ref.step(state, state, control, dt)


def test_markers_carry_forces_to_the_masters(wp):
    model, skin, body, fem = figure2_model()
    s0 = model.state()
    markers = skin.add_markers([[0.0, 0.0, 0.055], [-0.05, 0.02, 0.055]])
    fm = np.array([[0.0, 0.0, -1.0], [0.1, 0.0, -0.3]])
    gf = skin.generalized_forces(markers.vertex_forces(fm), s0.node_q, s0.body_q, model.dof_count)
    Jm = markers.selection() @ skin.jacobian(s0.node_q, s0.body_q, model.dof_count)
    assert np.allclose(gf, Jm.T @ fm.ravel(), atol=1e-12)
    solver = CoupledSolver(model, skins=[skin])
    ctl = model.control()
    ctl.marker_forces = {"skin": fm}
    st = model.state()
    solver.step(st, st, ctl, 0.01)
    assert np.allclose(total_momentum(model, st), 0.01 * fm.sum(0), rtol=1e-9, atol=1e-12)
    ctl.marker_forces = {"nope": fm}
    with pytest.raises(InputError, match="no skin named"):
        solver.step(st, st, ctl, 0.01)


def floor_and_box(divisions=4, drop=0.0005):
    """A fixed body carrying a skinned floor slab (top at z = 0) and a dynamic box resting on it."""
    b = ModelBuilder(gravity=(0.0, 0.0, -9.81))
    floor_body = b.add_body(kind="fixed", position=(0.0, 0.0, -0.05), name="ground")
    box_mesh = grid_box((0.05, 0.05, 0.05), (0.0, 0.0, 0.05 + drop), divisions=divisions)
    cube = b.add_body(mesh=box_mesh, density=1000.0, name="box")
    model = b.finalize("cpu", scalar="float64")
    floor_mesh = grid_box((0.3, 0.3, 0.05), (0.0, 0.0, -0.05), divisions=6)
    V = len(floor_mesh.points)
    w = make_skin_weights(V, num_frames=1, frames=(np.arange(V), np.zeros(V, int), np.ones(V)))
    floor = ModelSkin(model, floor_mesh, bodies=[floor_body], weights=w, name="floor")
    return model, floor, cube, box_mesh


def test_box_rests_on_skinned_floor_with_weight_balanced(wp):
    model, floor, cube, box_mesh = floor_and_box(divisions=4)
    margin = 1e-3
    solver = CoupledSolver(model, skins=[floor], contact_pairs=[(body_collidable(model, cube, box_mesh), skin_collidable(floor))], margin=margin)
    st = model.state()
    ctl = model.control()
    dt = 0.01
    for _ in range(60):
        solver.step(st, st, ctl, dt)
    c = solver.last_contacts
    weight = model.bodies[cube].mass * 9.81
    total = c["force"].sum(0)
    # 25 contacts on the box's bottom face: many more than its 6 degrees of freedom
    assert len(c["gap"]) >= 25
    assert c["gap"].min() > -margin
    assert abs(total[2] - weight) < 1e-3 * weight and np.abs(total[:2]).max() < 1e-6 * weight
    assert np.abs(st.body_qd[cube]).max() < 1e-3
    print(f"box on skinned floor: {len(c['gap'])} contacts, min gap {c['gap'].min() * 1e3:.4f} mm, "
          f"contact force {total[2]:.5f} N vs weight {weight:.5f} N")


def test_no_contact_gives_the_unconstrained_solution(wp):
    model, floor, cube, box_mesh = floor_and_box(drop=0.2)
    pair = (body_collidable(model, cube, box_mesh), skin_collidable(floor))
    a, b = model.state(), model.state()
    ctl = model.control()
    coupled = CoupledSolver(model, skins=[floor], contact_pairs=[pair])
    plain = ImplicitEulerSolver(model)
    for _ in range(10):
        coupled.step(a, a, ctl, 0.01)
        plain.step(b, b, ctl, 0.01)
    assert len(coupled.last_contacts["gap"]) == 0
    assert np.array_equal(a.body_q, b.body_q) and np.array_equal(a.body_qd, b.body_qd)


def test_ball_pressed_into_skin_pushes_fem_and_body(wp):
    """A kinematic ball pushed into the Figure 2 skin: both masters move, and their momentum equals
    the sum of the contact impulses (the ball is the only outside agent)."""
    b = ModelBuilder(gravity=(0.0, 0.0, 0.0))
    body_mesh = box((0.05, 0.05, 0.05), (-0.06, 0.0, 0.0))
    body = b.add_body(mesh=body_mesh, density=1000.0, name="bone")
    X, E = box_hex_mesh((2, 1, 1), (0.1, 0.1, 0.1), origin=(0.01, -0.05, -0.05))
    fem = b.add_fem(X, E, NeoHookeanMaterial(mu=3e4, kappa=3e5), density=1000.0, name="flesh")
    r = 0.03
    z0 = 0.055 + r + 0.0005
    speed = 0.05
    # the kinematic ball starts where its path starts (no position given)
    ball = b.add_body(kind="kinematic", path=lambda t: ((0.0, 0.0, z0 - speed * t), (0.0, 0.0, 0.0, 1.0)), name="ball")
    model = b.finalize("cpu", scalar="float64")
    skin = ModelSkin(model, grid_box((0.11, 0.055, 0.055), divisions=6), bodies=[body], body_meshes=[body_mesh], fems=[fem],
                     max_influences=2, name="skin")
    ball_mesh = icosphere(r, (0.0, 0.0, z0), subdivisions=2)
    solver = CoupledSolver(model, skins=[skin], contact_pairs=[(skin_collidable(skin), body_collidable(model, ball, ball_mesh))], margin=1e-3)
    st = model.state()
    ctl = model.control()
    impulse = np.zeros(3)
    for _ in range(20):
        solver.step(st, st, ctl, 0.005)
        c = solver.last_contacts
        # contact impulses act on the skin along +n of the ball's surface (outwards from the ball)
        impulse += (c["impulse"][:, None] * c["normal"]).sum(0)
    assert st.body_qd[body, 2] < 0 and st.node_qd[:, 2].mean() < 0  # both pushed down
    p = total_momentum(model, st)
    assert np.allclose(p, impulse, rtol=1e-6, atol=1e-9 * np.abs(impulse).max())
    assert impulse[2] < 0


def test_fem_block_rests_on_a_rigid_table(wp):
    """FEM–rigid contact (like the tongue on the palate): a soft block settles on a fixed box."""
    from warpskin.coupling import fem_collidable

    b = ModelBuilder(gravity=(0.0, 0.0, -9.81))
    table_mesh = box((0.2, 0.2, 0.02), (0.0, 0.0, -0.02))
    table = b.add_body(kind="fixed", position=(0.0, 0.0, -0.02), name="table")
    X, E = box_hex_mesh((2, 2, 2), (0.04, 0.04, 0.04), origin=(-0.02, -0.02, 0.0003))
    fem = b.add_fem(X, E, NeoHookeanMaterial(mu=2e4, kappa=2e5), density=1000.0, rayleigh=(5.0, 0.01), name="block")
    model = b.finalize("cpu", scalar="float64")
    solver = CoupledSolver(model, contact_pairs=[(fem_collidable(model, fem), body_collidable(model, table, table_mesh))], margin=1e-3)
    st, ctl = model.state(), model.control()
    for _ in range(80):
        solver.step(st, st, ctl, 0.005)
    c = solver.last_contacts
    weight = model.node_mass.sum() * 9.81
    assert len(c["gap"]) == 9 and c["gap"].min() > -1e-3  # the 3x3 bottom nodes
    assert abs(c["force"].sum(0)[2] - weight) < 0.01 * weight
    assert np.abs(st.node_qd).max() < 5e-3


def test_spring_on_a_skin_marker_equals_the_same_spring_on_the_node(wp):
    """A skin vertex bound to one FEM node with weight 1: a spring on its marker must move the model
    exactly as the dynamics' own spring on that node does (forces through Gᵀ, stiffness in the solve)."""
    from warpskin.coupling import SkinSpring
    from warpskin.skinning.distance_weights import fem_surface

    def build(with_node_spring):
        b = ModelBuilder(gravity=(0.0, 0.0, -9.81))
        X, E = box_hex_mesh((2, 1, 1), (0.1, 0.05, 0.05))
        fem = b.add_fem(X, E, NeoHookeanMaterial(mu=2e4, kappa=2e5), density=1000.0, rayleigh=(1.0, 0.01))
        b.fix_nodes(fem.nodes(np.nonzero(X[:, 0] == 0.0)[0]))
        tip = int(np.argmax(X[:, 0] + X[:, 1] + X[:, 2]))
        anchor = X[tip] + [0.02, 0.0, 0.05]
        if with_node_spring:
            b.add_spring(b.point("node", tip), b.point("world", local=anchor), stiffness=300.0, rest_length=0.02, damping=0.5)
        return b.finalize("cpu", scalar="float64"), X, E, tip, anchor

    model_a, X, E, tip, anchor = build(False)
    tri = fem_surface(E)
    verts = np.unique(tri)
    w = make_skin_weights(len(X), num_points=len(X), points=(verts, verts, np.ones(len(verts))), base_weight=np.where(np.isin(np.arange(len(X)), verts), 0.0, 1.0))
    from warpskin.io.trimesh import TriMesh

    skin = ModelSkin(model_a, TriMesh(X, tri), weights=w, name="skin")
    skin.add_markers([X[tip]])
    spring = SkinSpring("skin", 0, ("world", anchor), stiffness=300.0, rest_length=0.02, damping=0.5)
    coupled = CoupledSolver(model_a, skins=[skin], skin_springs=[spring])
    model_b, *_ = build(True)
    plain = ImplicitEulerSolver(model_b)
    a, b2 = model_a.state(), model_b.state()
    ca, cb = model_a.control(), model_b.control()
    for _ in range(10):
        coupled.step(a, a, ca, 0.01)
        plain.step(b2, b2, cb, 0.01)
    assert np.abs(a.node_q - model_a.node_rest).max() > 1e-3  # it moved
    assert np.allclose(a.node_q, b2.node_q, atol=1e-10, rtol=0) and np.allclose(a.node_qd, b2.node_qd, atol=1e-8, rtol=0)
    with pytest.raises(InputError, match="refactor_every=1"):
        CoupledSolver(model_a, skins=[skin], skin_springs=[spring], refactor_every=5)
    with pytest.raises(InputError, match="no marker 3"):
        CoupledSolver(model_a, skins=[skin], skin_springs=[SkinSpring("skin", 3, ("world", anchor), stiffness=1.0)])


@pytest.mark.parametrize("slope_deg,sticks", [(15.0, True), (35.0, False)])
def test_coulomb_friction_on_an_inclined_skinned_floor(wp, slope_deg, sticks):
    """μ = 0.5: a box sticks on a 15° skinned slope (tan 15° < μ) and slides down a 35° slope with
    the analytic acceleration g (sin θ − μ cos θ)."""
    from scipy.spatial.transform import Rotation

    from warpskin.io.trimesh import TriMesh

    mu, th = 0.5, np.radians(slope_deg)
    R = Rotation.from_rotvec([0.0, th, 0.0])
    b = ModelBuilder(gravity=(0.0, 0.0, -9.81))
    ground = b.add_body(kind="fixed", position=(0.0, 0.0, 0.0), name="ground")
    cube0 = grid_box((0.02, 0.02, 0.02), (0.0, 0.0, 0.02 + 2e-4), divisions=2)
    cube_mesh = TriMesh(R.apply(cube0.points), cube0.faces)
    cube = b.add_body(mesh=cube_mesh, density=1000.0, name="box")
    model = b.finalize("cpu", scalar="float64")
    floor0 = grid_box((0.3, 0.1, 0.02), (0.0, 0.0, -0.02), divisions=4)
    floor_mesh = TriMesh(R.apply(floor0.points), floor0.faces)
    V = len(floor_mesh.points)
    floor = ModelSkin(model, floor_mesh, bodies=[ground], weights=make_skin_weights(V, num_frames=1, frames=(np.arange(V), np.zeros(V, int), np.ones(V))))
    solver = CoupledSolver(model, skins=[floor], friction=mu, margin=1e-3,
                           contact_pairs=[(body_collidable(model, cube, cube_mesh), skin_collidable(floor))])
    st, ctl = model.state(), model.control()
    down = R.apply([-1.0, 0.0, 0.0])  # down the slope (rotation about +y tilts +x upwards)
    if down[2] > 0:
        down = -down
    dt = 0.005
    v = []
    for i in range(80):
        solver.step(st, st, ctl, dt)
        v.append(st.body_qd[cube, :3] @ down)
    if sticks:
        assert abs(v[-1]) < 1e-3
    else:
        a = (v[-1] - v[39]) / (40 * dt)
        want = 9.81 * (np.sin(th) - mu * np.cos(th))
        print(f"slide: a = {a:.4f} m/s² vs g(sin θ − μ cos θ) = {want:.4f}")
        assert a == pytest.approx(want, rel=0.03), (a, want)


def test_box_rests_on_a_rigid_floor_rigid_rigid_contact(wp):
    """Rigid–rigid contact through the same machinery: the box on the fixed floor body's own mesh."""
    model, floor, cube, box_mesh = floor_and_box(divisions=2)
    floor_mesh = grid_box((0.3, 0.3, 0.05), (0.0, 0.0, -0.05), divisions=2)
    pair = (body_collidable(model, cube, box_mesh), body_collidable(model, 0, floor_mesh))
    solver = CoupledSolver(model, contact_pairs=[pair], margin=1e-3)
    st, ctl = model.state(), model.control()
    for _ in range(40):
        solver.step(st, st, ctl, 0.01)
    c = solver.last_contacts
    weight = model.bodies[cube].mass * 9.81
    assert len(c["gap"]) == 9 and c["gap"].min() > -1e-3
    assert abs(c["force"].sum(0)[2] - weight) < 1e-3 * weight


def test_open_mesh_cannot_receive_contacts(wp):
    from warpskin import MeshError
    from warpskin.io.trimesh import TriMesh

    model, floor, cube, box_mesh = floor_and_box()
    open_floor = TriMesh(np.array([[-1.0, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]]), np.array([[0, 1, 2], [0, 2, 3]]), name="sheet")
    with pytest.raises(MeshError, match="sheet.*closed"):
        CoupledSolver(model, contact_pairs=[(body_collidable(model, cube, box_mesh), body_collidable(model, 0, open_floor, name="sheet"))])


# ----- world-fixed collidables ---------------------------------------------------------------------

def _sheet(half=0.1, z=0.0):
    """An open square sheet at height z (2 triangles, normal +z), the world's floor."""
    from warpskin.io.trimesh import TriMesh

    p = np.array([[-half, -half, z], [half, -half, z], [half, half, z], [-half, half, z]])
    return TriMesh(p, np.array([[0, 1, 2], [0, 2, 3]]), name="sheet")


def _fem_block(gap=0.0003, rayleigh=(5.0, 0.01)):
    b = ModelBuilder(gravity=(0.0, 0.0, -9.81))
    X, E = box_hex_mesh((2, 2, 2), (0.04, 0.04, 0.04), origin=(-0.02, -0.02, gap))
    fem = b.add_fem(X, E, NeoHookeanMaterial(mu=2e4, kappa=2e5), density=1000.0, rayleigh=rayleigh, name="block")
    return b.finalize("cpu", scalar="float64"), fem


def test_world_collidable_points_are_vertices_then_face_samples(wp):
    from warpskin.coupling import world_collidable

    sheet = _sheet()
    c = world_collidable(sheet)
    assert c.kind == "world" and np.array_equal(c.local_points, sheet.points)
    s = world_collidable(sheet, spacing=0.01)
    pts = s.local_points
    assert np.array_equal(pts[:4], sheet.points) and np.array_equal(s.faces, sheet.faces)
    assert len(np.unique(np.round(pts / 1e-9), axis=0)) == len(pts)  # no point twice
    assert np.abs(pts[:, 2]).max() == 0 and np.abs(pts[:, :2]).max() <= 0.1 + 1e-12  # on the sheet
    # every point of the sheet lies within the sub-triangle size of a sample (lattice step ≤ spacing)
    from scipy.spatial import cKDTree

    q = np.random.default_rng(1).uniform(-0.1, 0.1, (2000, 2))
    d, _ = cKDTree(pts[:, :2]).query(q)
    assert d.max() <= 0.01 * 1.01
    with pytest.raises(InputError, match="spacing must be a positive"):
        world_collidable(sheet, spacing=0.0)
    with pytest.raises(InputError, match="expected a TriMesh"):
        world_collidable(sheet.points)


def test_fem_block_rests_on_a_sampled_world_sheet_and_falls_past_its_bare_corners(wp):
    """An FEM block on an open sheet fixed in the world (its points against the block's closed
    surface, as the maxilla against the tongue). Sampled at 5 mm, the sheet carries the block: the
    contact force is its weight. Its 4 bare corners lie outside the 4 cm block, so it falls freely:
    z drops by g t²/2 (the analytic free fall), which is why a coarse moving mesh needs the samples."""
    from warpskin.coupling import fem_collidable, world_collidable

    dt, steps = 0.005, 80
    model, fem = _fem_block()
    solver = CoupledSolver(model, contact_pairs=[(world_collidable(_sheet(), spacing=0.005), fem_collidable(model, fem))],
                           margin=1e-3)
    st, ctl = model.state(), model.control()
    for _ in range(steps):
        solver.step(st, st, ctl, dt)
    c = solver.last_contacts
    weight = model.node_mass.sum() * 9.81
    assert len(c["gap"]) >= 25 and c["gap"].min() > -1e-3  # the 9×9 samples under the block, and no deeper than the margin
    # the force on the sheet (A) is the block's weight, downwards; none sideways
    assert c["force"].sum(0)[2] == pytest.approx(-weight, rel=0.01)
    assert np.abs(c["force"].sum(0)[:2]).max() < 1e-6 * weight
    assert st.node_q[:, 2].min() > -1e-3 and np.abs(st.node_qd).max() < 5e-3
    # without samples (undamped): no contact, and every node follows backward-Euler free fall,
    # v_k = −g k h, z_k = z0 − g h² k(k+1)/2 (→ g t²/2 as h → 0): 51.5 mm after 0.1 s
    model, fem = _fem_block(rayleigh=(0.0, 0.0))
    solver = CoupledSolver(model, contact_pairs=[(world_collidable(_sheet()), fem_collidable(model, fem))], margin=1e-3)
    st = model.state()
    z0 = st.node_q[:, 2].copy()
    k = 20
    for _ in range(k):
        solver.step(st, st, model.control(), dt)
        assert len(solver.last_contacts["gap"]) == 0
    np.testing.assert_allclose(z0 - st.node_q[:, 2], 9.81 * dt * dt * k * (k + 1) / 2, rtol=1e-9)
    assert st.node_q[:, 2].max() < 0  # the whole block is below the sheet


def test_rigid_box_rests_on_a_closed_world_table(wp):
    """A world collidable receiving contacts (the second of a pair): it must be closed, and it
    carries the box's weight."""
    from warpskin import MeshError
    from warpskin.coupling import world_collidable

    model, floor, cube, box_mesh = floor_and_box(divisions=2)
    table = grid_box((0.3, 0.3, 0.05), (0.0, 0.0, -0.05), divisions=2)
    solver = CoupledSolver(model, contact_pairs=[(body_collidable(model, cube, box_mesh), world_collidable(table, "table"))],
                           margin=1e-3)
    st, ctl = model.state(), model.control()
    for _ in range(40):
        solver.step(st, st, ctl, 0.01)
    c = solver.last_contacts
    weight = model.bodies[cube].mass * 9.81
    assert len(c["gap"]) == 9 and c["gap"].min() > -1e-3
    assert c["force"].sum(0)[2] == pytest.approx(weight, rel=1e-3)
    with pytest.raises(MeshError, match="sheet.*closed"):
        CoupledSolver(model, contact_pairs=[(body_collidable(model, cube, box_mesh), world_collidable(_sheet()))])


def test_bad_contact_pairs_are_refused(wp):
    from warpskin.coupling import Collidable, world_collidable

    model, floor, cube, box_mesh = floor_and_box()
    table = grid_box((0.3, 0.3, 0.05), (0.0, 0.0, -0.05), divisions=2)
    with pytest.raises(InputError, match="both fixed in the world"):
        CoupledSolver(model, contact_pairs=[(world_collidable(_sheet()), world_collidable(table, "table"))])
    odd = Collidable("odd", "plane", box_mesh.faces)
    with pytest.raises(InputError, match="unknown kind 'plane'"):
        CoupledSolver(model, contact_pairs=[(odd, body_collidable(model, cube, box_mesh))])
    with pytest.raises(InputError, match="world collidable 'bare' needs finite points"):
        CoupledSolver(model, contact_pairs=[(Collidable("bare", "world", box_mesh.faces), body_collidable(model, cube, box_mesh))])
    with pytest.raises(InputError, match="expected two Collidable"):
        CoupledSolver(model, contact_pairs=[(body_collidable(model, cube, box_mesh),)])


def test_contact_responses_from_touched_dofs_equal_the_row_solves():
    """Y = A⁻¹ Nᵀ for an affine solve y = A⁻¹ r + y0, by the touched-dof solves (more rows than
    touched dofs) and by row solves (fewer), against a dense solve."""
    import scipy.sparse as sp

    from warpskin.coupling import _contact_responses

    rng = np.random.default_rng(3)
    n = 30
    M = rng.normal(size=(n, n))
    A = M @ M.T + n * np.eye(n)
    y0 = rng.normal(size=n)
    base = lambda r: np.linalg.solve(A, r) + y0  # noqa: E731
    many = sp.random(40, n, density=0.02, random_state=4, format="csr")  # 40 rows on a few dofs
    few = sp.random(3, n, density=0.5, random_state=5, format="csr")     # 3 rows on many dofs
    for N in (many, few):
        want = np.linalg.solve(A, N.toarray().T)
        np.testing.assert_allclose(_contact_responses(base, N, n), want, rtol=1e-10, atol=1e-12)
    assert len(np.unique(many.indices)) < 40 and len(np.unique(few.indices)) > 3  # both branches ran


@pytest.mark.parametrize("mu", [0.0, 0.4])
def test_active_set_contact_solve_equals_the_full_lcp(wp, mu):
    """The contact LCP on an active set (response columns only for the contacts the solution needs)
    gives the full LCP's solution: a soft block tilted onto a table, with a 6 mm margin so that most
    candidate contacts are separated (λ = 0), stepped both ways to the same states."""
    from scipy.spatial.transform import Rotation

    from warpskin.coupling import fem_collidable

    def run(active):
        b = ModelBuilder(gravity=(0.0, 0.0, -9.81))
        table_mesh = box((0.2, 0.2, 0.02), (0.0, 0.0, -0.02))
        table = b.add_body(kind="fixed", position=(0.0, 0.0, -0.02), name="table")
        X, E = box_hex_mesh((3, 3, 2), (0.04, 0.04, 0.03), origin=(-0.02, -0.02, -0.015))
        X = Rotation.from_rotvec([0.12, 0.05, 0.0]).apply(X) + [0.0, 0.0, 0.0195]
        fem = b.add_fem(X, E, NeoHookeanMaterial(mu=2e4, kappa=2e5), density=1000.0, rayleigh=(5.0, 0.01), name="block")
        model = b.finalize("cpu", scalar="float64")
        solver = CoupledSolver(model, contact_pairs=[(fem_collidable(model, fem), body_collidable(model, table, table_mesh))],
                               margin=6e-3, friction=mu, contact_active_set=active)
        st, ctl = model.state(), model.control()
        out, sets, cands = [], [], []
        for _ in range(25):
            solver.step(st, st, ctl, 0.005)
            out.append(st.node_q.copy())
            sets.append(solver.last_contact_rows)
            cands.append(len(solver.last_contacts["gap"]))
        return np.array(out), solver.last_contacts, sets, cands

    q_act, c_act, sets, cands = run(True)
    q_all, c_all, _, _ = run(False)
    np.testing.assert_allclose(q_act, q_all, atol=1e-9)
    np.testing.assert_allclose(c_act["force"], c_all["force"], atol=1e-6 * np.abs(c_all["force"]).max())
    rows_per = 3 if mu > 0 else 1
    assert max(cands) >= 12 and min(cands) > 0
    assert sum(sets) <= 0.85 * rows_per * sum(cands), (sets, cands)  # fewer response columns than candidates


def test_contact_detection_finds_every_point_within_the_margin_or_inside(wp):
    """vertex_face_contacts (a BVH search pruned to the margin, ray parities for the others) against the
    independent closest-point and inside tests: random points around and deep inside an ellipsoid, its
    mesh refitted after a deformation (the solver's cached meshes) and built fresh."""
    import warp

    from warpskin.geometry import closest_points, points_inside, warp_mesh
    from warpskin.kernels.contact import vertex_face_contacts

    m = icosphere(0.05, subdivisions=3)
    P = m.points * np.array([1.3, 0.8, 1.1]) + [0.01, 0.0, 0.0]
    Q = np.random.default_rng(0).uniform(-0.08, 0.08, (3000, 3))
    margin = 0.004
    d, _, _ = closest_points(P, m.faces, Q)
    inside = points_inside(P, m.faces, Q)
    want = np.flatnonzero(inside | (d < margin))
    assert inside.sum() > 300 and (inside & (d > 2 * margin)).sum() > 100  # deep-inside points are tested
    refit = warp_mesh(m.points, m.faces, "cpu", winding_number=True)
    refit.points.assign(P.astype(np.float32))
    refit.refit()
    for mesh in (warp_mesh(P, m.faces, "cpu", winding_number=True), refit):
        cap = len(Q)
        arrs = [warp.zeros(1, dtype=warp.int32)] + [warp.zeros(cap, dtype=t) for t in (warp.int32, warp.int32, warp.vec3, warp.vec3, float)]
        warp.launch(vertex_face_contacts, cap, inputs=[mesh.id, warp.array(Q.astype(np.float32), dtype=warp.vec3), margin, cap],
                    outputs=arrs, device="cpu")
        n = int(arrs[0].numpy()[0])
        v = arrs[1].numpy()[:n]
        o = np.argsort(v)
        np.testing.assert_array_equal(v[o], want)
        np.testing.assert_allclose(arrs[5].numpy()[:n][o], np.where(inside, -d, d)[want], atol=1e-6)


def test_contact_definiteness_check_accepts_singular_psd_and_names_a_negative_eigenvalue():
    """The working set's D = N A⁻¹ Nᵀ: positive semi-definite (two identical rows: singular) passes the
    shifted-Cholesky test; one eigenvalue below −1e-9·scale raises, naming the row."""
    from types import SimpleNamespace

    from warpskin.contact_solve import ContactLCP
    from warpskin.errors import SimulationError

    me = SimpleNamespace(explain=None)
    n = np.array([[1.0, 2.0, 0.5]])
    D = np.vstack([n, n, [[0.0, 1.0, -1.0]]]) @ np.vstack([n, n, [[0.0, 1.0, -1.0]]]).T  # rank 2, PSD
    ContactLCP._check_definite(me, np.arange(3), np.zeros((3, 3)), D)
    Dbad = D - 1e-6 * np.trace(D) * np.eye(3)
    with pytest.raises(SimulationError, match="eigenvalue .* < 0"):
        ContactLCP._check_definite(me, np.array([4, 7, 9]), np.zeros((3, 3)), Dbad)
