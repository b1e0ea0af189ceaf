"""Skin self-contact: a skin's non-adjacent parts kept from passing through each other, as unilateral
constraints on its masters (the paper's eq. 10, N G u ≥ b, applied to the skin itself: its § 5 future work).

:class:`SkinSelfContact` holds a :class:`~warpskin.coupling.ModelSkin` (``faces``: the triangles
that take part, e.g. the lumen's own triangles without its caps) and finds, at the skin's current
points, every vertex within ``margin`` (m) of a triangle of another part of the same skin
(:func:`warpskin.kernels.skin_contact.skin_self_contacts`, a Warp BVH query per vertex):

* "another part": none of the triangle's vertices lies within ``exclude`` (m) of the vertex along
  the rest surface (Dijkstra on the rest mesh's edges), and the triangle faces the vertex (its
  normal toward the lumen and the vertex normal toward the lumen are opposed: dot < ``max_dot``);
* the vertex was not behind that triangle at rest (two walls of a thin septum are not a fold);
* the row: gap g = n·(x_v − Σ β_j x_j) (n the triangle's unit normal toward the lumen, β its nearest
  point's barycentric weights), and N = n·(G_v − Σ β_j G_j), G the skin's Jacobian on the model's
  velocities, so the rows act on the masters (tongue nodes) and carry prescribed masters' motion
  (the soft palate's ū) into the target as every contact does;
* and (``edge_edge``, default on) every pair of edges of different parts whose closest points lie
  inside both edges and are within ``margin``
  (:func:`warpskin.kernels.skin_contact.skin_edge_edge_contacts`, a Warp BVH of the edges' boxes;
  the same rest-geodesic exclusion, facing and rest tests, on the edges' lumen-side normals): two
  crossing edges of opposite walls that no vertex is near a triangle of. Row: closest points
  p_a = (1 − s) x_a0 + s x_a1, p_b = (1 − t) x_b0 + t x_b1 (float64), n = ±(e_a × e_b)/|e_a × e_b|
  (the exact direction of p_a − p_b for interior closest points; the sign puts b's lumen side toward
  a), g = n·(p_a − p_b) − thickness and N = n·((1 − s) G_a0 + s G_a1 − (1 − t) G_b0 − t G_b1), the
  exact gradient of g (s, t stationary and n ⟂ its own change).

:class:`SelfContactSolver` is a :class:`~warpskin.coupling.CoupledSolver` that adds these rows to
its contact rows every step (same complementarity problem, same target: gap + h N u ≥ 0 when
separated, a fraction of a penetration removed per step). Rows that act on no free velocity (both
sides on fixed or prescribed masters) are dropped: the solve cannot move them.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .coupling import CoupledSolver
from .errors import InputError


def rest_neighbourhoods(points, faces, radius: float):
    """CSR (start (V+1,), ids) of each vertex's vertices within ``radius`` (m) along the mesh's edges
    (itself included), sorted: Dijkstra on the edge graph of points (V, 3), faces (M, 3)."""
    from scipy.sparse.csgraph import dijkstra

    P = np.asarray(points, np.float64)
    F = np.asarray(faces, np.int64)
    e = np.unique(np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1), axis=0)
    w = np.linalg.norm(P[e[:, 0]] - P[e[:, 1]], axis=1)
    V = len(P)
    A = sp.csr_matrix((np.concatenate([w, w]), (np.concatenate([e[:, 0], e[:, 1]]), np.concatenate([e[:, 1], e[:, 0]]))),
                      shape=(V, V))
    used = np.unique(F)
    starts, ids = [0], []
    near = {}
    for s in range(0, len(used), 256):
        src = used[s:s + 256]
        D = dijkstra(A, indices=src, limit=radius)
        for k, v in enumerate(src):
            near[int(v)] = np.nonzero(np.isfinite(D[k]))[0].astype(np.int32)
    for v in range(V):
        nb = near.get(v, np.array([v], np.int32))
        ids.append(nb)
        starts.append(starts[-1] + len(nb))
    return np.array(starts, np.int32), np.concatenate(ids).astype(np.int32)


def mesh_edges(faces) -> np.ndarray:
    """(E, 2) the unique edges (i < j) of triangles faces (M, 3)."""
    F = np.asarray(faces, np.int64)
    return np.unique(np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1), axis=0)


def edge_normals(points, faces, edges, side=1.0) -> np.ndarray:
    """(E, 3) unit lumen-side normals of edges (E, 2): ``side`` × the sum of their end vertices' normals."""
    vn = vertex_normals(points, faces)
    n = side * (vn[edges[:, 0]] + vn[edges[:, 1]])
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return np.where(ln > 0, n / np.where(ln > 0, ln, 1.0), 0.0)


