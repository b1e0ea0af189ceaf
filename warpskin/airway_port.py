"""The lumen's cross-section in one cut plane, every frame: the velar port of the airway skin.

:func:`section_area` cuts a triangle mesh (points (V, 3) m, faces (M, 3)) with the plane through
``centre`` (3,) m normal to ``normal`` (3,), chains the segments into contours (the Warp kernel and the contour code of
:mod:`warpskin.acoustics.areas`), clips them to a ``window`` (width_u, width_v) m of the plane
around ``centre`` (so that far parts of the mesh the infinite plane also cuts are left out; an open
contour, where the plane leaves through a hole, is closed by its chord) and returns the area (m²)
of what they enclose by the even–odd rule: every contour inside an even number of others adds its
area, the others (islands, such as a uvula hanging into the passage) subtract theirs. Parallel
channels (the passage split around the uvula) add up. No contour in the window: area 0.

:class:`VelarPort` is that measurement on the airway skin at the soft palate: the skin has no nasal
passage (its four holes are the lips and three inferior cuts; behind the uvula it runs straight onto
the posterior pharyngeal wall, so no section through the nasopharynx meets the lumen), so the port
the soft palate opens and closes in this model is the **passage under the velum**, from the oral
cavity into the oropharynx: the plane through the centreline point where the tract turns down
(``PORT_CENTRE``, centreline point 6) normal to the centreline there (``PORT_NORMAL``, point 5 → 6).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .errors import InputError

#: the port plane (m): ArtiSynth's centreline point 6 (x 129.6, z 100.9 mm, below the velum) and the
#: unit normal along the centreline from point 5 (120.8, 109.3 mm)
PORT_CENTRE = np.array([0.1296, 0.0, 0.1009])
PORT_NORMAL = (lambda d: d / np.linalg.norm(d))(np.array([0.1296 - 0.1208, 0.0, 0.1009 - 0.1093]))


@dataclass
class Section:
    """What :func:`section_area` returns: ``area`` m², ``status`` ("open": contours in the window;
    "closed": the plane meets the mesh but nothing in the window encloses an area; "miss": it meets no
    triangle), ``contours`` (all of the plane's contours, each (k, 3) world points m, unclipped) and
    ``n_open`` (open ones among them)."""

    area: float
    status: str
    contours: list
    n_open: int


def _plane(centre, normal, lateral):
    from .acoustics.areas import Planes

    c = np.asarray(centre, np.float64).reshape(3)
    n = np.asarray(normal, np.float64).reshape(3)
    if not (np.isfinite(c).all() and np.isfinite(n).all()) or np.linalg.norm(n) == 0:
        raise InputError(f"section plane: centre {c.tolist()} m and normal {n.tolist()} must be finite, normal ≠ 0")
    n = n / np.linalg.norm(n)
    lat = np.asarray(lateral, np.float64)
    v = lat - (lat @ n) * n
    if np.linalg.norm(v) < 1e-9:
        alt = np.array([1.0, 0.0, 0.0]) if abs(n[0]) < 0.9 else np.array([0.0, 0.0, 1.0])
        v = alt - (alt @ n) * n
    v /= np.linalg.norm(v)
    u = np.cross(v, n)
    return Planes(c[None], n[None], u[None], v[None], np.zeros(1), 1.0)


class PlaneSection:
    """The section of a fixed-topology mesh (``faces`` (M, 3), ``n_points``) by one plane (``centre``,
    ``normal``, m), built once; :meth:`area` at the mesh's current points (V, 3) m."""

    def __init__(self, faces, n_points: int, centre, normal, *, window=(0.03, 0.04), lateral=(0.0, 1.0, 0.0),
                 device=None):
        from .acoustics.areas import PlaneSectioner

        w = np.asarray(window, np.float64).reshape(-1)
        if w.shape != (2,) or not (np.isfinite(w).all() and (w > 0).all()):
            raise InputError(f"section plane: window must be two widths > 0 in m (got {window!r})")
        self.window = (float(w[0]), float(w[1]))
        self.planes = _plane(centre, normal, lateral)
        self.sectioner = PlaneSectioner(faces, n_points, device=device)

    def area(self, points) -> Section:
        from .acoustics.contours import clip_to_rectangle, point_in_polygon, polygon_signed_area

        self.sectioner.set_points(points)
        contours = self.sectioner.contours(self.planes)[0]
        pl = self.planes
        world = [pl.centres[0] + c.points[:, :1] * pl.axis_u[0] + c.points[:, 1:] * pl.axis_v[0] for c in contours]
        n_open = sum(not c.closed for c in contours)
        hu, hv = 0.5 * self.window[0], 0.5 * self.window[1]
        polys = [clip_to_rectangle(c.points, hu, hv) for c in contours]  # an open one closed by its chord
        polys = [p for p in polys if len(p) >= 3]
        areas = np.array([abs(polygon_signed_area(p)) for p in polys])
        keep = areas > 0
        polys, areas = [p for p, k in zip(polys, keep) if k], areas[keep]
        if not polys:
            return Section(0.0, "closed" if contours else "miss", world, n_open)
        # even-odd: a contour inside an odd number of others is an island (subtracted)
        depth = [sum(1 for j, q in enumerate(polys) if j != i and areas[j] > areas[i] and point_in_polygon(p[0], q))
                 for i, p in enumerate(polys)]
        area = float(sum(a if d % 2 == 0 else -a for a, d in zip(areas, depth)))
        return Section(max(0.0, area), "open", world, n_open)


def section_area(points, faces, centre, normal, **options) -> Section:
    """Area (m²) of the section of the mesh (points (V, 3) m, faces (M, 3)) by the plane through
    ``centre`` normal to ``normal``, inside ``window`` around it (see the module docstring)."""
    pts = np.asarray(points, np.float64)
    return PlaneSection(faces, len(pts), centre, normal, **options).area(pts)


class VelarPort(PlaneSection):
    """The port under the velum (module docstring) on an airway skin mesh (``faces``, ``n_points``;
    the raw skin or the capped lumen container, whose first points are the skin's)."""

    def __init__(self, faces, n_points: int, *, device=None):
        super().__init__(faces, n_points, PORT_CENTRE, PORT_NORMAL, device=device)
