"""Area functions of an airway mesh: cross-sections by planes normal to a centreline.

``area_function(points, faces, centreline)`` puts N planes (default 20) at equal arc length along
the centreline polyline, each normal to the polyline segment it falls on; a Warp kernel
(:func:`kernels.acoustics.plane_triangle_segments`) cuts every triangle with every plane; the
segments are chained into contours (:mod:`.contours`) and each plane's area is that of the region
around the centreline point (islands subtracted), or ArtiSynth's sum of closed contours
(``mode="sum"``). Units: metres and m² (scale mm meshes when reading them).

For a running simulation, build :class:`PlaneSectioner` once (mesh topology) and call
:meth:`AreaFunctionTracker.update` with the skin's points every frame.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, MeshError
from .contours import Contour, Region, chain_segments, region_area

#: ArtiSynth's MINIMUM_TUBE_AREA: 1e-4 mm²
DEFAULT_FLOOR = 1e-10


@dataclass
class Planes:
    """Cut planes: centres, unit normals and in-plane unit axes (u, v), each (P, 3) m; s (P,) in [0, 1]."""

    centres: np.ndarray
    normals: np.ndarray
    axis_u: np.ndarray
    axis_v: np.ndarray
    s: np.ndarray
    length: float

    def __len__(self):
        return len(self.s)

    def to_world(self, i: int, uv) -> np.ndarray:
        """World point (3,) of in-plane coordinates ``uv`` (2,) on plane ``i``."""
        return self.centres[i] + uv[0] * self.axis_u[i] + uv[1] * self.axis_v[i]


def check_centreline(centreline, name: str = "centreline") -> np.ndarray:
    """Return the centreline as (K, 3) float64 with repeated points removed; raise InputError if unusable."""
    c = np.asarray(centreline, dtype=np.float64)
    if c.ndim != 2 or c.shape[1] != 3 or len(c) < 2:
        raise InputError(f"{name}: expected (K >= 2, 3) points, got shape {c.shape}")
    if not np.isfinite(c).all():
        raise InputError(f"{name}: non-finite coordinates")
    keep = np.ones(len(c), dtype=bool)
    keep[1:] = np.linalg.norm(np.diff(c, axis=0), axis=1) > 0
    c = c[keep]
    if len(c) < 2:
        raise InputError(f"{name}: all points coincide")
    return c


def centreline_planes(centreline, n_planes: int = 20, *, lateral=(0.0, 1.0, 0.0)) -> Planes:
    """N planes at normalised arc length s = i/(N−1) along a polyline (K, 3) m.

    A plane's normal is the direction of the segment holding its centre (the bisector of the two
    segments if the centre falls on an interior vertex). ``axis_v`` is ``lateral`` projected onto
    the plane (ArtiSynth keeps world y), ``axis_u = axis_v × normal``.
    """
    c = check_centreline(centreline)
    if int(n_planes) < 2:
        raise InputError(f"n_planes must be at least 2, got {n_planes}")
    n_planes = int(n_planes)
    seg = np.diff(c, axis=0)
    seg_len = np.linalg.norm(seg, axis=1)
    tang = seg / seg_len[:, None]
    cum = np.concatenate([[0.0], np.cumsum(seg_len)])
    total = float(cum[-1])
    s = np.linspace(0.0, 1.0, n_planes)
    arc = s * total
    k = np.clip(np.searchsorted(cum, arc, side="right") - 1, 0, len(seg) - 1)
    t = (arc - cum[k]) / seg_len[k]
    centres = c[k] + t[:, None] * seg[k]
    normals = tang[k].copy()
    tol = 1e-12 * total
    for i in range(n_planes):
        j = int(np.argmin(np.abs(cum - arc[i])))
        if 0 < j < len(seg) and abs(arc[i] - cum[j]) <= tol:  # on interior vertex j: bisector
            centres[i] = c[j]
            b = tang[j - 1] + tang[j]
            if np.linalg.norm(b) > 1e-12:
                normals[i] = b / np.linalg.norm(b)
    lat = np.asarray(lateral, dtype=np.float64)
    axis_v = lat[None, :] - (normals @ lat)[:, None] * normals
    for i in range(n_planes):
        if np.linalg.norm(axis_v[i]) < 1e-9:  # lateral along the normal: any perpendicular
            alt = np.array([1.0, 0.0, 0.0]) if abs(normals[i, 0]) < 0.9 else np.array([0.0, 0.0, 1.0])
            axis_v[i] = alt - normals[i] @ alt * normals[i]
    axis_v /= np.linalg.norm(axis_v, axis=1)[:, None]
    axis_u = np.cross(axis_v, normals)
    return Planes(centres, normals, axis_u, axis_v, s, total)


def edge_table(faces: np.ndarray) -> tuple[np.ndarray, int]:
    """face_edges (m, 3) int32: id of undirected edge (f[k], f[k+1]); and the number of edges."""
    fe, ev = edge_vertices(faces)
    return fe, len(ev)


def edge_vertices(faces: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """face_edges (m, 3) int32 as :func:`edge_table`, and the edges' vertices (E, 2) int64, lower id first
    (the order in which the section kernel computes an edge's crossing)."""
    f = np.asarray(faces, dtype=np.int64)
    e = np.stack([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]], axis=1).reshape(-1, 2)
    e.sort(axis=1)
    uniq, inv = np.unique(e, axis=0, return_inverse=True)
    return inv.reshape(-1, 3).astype(np.int32), uniq