def edge_pair_geometry(points, edges, pairs, normals):
    """Float64 closest points of edge pairs (k, 2) (rows of ``edges`` (E, 2), a < b): s, t (k,) on the
    infinite lines, the unit normal n (k, 3) ∝ e_a × e_b turned so that n·(normals[b] − normals[a]) ≥ 0,
    the signed distance d = n·(p_a − p_b) (k,) m, |p_a − p_b| (k,) and the point p_b (k, 3)."""
    P = np.asarray(points, np.float64)
    ea, eb = edges[pairs[:, 0]], edges[pairs[:, 1]]
    a0, b0 = P[ea[:, 0]], P[eb[:, 0]]
    d1, d2 = P[ea[:, 1]] - a0, P[eb[:, 1]] - b0
    r = a0 - b0
    aa, ee, bb = (d1 * d1).sum(1), (d2 * d2).sum(1), (d1 * d2).sum(1)
    c, f = (d1 * r).sum(1), (d2 * r).sum(1)
    den = aa * ee - bb * bb
    den = np.where(den > 0, den, np.inf)
    s = (bb * f - c * ee) / den
    t = (aa * f - bb * c) / den
    pa, pb = a0 + s[:, None] * d1, b0 + t[:, None] * d2
    n = np.cross(d1, d2)
    n /= np.maximum(np.linalg.norm(n, axis=1, keepdims=True), 1e-300)
    flip = (n * (normals[pairs[:, 1]] - normals[pairs[:, 0]])).sum(1) < 0
    n[flip] *= -1.0
    return s, t, n, ((pa - pb) * n).sum(1), np.linalg.norm(pa - pb, axis=1), pb


def edge_rows(J, edges, c):
    """Sparse rows (k, ndof) N = n·((1 − s) J_a0 + s J_a1 − (1 − t) J_b0 − t J_b1) of edge–edge contacts
    ``c`` (:meth:`SkinSelfContact.detect_edges`) from the skin's vertex Jacobian J (3V, ndof)."""
    idx = lambda v: (3 * np.asarray(v)[:, None] + np.arange(3)).ravel()  # noqa: E731
    ea, eb = edges[c["edge_a"]], edges[c["edge_b"]]
    w = [(ea[:, 0], 1.0 - c["s"]), (ea[:, 1], c["s"]), (eb[:, 0], -(1.0 - c["t"])), (eb[:, 1], -c["t"])]
    n = len(c["s"])
    Jrel = None
    for v, wt in w:
        term = sp.diags(np.repeat(wt, 3)) @ J[idx(v)]
        Jrel = term if Jrel is None else Jrel + term
    sel = sp.csr_matrix((c["normal"].ravel(), (np.repeat(np.arange(n), 3), np.arange(3 * n))), shape=(n, 3 * n))
    return (sel @ Jrel).tocsr()


def vertex_normals(points, faces) -> np.ndarray:
    """(V, 3) area-weighted unit vertex normals (the faces' winding)."""
    P = np.asarray(points, np.float64)
    F = np.asarray(faces, np.int64)
    n = np.cross(P[F[:, 1]] - P[F[:, 0]], P[F[:, 2]] - P[F[:, 0]])
    out = np.zeros_like(P)
    for k in range(3):
        np.add.at(out, F[:, k], n)
    ln = np.linalg.norm(out, axis=1, keepdims=True)
    return np.where(ln > 0, out / np.where(ln > 0, ln, 1.0), 0.0)


