"""The derivative of a skin's cross-section areas with respect to its vertices.

Each point of a section contour is where a mesh edge (a, b) (lower vertex id first, as the section
kernel computes it) crosses the plane (centre c, unit normal n, in-plane axes u, v):

    d_a = n·(x_a − c),  d_b = n·(x_b − c),  t = d_a / (d_a − d_b),  p = x_a + t (x_b − x_a),
    (u_p, v_p) = ((p − c)·u, (p − c)·v)

so ∂p/∂x_a = (1 − t) I − (x_b − x_a) d_b/(d_a − d_b)² nᵀ and ∂p/∂x_b = t I + (x_b − x_a) d_a/(d_a − d_b)² nᵀ
(both keep p in the plane: n·∂p = 0). A contour's polygon area is the shoelace sum
A = ½ Σ_i (u_i v_{i+1} − u_{i+1} v_i) (an open contour closed by the chord of its ends), with
∂A/∂u_i = ½ (v_{i+1} − v_{i−1}) and ∂A/∂v_i = ½ (u_{i−1} − u_{i+1}); a plane's area is that of its
region's outer contour minus its islands (:class:`.contours.Region` ``members``), each |signed area|.
The planes are fixed (the area tracker's ``recentre=0``); which contour is the region is a discrete
choice and has no derivative (the derivative holds on the piece where that choice does not change).
A plane whose area is at the tracker's floor (no region) has a zero row.

Everything is float64 and recomputed from the vertices (the section kernel's float32 points are
used only for the topology: which edges are cut and in which order).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import InputError


def contour_area_gradient(points, edge_vertices, edge_ids, centre, normal, axis_u, axis_v):
    """Signed shoelace area (m²) of the polygon whose points are the crossings of mesh edges ``edge_ids``
    (k,) with a plane, and its gradient: (vertex ids (2k,), dA/dx (2k, 3) m) — one row per edge end,
    duplicates to be summed. ``points`` (n, 3) m float64; ``edge_vertices`` (E, 2) lower id first."""
    X = np.asarray(points, dtype=np.float64)
    ev = np.asarray(edge_vertices, dtype=np.int64)[np.asarray(edge_ids, dtype=np.int64)]
    c, n, u, v = (np.asarray(a, dtype=np.float64) for a in (centre, normal, axis_u, axis_v))
    xa, xb = X[ev[:, 0]], X[ev[:, 1]]
    da, db = (xa - c) @ n, (xb - c) @ n
    den = da - db
    if np.any(den == 0.0):
        raise InputError("area Jacobian: a cut edge lies in its plane (both ends at the same distance)")
    t = da / den
    p = xa + t[:, None] * (xb - xa)
    pu, pv = (p - c) @ u, (p - c) @ v
    area = 0.5 * float(np.dot(pu, np.roll(pv, -1)) - np.dot(np.roll(pu, -1), pv))
    dAdu = 0.5 * (np.roll(pv, -1) - np.roll(pv, 1))
    dAdv = 0.5 * (np.roll(pu, 1) - np.roll(pu, -1))
    g = dAdu[:, None] * u[None] + dAdv[:, None] * v[None]  # dA/dp (k, 3), in the plane
    e = xb - xa
    ge = np.einsum("ij,ij->i", g, e)  # g·(x_b − x_a)
    grad_a = (1.0 - t)[:, None] * g - (ge * db / den**2)[:, None] * n[None]
    grad_b = t[:, None] * g + (ge * da / den**2)[:, None] * n[None]
    return area, np.concatenate([ev[:, 0], ev[:, 1]]), np.vstack([grad_a, grad_b])


def section_area_gradients(points, tracker, area_function=None) -> tuple[np.ndarray, sp.csr_matrix]:
    """Areas (P,) m² of the planes of ``tracker`` (an :class:`.areas.AreaFunctionTracker` just updated
    at ``points`` (n, 3) m) recomputed in float64 from its regions, and their Jacobian dA/dx (P, 3n)
    (m² per m, sparse; column 3i + k is vertex i's coordinate k). ``area_function``: the update's result
    (default: the tracker's last). Areas below the tracker's floor are the floor, with a zero row."""
    if tracker.recentre:
        raise InputError("area Jacobian: needs fixed planes (the tracker's recentre=0)")
    if getattr(tracker, "contours", None) is None:
        raise InputError("area Jacobian: update the area tracker at these points first")
    af = area_function if area_function is not None else getattr(tracker, "last", None)
    X = np.asarray(points, dtype=np.float64)
    planes = tracker.planes
    ev = tracker.sectioner.edge_vertices
    n3 = 3 * len(X)
    areas = np.zeros(len(planes))
    rows, cols, vals = [], [], []
    regions = af.regions if af is not None else None
    if regions is None or len(regions) != len(planes):
        raise InputError("area Jacobian: the tracker has no regions for its planes")
    for i, r in enumerate(regions):
        if r.clipped:
            raise InputError(f"area Jacobian: plane {i}'s region was clipped by the rectangle option (its points are "
                             "not all on mesh edges); use rectangle=None")
        total, gi, gv = 0.0, [], []
        for k, sign in r.members:
            c = tracker.contours[i][k]
            if c.edges is None:
                raise InputError(f"area Jacobian: plane {i} contour {k} has no edge ids")
            a, verts, grad = contour_area_gradient(X, ev, c.edges, planes.centres[i], planes.normals[i],
                                                   planes.axis_u[i], planes.axis_v[i])
            s = sign * (1.0 if a >= 0 else -1.0)  # the region uses |signed area|
            total += s * a
            gi.append(verts)
            gv.append(s * grad)
        if r.status == "miss" or total <= tracker.floor or not gi:
            areas[i] = max(total, tracker.floor)
            continue
        areas[i] = total
        verts, grad = np.concatenate(gi), np.vstack(gv)
        rows.append(np.full(3 * len(verts), i))
        cols.append((3 * verts[:, None] + np.arange(3)).ravel())
        vals.append(grad.ravel())
    if rows:
        D = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(len(planes), n3))
    else:
        D = sp.csr_matrix((len(planes), n3))
    D.sum_duplicates()
    return areas, D
