"""SPH liquid with moving, deforming triangle-mesh boundaries.

- :class:`FluidParams`: the liquid (spacing, density, viscosity, speed of sound, kernel, gravity);
- :func:`seed_box`, :func:`seed_mesh`: fluid lattices; :func:`box_mesh`, :func:`sphere_mesh`: containers;
- :class:`MeshBoundary`: a moving/deforming wall (Akinci boundary particles + mesh guard);
- :class:`WCSPHSolver`: weakly compressible SPH with CFL-adaptive sub-steps;
- :class:`DFSPHSolver`: divergence-free SPH (incompressible, density error ≤ 0.05 %);
- :class:`NeighborGrid`: the hash-grid neighbour search on its own.
"""

from .boundary import MeshBoundary
from .neighbors import NeighborGrid, periodic_shifts
from .params import LIQUIDS, FluidParams, kernel_values, lattice_kernel_sum
from .seeding import box_mesh, sample_surface, seed_box, seed_mesh, signed_distances, sphere_mesh
from .dfsph import DFSPHSolver
from .wcsph import WCSPHSolver

__all__ = [
    "FluidParams", "LIQUIDS", "kernel_values", "lattice_kernel_sum",
    "seed_box", "seed_mesh", "box_mesh", "sphere_mesh", "sample_surface", "signed_distances",
    "MeshBoundary", "NeighborGrid", "periodic_shifts", "WCSPHSolver", "DFSPHSolver",
]
