"""Skin markers: points on a skin mesh (a face and barycentric coordinates) that forces, springs,
muscles and tracking targets attach to.

A marker's position is ``m = Σ_v β_v x_v`` over its face's three vertices, so its velocity Jacobian
is ``G_m = Σ_v β_v G_v`` (exact, since the map is linear in the vertex positions) and a force f on
the marker reaches the masters as ``G_mᵀ f``.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..geometry import closest_points


class SkinMarkers:
    """Markers on a skin's faces.

    Args:
        skin: the :class:`~warpskin.skinning.Skin` (its ``faces`` must be set).
        faces: (n,) face indices.
        bary: (n, 3) barycentric coordinates on those faces (non-negative, summing to one).
    """

    def __init__(self, skin, faces, bary):
        if skin.faces is None:
            raise InputError("skin markers need a skin with faces")
        self.skin = skin
        self.face = np.asarray(faces, np.int64).reshape(-1)
        self.bary = np.asarray(bary, np.float64).reshape(-1, 3)
        if len(self.face) != len(self.bary):
            raise InputError(f"markers: {len(self.face)} faces but {len(self.bary)} barycentric triples")
        nf = len(skin.faces)
        bad = np.nonzero((self.face < 0) | (self.face >= nf))[0]
        if len(bad):
            raise InputError(f"marker {int(bad[0])}: face {int(self.face[bad[0]])} is outside 0..{nf - 1}")
        if not np.isfinite(self.bary).all() or (self.bary < -1e-9).any() or (np.abs(self.bary.sum(1) - 1) > 1e-6).any():
            bad = int(np.nonzero(~np.isfinite(self.bary).all(1) | (self.bary < -1e-9).any(1) | (np.abs(self.bary.sum(1) - 1) > 1e-6))[0][0])
            raise InputError(f"marker {bad}: barycentric coordinates {self.bary[bad].tolist()} must be >= 0 and sum to 1")
        self.vertices = skin.faces[self.face]  # (n, 3)

    @classmethod
    def at_points(cls, skin, points, device=None):
        """Markers at the points of the rest skin nearest to ``points`` (n, 3), metres."""
        d, face, bary = closest_points(skin.rest_points, skin.faces, points, device or skin.device)
        if (face < 0).any():
            raise InputError("markers: some points are farther than the search distance from the skin")
        bary = np.clip(bary, 0.0, None)
        return cls(skin, face, bary / bary.sum(1, keepdims=True))

    def __len__(self):
        return len(self.face)

    def positions(self, skin_positions) -> np.ndarray:
        """Marker positions (n, 3) from the skin's vertex positions (V, 3)."""
        x = np.asarray(skin_positions, np.float64)
        return np.einsum("nk,nki->ni", self.bary, x[self.vertices])

    def vertex_forces(self, forces) -> np.ndarray:
        """Skin-vertex forces (V, 3) equivalent to marker forces (n, 3): β_v f on each face vertex."""
        f = np.asarray(forces, np.float64).reshape(-1, 3)
        if len(f) != len(self):
            raise InputError(f"markers: {len(f)} forces for {len(self)} markers")
        out = np.zeros((self.skin.num_vertices, 3))
        for k in range(3):
            np.add.at(out, self.vertices[:, k], self.bary[:, k, None] * f)
        return out

    def selection(self):
        """The sparse (3n, 3V) matrix S with marker positions m = S x (and G_m = S G)."""
        import scipy.sparse as sp

        n = len(self)
        rows = (3 * np.arange(n)[:, None, None] + np.arange(3)[None, None, :]).repeat(3, 1)  # (n, 3 verts, 3)
        cols = 3 * self.vertices[:, :, None] + np.arange(3)[None, None, :]
        vals = np.repeat(self.bary[:, :, None], 3, axis=2)
        return sp.csr_matrix((vals.ravel(), (rows.ravel(), cols.ravel())), shape=(3 * n, 3 * self.skin.num_vertices))

    def jacobian(self, frame_poses=None, points=None):
        """Marker velocity Jacobian G_m = S G, sparse (3n, 6F + 3P)."""
        return (self.selection() @ self.skin.jacobian(frame_poses, points)).tocsr()

    def scatter_forces(self, forces, frame_poses=None, points=None):
        """Marker forces (n, 3) N to the masters: ``(frame wrenches (F, 6), point forces (P, 3))`` = G_mᵀ f."""
        return self.skin.scatter_forces(self.vertex_forces(forces), frame_poses, points)
