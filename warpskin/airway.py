"""The paper's upper airway as ArtiSynth's AirwaySkinDemo builds it: the masters, the skin, the weights.

:func:`build_upper_airway` takes the ArtiSynth airway data folder and returns an
:class:`UpperAirway`, used by both the ``airway`` and the ``swallow`` scenes:

* **model**: the muscle-driven FEM tongue (:func:`warpskin.dynamics.tongue.build_tongue`) and, with
  ``palate="kinematic"`` (default), the soft palate's 4433 nodes (4419 TetGen nodes + the 14 muscle
  points of the posture files) as kinematic nodes of the same model
  (:meth:`~warpskin.dynamics.model.ModelBuilder.add_kinematic_nodes`). As in AirwaySkinDemo, every
  palate node is non-dynamic, its rest is the ``sp_up_noattach.bin`` posture, and its position is
  (1 − b)·up + b·down (``sp_down_noattach.bin``) with the blend b(t) of :class:`BlendCurve` —
  by default :data:`DEMO_BLEND`, ArtiSynth's cubic interpolation through b = 1, 0, 1 at
  t = 0, 0.5, 1 s. The :class:`~warpskin.prescribed.PrescribedNodes` in ``prescribed`` give the
  solver the palate's velocities, so the skin's G columns on the palate nodes carry its motion into
  contacts.
* **frames**: the fixed rigid masters in AirwaySkinDemo's order: maxilla, jaw (at its rest pose),
  palate (``palate/badinpharyx_morphed.obj``, the posterior pharyngeal wall, when the soft palate is
  present; ``palate/badinpalate_morphed.obj`` without it, as AirwayXsectionDemo) and face.
* **skins**: the airway skin (``airway/badinairwaylips_morphed_n.obj``) or, with ``lumen=True``,
  the capped lumen container and the epiglottis body of :func:`warpskin.lumen.airway_container`,
  each a :class:`~warpskin.coupling.ModelSkin` with weights as ArtiSynth's
  ``SkinMeshBody.computeWeights``: for every master the distance to its nearest surface face (FEMs:
  the boundary of the elements, also for a vertex inside; DISPLACEMENT connections, barycentric on
  that face's 3 nodes), inverse-square over all masters (the nearest weight 1 before
  normalisation), no influence cap, computed once at rest (tongue rest file, palate up). Optional
  ``smoothing`` σ (m) diffuses the weights over the skin (:mod:`warpskin.skinning.smoothing`).

Contacts (:meth:`UpperAirway.contact_pairs`): tongue–maxilla (the open maxilla's points against the
closed tongue surface), tongue–jaw (free tongue surface nodes against the closed jaw), tongue–soft
palate both ways (palate surface vertices against the tongue, free tongue surface nodes against the
palate surface), all solved in the same implicit step by the :class:`~warpskin.coupling.CoupledSolver`.

Metres, seconds; +x posterior, +z superior (ArtiSynth's frame).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass, field

import numpy as np

from .errors import InputError

#: AirwaySkinDemo's soft-palate probe: knots (t s, b) and ArtiSynth's cubic interpolation
DEMO_BLEND_KNOTS = ((0.0, 1.0), (0.5, 0.0), (1.0, 1.0))
PALATE_MODES = ("kinematic", "off")


@dataclass
class BlendCurve:
    """A blend b(t) ∈ [0, 1] through knots (``times`` (k,) s, ``values`` (k,)), interpolated as an
    ArtiSynth numeric probe: ``"cubic"`` (maspack's NumericList cubic: Hermite on each interval
    with the tangents (v_{i+1} − v_{i−1}) / (t_{i+1} − t_{i−1}), one-sided at the ends), ``"linear"``
    or ``"step"``; held at the first / last knot outside them. ``source`` names it in messages.
    Raises InputError if a knot, or the interpolated curve (checked at 64 points per interval), lies
    outside [0, 1]."""

    times: np.ndarray
    values: np.ndarray
    interpolation: str = "cubic"
    source: str = "blend curve"

    def __post_init__(self):
        self.times = np.asarray(self.times, np.float64).reshape(-1)
        self.values = np.asarray(self.values, np.float64).reshape(-1)
        self.interpolation = self.interpolation.lower()
        if self.interpolation not in ("cubic", "linear", "step"):
            raise InputError(f"{self.source}: interpolation {self.interpolation!r} is not Cubic, Linear or Step")
        if len(self.times) != len(self.values) or len(self.times) == 0:
            raise InputError(f"{self.source}: {len(self.times)} knot times for {len(self.values)} values")
        if not (np.isfinite(self.times).all() and np.isfinite(self.values).all()):
            raise InputError(f"{self.source}: non-finite knot")
        if (np.diff(self.times) <= 0).any():
            k = int(np.nonzero(np.diff(self.times) <= 0)[0][0]) + 1
            raise InputError(f"{self.source}: knot {k} (t = {self.times[k]:.6g} s) does not follow the previous one")
        bad = np.nonzero((self.values < 0) | (self.values > 1))[0]
        if len(bad):
            k = int(bad[0])
            raise InputError(f"{self.source}: blend b = {self.values[k]:.6g} at knot {k} (t = {self.times[k]:.6g} s) "
                             "is outside [0, 1]")
        if len(self.times) > 1:
            t = np.concatenate([np.linspace(a, b, 65)[:-1] for a, b in zip(self.times[:-1], self.times[1:])])
            b = np.array([self.at(x) for x in t])
            out = np.nonzero((b < -1e-12) | (b > 1 + 1e-12))[0]
            if len(out):
                k = int(out[0])
                raise InputError(f"{self.source}: the {self.interpolation} interpolation reaches b = {b[k]:.6g} at "
                                 f"t = {t[k]:.6g} s, outside [0, 1] (use Linear interpolation or other knots)")

    def at(self, t: float) -> float:
        """b at time t (s)."""
        T, V = self.times, self.values
        t = float(t)
        if t <= T[0]:
            return float(V[0])
        if t >= T[-1]:
            return float(V[-1])
        i = int(np.searchsorted(T, t, side="right")) - 1
        if self.interpolation == "step":
            return float(V[i])
        h = T[i + 1] - T[i]
        s = (t - T[i]) / h
        if self.interpolation == "linear":
            return float(V[i] + s * (V[i + 1] - V[i]))
        v0 = (V[i + 1] - V[i - 1]) / (T[i + 1] - T[i - 1]) if i > 0 else (V[i + 1] - V[i]) / h
        v1 = (V[i + 2] - V[i]) / (T[i + 2] - T[i]) if i + 2 < len(T) else (V[i + 1] - V[i]) / h
        b1 = (2 * s - 3) * s * s
        b2 = ((s - 2) * s + 1) * s * h
        b3 = (s - 1) * s * s * h
        return float(b1 * (V[i] - V[i + 1]) + b2 * v0 + b3 * v1 + V[i])


#: the demo's blend: b = 1 (down), 0 (up), 1 at t = 0, 0.5, 1 s, cubic
DEMO_BLEND = BlendCurve([k[0] for k in DEMO_BLEND_KNOTS], [k[1] for k in DEMO_BLEND_KNOTS], "cubic",
                        "AirwaySkinDemo soft-palate probe")


def read_blend_curve(path) -> BlendCurve:
    """A soft-palate blend from an ArtiSynth numeric-probe file (data README 5.7): line 1
    ``start stop scale``, line 2 ``Cubic|Linear|Step 1 explicit``, then ``t b`` rows; knot times
    are relative to ``start`` (world time start + t), values × scale. InputError names the file."""
    from .io.artisynth_airway import read_numeric_probe

    path = os.fspath(path)
    p = read_numeric_probe(path)
    if p.values.shape[1] != 1:
        raise InputError(f"{path}:2: a blend probe has 1 value per knot, this one {p.values.shape[1]}")
    return BlendCurve(p.start + p.times, p.values[:, 0] * p.scale, p.interpolation, path)


@dataclass
class UpperAirway:
    """What :func:`build_upper_airway` returns (see the module docstring).

    model, tongue: the dynamics model and the :class:`~warpskin.dynamics.tongue.TongueModel`.
    palate: the :class:`~warpskin.io.artisynth_airway.SoftPalate` (None with ``palate="off"``);
    palate_nodes: its (4433,) global model node ids; palate_faces: its surface triangles (global ids).
    blend: the :class:`BlendCurve`. frames: {name: RigidMesh} of the fixed rigid masters, in order.
    masters: every master's name in AirwaySkinDemo's order. skin_mesh: the airway skin TriMesh.
    lumen: the :class:`~warpskin.lumen.AirwayContainer` (``lumen=True``) or None. skins:
    {name: ModelSkin}. prescribed: the PrescribedNodes for the solver. smoothing: σ (m) used.
    """

    model: object
    tongue: object
    palate: object
    palate_nodes: np.ndarray
    palate_faces: np.ndarray
    blend: BlendCurve | None
    frames: dict
    masters: list
    skin_mesh: object
    lumen: object
    skins: dict
    prescribed: list
    smoothing: float = 0.0
    tongue_faces: np.ndarray = field(default_factory=lambda: np.zeros((0, 3), np.int32))

    def palate_positions(self, t: float) -> np.ndarray:
        """(4433, 3) m soft-palate node positions at time t (s)."""
        return self.palate.blend(self.blend.at(t))

    def state(self, start: str = "rest"):
        """The model's initial state: the palate at its t = 0 blend (the demo's probe starts at b = 1,
        down, while the rest is up), the skins' points filled in. ``start``: "rest" (every tongue node at
        the rest posture) or "artisynth" (ArtiSynth's t = 0: the jaw- and hyoid-attached tongue nodes where
        its attachments put them, 0.74 / ≤ 0.24 mm off rest; :func:`~warpskin.dynamics.tongue.artisynth_initial_positions`)."""
        from .errors import InputError

        if start not in ("rest", "artisynth"):
            raise InputError(f"UpperAirway.state: start must be 'rest' or 'artisynth', got {start!r}")
        st = self.model.state()
        if start == "artisynth":
            from .dynamics.tongue import artisynth_initial_positions

            if self.tongue.jaw_on_body:
                raise InputError("UpperAirway.state: start='artisynth' needs the fixed-jaw tongue (jaw_body=None)")
            n = len(self.tongue.tongue.rest_points)
            st.node_q[:n] = artisynth_initial_positions(self.tongue.tongue)
        if self.palate is not None:
            st.node_q[self.palate_nodes] = self.palate_positions(0.0)
        st.skin_points = {n: s.positions(st.node_q, st.body_q) for n, s in self.skins.items()}
        return st

    def tongue_free_surface_nodes(self) -> np.ndarray:
        """Tongue surface nodes that are not fixed (jaw, hyoid or styloid attachment)."""
        surf = np.unique(self.tongue_faces)
        fixed = set(int(n) for n in self.tongue.fixed_nodes)
        return np.array([n for n in surf if int(n) not in fixed], np.int64)

    def contact_pairs(self, contacts=("maxilla", "jaw", "softpalate"), *, spacing: float = 2.0e-3):
        """Collidable pairs for :class:`~warpskin.coupling.CoupledSolver` (see the module docstring);
        ``spacing`` (m): the maxilla's face samples. ``contacts``: any of maxilla, jaw, softpalate."""
        from .coupling import Collidable, fem_collidable, world_collidable

        unknown = [c for c in contacts if c not in ("maxilla", "jaw", "softpalate")]
        if unknown:
            raise InputError(f"upper airway: unknown contact {unknown[0]!r} (known: maxilla, jaw, softpalate)")
        tongue = fem_collidable(self.model, self.model.fems[0], name="tongue")
        free = self.tongue_free_surface_nodes()
        tongue_pts = Collidable("tongue nodes", "fem", np.zeros((0, 3), np.int32), nodes=free)
        pairs = []
        if "maxilla" in contacts:
            pairs.append((world_collidable(self.frames["maxilla"].mesh, "maxilla", spacing=spacing), tongue))
        if "jaw" in contacts:
            pairs.append((tongue_pts, world_collidable(self.frames["jaw"].mesh, "jaw")))
        if "softpalate" in contacts and self.palate is not None:
            nodes, inv = np.unique(self.palate_faces, return_inverse=True)
            sp_surf = Collidable("softpalate", "fem", inv.reshape(-1, 3).astype(np.int32), nodes=nodes)
            pairs.append((Collidable("softpalate nodes", "fem", np.zeros((0, 3), np.int32), nodes=nodes), tongue))
            pairs.append((tongue_pts, sp_surf))
        return pairs


