"""Two-way SPH–skin coupling: the liquid's wall forces reach the skin's masters through Gᵀ."""

import math

import numpy as np

from warpskin.coupling import CoupledSolver, ModelSkin, SkinFluid
from warpskin.dynamics.model import ModelBuilder
from warpskin.skinning import make_skin_weights
from warpskin.sph import FluidParams, MeshBoundary, WCSPHSolver, box_mesh, seed_box


def test_liquid_at_rest_loads_the_skins_master_with_its_weight_at_its_centre(wp):
    """A tank skinned to a rigid body whose centre of mass is off to the side: once the liquid rests,
    Gᵀ of the wall forces is its weight, with the torque of that weight acting at the liquid's centre."""
    dx, D, W, Z, g = 0.01, 0.08, 0.08, 0.04, 9.81
    b = ModelBuilder(gravity=(0.0, -g, 0.0))
    body = b.add_body(kind="fixed", position=(-0.1, 0.0, 0.02), name="hand")
    model = b.finalize("cpu", scalar="float64")
    tank = box_mesh((0, 0, 0), (W, 1.5 * D, Z), spacing=dx, name="cup")
    V = len(tank.points)
    skin = ModelSkin(model, tank, bodies=[body], weights=make_skin_weights(V, num_frames=1, frames=(np.arange(V), np.zeros(V, int), np.ones(V))), name="cup")
    p = FluidParams(dx=dx, viscosity=1.0, max_speed=math.sqrt(2 * g * D), gravity=(0, -g, 0))
    x = seed_box((dx / 2, dx / 2, dx / 2), (W - dx / 2, D + dx / 2, Z - dx / 2), dx)
    wall = MeshBoundary(tank, spacing=dx, two_way=True)
    fluid = WCSPHSolver(p, x, boundaries=[wall])
    link = SkinFluid(fluid, wall, skin)
    solver = CoupledSolver(model, skins=[skin])
    st, ctl = model.state(), model.control()
    fluid.damping = 100.0
    wrenches = []
    for f in range(35):
        fluid.gravity = (0.0, -g * min(1.0, (f + 1) / 10), 0.0)
        if f == 30:
            fluid.damping = 0.0
        forces = link.exchange(st, ctl, 0.01)
        solver.step(st, st, ctl, 0.01)
        if f >= 30:
            wrenches.append(skin.generalized_forces(forces, st.node_q, st.body_q, model.dof_count)[:6])
    wr = np.mean(wrenches, axis=0)
    weight = np.array([0.0, -fluid.n * fluid.mass * g, 0.0])
    centre = fluid.positions().mean(0)
    torque = np.cross(centre - st.body_q[body, :3], weight)
    print("wall force", wr[:3], "weight", weight, "torque", wr[3:], "expected", torque)
    assert np.abs(wr[:3] - weight).max() < 0.05 * abs(weight[1])
    assert np.abs(wr[3:] - torque).max() < 0.05 * np.abs(torque).max()
