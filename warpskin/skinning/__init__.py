"""Skinning API: skin meshes driven by rigid frames, FEM nodes and elements (Stavness et al. 2014).

* :func:`make_skin_weights` — connections from explicit (vertex, master, weight) triplets;
* :func:`compute_skin_weights` — weights from distances to the masters' surfaces;
* :class:`Skin` — the device-side skin: positions, velocities, the Jacobian G and the Gᵀ scatter.
"""

from .distance_weights import FemMaster, compute_skin_weights, distance_weights, fem_surface
from .embedding import check_elements, element_volumes, embed_points, hex_coords, hex_shape, tet_coords
from .markers import SkinMarkers
from .skin import BLENDINGS, Skin
from .weights import SkinWeights, make_skin_weights

__all__ = [
    "BLENDINGS",
    "FemMaster",
    "Skin",
    "SkinMarkers",
    "SkinWeights",
    "check_elements",
    "compute_skin_weights",
    "distance_weights",
    "element_volumes",
    "embed_points",
    "fem_surface",
    "hex_coords",
    "hex_shape",
    "make_skin_weights",
    "tet_coords",
]
