"""The airway lumen as a closed SPH container, and a liquid bolus seeded in its oral cavity. Metres.

The ArtiSynth airway skin (data README 8.1) has a main component (a sphere with 4 holes: the
perioral rim and three inferior cuts) and a separate closed body (probably the epiglottis). Its
normals point INTO the lumen. :func:`airway_container` returns:

* the **container**: the main component with its 4 holes capped, wound outward (flipped), so
  "inside" (negative signed distance, winding number +1) is the lumen, as
  :class:`warpskin.sph.MeshBoundary` expects of a container. The caps are the fan caps of
  :func:`warpskin.io.trimesh.cap_holes` (enclosed volume 9,287 mm³), but each fan triangle is split
  into strips by concentric rings (``ring_spacing``) — the same surface, with no long slivers: the
  boundary-particle sampler lays a k × k lattice on a triangle, k from its longest edge, so the
  40 mm fan slivers of the perioral rim alone would get ≈ 430 000 boundary particles at 1 mm;
* the **epiglottis**: the separate component, whose normals (pointing into the lumen) are already
  outward of the body; it is an obstacle inside the container.

The perioral cap crosses the head, so the capped surface is self-intersecting there: the region
between the lower lip, chin skin and cap has winding number −1 (counted as outside), and a sliver in
front of the upper lip +1. A bolus must therefore be seeded **behind the lips**: posterior to every
vertex of the perioral rim (x > max rim x ≈ 70.3 mm; the cap lies in the rim's convex hull).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .errors import InputError
from .io.trimesh import TriMesh, boundary_loops, connected_components, flipped


@dataclass
class AirwayContainer:
    """What :func:`airway_container` returns.

    container: closed outward TriMesh (C points) of the capped main component; its first V_main
    points are the skin's vertices ``main_vertices`` (V_main,), the rest are cap points. loops: the
    4 boundary loops (indices into the container's points). x_lip: max x (m) of the perioral rim
    loop (the longest). epiglottis: closed outward TriMesh of the separate body (None if the skin
    has one component); epi_vertices: its skin vertex indices.
    """

    container: TriMesh
    main_vertices: np.ndarray
    loops: list
    x_lip: float
    epiglottis: TriMesh | None
    epi_vertices: np.ndarray


def _compact(mesh: TriMesh, faces: np.ndarray, name: str):
    used = np.unique(faces)
    remap = np.full(len(mesh.points), -1, np.int64)
    remap[used] = np.arange(len(used))
    return TriMesh(mesh.points[used], remap[faces], name=name), used


def _ring_caps(mesh: TriMesh, ring_spacing: float):
    """Cap every boundary loop with the fan around its centroid, each fan triangle cut into
    concentric strips about ``ring_spacing`` (m) apart (same surface as the fan, winding as
    :func:`~warpskin.io.trimesh.cap_holes`). Returns (TriMesh, loops)."""
    loops = boundary_loops(mesh.faces)
    pts = [mesh.points]
    faces = [mesh.faces]
    n = len(mesh.points)
    for loop in loops:
        rim = mesh.points[loop]
        c = rim.mean(0)
        K = max(1, int(math.ceil(np.linalg.norm(rim - c, axis=1).max() / ring_spacing)))
        L = len(loop)
        # ring j (j = 1 … K−1) at s = 1 − j/K: L points c + s (rim − c); ring 0 is the loop itself
        s = 1.0 - np.arange(1, K) / K
        rings = c + s[:, None, None] * (rim - c)[None]
        ids = [np.asarray(loop, np.int64)] + [n + j * L + np.arange(L) for j in range(K - 1)]
        n += (K - 1) * L
        centre = n
        n += 1
        pts += [rings.reshape(-1, 3), c[None]]
        for j in range(K - 1):
            a, b = ids[j], np.roll(ids[j], -1)  # boundary edge a→b: cap triangles wind b, a, …
            ia, ib = ids[j + 1], np.roll(ids[j + 1], -1)
            faces += [np.stack([b, a, ia], 1), np.stack([b, ia, ib], 1)]
        a, b = ids[-1], np.roll(ids[-1], -1)
        faces.append(np.stack([b, a, np.full(L, centre)], 1))
    return TriMesh(np.concatenate(pts), np.concatenate(faces), name=f"{mesh.name} (capped)"), loops


def airway_container(skin: TriMesh, *, ring_spacing: float = 2.0e-3) -> AirwayContainer:
    """The capped, outward-wound lumen of the airway skin ``skin`` (the README 8.1 mesh, m) and its
    separate epiglottis body. Raises InputError if the largest component's capped surface is not
    closed or does not enclose a positive volume after flipping."""
    if not ring_spacing > 0:
        raise InputError(f"airway_container: ring_spacing must be > 0 m (got {ring_spacing})")
    labels = connected_components(skin.faces, len(skin.points))
    ids, counts = np.unique(labels, return_counts=True)
    order = ids[np.argsort(-counts)]
    main, main_v = _compact(skin, skin.faces[labels == order[0]], "airway lumen")
    capped, loops = _ring_caps(main, ring_spacing)
    box = flipped(capped)
    box.name = "airway lumen"
    if not box.is_closed() or box.volume() <= 0:
        raise InputError(f"airway_container: the capped main component of {skin.name!r} is not a closed surface "
                         f"enclosing the lumen (volume {box.volume():.3g} m³ after flipping)")
    rim = max(loops, key=len)
    epi, epi_v = None, np.zeros(0, np.int64)
    if len(order) > 1:
        epi, epi_v = _compact(skin, skin.faces[labels == order[1]], "epiglottis")
        if epi.volume() < 0:
            epi = flipped(epi)
    return AirwayContainer(box, main_v, loops, float(main.points[rim, 0].max()), epi, epi_v)


def seed_bolus(inside_distance, outside_distances, lo, hi, dx: float, volume: float, *, x_min: float,
               x_max: float, margin: float | None = None):
    """Lattice points (n, 3) (m) of spacing dx of a bolus of at most ``volume`` m³ (n = ⌊volume/dx³⌋,
    or all that fit): the points of the box [lo, hi] with x_min < x < x_max, at least ``margin``
    (default dx) inside the container (``inside_distance(points)`` → signed distances, < 0 inside)
    and outside each obstacle (``outside_distances``: functions → signed distances, > 0 outside),
    taken in order of increasing x (the bolus fills the region from x_min). Raises InputError if
    no point fits."""
    if not (dx > 0 and volume > 0):
        raise InputError(f"seed_bolus: dx and volume must be > 0 (got {dx} m, {volume} m³)")
    m = dx if margin is None else float(margin)
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    lo = np.array([max(lo[0], x_min), lo[1], lo[2]])
    hi = np.array([min(hi[0], x_max), hi[1], hi[2]])
    if (hi <= lo).any():
        raise InputError(f"seed_bolus: the seeding box {lo.tolist()}..{hi.tolist()} m is empty")
    axes = [lo[k] + 0.5 * dx + np.arange(max(0, int((hi[k] - lo[k]) / dx))) * dx for k in range(3)]
    if min(len(a) for a in axes) == 0:
        raise InputError(f"seed_bolus: spacing dx = {dx} m is larger than the seeding region")
    X = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    keep = inside_distance(X) <= -m
    for f in outside_distances:
        keep &= f(X) >= m
    X = X[keep]
    if len(X) == 0:
        raise InputError(f"seed_bolus: no particle of spacing dx = {dx * 1e3:.3g} mm fits in the oral cavity "
                         f"(x {x_min * 1e3:.1f}–{x_max * 1e3:.1f} mm, {m * 1e3:.3g} mm from the walls); lower dx")
    X = X[np.argsort(X[:, 0], kind="stable")]
    return X[: max(1, min(len(X), int(math.floor(volume / dx**3 * (1.0 + 1e-9)))))]
