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
  (the soft palate's ū) into the target as every contact does.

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
    walls at rest on each other do not touch exactly.
    """

    def __init__(self, skin, faces=None, *, lumen_side: int = 1, margin: float = 2.0e-3, exclude=None,
                 max_dot: float = -0.3, rest_behind=None, thickness=None, name=None):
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
    on skins of ``skins``); frictionless. ``last_self_contacts``: how many rows each took last step."""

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
        self.self_contact_stats = {"max rows": 0, "min gap (mm)": np.inf}

    def _line_forces(self, x, bp, bq, control, f, h):
        out = super()._line_forces(x, bp, bq, control, f, h)
        if not self.self_contacts:
            return out
        body_q = np.hstack([bp, bq]) if self.model.body_count else np.zeros((0, 7))
        fields = {k: [v] for k, v in self._contacts.items() if k in ("pair", "vertex", "face", "normal", "gap", "point",
                                                                       "tangent1", "tangent2")}
        rows = [self._N] if self._N is not None and self._N.shape[0] else []
        from .contact_solve import _tangents

        for i, sc in enumerate(self.self_contacts):
            pts, J = self._skin_geometry(sc.skin, x, body_q)
            c = sc.detect(pts)
            n = len(c["vertex"])
            self.last_self_contacts[sc.name] = n
            if n == 0:
                continue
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
            st = self.self_contact_stats
            st["max rows"] = max(st["max rows"], n)
            st["min gap (mm)"] = min(st["min gap (mm)"], 1e3 * float(c["gap"].min()))
        if rows:
            self._contacts = dict(self._contacts, **{k: np.concatenate(v) for k, v in fields.items()})
            self._N = sp.vstack(rows).tocsr()
        return out

    def _make_solver(self, Ared, Gred, G, ub):
        N = self._N
        if self.self_contacts and N is not None and N.shape[0]:
            live = np.asarray(abs(N @ self._P).sum(1)).ravel() > 0
            if not live.all():  # rows on fixed or prescribed masters only: nothing can move them
                self._N = N[live]
                self._contacts = {k: (v[live] if isinstance(v, np.ndarray) and len(v) == len(live) else v)
                                  for k, v in self._contacts.items()}
        return super()._make_solver(Ared, Gred, G, ub)
