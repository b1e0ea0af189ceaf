"""Placing particles: fluid lattices in a box or a closed mesh, boundary samples on a mesh surface,
and simple closed meshes (boxes, spheres) for containers. Lengths in metres."""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError, MeshError
from ..io.trimesh import TriMesh


def seed_box(lo, hi, dx: float) -> np.ndarray:
    """Cubic lattice of spacing dx filling the box [lo, hi] (m): cell centres, so the outer particles
    sit dx/2 inside each face. Returns (n, 3) float64. Raises InputError for an empty box."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    if lo.shape != (3,) or hi.shape != (3,) or not (dx > 0):
        raise InputError(f"seed_box: lo and hi must be 3-vectors and dx > 0 (got {lo}, {hi}, {dx})")
    n = np.floor((hi - lo) / dx + 1e-9).astype(int)
    if (n < 1).any():
        raise InputError(f"seed_box: box {lo.tolist()}..{hi.tolist()} holds no particle at spacing {dx} m")
    axes = [lo[k] + (np.arange(n[k]) + 0.5) * dx + 0.5 * ((hi[k] - lo[k]) - n[k] * dx) for k in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    return np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)


def seed_mesh(mesh: TriMesh, dx: float, *, margin: float | None = None, device="cpu") -> np.ndarray:
    """Cubic lattice of spacing dx (m) inside the closed mesh, keeping points at least ``margin``
    (default dx: the boundary particles sit on the surface, so the fluid starts one spacing away). Raises MeshError if the mesh is open, InputError if nothing fits."""
    mesh.require_closed("seeding fluid inside it")
    if margin is None:
        margin = dx
    lo = mesh.points.min(0)
    hi = mesh.points.max(0)
    n = np.floor((hi - lo) / dx).astype(int) + 1
    axes = [lo[k] + 0.5 * ((hi[k] - lo[k]) - (n[k] - 1) * dx) + np.arange(n[k]) * dx for k in range(3)]
    X, Y, Z = np.meshgrid(*axes, indexing="ij")
    pts = np.stack([X.ravel(), Y.ravel(), Z.ravel()], axis=1)
    d = signed_distances(mesh, pts, device=device)
    keep = d <= -margin
    if not keep.any():
        raise InputError(f"seed_mesh: no particle of spacing {dx} m fits inside mesh {mesh.name!r}")
    return pts[keep]


def signed_distances(mesh: TriMesh, points: np.ndarray, *, device="cpu") -> np.ndarray:
    """Signed distance (m) of each point to the closed mesh, negative inside (Warp closest-point query,
    side from the generalised winding number)."""
    from ..device import init_warp

    wp = init_warp()
    from ..kernels import sph as K

    wmesh = wp.Mesh(
        points=wp.array(mesh.points.astype(np.float32), dtype=wp.vec3, device=device),
        indices=wp.array(mesh.faces.ravel().astype(np.int32), dtype=wp.int32, device=device),
        support_winding_number=True,
    )
    x = wp.array(np.asarray(points, dtype=np.float32), dtype=wp.vec3, device=device)
    out = wp.zeros(len(points), dtype=float, device=device)
    big = float(10.0 * np.ptp(mesh.points, axis=0).max() + 10.0 * np.abs(points).max() + 1.0)
    wp.launch(K.signed_distance, dim=len(points), inputs=[wmesh.id, x, big], outputs=[out], device=device)
    return out.numpy().astype(np.float64)


def sample_surface(mesh: TriMesh, spacing: float):
    """Boundary particles on the mesh surface at about ``spacing`` (m), bound to the faces.

    Each face is divided into k² sub-triangles, k = ⌈longest edge / spacing⌉, and sampled at the
    barycentric lattice points; points shared by neighbouring faces are kept once. A sliver (a face
    for which that lattice would hold more than twice the points of the one below) is sampled in
    rows parallel to its longest edge instead, ⌈height / spacing⌉ + 1 rows each at ``spacing``, so
    that long thin faces (fan caps, for one) get points in proportion to their area, not to the
    square of their length. Returns (face (k,) int32, bary (k, 3) float64): the sample is
    Σ bary[:, c]·points[faces[face, c]]."""
    if not (spacing > 0):
        raise InputError(f"sample_surface: spacing must be positive (got {spacing})")
    p = mesh.points
    f = mesh.faces
    faces_out, bary_out = [], []
    edges = np.stack(
        [
            np.linalg.norm(p[f[:, 1]] - p[f[:, 0]], axis=1),
            np.linalg.norm(p[f[:, 2]] - p[f[:, 1]], axis=1),
            np.linalg.norm(p[f[:, 0]] - p[f[:, 2]], axis=1),
        ],
        axis=1,
    )
    e = edges.max(1)
    ks = np.maximum(1, np.ceil(e / spacing - 1e-9).astype(int))
    area = 0.5 * np.linalg.norm(np.cross(p[f[:, 1]] - p[f[:, 0]], p[f[:, 2]] - p[f[:, 0]]), axis=1)
    height = 2.0 * area / np.maximum(e, 1e-300)
    rows = np.maximum(1, np.ceil(height / spacing - 1e-9).astype(int))
    lattice_count = (ks + 1) * (ks + 2) // 2
    row_count = (rows + 1) * (ks + 1)  # an upper bound of the row sampling's points
    sliver = lattice_count > 2 * row_count
    for k in np.unique(ks[~sliver]):
        idx = np.nonzero((ks == k) & ~sliver)[0]
        i, j = np.meshgrid(np.arange(k + 1), np.arange(k + 1), indexing="ij")
        m = (i + j) <= k
        b0 = i[m] / k
        b1 = j[m] / k
        bary = np.stack([b0, b1, 1.0 - b0 - b1], axis=1)
        faces_out.append(np.repeat(idx, len(bary)))
        bary_out.append(np.tile(bary, (len(idx), 1)))
    for fi in np.nonzero(sliver)[0]:
        faces_out_f, bary_f = _sliver_samples(int(fi), edges[fi], int(ks[fi]), int(rows[fi]))
        faces_out.append(faces_out_f)
        bary_out.append(bary_f)
    face = np.concatenate(faces_out).astype(np.int32)
    bary = np.concatenate(bary_out)
    pos = np.einsum("kc,kcd->kd", bary, p[f[face]])
    key = np.round(pos / (1e-3 * spacing)).astype(np.int64)
    _, first = np.unique(key, axis=0, return_index=True)
    first.sort()
    return face[first], bary[first]


def _sliver_samples(fi: int, edge_lengths, k: int, rows: int):
    """Row sampling of one long thin face: rows w = j/rows (j = 0 … rows) between its longest edge
    (w = 0, at the same k + 1 points as the lattice of a neighbour sharing that edge) and the
    opposite vertex (w = 1), each row at about the spacing along its length (1 − w)·L."""
    a = int(np.argmax(edge_lengths))  # edge a runs from corner a to corner (a + 1) % 3
    c0, c1, c2 = a, (a + 1) % 3, (a + 2) % 3
    out = []
    for j in range(rows + 1):
        w = j / rows
        n = max(0, int(np.ceil(k * (1.0 - w) - 1e-9)))
        u = np.arange(n + 1) / max(n, 1) if n > 0 else np.zeros(1)
        b = np.zeros((len(u), 3))
        b[:, c0] = (1.0 - w) * (1.0 - u)
        b[:, c1] = (1.0 - w) * u
        b[:, c2] = w
        out.append(b)
    bary = np.concatenate(out)
    return np.full(len(bary), fi), bary


def box_mesh(lo, hi, *, spacing: float | None = None, name: str = "box") -> TriMesh:
    """Closed, outward-oriented box [lo, hi] (m); each face a grid of cells no larger than ``spacing``."""
    lo = np.asarray(lo, dtype=np.float64)
    hi = np.asarray(hi, dtype=np.float64)
    if (hi <= lo).any():
        raise InputError(f"box_mesh: hi {hi.tolist()} must exceed lo {lo.tolist()} on every axis")
    ext = hi - lo
    n = np.ones(3, int) if spacing is None else np.maximum(1, np.ceil(ext / spacing - 1e-9).astype(int))
    verts: list[np.ndarray] = []
    tris: list[np.ndarray] = []
    count = 0
    for axis in range(3):
        u, v = [a for a in range(3) if a != axis]
        for side in (0, 1):
            nu, nv = n[u], n[v]
            a, b = np.meshgrid(np.arange(nu + 1) / nu, np.arange(nv + 1) / nv, indexing="ij")
            q = np.zeros((a.size, 3))
            q[:, axis] = lo[axis] if side == 0 else hi[axis]
            q[:, u] = lo[u] + a.ravel() * ext[u]
            q[:, v] = lo[v] + b.ravel() * ext[v]
            vid = np.arange(a.size).reshape(nu + 1, nv + 1) + count
            c00, c10, c01, c11 = vid[:-1, :-1], vid[1:, :-1], vid[:-1, 1:], vid[1:, 1:]
            t = np.concatenate(
                [np.stack([c00, c10, c11], -1).reshape(-1, 3), np.stack([c00, c11, c01], -1).reshape(-1, 3)]
            )
            # (u, v, axis) right-handed? then the normal of (c00, c10, c11) is +axis
            rh = np.cross(np.eye(3)[u], np.eye(3)[v])[axis] > 0
            if rh != (side == 1):
                t = t[:, [0, 2, 1]]
            verts.append(q)
            tris.append(t)
            count += a.size
    pts = np.concatenate(verts)
    faces = np.concatenate(tris)
    key = np.round((pts - lo) / (1e-6 * ext.max())).astype(np.int64)
    _, first, inverse = np.unique(key, axis=0, return_index=True, return_inverse=True)
    mesh = TriMesh(pts[first], inverse.reshape(-1)[faces], name=name)
    if mesh.volume() <= 0:
        raise MeshError("box_mesh produced an inward-oriented mesh")  # defensive: orientation bug
    return mesh


def sphere_mesh(center, radius: float, *, subdivisions: int = 3, name: str = "sphere") -> TriMesh:
    """Closed, outward-oriented icosphere (m); 20·4^subdivisions triangles."""
    t = (1.0 + math.sqrt(5.0)) / 2.0
    v = np.array(
        [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t], [0, 1, -t],
         [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]],
        dtype=np.float64,
    )
    f = np.array(
        [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4], [11, 10, 2],
         [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9], [4, 9, 5],
         [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]],
    )
    v /= np.linalg.norm(v, axis=1, keepdims=True)
    for _ in range(subdivisions):
        edges = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        mids = v[uniq[:, 0]] + v[uniq[:, 1]]
        mids /= np.linalg.norm(mids, axis=1, keepdims=True)
        m = inv.reshape(3, -1).T + len(v)  # midpoints of edges 01, 12, 20 per face
        v = np.concatenate([v, mids])
        f = np.concatenate(
            [np.stack([f[:, 0], m[:, 0], m[:, 2]], 1), np.stack([f[:, 1], m[:, 1], m[:, 0]], 1),
             np.stack([f[:, 2], m[:, 2], m[:, 1]], 1), m]
        )
    return TriMesh(np.asarray(center, dtype=np.float64) + radius * v, f, name=name)
