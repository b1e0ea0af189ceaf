"""One simulator: skins on a dynamics model, forces through Gᵀ, and contact as unilateral constraints.

* :class:`ModelSkin` binds a skin mesh to a :class:`~warpskin.dynamics.model.Model`: its frames are
  model rigid bodies, its points are model FEM nodes (element or displacement connections).
* :class:`CoupledSolver` is the implicit solver with, in the same step,
  - forces on skin vertices and skin markers mapped to the masters by Gᵀ (ArtiSynth's ``addForce``),
    evaluated at the start of the step, plus optional generalised forces;
  - contacts between collidable meshes (skins, rigid-body meshes, FEM surfaces, meshes fixed in the
    world) as unilateral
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
from .errors import InputError, SimulationError
from .io.trimesh import TriMesh
from .skinning import FemMaster, Skin, SkinMarkers, compute_skin_weights

# the collidables, the contact solve and the liquid coupling live in their own modules; these names
# stay importable from here
from .collidables import (COLLIDABLE_KINDS, Collidable, _fem_elements, body_collidable,  # noqa: E402,F401
                          fem_collidable, skin_collidable, world_collidable)
from .contact_solve import (_CONTACT_FIELDS, ContactLCP, _contact_responses, _empty_contacts, _pgs,  # noqa: E402,F401
                            _tangents, explain_indefinite)
from .skin_fluid import SkinFluid  # noqa: E402,F401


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
class SkinSpring:
    """An axial spring or muscle with one end on a skin marker, the other on a marker, node, body or the world.

    ``other``: ``("world", p)`` (p (3,) m), ``("node", i)``, ``("body", b, local (3,) m in the body frame)``
    or ``("marker", skin_name, k)``. ``kind`` "spring": T = k (l − l0) + c l̇ (``stiffness`` N/m,
    ``rest_length`` m, default the initial length, ``damping`` N s/m); "muscle": Hill-type
    T = F_max (a f_L(l/l_opt) + f_P(l/l_opt)) + c l̇ with activation a =
    ``control.skin_muscle_activation[i]`` (i = this spring's index). The force reaches the masters
    through G_mᵀ and its stiffness (Jᵀ K J, with J the relative-velocity Jacobian through G) enters the
    implicit solve of the same step.
    """

    skin: str
    marker: int
    other: tuple
    kind: str = "spring"
    stiffness: float = 0.0
    rest_length: float | None = None
    damping: float = 0.0
    max_force: float = 0.0
    optimal_length: float | None = None


#: contact detection queries only the points of A within B's bounding box grown by this × margin (+ 0.1 mm)
_AABB_GROW = 2.0


class CoupledSolver(ImplicitEulerSolver):
    """Implicit Euler with skins (Gᵀ forces), skin markers and contacts (see module docstring).

    Args:
        model: the dynamics model.
        skins: :class:`ModelSkin` objects (updated every step).
        contact_pairs: ``(A, B)`` :class:`Collidable` pairs: vertices of A against the closed mesh B.
        margin: contact detection distance (m); pairs closer than this are constrained.
        restitution_rate: fraction of a penetration removed per step (0..1).
        friction: Coulomb friction coefficient μ (0: frictionless); two tangent rows per contact,
            |λ_t| ≤ μ λ_n on each (a pyramidal cone).
        skin_springs: :class:`SkinSpring` objects (springs and muscles on skin markers).
        pgs_iterations, pgs_tol: projected Gauss–Seidel settings.
        contact_active_set: solve the contact LCP on an active set of the candidate contacts (response
            columns only for the contacts the solution needs; the same solution), or on all of them.
        kwargs: passed to :class:`~warpskin.dynamics.solver.ImplicitEulerSolver`.
    """

    def __init__(self, model, *, skins=(), contact_pairs=(), skin_springs=(), margin=1e-3, restitution_rate=0.2,
                 friction=0.0, pgs_iterations=500, pgs_tol=1e-10, prescribed=(), contact_active_set=True,
                 **kwargs):
        super().__init__(model, **kwargs)
        self.skins = {s.name: s for s in skins}
        #: :class:`~warpskin.prescribed.PrescribedNodes` moved by this solver (their ū enters each step)
        self.prescribed = list(prescribed)
        for pn in self.prescribed:
            pn.check(model)
        self._u_prescribed = None
        self.skin_springs = list(skin_springs)
        if (contact_pairs or skin_springs) and getattr(self, "refactor_every", 1) > 1:
            raise InputError("contacts and skin springs change the system every step: use refactor_every=1 "
                             "(a frozen factorisation would skip them between refactorisations)")
        self._check_springs()
        self.contact_pairs = list(contact_pairs)
        s0 = model.state()
        self._geometry_cache = {}
        for ip, pair in enumerate(self.contact_pairs):
            if len(pair) != 2 or not all(isinstance(c, Collidable) for c in pair):
                raise InputError(f"contact pair {ip}: expected two Collidable objects (A, B)")
            for c in pair:
                if c.kind not in COLLIDABLE_KINDS:
                    raise InputError(f"contact pair {ip}: collidable {c.name!r} has unknown kind {c.kind!r} "
                                     f"(known: {', '.join(COLLIDABLE_KINDS)})")
                if c.kind == "world" and (c.local_points is None or not np.isfinite(c.local_points).all()):
                    raise InputError(f"contact pair {ip}: world collidable {c.name!r} needs finite points "
                                     "(make it with world_collidable)")
            if pair[0].kind == "world" and pair[1].kind == "world":
                raise InputError(f"contact pair {ip}: {pair[0].name!r} and {pair[1].name!r} are both fixed in the "
                                 "world, so neither can move")
        for a, b in self.contact_pairs:
            # the inside test (winding number) of the receiving mesh needs it watertight
            TriMesh(self._coll_points(b, s0.node_q, s0.body_q), b.faces, name=b.name).require_closed(
                f"receiving contacts from {a.name!r}")
        if margin < 0:
            raise InputError(f"contact margin must be >= 0 m, got {margin}")
        if friction < 0:
            raise InputError(f"friction coefficient must be >= 0, got {friction}")
        self.margin, self.restitution_rate, self.friction = float(margin), float(restitution_rate), float(friction)
        self.pgs_iterations, self.pgs_tol = int(pgs_iterations), float(pgs_tol)
        self.contact_active_set = bool(contact_active_set)
        self.last_contacts = _empty_contacts()
        self._N = None

    # ------------------------------------------------------------------ geometry of collidables
    def _skin_geometry(self, ms: ModelSkin, x, body_q):
        """(positions (V, 3), Jacobian (3V, ndof)) of a skin at one configuration, computed once per
        solve and shared by contacts, markers and springs (the Jacobian only when first asked for)."""
        key = ms.name
        cache = self._geometry_cache
        if key not in cache:
            cache[key] = [ms.positions(x, body_q), None]
        if cache[key][1] is None:
            cache[key][1] = ms.jacobian(x, body_q, self.ndof)
        return cache[key]

    def _skin_points(self, ms: ModelSkin, x, body_q):
        cache = self._geometry_cache
        if ms.name not in cache:
            cache[ms.name] = [ms.positions(x, body_q), None]
        return cache[ms.name][0]

    def _coll_points(self, c: Collidable, x, body_q):
        from .dynamics.rigid import quat_to_matrix

        if c.kind == "skin":
            return self._skin_points(c.skin, x, body_q)
        if c.kind == "body":
            return body_q[c.body, :3] + c.local_points @ quat_to_matrix(body_q[c.body, 3:]).T
        if c.kind == "world":
            return c.local_points
        return x[c.nodes]

    def _coll_jacobian(self, c: Collidable, verts, pts, x, body_q):
        """Velocity Jacobian (3k, ndof) of vertices ``verts`` of collidable ``c`` at positions ``pts``."""
        k = len(verts)
        if c.kind == "skin":
            J = self._skin_geometry(c.skin, x, body_q)[1]
            return J[(3 * np.asarray(verts)[:, None] + np.arange(3)).ravel()]
        if c.kind == "fem":
            nd = c.nodes[verts]
            rows = np.arange(3 * k)
            cols = (3 * nd[:, None] + np.arange(3)).ravel()
            return sp.csr_matrix((np.ones(3 * k), (rows, cols)), shape=(3 * k, self.ndof))
        if c.kind == "world":
            return sp.csr_matrix((3 * k, self.ndof))
        return self._body_point_jacobian(c.body, pts - body_q[c.body, :3])

    def _body_point_jacobian(self, b, r):
        """Velocity Jacobian (3k, ndof) of points at offsets r (k, 3) from body b's origin: [I, −[r]×]."""
        r = np.asarray(r, np.float64).reshape(-1, 3)
        k = len(r)
        blocks = np.zeros((k, 3, 6))
        blocks[:, :, :3] = np.eye(3)
        blocks[:, :, 3:] = -np.array([_skew(ri) for ri in r]).reshape(k, 3, 3)
        rows = np.repeat(np.arange(3 * k), 6)
        cols = np.tile(self.n3 + 6 * b + np.arange(6), 3 * k)
        return sp.csr_matrix((blocks.ravel(), (rows, cols)), shape=(3 * k, self.ndof))

    # ------------------------------------------------------------------ springs and muscles on the skin
    def _check_springs(self):
        s0 = self.model.state()
        self._geometry_cache = {}
        for i, sp_ in enumerate(self.skin_springs):
            if sp_.kind not in ("spring", "muscle"):
                raise InputError(f"skin spring {i}: kind must be 'spring' or 'muscle', got {sp_.kind!r}")
            ms = self._skin(sp_.skin)
            if ms.markers is None or not (0 <= sp_.marker < len(ms.markers)):
                raise InputError(f"skin spring {i}: skin {sp_.skin!r} has no marker {sp_.marker}")
            if sp_.stiffness < 0 or sp_.damping < 0 or sp_.max_force < 0:
                raise InputError(f"skin spring {i}: stiffness, damping and max_force must be >= 0")
            pa, _ = self._end(("marker", sp_.skin, sp_.marker), s0.node_q, s0.body_q, jac=False)
            pb, _ = self._end(sp_.other, s0.node_q, s0.body_q, jac=False)
            l0 = float(np.linalg.norm(pb - pa))
            if sp_.rest_length is None:
                sp_.rest_length = l0
            if sp_.optimal_length is None:
                sp_.optimal_length = l0
            if sp_.kind == "muscle" and not sp_.optimal_length > 0:
                raise InputError(f"skin muscle {i}: optimal length must be > 0 m")

    def _end(self, end, x, body_q, jac=True):
        """World position (3,) of a spring end and its velocity Jacobian (3, ndof) (sparse)."""
        from .dynamics.rigid import quat_to_matrix

        kind = end[0]
        if kind == "world":
            return np.asarray(end[1], np.float64).reshape(3), (sp.csr_matrix((3, self.ndof)) if jac else None)
        if kind == "node":
            i = int(end[1])
            if not 0 <= i < self.model.node_count:
                raise InputError(f"spring end: unknown node {i}")
            J = sp.csr_matrix((np.ones(3), (np.arange(3), 3 * i + np.arange(3))), shape=(3, self.ndof)) if jac else None
            return x[i].copy(), J
        if kind == "body":
            b = int(end[1])
            if not 0 <= b < self.model.body_count:
                raise InputError(f"spring end: unknown body {b}")
            r = quat_to_matrix(body_q[b, 3:]) @ np.asarray(end[2], np.float64).reshape(3)
            return body_q[b, :3] + r, (self._body_point_jacobian(b, r) if jac else None)
        if kind == "marker":
            ms = self._skin(end[1])
            k = int(end[2])
            if ms.markers is None or not 0 <= k < len(ms.markers):
                raise InputError(f"spring end: skin {end[1]!r} has no marker {k}")
            pos = ms.markers.positions(self._skin_points(ms, x, body_q))[k]
            J = None
            if jac:
                S = ms.markers.selection()[3 * k : 3 * k + 3]
                J = (S @ self._skin_geometry(ms, x, body_q)[1]).tocsr()
            return pos, J
        raise InputError(f"spring end kind must be world, node, body or marker, got {kind!r}")

    def _skin_spring_terms(self, x, body_q, control, f, h):
        """Adds the skin springs' forces to f; returns the matrix added to the system (ndof, ndof) or None."""
        if not self.skin_springs:
            return None
        act = np.asarray(getattr(control, "skin_muscle_activation", np.zeros(len(self.skin_springs))), np.float64).reshape(-1)
        if len(act) != len(self.skin_springs):
            raise InputError(f"control.skin_muscle_activation has {len(act)} entries for {len(self.skin_springs)} skin springs")
        extra = None
        for i, s_ in enumerate(self.skin_springs):
            pa, Ja = self._end(("marker", s_.skin, s_.marker), x, body_q)
            pb, Jb = self._end(s_.other, x, body_q)
            d = pb - pa
            l = float(np.linalg.norm(d))
            if not np.isfinite(l) or l == 0.0:
                raise SimulationError(f"skin spring {i}: zero or invalid length")
            n = d / l
            T, dT = _axial_tension(s_, pa, pb, act[i])
            Jrel = (Jb - Ja).tocsr()
            f -= Jrel.T @ (T * n)
            K = dT * np.outer(n, n) + (T / l) * (np.eye(3) - np.outer(n, n))
            B = h * h * K + h * s_.damping * np.outer(n, n)
            term = Jrel.T @ sp.csr_matrix(B) @ Jrel
            extra = term if extra is None else extra + term
        return extra

    def _receiving_mesh(self, ip, points, faces):
        """The ``wp.Mesh`` of pair ``ip``'s receiving collidable at ``points`` (n, 3) m: built once, then
        its vertices updated and its BVH refitted (same faces), which is exact and ~10× cheaper."""
        from .geometry import warp_mesh

        cache = self.__dict__.setdefault("_mesh_cache", {})
        entry = cache.get(ip)
        if entry is None or entry.points.shape[0] != len(points):
            entry = cache[ip] = warp_mesh(points, faces, "cpu", winding_number=True)
        else:
            entry.points.assign(np.asarray(points, np.float32))
            entry.refit()
        return entry

    def detect_contacts(self, x, body_q):
        """Contacts at node positions ``x`` and body poses ``body_q``: dict of arrays and the rows N."""
        import warp as wp

        from .kernels.contact import vertex_face_contacts

        out = {k: [] for k in _CONTACT_FIELDS}
        rows = []
        for ip, (A, B) in enumerate(self.contact_pairs):
            pa = self._coll_points(A, x, body_q)
            pb = self._coll_points(B, x, body_q)
            faces = B.faces
            # only A's points within B's bounding box grown by twice the margin can be closer than the margin
            # or inside B (closed): the others need no (unbounded) closest-point query
            grow = _AABB_GROW * self.margin + 1e-4
            near = np.flatnonzero(np.all((pa >= pb.min(axis=0) - grow) & (pa <= pb.max(axis=0) + grow), axis=1))
            if len(near) == 0:
                continue
            mesh = self._receiving_mesh(ip, pb, faces)
            cap = len(near)
            pts = wp.array(pa[near].astype(np.float32), dtype=wp.vec3, device="cpu")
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
            v = near[vert.numpy()[:n].astype(np.int64)]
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
            sel = lambda d: sp.csr_matrix((d.ravel(), (np.repeat(np.arange(n), 3), np.arange(3 * n))), shape=(n, 3 * n))  # noqa: E731
            t1, t2 = _tangents(nvec)
            rows.append((sel(nvec) @ Jrel, sel(t1) @ Jrel, sel(t2) @ Jrel))
            out["tangent1"].append(t1)
            out["tangent2"].append(t2)
            out["pair"].append(np.full(n, ip))
            out["vertex"].append(v)
            out["face"].append(f)
            out["normal"].append(nvec)
            out["gap"].append(g)
            out["point"].append(c)
        empty = _empty_contacts()
        res = {k: (np.concatenate(val) if val else empty[k]) for k, val in out.items()}
        if not rows:
            return res, sp.csr_matrix((0, self.ndof))
        N = sp.vstack([r[0] for r in rows])
        if self.friction > 0:  # rows: all normals, then all first tangents, then all second tangents
            N = sp.vstack([N, sp.vstack([r[1] for r in rows]), sp.vstack([r[2] for r in rows])])
        return res, N.tocsr()

    # ------------------------------------------------------------------ solver hooks
    def _line_forces(self, x, bp, bq, control, f, h):
        self._geometry_cache = {}  # a new configuration: skin positions and Jacobians are recomputed
        out = super()._line_forces(x, bp, bq, control, f, h)
        body_q = np.hstack([bp, bq]) if self.model.body_count else np.zeros((0, 7))
        # control.generalized_forces is added by ImplicitEulerSolver._line_forces
        self._extra = self._skin_spring_terms(x, body_q, control, f, h)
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

    def _reduce(self, A, P):
        Ared = super()._reduce(A, P)
        extra = getattr(self, "_extra", None)
        if extra is not None:
            Ared = (Ared + (P.T @ extra @ P)).tocsr()
        return Ared

    def _build_P(self, x, bp):
        P = super()._build_P(x, bp)
        self._P = P
        return P

    def _ubar(self, x, bp, kin):
        ub = super()._ubar(x, bp, kin)
        if self._u_prescribed is not None:
            ub = ub + self._u_prescribed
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
        k = len(gap)
        # target: gap + h N u >= 0 when separated (speculative), remove a fraction of penetrations;
        # friction rows aim at zero tangential velocity within |λ_t| ≤ μ λ_n
        b = np.where(gap >= 0, -gap / h, -self.restitution_rate * gap / h)
        if self.friction > 0:
            b = np.concatenate([b, np.zeros(2 * k)])
        lcp = ContactLCP(base, Nred, c0, b, self.nred, k, mu=self.friction, iterations=self.pgs_iterations,
                         tol=self.pgs_tol, active_set=self.contact_active_set)
        lcp.explain = self._explain_indefinite

        def solve(rr):
            u0 = base(rr)
            c = self._contacts
            ids = c["pair"] * (1 << 32) + c["vertex"]  # a contact's identity across steps: (pair, vertex of A)
            # seeded by the previous step's closed contacts (the same seed for every solve of this step)
            seed = np.flatnonzero(np.isin(ids, getattr(self, "_closed_ids", ())))
            u, lam = lcp.solve(u0, warm=getattr(self, "_lam_warm", None), seed=seed)
            self._lam_warm = lam
            self.last_contact_rows = len(lcp.set)
            force = (lam[:k] / h)[:, None] * c["normal"]
            if self.friction > 0:
                force = force + (lam[k : 2 * k] / h)[:, None] * c["tangent1"] + (lam[2 * k :] / h)[:, None] * c["tangent2"]
            self.last_contacts = dict(c, impulse=lam[:k], force=force)
            return u

        # the contact system, for linearisations about this step's contact set (TrackingController)
        solve.contact = lcp
        return solve

    def _contact_name(self, ip):
        """A contact pair index's name, for messages."""
        if ip < len(self.contact_pairs):
            return f"{self.contact_pairs[ip][0].name} → {self.contact_pairs[ip][1].name}"
        return f"pair {ip}"

    def _explain_indefinite(self, row, y):
        return explain_indefinite(self, row, y)

    def step(self, state_in, state_out, control, dt):
        before = self._pair_points(state_in) if self.contact_pairs else None
        targets = []
        if self.prescribed:  # prescribed nodes: ū = (x(t + h) − x(t)) / h for this step
            u = np.zeros(self.ndof)
            for pn in self.prescribed:
                x1 = pn.at(state_in.time + dt)
                v = (x1 - state_in.node_q[pn.nodes]) / dt
                u[(3 * pn.nodes[:, None] + np.arange(3)).ravel()] = v.ravel()
                targets.append((pn.nodes, x1, v))
            self._u_prescribed = u
        try:
            super().step(state_in, state_out, control, dt)
        finally:
            self._u_prescribed = None
        c = self.last_contacts
        if len(c.get("impulse", ())):
            self._closed_ids = (c["pair"] * (1 << 32) + c["vertex"])[c["impulse"] > 0.0]
        for nodes, x1, v in targets:
            state_out.node_q[nodes] = x1
            state_out.node_qd[nodes] = v
        self.update_skin_points(state_out)
        if before is not None:
            self.check_tunnelling(before, self._pair_points(state_out), dt)

    def _pair_points(self, state):
        x, bq = np.asarray(state.node_q, np.float64), np.asarray(state.body_q, np.float64)
        return [(self._coll_points(A, x, bq).copy(), self._coll_points(B, x, bq).copy()) for A, B in self.contact_pairs]

    def check_tunnelling(self, before, after, dt):
        """Raise :class:`SimulationError` if, during one step, a point of the first collidable of a
        pair moved through the second's surface from outside to outside (a step so large that contact
        detection within ``margin`` never saw it). Only points that moved more than the margin and
        started farther than the margin from the second collidable (else they were contacts) can do
        so; each is ray-cast (start -> end) against the second's surface at the end of the step."""
        from .geometry import closest_points, points_inside, segments_crossing

        for (A, B), (pa0, pb0), (pa1, pb1) in zip(self.contact_pairs, before, after):
            move = np.linalg.norm(pa1 - pa0, axis=1)
            fast = np.flatnonzero(move > max(self.margin, 1e-12))
            if not len(fast):
                continue
            # relative motion: take the second collidable's mean displacement out (a rigid shift of it)
            shift = (pb1 - pb0).mean(0)
            start = pa0[fast] + shift
            t = segments_crossing(pb1, B.faces, start, pa1[fast])
            hit = fast[t >= 0]
            if not len(hit):
                continue
            was_in = points_inside(pb0, B.faces, pa0[hit])
            now_in = points_inside(pb1, B.faces, pa1[hit])
            # a point within the margin at the start was a contact (constrained, not unseen): sliding
            # along the surface may graze it without passing through
            d0, _, _ = closest_points(pb0, B.faces, pa0[hit])
            through = hit[~was_in & ~now_in & (d0 > self.margin)]
            if len(through):
                v = float(move[through].max() / dt)
                raise SimulationError(
                    f"contact {A.name} -> {B.name}: {len(through)} point(s) of {A.name} passed through {B.name} "
                    f"within one step (up to {move[through].max():.3g} m in dt = {dt:g} s; contact margin "
                    f"{self.margin:g} m): use dt <= {self.margin / v if self.margin > 0 else 0:.2g} s or a larger margin")

    def update_skin_points(self, state):
        """Set ``state.skin_points`` {name: (V, 3) m} from the state's masters (done after every step;
        call it for an initial state)."""
        state.skin_points = {n: s.positions(state.node_q, state.body_q) for n, s in self.skins.items()}
        return state


def _skew(a):
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _axial_tension(s_, pa, pb, activation):
    """Tension T (N) and dT/dl of a skin spring or muscle, by the dynamics' own axial-force kernels."""
    import warp as wp

    from .kernels import rigid as kr

    f64 = lambda v: wp.array([float(v)], dtype=wp.float64, device="cpu")  # noqa: E731
    xa = wp.array(np.asarray(pa, np.float64).reshape(1, 3), dtype=wp.vec3d, device="cpu")
    xb = wp.array(np.asarray(pb, np.float64).reshape(1, 3), dtype=wp.vec3d, device="cpu")
    T, dT, c = (wp.zeros(1, dtype=wp.float64, device="cpu") for _ in range(3))
    if s_.kind == "spring":
        wp.launch(kr.spring_tension, 1, inputs=[xa, xb, f64(s_.stiffness), f64(s_.rest_length), f64(s_.damping)],
                  outputs=[T, dT, c], device="cpu")
    else:
        law = wp.array([0], dtype=wp.int32, device="cpu")
        wp.launch(kr.hill_muscle_tension, 1, inputs=[xa, xb, f64(s_.max_force), f64(s_.optimal_length), f64(s_.damping),
                                                     f64(activation), law], outputs=[T, dT, c], device="cpu")
    return float(T.numpy()[0]), float(dT.numpy()[0])


