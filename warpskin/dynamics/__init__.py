"""Dynamics: rigid bodies, joints, FEM, muscles, attachments and the implicit solver.

``ModelBuilder`` → ``finalize(device)`` → ``Model``; ``model.state()``, ``model.control()``;
``ImplicitEulerSolver(model).step(state_in, state_out, control, dt)``. Importing this package does not
import Warp.
"""

from .materials import (CorotatedLinearMaterial, LinearMaterial, MooneyRivlinMaterial, NeoHookeanMaterial,
                        lame_from_young)
from .meshing import box_hex_mesh, box_tet_mesh
from .model import Control, FemHandle, Model, ModelBuilder, State
from .rigid import KinematicPath, mesh_mass_properties
from .solver import ImplicitEulerSolver
from .tongue import TongueModel, build_tongue

__all__ = [
    "Control", "CorotatedLinearMaterial", "FemHandle", "ImplicitEulerSolver", "KinematicPath", "LinearMaterial",
    "Model", "ModelBuilder", "MooneyRivlinMaterial", "NeoHookeanMaterial", "State", "TongueModel",
    "box_hex_mesh", "box_tet_mesh", "build_tongue", "lame_from_young", "mesh_mass_properties",
]
