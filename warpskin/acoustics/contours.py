"""Chaining plane-section segments into contours, and the area of the region around a point.

Segments come from :func:`kernels.acoustics.plane_triangle_segments`: 2-D end points in a plane's
(u, v) frame (m) and the ids of the two mesh edges each one joins. Two segments that share a mesh
edge are consecutive on a contour; a contour that returns to its first edge is closed, one that ends
at an edge used by a single segment (a mesh boundary) is open.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


@dataclass
class Contour:
    """One section contour: ``points`` (k, 2) in the plane frame (m); ``closed`` False at a mesh boundary;
    ``edges`` (k,) int: the id of the mesh edge each point lies on (:func:`.areas.edge_table`), or None."""

    points: np.ndarray
    closed: bool
    edges: np.ndarray | None = None

    @property
    def signed_area(self) -> float:
        return polygon_signed_area(self.points)


def polygon_signed_area(pts: np.ndarray) -> float:
    """Shoelace area (m²) of a polygon (k, 2), positive counter-clockwise; the last point joins the first."""
    if len(pts) < 3:
        return 0.0
    x, y = pts[:, 0], pts[:, 1]
    return 0.5 * float(np.dot(x, np.roll(y, -1)) - np.dot(np.roll(x, -1), y))


def polygon_centroid(pts: np.ndarray) -> np.ndarray:
    """Area centroid (2,) of a polygon; the vertex mean if its area is ~0."""
    x, y = pts[:, 0], pts[:, 1]
    xn, yn = np.roll(x, -1), np.roll(y, -1)
    cr = x * yn - xn * y
    a = cr.sum() / 2.0
    if abs(a) < 1e-300 or len(pts) < 3:
        return pts.mean(axis=0)
    return np.array([((x + xn) * cr).sum(), ((y + yn) * cr).sum()]) / (6.0 * a)


def point_in_polygon(pt, pts: np.ndarray) -> bool:
    """Even-odd rule: is the 2-D point ``pt`` inside the closed polygon ``pts`` (k, 2)?"""
    x, y = float(pt[0]), float(pt[1])
    xi, yi = pts[:, 0], pts[:, 1]
    xj, yj = np.roll(xi, 1), np.roll(yi, 1)
    crosses = (yi > y) != (yj > y)
    with np.errstate(divide="ignore", invalid="ignore"):
        xint = xi + (y - yi) * (xj - xi) / (yj - yi)
    return bool(np.count_nonzero(crosses & (x < xint)) % 2)


def clip_to_rectangle(pts: np.ndarray, half_u: float, half_v: float) -> np.ndarray:
    """Sutherland–Hodgman clip of a polygon (k, 2) to |u| ≤ half_u, |v| ≤ half_v.

    The clip region is convex, so the result's area is that of the intersection even for a concave
    input polygon (pieces may be joined by zero-area edges along the rectangle's border).
    """
    out = np.asarray(pts, dtype=np.float64)
    for axis, bound in ((0, half_u), (0, -half_u), (1, half_v), (1, -half_v)):
        if len(out) == 0:
            break
        sgn = 1.0 if bound > 0 else -1.0
        inside = sgn * out[:, axis] <= abs(bound)
        prev = np.roll(out, 1, axis=0)
        prev_in = np.roll(inside, 1)
        res = []
        for q, qi, r, ri in zip(out, inside, prev, prev_in):
            if qi != ri:  # the edge r -> q crosses the border
                t = (sgn * abs(bound) - r[axis]) / (q[axis] - r[axis])
                res.append(r + t * (q - r))
            if qi:
                res.append(q)
        out = np.array(res).reshape(-1, 2)
    return out


def chain_segments(uv: np.ndarray, edges: np.ndarray) -> list[Contour]:
    """Chain segments (uv (S, 4) = u0, v0, u1, v1; edges (S, 2) int) into contours.

    Works for any winding (segments are joined through the mesh edge they share, whatever their
    direction); assumes a manifold mesh (an edge joins at most two segments).
    """
    s_count = len(uv)
    if s_count == 0:
        return []
    ends = np.asarray(edges, dtype=np.int64).reshape(-1)  # entry 2s+k: end k of segment s
    order = np.argsort(ends, kind="stable")
    sorted_e = ends[order]
    partner = np.full(2 * s_count, -1, dtype=np.int64)
    same = sorted_e[1:] == sorted_e[:-1]
    a, b = order[:-1][same], order[1:][same]
    partner[a] = b
    partner[b] = a
    pts = np.asarray(uv, dtype=np.float64).reshape(-1, 2)  # point of end 2s+k
    partner_l = partner.tolist()
    visited = bytearray(s_count)
    contours: list[Contour] = []

    def walk(seg: int, k: int, out: list[int]):
        # leave segment ``seg`` through its end ``k``; collect end-entry ids; stop at a boundary or the start
        while True:
            out.append(2 * seg + k)
            nxt = partner_l[2 * seg + k]
            if nxt < 0:
                return False
            seg, k = nxt >> 1, 1 - (nxt & 1)
            if visited[seg]:
                return True
            visited[seg] = 1

    for s in range(s_count):
        if visited[s]:
            continue
        visited[s] = 1
        fwd: list[int] = []
        closed = walk(s, 1, fwd)
        if closed:
            ids = fwd
        else:
            back: list[int] = []
            walk(s, 0, back)
            # back holds ends leaving towards the start; reverse it to run boundary -> s
            ids = back[::-1] + fwd
        contours.append(Contour(points=pts[ids], closed=closed, edges=ends[ids]))
    return contours


@dataclass
class Region:
    """The region picked on one plane: area (m²), its centroid (2,) in the plane frame, and how it was found.

    status: 'enclosing' (a closed contour around the centreline point), 'nearest' (the point was in
    no contour; the nearest one was used), 'sum' (ArtiSynth rule: all closed contours), 'miss'
    (no usable contour: the floor is used). ``members``: the (index into the plane's contours, sign)
    pairs whose polygon areas make the area (+1 the outer contour, −1 its islands; every contour for
    'sum'); ``clipped``: a member was clipped by the rectangle (its points are then not all on mesh edges).
    """

    area: float
    centroid: np.ndarray
    status: str
    n_contours: int
    n_open: int
    members: tuple = ()
    clipped: bool = False


def _prepare(contours: list[Contour], rectangle, open_contours: str):
    """The polygons (k_i, 2) of the usable contours, their indices in ``contours`` and whether each was clipped."""
    polys, src, clipped = [], [], []
    for i, c in enumerate(contours):
        pts = c.points
        cut = False
        if rectangle is not None:
            hu, hv = 0.5 * rectangle[0], 0.5 * rectangle[1]
            leaves = bool(((np.abs(pts[:, 0]) > hu) | (np.abs(pts[:, 1]) > hv)).any())
            if leaves:
                if open_contours == "ignore":
                    continue  # ArtiSynth: cut by the rectangle's edge -> open -> zero
                pts = clip_to_rectangle(pts, hu, hv)
                cut = True
        if not c.closed and open_contours == "ignore":
            continue
        if len(pts) >= 3:
            polys.append(pts)  # an open contour is closed by the chord joining its ends
            src.append(i)
            clipped.append(cut)
    return polys, src, clipped


def region_area(
    contours: list[Contour],
    *,
    centre=(0.0, 0.0),
    rectangle=None,
    open_contours: str = "close",
    mode: str = "enclosing",
    area_hint: float | None = None,
    max_ratio: float = 4.0,
) -> Region:
    """Area (m²) of the section region around ``centre`` (2,) from a plane's contours.

    ``area_hint`` (m², mode 'enclosing'): the area of this plane's region a moment ago (the area
    tracker's ``follow``). A lumen's area changes continuously, so the outer contour is looked for only
    among contours whose area is within a factor ``max_ratio`` of it, when any is; otherwise among all.

    mode 'enclosing': the innermost closed contour containing ``centre``, minus the contours directly
    inside it (islands such as the epiglottis); if no contour contains the point, the nearest one
    (by distance to its vertices) with its islands. mode 'sum': the sum of all contour areas
    (ArtiSynth's rule). open_contours 'close' joins an open contour's ends by a chord; 'ignore'
    drops it (and, with a ``rectangle`` (width_u, width_v) m, drops contours the rectangle cuts,
    as ArtiSynth does). 'close' clips contours to the rectangle instead.
    """
    n_open = sum(not c.closed for c in contours)
    polys, src, clipped = _prepare(contours, rectangle, open_contours)
    centre = np.asarray(centre, dtype=np.float64)
    if not polys:
        return Region(0.0, centre.copy(), "miss", len(contours), n_open)
    areas = np.array([abs(polygon_signed_area(p)) for p in polys])
    if mode == "sum":
        big = int(np.argmax(areas))
        return Region(float(areas.sum()), polygon_centroid(polys[big]), "sum", len(contours), n_open,
                      tuple((src[i], 1) for i in range(len(polys))), any(clipped))
    # nesting: parent = the smallest polygon containing a polygon's first vertex
    k = len(polys)
    contains = np.zeros((k, k), dtype=bool)  # contains[i, j]: polygon i contains polygon j
    for i in range(k):
        for j in range(k):
            if i != j and areas[i] > areas[j] and point_in_polygon(polys[j][0], polys[i]):
                contains[i, j] = True
    cand = list(range(k))
    if area_hint is not None and area_hint > 0:
        near = [i for i in cand if area_hint / max_ratio <= areas[i] <= area_hint * max_ratio]
        cand = near or cand
    around = [i for i in cand if point_in_polygon(centre, polys[i])]
    status = "enclosing"
    if around:
        outer = min(around, key=lambda i: areas[i])
    else:
        status = "nearest"
        dist = [np.min(np.linalg.norm(p - centre, axis=1)) for p in polys]
        # prefer contours that are not islands of another one
        top = [i for i in cand if not contains[:, i].any()]
        outer = min(top or cand, key=lambda i: dist[i])
    # islands: polygons inside ``outer`` with no polygon in between
    inside = np.nonzero(contains[outer])[0]
    islands = [j for j in inside if not any(contains[m, j] for m in inside if m != j)]
    area = float(areas[outer] - sum(areas[j] for j in islands))
    members = ((src[outer], 1),) + tuple((src[j], -1) for j in islands)
    return Region(max(area, 0.0), polygon_centroid(polys[outer]), status, len(contours), n_open, members,
                  any(clipped[i] for i in [outer, *islands]))