class PlaneSectioner:
    """Cuts a fixed-topology triangle mesh with planes on a Warp device (built once, used every frame).

    faces (m, 3) int; ``capacity``: initial segments per plane (grown automatically).
    """

    def __init__(self, faces, n_points: int, *, device=None, capacity: int = 1024):
        from ..device import init_warp, resolve_device

        self.wp = init_warp()
        self.device = resolve_device(device)
        faces = np.asarray(faces, dtype=np.int32)
        if faces.ndim != 2 or faces.shape[1] != 3 or len(faces) == 0:
            raise MeshError(f"faces: expected (m, 3) triangles, got shape {faces.shape}")
        if faces.min() < 0 or faces.max() >= n_points:
            raise MeshError(f"faces: vertex indices outside 0..{n_points - 1}")
        fe, self.edge_vertices = edge_vertices(faces)
        self.n_edges = len(self.edge_vertices)
        wp = self.wp
        self.n_points = int(n_points)
        self.n_faces = len(faces)
        self._faces = wp.array(faces, dtype=wp.int32, device=self.device)
        self._face_edges = wp.array(fe, dtype=wp.int32, device=self.device)
        self._points = wp.zeros(self.n_points, dtype=wp.vec3, device=self.device)
        self.capacity = int(capacity)
        self._n_planes = -1

    def _alloc(self, n_planes: int):
        wp = self.wp
        d = self.device
        self._n_planes = n_planes
        self._plane_arrays = [wp.zeros(n_planes, dtype=wp.vec3, device=d) for _ in range(4)]
        self._count = wp.zeros(n_planes, dtype=wp.int32, device=d)
        self._uv = wp.zeros((n_planes, self.capacity), dtype=wp.vec4, device=d)
        self._edges = wp.zeros((n_planes, self.capacity), dtype=wp.vec2i, device=d)

    def set_points(self, points):
        """Copy the mesh points (n, 3) m to the device (a Warp vec3 array on the device is copied as is)."""
        wp = self.wp
        if isinstance(points, wp.array):
            wp.copy(self._points, points)
            return
        pts = np.asarray(points, dtype=np.float32)
        if pts.shape != (self.n_points, 3):
            raise InputError(f"points: expected shape ({self.n_points}, 3), got {pts.shape}")
        if not np.isfinite(pts).all():
            raise InputError("points: non-finite coordinates")
        self._points.assign(pts)

    def launch(self, planes: Planes):
        """Launch the segment kernel for ``planes`` on the current points (no host sync)."""
        from warpskin.kernels import acoustics as K

        wp = self.wp
        p = len(planes)
        if p != self._n_planes:
            self._alloc(p)
        for arr, val in zip(self._plane_arrays, (planes.centres, planes.normals, planes.axis_u, planes.axis_v)):
            arr.assign(np.asarray(val, dtype=np.float32))
        self._count.zero_()
        wp.launch(
            K.plane_triangle_segments,
            dim=(p, self.n_faces),
            inputs=[self._points, self._faces, self._face_edges, *self._plane_arrays, self.capacity],
            outputs=[self._count, self._uv, self._edges],
            device=self.device,
        )

    def segments(self, planes: Planes):
        """Per plane: (uv (S, 4) float64 m, edges (S, 2) int) of the current points."""
        self.launch(planes)
        counts = self._count.numpy()
        if counts.max(initial=0) > self.capacity:
            self.capacity = int(counts.max() * 1.25) + 16
            self._n_planes = -1
            self.launch(planes)
            counts = self._count.numpy()
        uv = self._uv.numpy()
        ed = self._edges.numpy()
        return [(uv[i, : counts[i]].astype(np.float64), ed[i, : counts[i]]) for i in range(len(planes))]

    def contours(self, planes: Planes) -> list[list[Contour]]:
        """Contours of every plane for the current points."""
        return [chain_segments(uv, ed) for uv, ed in self.segments(planes)]


