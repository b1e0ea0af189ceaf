"""One simulator: skins on a dynamics model, forces through Gᵀ, and contact as unilateral constraints.

* :class:`ModelSkin` binds a skin mesh to a :class:`~warpskin.dynamics.model.Model`: its frames are
  model rigid bodies, its points are model FEM nodes (element or displacement connections).
* :class:`CoupledSolver` is the implicit solver with, in the same step,
  - forces on skin vertices and skin markers mapped to the masters by Gᵀ (ArtiSynth's ``addForce``),
    evaluated at the start of the step, plus optional generalised forces;
  - contacts between collidable meshes (skins, rigid-body meshes, FEM surfaces) as unilateral
    constraints ``N u ≥ b`` with, for a skin vertex, the exact row ``nᵀ G_v`` (ArtiSynth approximates
    the frame part). They are solved with the implicit step as a complementarity problem on the
    Schur complement ``D = N A⁻¹ Nᵀ`` (projected Gauss–Seidel; D may be singular when contacts
    outnumber the master degrees of freedom).

Model generalised velocities: FEM nodes (3 each) then bodies (6 each: v of the COM, ω, world).
Control inputs: ``control.skin_forces[name]`` (V, 3) N, ``control.marker_forces[name]`` (n, 3) N,
``control.generalized_forces`` (ndof,) N / N·m. After each step ``state.skin_points[name]`` holds the
skin vertex positions (V, 3) m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from .dynamics.solver import ImplicitEulerSolver
from .errors import InputError
from .io.trimesh import TriMesh
from .skinning import FemMaster, Skin, SkinMarkers, compute_skin_weights
from .skinning.distance_weights import fem_surface


def _fem_elements(model, fem):
    """Global element connectivity of one FEM handle of ``model``."""
    for es in model.element_sets:
        if es.kind == fem.kind:
            return es.elements_np[fem.element_offset : fem.element_offset + fem.element_count].astype(np.int64)
    raise InputError(f"FEM {fem.name!r} has no elements in the model")


class ModelSkin:
    """A skin mesh driven by bodies and FEM nodes of a model.

    Args:
        model: the dynamics model.
        mesh: the skin :class:`TriMesh` at the model's initial configuration (m).
        bodies: model body indices that are frame masters (skin frame k = ``bodies[k]``).
        body_meshes: one :class:`TriMesh` per entry of ``bodies`` (world, initial pose), used for
            distance weights; required unless ``weights`` is given.
        static_frames: rigid parts that are not in the model (fixed bones such as a maxilla): a list
            of ``(pose (7,), mesh)``; they follow ``bodies`` in the skin's frame order and never move.
        fems: :class:`~warpskin.dynamics.model.FemHandle` objects whose nodes are point masters.
        weights: explicit :class:`~warpskin.skinning.SkinWeights` (frames = ``bodies`` order, points
            = model node indices); otherwise computed from distances with ``method``, ``sigma``,
            ``max_influences`` and ``connection``.
        blending: ``"linear"`` or ``"dual-quaternion"``.
        name: key of this skin in controls and states.
    """

    def __init__(self, model, mesh: TriMesh, *, bodies=(), body_meshes=None, fems=(), static_frames=(), weights=None,
                 method="inverse-square", sigma=None, max_influences=4, connection="element", blending="linear", name="skin"):
        self.model = model
        self.name = name
        self.mesh = mesh
        self.bodies = [int(b) for b in bodies]
        self.static_poses = np.array([Skin._check_poses(np.asarray(p, float).reshape(1, 7), "static frame")[0]
                                      for p, _ in static_frames]).reshape(-1, 7)
        for b in self.bodies:
            if not (0 <= b < model.body_count):
                raise InputError(f"skin {name!r}: unknown body {b} ({model.body_count} bodies)")
        if weights is None:
            if body_meshes is None and self.bodies:
                raise InputError(f"skin {name!r}: give body_meshes (one per body) or explicit weights")
            body_meshes = list(body_meshes or [])
            if len(body_meshes) != len(self.bodies):
                raise InputError(f"skin {name!r}: {len(body_meshes)} body meshes for {len(self.bodies)} bodies")
            body_meshes += [m for _, m in static_frames]
            masters = [FemMaster(model.node_rest, _fem_elements(model, f), 0, f.name) for f in fems]
            weights = compute_skin_weights(mesh.points, frame_meshes=body_meshes, fems=masters, num_points=model.node_count,
                                           method=method, sigma=sigma, max_influences=max_influences, connection=connection)
        nfr = len(self.bodies) + len(self.static_poses)
        if weights.num_frames != nfr or weights.num_points not in (0, model.node_count):
            raise InputError(f"skin {name!r}: weights have {weights.num_frames} frames and {weights.num_points} points; "
                             f"expected {nfr} frames and 0 or {model.node_count} points")
        state = model.state()
        T0 = self._frame_poses(state.body_q)
        X = model.node_rest if weights.num_points else np.zeros((0, 3))
        self.skin = Skin(mesh.points, weights, frame_rest_poses=T0, point_rest_positions=X, faces=mesh.faces,
                         blending=blending, precision="float64")
        # skin master dof -> model dof
        n3 = 3 * model.node_count
        fd = [n3 + 6 * b + np.arange(6) for b in self.bodies] + [np.full(6, -1) for _ in self.static_poses]
        pd = [np.arange(3 * weights.num_points)]
        #: model dof of each skin master dof (-1: a static frame, no dof)
        self.dof_map = np.concatenate(fd + pd).astype(np.int64)
        self.markers: SkinMarkers | None = None

    def _frame_poses(self, body_q):
        parts = [body_q[self.bodies]] if self.bodies else []
        return np.concatenate(parts + [self.static_poses]) if parts else self.static_poses.copy()

    def add_markers(self, points):
        """Markers at the rest-skin points nearest to ``points`` (n, 3) m; forces in ``control.marker_forces``."""
        self.markers = SkinMarkers.at_points(self.skin, points)
        return self.markers

    def masters(self, x, body_q):
        """(frame poses (F, 7), points (P, 3)) of this skin's masters from node positions and body poses."""
        return self._frame_poses(body_q), (x if self.skin.num_points else np.zeros((0, 3)))

    def positions(self, x, body_q):
        T, X = self.masters(x, body_q)
        return self.skin.positions(T, X)

    def generalized_forces(self, forces, x, body_q, ndof):
        """Model generalised forces (ndof,) of skin-vertex forces (V, 3): Gᵀ f, scattered to model dofs."""
        T, X = self.masters(x, body_q)
        wr, pf = self.skin.scatter_forces(forces, T, X)
        out = np.zeros(ndof)
        live = self.dof_map >= 0
        np.add.at(out, self.dof_map[live], np.concatenate([wr.ravel(), pf.ravel()])[live])
        return out

    def jacobian(self, x, body_q, ndof, vertices=None):
        """Vertex velocity Jacobian in model dofs, sparse (3V, ndof) (or rows of ``vertices`` only)."""
        T, X = self.masters(x, body_q)
        G = self.skin.jacobian(T, X).tocoo()
        col = self.dof_map[G.col]
        live = col >= 0
        J = sp.csr_matrix((G.data[live], (G.row[live], col[live])), shape=(G.shape[0], ndof))
        if vertices is not None:
            rows = (3 * np.asarray(vertices)[:, None] + np.arange(3)).ravel()
            J = J[rows]
        return J