def airway_weights(points, faces, fem_masters, frame_meshes, *, num_points: int, smoothing: float = 0.0,
                   max_influences=None):
    """ArtiSynth's ``computeWeights`` for skin ``points`` (V, 3) m: distances to each master's nearest
    surface face (FEMs: DISPLACEMENT connections, also inside), inverse-square over all masters,
    optionally diffused over the skin (σ = ``smoothing`` m, needs ``faces``). Checks the partition
    of unity (InputError naming the first vertex off by > 1e-6)."""
    from .skinning import compute_skin_weights
    from .skinning.weights import point_weight_sums

    w = compute_skin_weights(points, frame_meshes=frame_meshes, fems=fem_masters, num_points=num_points,
                             method="inverse-square", max_influences=max_influences, connection="displacement",
                             inside="surface", smoothing=smoothing, faces=faces)
    total = w.frame_weight_matrix().sum(1) + point_weight_sums(w) + w.base_weight
    bad = np.nonzero(np.abs(total - 1.0) > 1e-6)[0]
    if len(bad):
        raise InputError(f"airway weights: vertex {int(bad[0])} has weights summing to {total[bad[0]]:.9g}, not 1")
    return w


def build_upper_airway(data, *, palate: str = "kinematic", palate_curve=None, lumen: bool = False,
                       epiglottis: bool = True, ring_spacing: float = 2.0e-3, smoothing: float = 0.0,
                       max_influences=None, gravity=(0.0, 0.0, -9.81), scalar: str = "float64",
                       incompressibility: str = "auto") -> UpperAirway:
    """The upper airway of AirwaySkinDemo from the data folder ``data`` (see the module docstring).

    Args:
        palate: ``"kinematic"`` (the soft palate blended between its postures) or ``"off"`` (no soft
            palate, AirwayXsectionDemo's masters).
        palate_curve: a :class:`BlendCurve`, a path to an ArtiSynth numeric probe (one value), or
            None for :data:`DEMO_BLEND`.
        lumen: skin the capped lumen container (and, with ``epiglottis``, the epiglottis body)
            instead of the raw skin mesh; ``ring_spacing`` (m) for its caps.
        smoothing: σ (m) of the weight diffusion over the skin (0: ArtiSynth's weights as they are).
        max_influences: cap on masters per vertex (None: all, as ArtiSynth).
        incompressibility: the tongue's hard volume constraints (ArtiSynth's ``"auto"``) or ``"off"``
            (the penalty bulk term only), passed to :func:`~warpskin.dynamics.tongue.build_tongue`.
    """
    from .coupling import ModelSkin
    from .dynamics.tongue import build_tongue
    from .io.artisynth_airway import load_airway_skin, load_rigid_meshes, load_soft_palate
    from .prescribed import PrescribedNodes
    from .skinning import FemMaster
    from .skinning.distance_weights import fem_surface

    if palate not in PALATE_MODES:
        raise InputError(f"palate must be one of {', '.join(PALATE_MODES)} (got {palate!r})")
    if not (math.isfinite(smoothing) and smoothing >= 0):
        raise InputError(f"smoothing must be a length >= 0 in m (got {smoothing})")
    blend = None
    sp = None
    if palate == "kinematic":
        if palate_curve is None:
            blend = DEMO_BLEND
        elif isinstance(palate_curve, BlendCurve):
            blend = palate_curve
        else:
            blend = read_blend_curve(palate_curve)
        sp = load_soft_palate(data)
    handles = {}

    def add_palate(builder):
        handles["palate"] = builder.add_kinematic_nodes(sp.up, name="softpalate")

    tm = build_tongue(data, scalar=scalar, gravity=gravity, extend=add_palate if sp is not None else None,
                      incompressibility=incompressibility)
    model = tm.model
    names = ["maxilla", "jaw", "pharynx" if sp is not None else "palate", "face"]
    rigid = load_rigid_meshes(data, names)
    frames = {("palate" if n == "pharynx" else n): rigid[n] for n in names}
    tongue_fem = FemMaster(model.node_rest[: len(tm.tongue.rest_points)], tm.tongue.hexes, 0, "tongue")
    fem_masters = [tongue_fem]
    palate_nodes = np.zeros(0, np.int64)
    palate_faces = np.zeros((0, 3), np.int32)
    if sp is not None:
        h = handles["palate"]
        palate_nodes = h.nodes()
        fem_masters.append(FemMaster(sp.up, sp.mesh.cells["tetra"], h.node_offset, "softpalate"))
        palate_faces = (fem_surface(sp.mesh.cells["tetra"]) + h.node_offset).astype(np.int32)
    masters = ["tongue"] + (["softpalate"] if sp is not None else []) + list(frames)
    skin_mesh = load_airway_skin(data)
    box = None
    targets = [("airway", skin_mesh)]
    if lumen:
        from .lumen import airway_container

        box = airway_container(skin_mesh, ring_spacing=ring_spacing)
        targets = [("lumen", box.container)]
        if epiglottis and box.epiglottis is not None:
            targets.append(("epiglottis", box.epiglottis))
    identity = np.array([0, 0, 0, 0, 0, 0, 1.0])
    frame_meshes = [r.mesh for r in frames.values()]
    skins = {}
    for name, mesh in targets:
        w = airway_weights(mesh.points, mesh.faces, fem_masters, frame_meshes, num_points=model.node_count,
                           smoothing=smoothing, max_influences=max_influences)
        skins[name] = ModelSkin(model, mesh, static_frames=[(identity, m) for m in frame_meshes], weights=w, name=name)
    prescribed = []
    if sp is not None:
        prescribed.append(PrescribedNodes(palate_nodes, lambda t: sp.blend(blend.at(t)), name="softpalate"))
    return UpperAirway(model, tm, sp, palate_nodes, palate_faces, blend, frames, masters, skin_mesh, box, skins,
                       prescribed, float(smoothing), fem_surface(tm.tongue.hexes))