@dataclass
class AreaFunction:
    """Areas (P,) m² at planes (P) along the centreline (the centreline's order), arc length s (P,) in
    [0, 1] of a centreline ``length`` m; ``regions`` says how each area was found."""

    areas: np.ndarray
    planes: Planes
    regions: list[Region] = field(default_factory=list)

    @property
    def length(self) -> float:
        return self.planes.length

    @property
    def s(self) -> np.ndarray:
        return self.planes.s


def _check_mode(mode, open_contours, rectangle):
    if mode not in ("enclosing", "sum"):
        raise InputError(f"mode must be 'enclosing' or 'sum', got {mode!r}")
    if open_contours not in ("close", "ignore"):
        raise InputError(f"open_contours must be 'close' or 'ignore', got {open_contours!r}")
    if rectangle is not None:
        r = np.asarray(rectangle, dtype=np.float64).reshape(-1)
        if r.shape != (2,) or not (r > 0).all():
            raise InputError(f"rectangle must be two positive widths (m), got {rectangle!r}")
        return (float(r[0]), float(r[1]))
    return None


class AreaFunctionTracker:
    """Area function of a deforming mesh, every frame: planes from a centreline, a Warp sectioner.

    ``faces`` (m, 3); ``centreline`` (K, 3) m; options as :func:`area_function`, and ``follow``: from the
    second :meth:`update` on, each plane's region is the one around the previous frame's region centroid
    (in that plane) instead of around the centreline point. A lumen moves continuously, so the region
    follows it instead of jumping to another contour that comes to enclose the fixed centreline point (on
    the vowels' lip plane, the face patch's open boundary closed by a chord: 76 → 665 → 771 → 75 mm² in
    three frames, a click in the sound). And the region's outer contour is looked for only among the contours
    whose area is within 4× of the previous frame's region, when any is (:func:`.contours.region_area`'s
    ``area_hint``): on the vowels' plane 19, at the mesh's open hypopharynx cut, the lumen's contour opens
    and its chord-closed polygon stops enclosing the followed centroid, and the region jumped from the
    224 mm² lumen to a 0.6 mm² fragment next to it, kept for the rest of the run. Needs ``recentre=0`` (fixed planes).
    """

    def __init__(
        self,
        faces,
        n_points: int,
        centreline,
        n_planes: int = 20,
        *,
        floor: float = DEFAULT_FLOOR,
        rectangle=None,
        open_contours: str = "close",
        mode: str = "enclosing",
        recentre: int = 0,
        lateral=(0.0, 1.0, 0.0),
        follow: bool = False,
        device=None,
    ):
        self.rectangle = _check_mode(mode, open_contours, rectangle)
        if not floor >= 0:
            raise InputError(f"floor must be >= 0 m², got {floor}")
        self.mode = mode
        self.open_contours = open_contours
        self.floor = float(floor)
        self.recentre = int(recentre)
        if follow and self.recentre:
            raise InputError("follow=True needs recentre=0 (it follows regions on fixed planes)")
        self.follow = bool(follow)
        self._centres = None  # (P, 2) in-plane points the regions are looked for around (follow)
        self._areas = None  # (P,) the previous regions' areas (follow: the next region's area hint)
        self.lateral = lateral
        self.n_planes = int(n_planes)
        self.centreline = check_centreline(centreline)
        self.planes = centreline_planes(self.centreline, self.n_planes, lateral=lateral)
        self.sectioner = PlaneSectioner(faces, n_points, device=device)

    def _regions(self, planes: Planes) -> list[Region]:
        cs = self.sectioner.contours(planes)
        #: the last update's contours per plane (the regions' ``members`` index them)
        self.contours = cs
        centres = self._centres if self._centres is not None else np.zeros((len(cs), 2))
        hints = self._areas if self._areas is not None else [None] * len(cs)
        regions = [
            region_area(c, centre=centres[i], rectangle=self.rectangle, open_contours=self.open_contours,
                        mode=self.mode, area_hint=hints[i])
            for i, c in enumerate(cs)
        ]
        if self.follow:
            self._centres = np.array([r.centroid if r.status != "miss" else centres[i]
                                      for i, r in enumerate(regions)])
            self._areas = [r.area if r.status != "miss" else hints[i] for i, r in enumerate(regions)]
        return regions

    def update(self, points) -> AreaFunction:
        """Area function of the mesh at ``points`` (n, 3) m (NumPy or a Warp vec3 array)."""
        self.sectioner.set_points(points)
        planes = self.planes
        regions = self._regions(planes)
        for _ in range(self.recentre):
            cen = np.array(
                [planes.to_world(i, r.centroid) if r.status != "miss" else planes.centres[i] for i, r in enumerate(regions)]
            )
            planes = centreline_planes(cen, self.n_planes, lateral=self.lateral)
            regions = self._regions(planes)
        areas = np.array([max(r.area, self.floor) for r in regions])
        #: the last update's result (its regions index :attr:`contours`)
        self.last = AreaFunction(areas, planes, regions)
        return self.last