@dataclass
class Collidable:
    """A mesh that takes part in contact: ``kind`` "skin" (a :class:`ModelSkin`), "body" (a rigid
    body with a mesh in body coordinates) or "fem" (the surface of an FEM). Collidables that receive
    contacts (the second of a pair) must be closed."""

    name: str
    kind: str
    faces: np.ndarray
    skin: ModelSkin | None = None
    body: int = -1
    local_points: np.ndarray | None = None
    nodes: np.ndarray | None = None  # FEM: surface vertex -> model node


def skin_collidable(ms: ModelSkin) -> Collidable:
    return Collidable(ms.name, "skin", ms.mesh.faces.astype(np.int32), skin=ms)


def body_collidable(model, body: int, mesh: TriMesh, name=None) -> Collidable:
    """A rigid body's mesh (given in world coordinates at the body's initial pose)."""
    from .dynamics.rigid import quat_to_matrix

    s = model.state()
    R = quat_to_matrix(s.body_q[body, 3:])
    local = (mesh.points - s.body_q[body, :3]) @ R
    return Collidable(name or f"body{body}", "body", mesh.faces.astype(np.int32), body=int(body), local_points=local)


def fem_collidable(model, fem, name=None) -> Collidable:
    """The boundary surface of an FEM of ``model``."""
    tri = fem_surface(_fem_elements(model, fem))
    nodes, inv = np.unique(tri, return_inverse=True)
    return Collidable(name or fem.name, "fem", inv.reshape(-1, 3).astype(np.int32), nodes=nodes)