def mesh_edges(faces) -> np.ndarray:
    """(E, 2) undirected edges (sorted pairs) of triangles (M, 3)."""
    f = np.asarray(faces, np.int64)
    e = np.sort(np.concatenate([f[:, [0, 1]], f[:, [1, 2]], f[:, [2, 0]]]), axis=1)
    return np.unique(e, axis=0)


def self_crossings(points, faces, *, device=None, per_edge: bool = False):
    """Edge–triangle self-crossings of a triangle mesh at ``points`` (V, 3) m: the number of (edge,
    triangle) pairs of the mesh where the edge passes through the triangle and shares no vertex with
    it (a Warp BVH query per edge, float32). A mesh that does not fold through itself has none. With
    ``per_edge``, also returns the edges (E, 2) and each one's count (E,)."""
    from .device import init_warp, resolve_device
    from .geometry import warp_mesh
    from .kernels.crossings import edge_triangle_crossings

    wp = init_warp()
    dev = resolve_device(device)
    P = np.asarray(points, np.float64).reshape(-1, 3)
    F = np.asarray(faces, np.int32).reshape(-1, 3)
    E = mesh_edges(F)
    mesh = warp_mesh(P, F, dev)
    cnt = wp.zeros(len(E), dtype=wp.int32, device=dev)
    wp.launch(edge_triangle_crossings, len(E),
              inputs=[mesh.id, wp.array(P.astype(np.float32), dtype=wp.vec3, device=dev),
                      wp.array(F, dtype=wp.int32, device=dev), wp.array(E.astype(np.int32), dtype=wp.int32, device=dev)],
              outputs=[cnt], device=dev)
    c = cnt.numpy()
    return (int(c.sum()), E, c) if per_edge else int(c.sum())



