"""Tracking targets for :class:`~warpskin.dynamics.tracking.TrackingController`: a point of the model
(an FEM node, a point embedded in an FEM element — a marker —, a point on a rigid body, or a skin
vertex) and the trajectory it should follow.

Each target gives, at a configuration, its world position p (3,) m and its velocity Jacobian J
(3, ndof) (sparse): the point's velocity is J u for the model's generalised velocity u. For a skin
vertex J is the rows of the skin's G (:meth:`warpskin.coupling.ModelSkin.jacobian`), so a target on
the airway wall moves whatever masters (FEM nodes, bodies) the vertex is skinned to.

Trajectories: :class:`Trajectory` (knot times (k,) s, positions (k, 3) m, linear between knots and
held outside them, like an ArtiSynth ``Linear`` numeric probe), from NumPy arrays or from an
ArtiSynth numeric-probe file (:func:`read_target_probe`, the format of ``probes/invTargetPos``).
"""

from __future__ import annotations

import abc

import os
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from ..errors import InputError


@dataclass
class Trajectory:
    """Knot ``times`` (k,) s, strictly increasing, and ``positions`` (k, 3) m (or (k, d) values of a
    d-dimensional target, e.g. (k, 1) areas m² of an :class:`~warpskin.dynamics.area_targets.AreaTarget`);
    linear in between, held at the first/last knot outside [times[0], times[-1]]."""

    times: np.ndarray
    positions: np.ndarray

    def __post_init__(self):
        t = np.atleast_1d(np.asarray(self.times, dtype=np.float64))
        p = np.asarray(self.positions, dtype=np.float64)
        if p.ndim == 1 and p.shape == (3,) and t.size == 1:
            p = p[None]
        if t.ndim != 1 or p.ndim != 2 or p.shape[0] != len(t) or p.shape[1] < 1:
            raise InputError(f"trajectory: times must be (k,) and positions (k, 3); got {t.shape} and {p.shape}")
        if len(t) == 0:
            raise InputError("trajectory: needs at least one knot")
        if not (np.isfinite(t).all() and np.isfinite(p).all()):
            raise InputError("trajectory: times and positions must be finite")
        if (np.diff(t) <= 0).any():
            raise InputError(f"trajectory: knot times must increase (knot {int(np.argmax(np.diff(t) <= 0)) + 1})")
        self.times, self.positions = t, p

    @property
    def dim(self) -> int:
        """Values per knot (3 for a point)."""
        return int(self.positions.shape[1])

    def at(self, t: float) -> np.ndarray:
        """Position (3,) m (or value (d,)) at time t (s)."""
        return np.array([np.interp(float(t), self.times, self.positions[:, i]) for i in range(self.dim)])


def as_trajectory(traj) -> Trajectory:
    """A :class:`Trajectory` from itself, from ``(times, positions)``, or from one fixed point (3,)."""
    if isinstance(traj, Trajectory):
        return traj
    if isinstance(traj, tuple) and len(traj) == 2:
        return Trajectory(*traj)
    p = np.asarray(traj, dtype=np.float64)
    if p.shape == (3,):
        return Trajectory(np.zeros(1), p[None])
    raise InputError(f"trajectory: expected a Trajectory, (times, positions) or a fixed point (3,), got shape {p.shape}")


class Target(abc.ABC):
    """A tracked point and its trajectory (``weight`` ≥ 0, dimensionless; ``name`` for reports).

    ``dim``: the rows the target adds to the tracking problem (3 for a point; 1 for an area); its
    ``position`` is (dim,) and its ``jacobian`` (dim, ndof)."""

    kind = ""
    dim = 3

    def __init__(self, trajectory, weight: float = 1.0, name: str = ""):
        self.trajectory = as_trajectory(trajectory)
        w = float(weight)
        if not (np.isfinite(w) and w >= 0):
            raise InputError(f"target {name or self.kind!r}: weight must be a finite number >= 0, got {weight}")
        self.weight = w
        self.name = name
        if self.trajectory.dim != self.dim:
            raise InputError(f"target {name or self.kind!r}: its trajectory has {self.trajectory.dim} values per knot; "
                             f"a {self.kind or 'point'} target needs {self.dim}")

    def row_weights(self) -> np.ndarray:
        """The weight of each of the target's rows (dim,)."""
        return np.full(self.dim, self.weight)

    @abc.abstractmethod
    def position(self, x, body_q, skin_points=None) -> np.ndarray:
        """World position (3,) m of the tracked point in configuration (x, body_q)."""

    @abc.abstractmethod
    def jacobian(self, x, body_q, ndof: int):
        """Velocity Jacobian (3, ndof) of the tracked point."""

    def check(self, model, skins=None):
        """Raise InputError if the target refers to something the model (or the solver's skins) lacks."""