class CoupledSolver(ImplicitEulerSolver):
    """Implicit Euler with skins (Gᵀ forces), skin markers and contacts (see module docstring).

    Args:
        model: the dynamics model.
        skins: :class:`ModelSkin` objects (updated every step).
        contact_pairs: ``(A, B)`` :class:`Collidable` pairs: vertices of A against the closed mesh B.
        margin: contact detection distance (m); pairs closer than this are constrained.
        restitution_rate: fraction of a penetration removed per step (0..1).
        pgs_iterations, pgs_tol: projected Gauss–Seidel settings.
        kwargs: passed to :class:`~warpskin.dynamics.solver.ImplicitEulerSolver`.
    """

    def __init__(self, model, *, skins=(), contact_pairs=(), margin=1e-3, restitution_rate=0.2, pgs_iterations=500,
                 pgs_tol=1e-10, **kwargs):
        super().__init__(model, **kwargs)
        self.skins = {s.name: s for s in skins}
        self.contact_pairs = list(contact_pairs)
        for a, b in self.contact_pairs:
            if b.kind == "skin":
                TriMesh(b.skin.mesh.points, b.faces, name=b.name).require_closed("receiving contacts")
        if margin < 0:
            raise InputError(f"contact margin must be >= 0 m, got {margin}")
        self.margin, self.restitution_rate = float(margin), float(restitution_rate)
        self.pgs_iterations, self.pgs_tol = int(pgs_iterations), float(pgs_tol)
        self.last_contacts = _empty_contacts()
        self._N = None

    # ------------------------------------------------------------------ geometry of collidables
    def _coll_points(self, c: Collidable, x, body_q):
        from .dynamics.rigid import quat_to_matrix

        if c.kind == "skin":
            return c.skin.positions(x, body_q)
        if c.kind == "body":
            return body_q[c.body, :3] + c.local_points @ quat_to_matrix(body_q[c.body, 3:]).T
        return x[c.nodes]

    def _coll_jacobian(self, c: Collidable, verts, pts, x, body_q):
        """Velocity Jacobian (3k, ndof) of vertices ``verts`` of collidable ``c`` at positions ``pts``."""
        k = len(verts)
        if c.kind == "skin":
            return c.skin.jacobian(x, body_q, self.ndof, verts)
        if c.kind == "fem":
            nd = c.nodes[verts]
            rows = np.arange(3 * k)
            cols = (3 * nd[:, None] + np.arange(3)).ravel()
            return sp.csr_matrix((np.ones(3 * k), (rows, cols)), shape=(3 * k, self.ndof))
        r = pts - body_q[c.body, :3]
        d = self.n3 + 6 * c.body
        blocks = np.zeros((k, 3, 6))
        blocks[:, :, :3] = np.eye(3)
        blocks[:, 0, 4], blocks[:, 0, 5] = r[:, 2], -r[:, 1]
        blocks[:, 1, 3], blocks[:, 1, 5] = -r[:, 2], r[:, 0]
        blocks[:, 2, 3], blocks[:, 2, 4] = r[:, 1], -r[:, 0]
        rows = np.repeat(np.arange(3 * k), 6)
        cols = np.tile(d + np.arange(6), 3 * k)
        return sp.csr_matrix((blocks.ravel(), (rows, cols)), shape=(3 * k, self.ndof))

    def detect_contacts(self, x, body_q):
        """Contacts at node positions ``x`` and body poses ``body_q``: dict of arrays and the rows N."""
        import warp as wp

        from .geometry import warp_mesh
        from .kernels.contact import vertex_face_contacts

        out = {k: [] for k in _CONTACT_FIELDS}
        rows = []
        for ip, (A, B) in enumerate(self.contact_pairs):
            pa = self._coll_points(A, x, body_q)
            pb = self._coll_points(B, x, body_q)
            faces = B.faces
            mesh = warp_mesh(pb, faces, "cpu", winding_number=True)
            cap = len(pa)
            pts = wp.array(pa.astype(np.float32), dtype=wp.vec3, device="cpu")
            count = wp.zeros(1, dtype=wp.int32, device="cpu")
            vert = wp.zeros(cap, dtype=wp.int32, device="cpu")
            face = wp.zeros(cap, dtype=wp.int32, device="cpu")
            bary = wp.zeros(cap, dtype=wp.vec3, device="cpu")
            nrm = wp.zeros(cap, dtype=wp.vec3, device="cpu")
            gap = wp.zeros(cap, dtype=float, device="cpu")
            wp.launch(vertex_face_contacts, cap, inputs=[mesh.id, pts, self.margin, cap], outputs=[count, vert, face, bary, nrm, gap], device="cpu")
            n = int(count.numpy()[0])
            if n == 0:
                continue
            v = vert.numpy()[:n].astype(np.int64)
            order = np.argsort(v)
            v, f = v[order], face.numpy()[:n][order].astype(np.int64)
            beta = bary.numpy()[:n][order].astype(np.float64)
            # recompute normal and gap in float64 from the positions
            tri = pb[faces[f]]
            nvec = np.cross(tri[:, 1] - tri[:, 0], tri[:, 2] - tri[:, 0])
            nvec /= np.linalg.norm(nvec, axis=1, keepdims=True)
            c = np.einsum("kj,kji->ki", beta, tri)
            g = np.einsum("ki,ki->k", pa[v] - c, nvec)
            JA = self._coll_jacobian(A, v, pa[v], x, body_q)
            fv = faces[f]  # (n, 3)
            JB = None
            for j in range(3):
                Jj = self._coll_jacobian(B, fv[:, j], pb[fv[:, j]], x, body_q)
                Jj = sp.diags(np.repeat(beta[:, j], 3)) @ Jj
                JB = Jj if JB is None else JB + Jj
            Jrel = (JA - JB).tocsr()
            Nsel = sp.csr_matrix((nvec.ravel(), (np.repeat(np.arange(n), 3), np.arange(3 * n))), shape=(n, 3 * n))
            rows.append(Nsel @ Jrel)
            out["pair"].append(np.full(n, ip))
            out["vertex"].append(v)
            out["face"].append(f)
            out["normal"].append(nvec)
            out["gap"].append(g)
            out["point"].append(c)
        empty = _empty_contacts()
        res = {k: (np.concatenate(val) if val else empty[k]) for k, val in out.items()}
        N = sp.vstack(rows).tocsr() if rows else sp.csr_matrix((0, self.ndof))
        return res, N

    # ------------------------------------------------------------------ solver hooks
    def _line_forces(self, x, bp, bq, control, f, h):
        out = super()._line_forces(x, bp, bq, control, f, h)
        body_q = np.hstack([bp, bq]) if self.model.body_count else np.zeros((0, 7))
        gf = getattr(control, "generalized_forces", None)
        if gf is not None:
            gf = np.asarray(gf, np.float64).reshape(-1)
            if len(gf) != self.ndof:
                raise InputError(f"control.generalized_forces has {len(gf)} entries, the model has {self.ndof} dofs")
            f += gf
        for name, forces in (getattr(control, "skin_forces", None) or {}).items():
            f += self._skin(name).generalized_forces(forces, x, body_q, self.ndof)
        for name, forces in (getattr(control, "marker_forces", None) or {}).items():
            ms = self._skin(name)
            if ms.markers is None:
                raise InputError(f"skin {name!r} has no markers (call add_markers first)")
            f += ms.generalized_forces(ms.markers.vertex_forces(forces), x, body_q, self.ndof)
        # contacts at the start-of-step configuration, used by this step's solve
        self._h = h
        if self.contact_pairs:
            self._contacts, self._N = self.detect_contacts(x, body_q)
        else:
            self._contacts, self._N = _empty_contacts(), None
        return out

    def _skin(self, name):
        if name not in self.skins:
            raise InputError(f"no skin named {name!r} (skins: {', '.join(self.skins) or 'none'})")
        return self.skins[name]

    def _build_P(self, x, bp):
        P = super()._build_P(x, bp)
        self._P = P
        return P

    def _ubar(self, x, bp, kin):
        ub = super()._ubar(x, bp, kin)
        self._ub = ub
        return ub

    def _make_solver(self, Ared, Gred, G, ub):
        base = super()._make_solver(Ared, Gred, G, ub)
        N = self._N
        if N is None or N.shape[0] == 0:
            self.last_contacts = dict(self._contacts, impulse=np.zeros(0), force=np.zeros((0, 3)))
            return base
        h = self._h
        Nred = (N @ self._P).tocsr()
        c0 = N @ self._ub
        gap = self._contacts["gap"]
        # target: gap + h N u >= 0 when separated (speculative), remove a fraction of penetrations
        b = np.where(gap >= 0, -gap / h, -self.restitution_rate * gap / h)
        y0 = base(np.zeros(self.nred))
        Y = np.stack([base(np.asarray(Nred[i].todense()).ravel()) - y0 for i in range(Nred.shape[0])], axis=1)
        D = np.asarray(Nred @ Y)

        def solve(rr):
            u0 = base(rr)
            w0 = Nred @ u0 + c0 - b
            lam = _pgs(D, w0, self.pgs_iterations, self.pgs_tol, warm=getattr(self, "_lam_warm", None))
            self._lam_warm = lam
            self.last_contacts = dict(self._contacts, impulse=lam, force=(lam / h)[:, None] * self._contacts["normal"])
            return u0 + Y @ lam

        return solve

    def step(self, state_in, state_out, control, dt):
        super().step(state_in, state_out, control, dt)
        body_q = state_out.body_q
        state_out.skin_points = {n: s.positions(state_out.node_q, body_q) for n, s in self.skins.items()}