#: the region "under the palate" of issue 14's crossing goal: edge midpoints at x 65–110 mm, z > 100 mm
UNDER_PALATE_X = (0.065, 0.110)
UNDER_PALATE_Z = 0.100


def skin_crossings(points, faces, *, device=None) -> tuple[int, int]:
    """(whole, under the palate): the :func:`self_crossings` of the mesh (points (V, 3) m, faces (M, 3))
    and those of its edges whose midpoints lie under the hard palate (:data:`UNDER_PALATE_X`,
    :data:`UNDER_PALATE_Z`)."""
    n, E, c = self_crossings(points, faces, device=device, per_edge=True)
    P = np.asarray(points, np.float64)
    mid = 0.5 * (P[E[:, 0]] + P[E[:, 1]])
    under = (mid[:, 0] > UNDER_PALATE_X[0]) & (mid[:, 0] < UNDER_PALATE_X[1]) & (mid[:, 2] > UNDER_PALATE_Z)
    return int(n), int(c[under].sum())


def velopharyngeal_gap(upper: UpperAirway, node_q) -> float:
    """Smallest distance (m) from the soft palate's surface nodes (at ``node_q``) to the posterior
    pharyngeal wall (the "palate" master, ``badinpharyx_morphed``): 0 when the velum closes the
    nasopharynx. The skin has no nasal passage (it closes behind the uvula) and the wall's section
    is an open sheet, so the port is measured as this gap, not as a cut-plane area."""
    from .geometry import closest_points

    if upper.palate is None:
        raise InputError("velopharyngeal_gap: the upper airway has no soft palate")
    wall = upper.frames["palate"].mesh
    d, _, _ = closest_points(wall.points, wall.faces, node_q[np.unique(upper.palate_faces)])
    return float(d.min())