class SkinSelfContact:
    """Self-contact of ``skin`` (a ModelSkin) on its triangles ``faces`` (default: all of its mesh).

    lumen_side: +1 if the faces' normals point into the lumen (the raw ArtiSynth skin), −1 if they
    point away from it (the outward-wound lumen container). margin (m): detection distance.
    exclude (m): rest geodesic radius within which triangles are the vertex's own part (default 3 ×
    margin). max_dot: normal opposition threshold. rest_behind (m): a vertex behind a triangle at
    rest within this distance is a septum pair, never a contact (default 4 × margin). thickness (m):
    the walls are kept this far apart (gap = distance − thickness; default 0.1 × margin), so that
    walls at rest on each other do not touch exactly. edge_edge: also edge–edge rows (see the module
    docstring); min_sin: edge pairs more parallel than this (sine of their angle) are left to the
    vertex–triangle rows.
    """

    def __init__(self, skin, faces=None, *, lumen_side: int = 1, margin: float = 2.0e-3, exclude=None,
                 max_dot: float = -0.3, rest_behind=None, thickness=None, edge_edge: bool = True,
                 min_sin: float = 0.05, name=None):
        if lumen_side not in (1, -1):
            raise InputError(f"skin self-contact: lumen_side must be +1 or -1 (got {lumen_side!r})")
        if not margin > 0:
            raise InputError(f"skin self-contact: margin must be > 0 m (got {margin})")
        self.skin = skin
        self.name = name or f"{skin.name} self"
        F = np.asarray(skin.mesh.faces if faces is None else faces, np.int32)
        if F.ndim != 2 or F.shape[1] != 3 or len(F) == 0 or F.min() < 0 or F.max() >= len(skin.mesh.points):
            raise InputError(f"skin self-contact {self.name!r}: faces must be (M, 3) vertex ids of the skin's "
                             f"{len(skin.mesh.points)} points")
        self.faces = F
        self.side = float(lumen_side)
        self.margin = float(margin)
        self.exclude = 3.0 * self.margin if exclude is None else float(exclude)
        self.rest_behind = 4.0 * self.margin if rest_behind is None else float(rest_behind)
        self.max_dot = float(max_dot)
        self.thickness = 0.1 * self.margin if thickness is None else float(thickness)
        if not 0 <= self.thickness < self.margin:
            raise InputError(f"skin self-contact: thickness must be in [0, margin) m (got {self.thickness})")
        self.rest = np.asarray(skin.mesh.points, np.float64)
        self.excl_start, self.excl = rest_neighbourhoods(self.rest, F, self.exclude)
        self.vertices = np.unique(F)
        self.edge_edge = bool(edge_edge)
        self.min_sin = float(min_sin)
        if not 0 <= self.min_sin < 1:
            raise InputError(f"skin self-contact: min_sin must be in [0, 1) (got {min_sin})")
        self.edges = mesh_edges(F)
        self.rest_edge_normals = edge_normals(self.rest, F, self.edges, self.side)

    def detect_edges(self, points):
        """Edge–edge contacts at skin points (V, 3) m: dict edge_a, edge_b (k,) (rows of ``edges``,
        a < b), s, t (k,) (the closest points' parameters on edges a and b), normal (k, 3), gap (k,) m
        (n·(p_a − p_b) − ``thickness``), point (k, 3) (p_b). Empty when ``edge_edge`` is off."""
        import warp as wp

        from .device import init_warp
        from .kernels.skin_contact import skin_edge_edge_contacts

        P = np.asarray(points, np.float64)
        E = self.edges
        empty = dict(edge_a=np.zeros(0, np.int64), edge_b=np.zeros(0, np.int64), s=np.zeros(0), t=np.zeros(0),
                     normal=np.zeros((0, 3)), gap=np.zeros(0), point=np.zeros((0, 3)))
        if not self.edge_edge or not len(E):
            return empty
        init_warp()
        en = edge_normals(P, self.faces, E, self.side)
        lo = np.minimum(P[E[:, 0]], P[E[:, 1]]).astype(np.float32)
        hi = np.maximum(P[E[:, 0]], P[E[:, 1]]).astype(np.float32)
        arr = lambda a, dt: wp.array(a, dtype=dt, device="cpu")  # noqa: E731
        inputs = [wp.Bvh(arr(lo, wp.vec3), arr(hi, wp.vec3)), arr(P.astype(np.float32), wp.vec3),
                  arr(self.rest.astype(np.float32), wp.vec3), arr(E.astype(np.int32), wp.int32),
                  arr(en.astype(np.float32), wp.vec3), arr(self.rest_edge_normals.astype(np.float32), wp.vec3),
                  arr(self.excl_start, wp.int32), arr(self.excl, wp.int32), self.margin, self.max_dot, self.min_sin,
                  self.rest_behind]
        cap = max(64, 2 * len(E))
        while True:  # every admissible pair; more room if they did not fit
            count = wp.zeros(1, dtype=wp.int32, device="cpu")
            ea, eb = wp.zeros(cap, dtype=wp.int32, device="cpu"), wp.zeros(cap, dtype=wp.int32, device="cpu")
            wp.launch(skin_edge_edge_contacts, len(E), device="cpu", inputs=[inputs[0].id, *inputs[1:], cap],
                      outputs=[count, ea, eb])
            total = int(count.numpy()[0])
            if total <= cap:
                break
            cap = total
        if total == 0:
            return empty
        pairs = np.unique(np.stack([ea.numpy()[:total], eb.numpy()[:total]], 1).astype(np.int64), axis=0)
        s, t, nrm, d, dist, pb = edge_pair_geometry(P, E, pairs, en)
        keep = (s > 0) & (s < 1) & (t > 0) & (t < 1) & (dist < self.margin)  # the float32 search, checked in float64
        return dict(edge_a=pairs[keep, 0], edge_b=pairs[keep, 1], s=s[keep], t=t[keep], normal=nrm[keep],
                    gap=d[keep] - self.thickness, point=pb[keep])

    def detect(self, points):
        """Contacts at skin points (V, 3) m: dict vertex (k,), face (k,) (rows of ``faces``), bary (k, 3),
        normal (k, 3), gap (k,) m (signed distance to the triangle minus ``thickness``), point (k, 3)."""
        import warp as wp

        from .device import init_warp
        from .geometry import warp_mesh
        from .kernels.skin_contact import skin_self_contacts

        init_warp()
        P = np.asarray(points, np.float64)
        F = self.faces
        mesh = warp_mesh(P, F, "cpu")
        V = len(P)
        vn = vertex_normals(P, F)
        cap = V
        arr = lambda a, dt: wp.array(a, dtype=dt, device="cpu")  # noqa: E731
        count = wp.zeros(1, dtype=wp.int32, device="cpu")
        out = [wp.zeros(cap, dtype=t, device="cpu") for t in (wp.int32, wp.int32, wp.vec3, wp.vec3, float)]
        wp.launch(skin_self_contacts, V, device="cpu",
                  inputs=[mesh.id, arr(P.astype(np.float32), wp.vec3), arr(self.rest.astype(np.float32), wp.vec3),
                          arr(F, wp.int32), arr(vn.astype(np.float32), wp.vec3), arr(self.excl_start, wp.int32),
                          arr(self.excl, wp.int32), self.margin, self.side, self.max_dot, self.rest_behind, cap],
                  outputs=[count, *out])
        n = min(int(count.numpy()[0]), cap)
        v, f, b, _, _ = (o.numpy()[:n] for o in out)
        order = np.argsort(v, kind="stable")
        v, f, b = v[order].astype(np.int64), f[order].astype(np.int64), b[order].astype(np.float64)
        # normal and gap again in float64
        tri = P[F[f]]
        nrm = self.side * np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
        nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
        c = np.einsum("kj,kji->ki", b, tri)
        g = np.einsum("ki,ki->k", P[v] - c, nrm) - self.thickness
        return {"vertex": v, "face": f, "bary": b, "normal": nrm, "gap": g, "point": c}


