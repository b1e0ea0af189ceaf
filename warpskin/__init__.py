"""warpskin: unified skinning of rigid and deformable models for anatomical simulation, on NVIDIA Warp.

Conventions used everywhere in warpskin:

* SI units: metres, kilograms, seconds, newtons, pascals.
* Quaternions are stored (x, y, z, w), Warp's order.
* A rigid frame's **generalised velocity** is the 6-vector (v, ω): v the world velocity of the frame's
  origin, ω its angular velocity in world coordinates — linear first, then angular. A **wrench** is
  (f, τ) in the same order: force, and torque about the frame's origin, both in world coordinates.

Importing warpskin does not import Warp or USD; they load on first use.
"""

from .errors import InputError, MeshError, SimulationError, WarpskinError
from .io.ansys import read_ansys
from .io.artisynth import load_airway, load_tongue
from .io.meshfiles import read_ply, read_stl, read_trimesh, read_volume_mesh
from .io.memory import InMemoryRecorder
from .io.tetgen import read_tetgen
from .io.trimesh import TriMesh, read_obj
from .io.usd import UsdRecorder, describe_usd
from .io.volume import VolumeMesh
from .recorder import Recorder
from .runner import run_scene
from .scene import Scene
from .skinning import (
    FemMaster,
    Skin,
    SkinMarkers,
    SkinWeights,
    compute_skin_weights,
    embed_points,
    make_skin_weights,
)

__version__ = "0.1.0"

__all__ = [
    "FemMaster",
    "InMemoryRecorder",
    "InputError",
    "MeshError",
    "Recorder",
    "Scene",
    "SimulationError",
    "Skin",
    "SkinMarkers",
    "SkinWeights",
    "TriMesh",
    "UsdRecorder",
    "VolumeMesh",
    "WarpskinError",
    "__version__",
    "compute_skin_weights",
    "describe_usd",
    "embed_points",
    "load_airway",
    "load_tongue",
    "make_skin_weights",
    "read_ansys",
    "read_obj",
    "read_ply",
    "read_stl",
    "read_tetgen",
    "read_trimesh",
    "read_volume_mesh",
    "run_scene",
]