def _rows(nodes, weights, ndof):
    nodes = np.asarray(nodes, dtype=np.int64)
    w = np.asarray(weights, dtype=np.float64)
    rows = np.tile(np.arange(3), len(nodes))
    cols = (3 * nodes[:, None] + np.arange(3)).ravel()
    return sp.csr_matrix((np.repeat(w, 3), (rows, cols)), shape=(3, ndof))


class NodeTarget(Target):
    """FEM node ``node`` (model node index)."""

    kind = "node"

    def __init__(self, node: int, trajectory, weight=1.0, name=""):
        super().__init__(trajectory, weight, name or f"node {int(node)}")
        self.node = int(node)

    def check(self, model, skins=None):
        if not 0 <= self.node < model.node_count:
            raise InputError(f"target {self.name!r}: unknown node {self.node} (the model has {model.node_count} nodes)")

    def position(self, x, body_q, skin_points=None):
        return np.asarray(x[self.node], dtype=np.float64)

    def jacobian(self, x, body_q, ndof):
        return _rows([self.node], [1.0], ndof)


class MarkerTarget(Target):
    """A point embedded in an FEM element: position Σ_a N_a x_a over the element's ``nodes`` with
    shape-function weights ``weights`` (fixed natural coordinates). Make one with :func:`marker_target`."""

    kind = "marker"

    def __init__(self, nodes, weights, trajectory, weight=1.0, name=""):
        super().__init__(trajectory, weight, name or "marker")
        self.nodes = np.asarray(nodes, dtype=np.int64)
        self.weights = np.asarray(weights, dtype=np.float64)
        if self.nodes.shape != self.weights.shape or self.nodes.ndim != 1:
            raise InputError(f"target {self.name!r}: nodes and weights must have the same shape (n,)")

    def check(self, model, skins=None):
        bad = self.nodes[(self.nodes < 0) | (self.nodes >= model.node_count)]
        if len(bad):
            raise InputError(f"target {self.name!r}: unknown node {int(bad[0])} (the model has {model.node_count} nodes)")

    def position(self, x, body_q, skin_points=None):
        return self.weights @ np.asarray(x, dtype=np.float64)[self.nodes]

    def jacobian(self, x, body_q, ndof):
        return _rows(self.nodes, self.weights, ndof)


class BodyPointTarget(Target):
    """A point fixed in rigid body ``body`` at ``local`` (3,) m in the body frame (COM origin)."""

    kind = "body"

    def __init__(self, body: int, local, trajectory, weight=1.0, name=""):
        super().__init__(trajectory, weight, name or f"body {int(body)} point")
        self.body = int(body)
        self.local = np.asarray(local, dtype=np.float64).reshape(3)

    def check(self, model, skins=None):
        if not 0 <= self.body < model.body_count:
            raise InputError(f"target {self.name!r}: unknown body {self.body} (the model has {model.body_count} bodies)")

    def _r(self, body_q):
        from .rigid import quat_to_matrix

        return quat_to_matrix(body_q[self.body, 3:]) @ self.local

    def position(self, x, body_q, skin_points=None):
        return body_q[self.body, :3] + self._r(body_q)

    def jacobian(self, x, body_q, ndof):
        from .rigid import skew

        n3 = ndof - 6 * len(body_q)
        blk = np.hstack([np.eye(3), -skew(self._r(body_q))])
        cols = n3 + 6 * self.body + np.arange(6)
        return sp.csr_matrix((blk.ravel(), (np.repeat(np.arange(3), 6), np.tile(cols, 3))), shape=(3, ndof))


class SkinVertexTarget(Target):
    """Vertex ``vertex`` of the :class:`~warpskin.coupling.ModelSkin` named ``skin`` (a skin of the
    solver): its velocity is G_v u, through every master it is skinned to."""

    kind = "skin"

    def __init__(self, skin, vertex: int, trajectory, weight=1.0, name=""):
        self.skin_name = skin if isinstance(skin, str) else skin.name
        super().__init__(trajectory, weight, name or f"{self.skin_name} vertex {int(vertex)}")
        self.vertex = int(vertex)
        self.skin = None if isinstance(skin, str) else skin

    def check(self, model, skins=None):
        skins = skins or {}
        if self.skin is None:
            if self.skin_name not in skins:
                raise InputError(f"target {self.name!r}: the solver has no skin named {self.skin_name!r} "
                                 f"(skins: {', '.join(skins) or 'none'})")
            self.skin = skins[self.skin_name]
        nv = len(self.skin.mesh.points)
        if not 0 <= self.vertex < nv:
            raise InputError(f"target {self.name!r}: unknown vertex {self.vertex} (skin {self.skin_name!r} has {nv})")

    def position(self, x, body_q, skin_points=None):
        if skin_points is not None and self.skin_name in skin_points:
            return np.asarray(skin_points[self.skin_name][self.vertex], dtype=np.float64)
        return self.skin.positions(x, body_q)[self.vertex]

    def jacobian(self, x, body_q, ndof):
        return self.skin.jacobian(x, body_q, ndof, vertices=[self.vertex])