def _pgs(D, w0, iterations, tol, warm=None):
    """Projected Gauss–Seidel for 0 ≤ λ ⊥ D λ + w0 ≥ 0 (a Warp kernel, one thread on the CPU)."""
    import warp as wp

    from .kernels.contact import pgs_solve

    n = len(w0)
    lam0 = np.zeros(n) if warm is None or len(warm) != n else np.maximum(warm, 0.0)
    Dw = wp.array(np.ascontiguousarray(D, np.float64), dtype=wp.float64, device="cpu")
    ww = wp.array(np.asarray(w0, np.float64), dtype=wp.float64, device="cpu")
    lam = wp.array(lam0, dtype=wp.float64, device="cpu")
    sweeps = wp.zeros(1, dtype=wp.int32, device="cpu")
    wp.launch(pgs_solve, 1, inputs=[Dw, ww, int(iterations), float(tol)], outputs=[lam, sweeps], device="cpu")
    return lam.numpy()


_CONTACT_FIELDS = {"pair": (np.int64, ()), "vertex": (np.int64, ()), "face": (np.int64, ()), "normal": (np.float64, (3,)),
                   "gap": (np.float64, ()), "point": (np.float64, (3,))}


def _empty_contacts():
    """Contacts as arrays: pair index, vertex of A, face of B, normal (k, 3), gap (m), point on B (k, 3),
    impulse (k,) N·s and force (k, 3) N on A."""
    out = {k: np.zeros((0, *shape), dt) for k, (dt, shape) in _CONTACT_FIELDS.items()}
    out.update(impulse=np.zeros(0), force=np.zeros((0, 3)))
    return out


def skin_state_points(solver: CoupledSolver, state):
    """Skin vertex positions {name: (V, 3)} for ``state`` (e.g. the initial state)."""
    return {n: s.positions(state.node_q, state.body_q) for n, s in solver.skins.items()}