def area_function(points, faces, centreline, n_planes: int = 20, **options) -> AreaFunction:
    """Area function (m²) of a mesh (points (n, 3) m, faces (m, 3)) along ``centreline`` (K, 3) m.

    Options: ``floor`` (m², default 1e-10 = ArtiSynth's 1e-4 mm²), ``rectangle`` (width_u, width_v)
    m finite plane (ArtiSynth: (0.04, 0.05)), ``open_contours`` 'close' | 'ignore', ``mode``
    'enclosing' | 'sum', ``recentre`` (iterations of moving the centreline onto the region
    centroids), ``lateral`` (in-plane v axis hint, default world y), ``device``.
    """
    pts = np.asarray(points, dtype=np.float64)
    tracker = AreaFunctionTracker(faces, len(pts), centreline, n_planes, **options)
    return tracker.update(pts)


def read_centreline(path, *, scale: float = 1.0) -> np.ndarray:
    """Read a centreline text file: one point per line, 'x y z' (or 'x z' for a mid-sagittal y = 0
    line); '#' comments; values times ``scale`` give metres. Returns (K, 3)."""
    import os

    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such file")
    rows = []
    with open(path, encoding="utf-8") as f:
        for lineno, line in enumerate(f, 1):
            line = line.split("#", 1)[0].replace(",", " ").strip()
            if not line:
                continue
            try:
                vals = [float(t) for t in line.split()]
            except ValueError:
                raise InputError(f"{path}:{lineno}: expected numbers, got {line!r}") from None
            if len(vals) == 2:
                vals = [vals[0], 0.0, vals[1]]
            if len(vals) != 3:
                raise InputError(f"{path}:{lineno}: expected 'x y z' or 'x z', got {len(vals)} values")
            rows.append(vals)
    if len(rows) < 2:
        raise InputError(f"{path}: a centreline needs at least 2 points")
    return check_centreline(np.array(rows) * scale, name=path)
