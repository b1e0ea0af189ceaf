"""Simple triangle meshes for scenes and tests (metres)."""

from __future__ import annotations

import numpy as np

from .errors import InputError
from .io.trimesh import TriMesh


def cylinder(radius: float = 0.05, length: float = 1.0, *, segments: int = 32, rings: int = 33, capped: bool = True) -> TriMesh:
    """A cylinder along +x from x = 0 to x = ``length`` (m), ``rings`` vertex rings of ``segments``.

    Vertex ``r * segments + s`` is ring r, angle 2πs/segments. With ``capped`` the ends are closed
    by a centre vertex each (the last two vertices), giving a watertight mesh with outward normals.
    """
    if radius <= 0 or length <= 0:
        raise InputError(f"cylinder: radius and length must be positive (got {radius}, {length})")
    if segments < 3 or rings < 2:
        raise InputError(f"cylinder: need segments >= 3 and rings >= 2 (got {segments}, {rings})")
    a = 2 * np.pi * np.arange(segments) / segments
    x = np.linspace(0.0, length, rings)
    pts = np.stack(
        [np.repeat(x, segments), np.tile(radius * np.cos(a), rings), np.tile(radius * np.sin(a), rings)], axis=1
    )
    faces = []
    for r in range(rings - 1):
        for s in range(segments):
            i0 = r * segments + s
            i1 = r * segments + (s + 1) % segments
            j0, j1 = i0 + segments, i1 + segments
            faces += [[i0, i1, j1], [i0, j1, j0]]
    if capped:
        c0, c1 = len(pts), len(pts) + 1
        pts = np.vstack([pts, [[0.0, 0.0, 0.0], [length, 0.0, 0.0]]])
        last = (rings - 1) * segments
        for s in range(segments):
            faces.append([c0, (s + 1) % segments, s])
            faces.append([c1, last + s, last + (s + 1) % segments])
    return TriMesh(pts, np.asarray(faces), name="cylinder")


def box(half_extents=(0.5, 0.5, 0.5), center=(0.0, 0.0, 0.0)) -> TriMesh:
    """An axis-aligned box (12 triangles, outward normals) with the given half extents (m)."""
    h = np.asarray(half_extents, np.float64)
    if (h <= 0).any():
        raise InputError(f"box: half extents must be positive, got {h.tolist()}")
    s = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], float)
    f = [[0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7], [0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7]]
    return TriMesh(s * h + np.asarray(center, float), np.asarray(f), name="box")


def ring_area(points: np.ndarray, normal) -> float:
    """Area (m²) of the closed polygon ``points`` (k, 3) projected on the plane with ``normal``."""
    n = np.asarray(normal, np.float64)
    n = n / np.linalg.norm(n)
    c = points.mean(0)
    return 0.5 * abs(np.sum(np.cross(points - c, np.roll(points, -1, axis=0) - c) @ n))