class SelfContactSolver(CoupledSolver):
    """A CoupledSolver with skin self-contacts (``self_contacts``: :class:`SkinSelfContact` objects
    on skins of ``skins``); frictionless. ``last_self_contacts`` / ``last_edge_contacts``: how many
    vertex–triangle / edge–edge rows each took last step (before the rows on fixed or prescribed
    masters only are dropped). Contact pair index of self-contact i: ``len(contact_pairs) + i``
    (vertex–triangle), ``len(contact_pairs) + len(self_contacts) + i`` (edge–edge)."""

    def __init__(self, model, *, self_contacts=(), **kwargs):
        super().__init__(model, **kwargs)
        self.self_contacts = list(self_contacts)
        if self.self_contacts and self.friction > 0:
            raise InputError("skin self-contact is frictionless: use friction=0 with self_contacts")
        if self.self_contacts and getattr(self, "refactor_every", 1) > 1:
            raise InputError("skin self-contacts change the system every step: use refactor_every=1")
        for sc in self.self_contacts:
            if sc.skin.name not in self.skins or self.skins[sc.skin.name] is not sc.skin:
                raise InputError(f"skin self-contact {sc.name!r}: its skin {sc.skin.name!r} is not one of the solver's skins")
        self.last_self_contacts = {sc.name: 0 for sc in self.self_contacts}
        self.last_edge_contacts = {sc.name: 0 for sc in self.self_contacts}
        self.self_contact_stats = {"max rows": 0, "max edge rows": 0, "min gap (mm)": np.inf}

    def _line_forces(self, x, bp, bq, control, f, h):
        out = super()._line_forces(x, bp, bq, control, f, h)
        if not self.self_contacts:
            return out
        body_q = np.hstack([bp, bq]) if self.model.body_count else np.zeros((0, 7))
        fields = {k: [v] for k, v in self._contacts.items() if k in ("pair", "vertex", "face", "normal", "gap", "point",
                                                                       "tangent1", "tangent2")}
        rows = [self._N] if self._N is not None and self._N.shape[0] else []
        from .contact_solve import _tangents

        ns = len(self.self_contacts)
        for i, sc in enumerate(self.self_contacts):
            pts, J = self._skin_geometry(sc.skin, x, body_q)
            c = sc.detect(pts)
            ce = sc.detect_edges(pts)
            n, ne = len(c["vertex"]), len(ce["s"])
            self.last_self_contacts[sc.name] = n
            self.last_edge_contacts[sc.name] = ne
            st = self.self_contact_stats
            st["max rows"] = max(st["max rows"], n)
            st["max edge rows"] = max(st["max edge rows"], ne)
            if n + ne:
                st["min gap (mm)"] = min(st["min gap (mm)"], 1e3 * float(np.concatenate([c["gap"], ce["gap"]]).min()))
            if n:
                fv = sc.faces[c["face"]]
                idx = lambda v: (3 * np.asarray(v)[:, None] + np.arange(3)).ravel()  # noqa: E731
                Jrel = J[idx(c["vertex"])]
                for j in range(3):
                    Jrel = Jrel - sp.diags(np.repeat(c["bary"][:, j], 3)) @ J[idx(fv[:, j])]
                sel = sp.csr_matrix((c["normal"].ravel(), (np.repeat(np.arange(n), 3), np.arange(3 * n))), shape=(n, 3 * n))
                rows.append((sel @ Jrel).tocsr())
                t1, t2 = _tangents(c["normal"])
                for k, v in (("pair", np.full(n, len(self.contact_pairs) + i)), ("vertex", c["vertex"]), ("face", c["face"]),
                             ("normal", c["normal"]), ("gap", c["gap"]), ("point", c["point"]), ("tangent1", t1),
                             ("tangent2", t2)):
                    fields[k].append(v)
            if ne:  # edge–edge rows: pair index after all vertex–triangle ones, "vertex" = edge a, "face" = edge b
                rows.append(edge_rows(J, sc.edges, ce))
                t1, t2 = _tangents(ce["normal"])
                for k, v in (("pair", np.full(ne, len(self.contact_pairs) + ns + i)), ("vertex", ce["edge_a"]),
                             ("face", ce["edge_b"]), ("normal", ce["normal"]), ("gap", ce["gap"]), ("point", ce["point"]),
                             ("tangent1", t1), ("tangent2", t2)):
                    fields[k].append(v)
        if rows:
            self._contacts = dict(self._contacts, **{k: np.concatenate(v) for k, v in fields.items()})
            self._N = sp.vstack(rows).tocsr()
        return out

    def _contact_name(self, ip):
        k = ip - len(self.contact_pairs)
        ns = len(self.self_contacts)
        if 0 <= k < 2 * ns:
            return f"{self.self_contacts[k % ns].name} ({'vertex–triangle' if k < ns else 'edge–edge'})"
        return super()._contact_name(ip)

    def _make_solver(self, Ared, Gred, G, ub):
        N = self._N
        if self.self_contacts and N is not None and N.shape[0]:
            live = np.asarray(abs(N @ self._P).sum(1)).ravel() > 0
            if not live.all():  # rows on fixed or prescribed masters only: nothing can move them
                self._N = N[live]
                self._contacts = {k: (v[live] if isinstance(v, np.ndarray) and len(v) == len(live) else v)
                                  for k, v in self._contacts.items()}
        return super()._make_solver(Ared, Gred, G, ub)