def marker_target(model, fem, point, trajectory, weight=1.0, name="") -> MarkerTarget:
    """A :class:`MarkerTarget` at the world ``point`` (3,) m of the rest configuration, embedded in the
    element of FEM handle ``fem`` that contains it (InputError if none does)."""
    from ..skinning.embedding import embed_points

    x = np.asarray(point, dtype=np.float64).reshape(3)
    es = next((e for e in model.element_sets if e.kind == fem.kind), None)
    if es is None:
        raise InputError(f"marker target: FEM {fem.name!r} has no elements in the model")
    el = es.elements_np[fem.element_offset: fem.element_offset + fem.element_count].astype(np.int64)
    # the containing element by the embedding's point-in-element search (never only the nearest centroids)
    ee, NN, dist = embed_points(x[None], model.node_rest, el)
    e, N = int(ee[0]), NN[0]
    if dist[0] > 1e-8:
        raise InputError(f"marker target {name or ''}: point {x.tolist()} m lies outside FEM {fem.name!r} "
                         f"(nearest element {int(e)}, {dist[0]:.3g} m away)")
    return MarkerTarget(el[e], N, trajectory, weight, name or f"marker in element {int(e)}")


# --- probe files ----------------------------------------------------------------------------------

def read_target_probe(path, count: int | None = None, *, unit_scale: float = 1.0e-3) -> list[Trajectory]:
    """Trajectories of ``count`` points from an ArtiSynth numeric-probe file (``probes/invTargetPos``:
    line 1 ``start stop scale``, line 2 ``Linear 3n explicit``, then knots ``t x1 y1 z1 … xn yn zn``).

    Values are multiplied by the probe's scale and by ``unit_scale`` (1e-3: ArtiSynth's airway model
    works in mm). Read by :func:`warpskin.io.artisynth_airway.read_numeric_probe`, the excitation
    probes' reader; InputError naming the file and line for a wrong column count (not a multiple of
    3, or not 3·``count``), non-increasing times, non-numbers or non-finite values, or an
    interpolation other than Linear."""
    from ..io.artisynth_airway import read_numeric_probe

    path = os.fspath(path)
    probe = read_numeric_probe(path)
    size = probe.values.shape[1]
    if size % 3 or (count is not None and size != 3 * count):
        want = f"3 × {count} = {3 * count}" if count is not None else "a multiple of 3"
        raise InputError(f"{path}:2: {size} values per knot; expected {want} (x y z per target)")
    if probe.interpolation.lower() != "linear":
        raise InputError(f"{path}:2: interpolation {probe.interpolation!r} is not supported (only Linear)")
    vals = probe.values * float(probe.scale) * float(unit_scale)
    bad = ~np.isfinite(vals).all(axis=1)
    if bad.any():
        with open(path, "r", encoding="latin-1") as f:
            lines = [i for i, s in enumerate(f.read().splitlines(), 1) if s.strip()][2:]
        raise InputError(f"{path}:{lines[int(np.argmax(bad))]}: non-finite value")
    return [Trajectory(probe.times.copy(), vals[:, 3 * i: 3 * i + 3]) for i in range(size // 3)]


def write_probe(path, times, values, *, scale: float = 1.0, start=None, stop=None) -> str:
    """Write an ArtiSynth numeric-probe text file (``Linear`` knots ``t v1 … vn``), atomically.
    ``values`` (k, n) are written divided by ``scale`` (the header's scale); returns the path."""
    from ..io.atomic import atomic_path

    t = np.asarray(times, dtype=np.float64)
    v = np.atleast_2d(np.asarray(values, dtype=np.float64))
    if v.shape[0] != len(t):
        raise InputError(f"write_probe: {len(t)} times for {v.shape[0]} rows")
    start = float(t[0]) if start is None and len(t) else float(start or 0.0)
    stop = float(t[-1]) if stop is None and len(t) else float(stop or 0.0)
    lines = [f"{start!r} {stop!r} {float(scale)!r}", f"Linear {v.shape[1]} explicit"]
    lines += [" ".join([repr(float(ti))] + [repr(float(x)) for x in row / scale]) for ti, row in zip(t, v)]
    with atomic_path(path) as tmp:
        with open(tmp, "w") as f:
            f.write("\n".join(lines) + "\n")
    return os.fspath(path)


def write_csv(path, times, values, names) -> str:
    """Write ``time,<names…>`` and one row per time, atomically; returns the path."""
    from ..io.atomic import atomic_path

    v = np.atleast_2d(np.asarray(values, dtype=np.float64))
    if v.shape != (len(times), len(names)):
        raise InputError(f"write_csv: values {v.shape} do not match {len(times)} times × {len(names)} names")
    with atomic_path(path) as tmp:
        with open(tmp, "w") as f:
            f.write(",".join(["time"] + [str(n) for n in names]) + "\n")
            for ti, row in zip(times, v):
                f.write(",".join([repr(float(ti))] + [repr(float(x)) for x in row]) + "\n")
    return os.fspath(path)
