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


def grid_box(half_extents=(0.5, 0.5, 0.5), center=(0.0, 0.0, 0.0), divisions: int = 4) -> TriMesh:
    """A closed box surface with each face split into ``divisions``² quads (2 triangles each)."""
    n = int(divisions)
    if n < 1:
        raise InputError(f"grid_box: divisions must be >= 1, got {divisions}")
    h = np.asarray(half_extents, np.float64)
    if (h <= 0).any():
        raise InputError(f"grid_box: half extents must be positive, got {h.tolist()}")
    pts, faces, index = [], [], {}
    t = np.linspace(-1.0, 1.0, n + 1)

    def vid(p):
        key = tuple(np.round(p, 12))
        if key not in index:
            index[key] = len(pts)
            pts.append(p)
        return index[key]

    for axis in range(3):
        for sign in (-1.0, 1.0):
            u, v = (axis + 1) % 3, (axis + 2) % 3  # e_u × e_v = +e_axis
            if sign < 0:
                u, v = v, u  # keep the winding outward
            for i in range(n):
                for j in range(n):
                    quad = []
                    for di, dj in ((0, 0), (1, 0), (1, 1), (0, 1)):
                        p = np.zeros(3)
                        p[axis] = sign
                        p[u], p[v] = t[i + di], t[j + dj]
                        quad.append(vid(p))
                    faces += [[quad[0], quad[1], quad[2]], [quad[0], quad[2], quad[3]]]
    mesh = TriMesh(np.asarray(pts) * h + np.asarray(center, float), np.asarray(faces), name="grid_box")
    if mesh.volume() < 0:
        mesh.faces = mesh.faces[:, [0, 2, 1]]
    return mesh


def icosphere(radius: float = 1.0, center=(0.0, 0.0, 0.0), subdivisions: int = 2) -> TriMesh:
    """A closed sphere of triangles (outward normals) by subdividing an icosahedron."""
    if radius <= 0:
        raise InputError(f"icosphere: radius must be positive, got {radius}")
    g = (1 + 5**0.5) / 2
    v = [[-1, g, 0], [1, g, 0], [-1, -g, 0], [1, -g, 0], [0, -1, g], [0, 1, g], [0, -1, -g], [0, 1, -g], [g, 0, -1], [g, 0, 1], [-g, 0, -1], [-g, 0, 1]]
    f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
         [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    pts = [np.asarray(p, float) / np.linalg.norm(p) for p in v]
    for _ in range(int(subdivisions)):
        cache, nf = {}, []

        def mid(a, b):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = pts[a] + pts[b]
                cache[key] = len(pts)
                pts.append(m / np.linalg.norm(m))
            return cache[key]

        for a, b, c in f:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            nf += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        f = nf
    mesh = TriMesh(np.asarray(pts) * radius + np.asarray(center, float), np.asarray(f), name="icosphere")
    if mesh.volume() < 0:
        mesh.faces = mesh.faces[:, [0, 2, 1]]
    return mesh
