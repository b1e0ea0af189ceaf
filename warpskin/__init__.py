"""warpskin: unified skinning of rigid and deformable models for anatomical simulation, on NVIDIA Warp.

Conventions used everywhere in warpskin:

* SI units: metres, kilograms, seconds, newtons, pascals.
* Quaternions are stored (x, y, z, w), Warp's order.
* A rigid frame's **generalised velocity** is the 6-vector (v, ω): v the world velocity of the frame's
  origin, ω its angular velocity in world coordinates — linear first, then angular. A **wrench** is
  (f, τ) in the same order: force, and torque about the frame's origin, both in world coordinates.
"""

from .errors import InputError, MeshError, SimulationError, WarpskinError

__version__ = "0.1.0"

__all__ = ["InputError", "MeshError", "SimulationError", "WarpskinError", "__version__"]
