"""Area targets for :class:`~warpskin.dynamics.tracking.TrackingController`: the cross-section area of a
skinned airway on one of its cut planes, driven towards a target area.

A skin's section areas are functions of its vertices, and the vertices of its masters (FEM nodes,
bodies) through the skin Jacobian G, so the area of plane k moves at

    dA_k/dt = (∂A_k/∂x_skin) G u            (m²/s; u the model's generalised velocity)

and the controller's H row of an area target is (∂A_k/∂x_skin) G P (solve(Pᵀ h F_j) − solve(0)): the
same bounded least squares as point targets, through the same step. ∂A_k/∂x_skin is the analytic
derivative of the cut polygon's area (:mod:`warpskin.acoustics.area_jacobian`), checked against
finite differences in ``tests/test_area_targets.py``.

**Units and weights.** An area target has one row, in m² (its value) and m²/s (its velocity); its
``weight`` multiplies that row. With the controller's ``normalize`` (H and v̄ divided by ‖H‖_F) the
overall scale cancels when every target is an area target, so only the ratios of the weights matter.
Mixed with point targets (rows in m/s) an area row's weight converts m²/s to m/s: a weight w (m⁻¹)
makes an area rate error of 1 cm²/s count like a point velocity error of w · 10⁻⁴ m/s. The ``vowels``
scene weights plane k by A_ref / A*_k (relative area errors; see docs/vowels.md).

:class:`SkinSections` holds the planes and an :class:`~warpskin.acoustics.areas.AreaFunctionTracker` of
its own (with ``follow``, each plane's region is the lumen of the previous evaluation) and caches the
areas and the (P, ndof) Jacobian of the last configuration, so P targets on one skin cut it once per
configuration.
"""

from __future__ import annotations

import hashlib

import numpy as np
import scipy.sparse as sp

from ..errors import InputError
from .targets import Target, Trajectory


class SkinSections:
    """Cross-section areas (P,) m² of the :class:`~warpskin.coupling.ModelSkin` ``skin`` on the planes of
    ``centreline`` (K, 3) m (``n_planes`` at equal arc length, as :class:`~warpskin.acoustics.SkinVoice`),
    and their Jacobian (P, ndof) in the model's generalised velocities. ``area_options`` go to the
    :class:`~warpskin.acoustics.areas.AreaFunctionTracker` (``rectangle`` and ``recentre`` are refused:
    the derivative needs fixed planes and contour points on mesh edges)."""

    def __init__(self, skin, centreline, n_planes: int = 20, **area_options):
        from ..acoustics.areas import AreaFunctionTracker

        if area_options.get("rectangle") is not None:
            raise InputError("skin sections: rectangle is not supported (clipped contours have no area Jacobian)")
        if area_options.get("recentre"):
            raise InputError("skin sections: recentre is not supported (the area Jacobian needs fixed planes)")
        self.skin = skin
        self.name = skin.name
        mesh = skin.mesh
        self.tracker = AreaFunctionTracker(mesh.faces, len(mesh.points), centreline, n_planes, **area_options)
        self.planes = self.tracker.planes
        self._key = None
        self._areas = None
        self._D = None
        self._J = {}

    def __len__(self):
        return len(self.planes)

    @staticmethod
    def _hash(*arrays) -> bytes:
        h = hashlib.blake2b(digest_size=16)
        for a in arrays:
            h.update(np.ascontiguousarray(a, dtype=np.float64).tobytes())
        return h.digest()

    def _update(self, points, key=None):
        key = self._hash(points) if key is None else key
        if key != self._key:
            from ..acoustics.area_jacobian import section_area_gradients

            pts = np.asarray(points, dtype=np.float64)
            af = self.tracker.update(pts)
            self._areas, self._D = section_area_gradients(pts, self.tracker, af)
            self._key, self._J = key, {}
        return key

    def _at(self, x, body_q):
        """Update at configuration (x, body_q) (cached by the configuration: the skin's points are
        computed by the skin itself, so the areas and the Jacobian of one configuration agree)."""
        key = self._hash(x, body_q)
        if key != self._key:
            self._update(self.skin.positions(x, body_q), key)
        return key

    def areas(self, x, body_q) -> np.ndarray:
        """Areas (P,) m² at configuration (x (N, 3) m, body_q (B, 7))."""
        self._at(x, body_q)
        return self._areas.copy()

    def gradient(self, points) -> sp.csr_matrix:
        """dA/dx_skin (P, 3V) of the skin at ``points`` (V, 3) m."""
        self._update(points)
        return self._D

    def jacobian(self, x, body_q, ndof: int) -> sp.csr_matrix:
        """dA/dt per generalised velocity: (∂A/∂x_skin) G, sparse (P, ndof) (m² per unit of u)."""
        key = self._at(x, body_q)
        if ndof not in self._J:
            used = np.unique(self._D.indices // 3)
            if len(used):
                G = self.skin.jacobian(x, body_q, ndof, vertices=used)
                cols = (3 * used[:, None] + np.arange(3)).ravel()
                self._J[ndof] = sp.csr_matrix(self._D[:, cols] @ G)
            else:
                self._J[ndof] = sp.csr_matrix((len(self.planes), ndof))
        assert key == self._key
        return self._J[ndof]


class AreaTarget(Target):
    """The area (m²) of plane ``plane`` of ``sections`` (:class:`SkinSections`) following ``trajectory``:
    a :class:`~warpskin.dynamics.targets.Trajectory` of (k, 1) areas, or ``(times (k,), areas (k,))``, or one
    area. One row (m², m²/s); ``weight`` as the module docstring says.

    ``log=True`` tracks ln(A / 1 m²) instead: the row is (1/A) dA/dt (1/s, dimensionless value), so every
    plane's error counts relative to its area (a formant's shift is a sum of the planes' relative area
    changes weighted by its sensitivity function: δF/F = Σ S_k δA_k/A_k, Fant 1960), the knots are
    interpolated geometrically, and the reported error |ln A − ln A*| is dimensionless."""

    kind = "area"
    dim = 1

    def __init__(self, sections: SkinSections, plane: int, trajectory, weight: float = 1.0, name: str = "",
                 log: bool = False):
        if not isinstance(sections, SkinSections):
            raise InputError(f"area target: sections must be SkinSections, got {type(sections).__name__}")
        self.sections = sections
        self.skin_name = sections.name
        p = int(plane)
        if not 0 <= p < len(sections):
            raise InputError(f"area target: unknown plane {plane} (the sections have {len(sections)} planes)")
        self.plane = p
        if isinstance(trajectory, tuple) and len(trajectory) == 2:
            t, a = (np.asarray(v, dtype=np.float64) for v in trajectory)
            trajectory = Trajectory(t, a.reshape(-1, 1))
        elif not isinstance(trajectory, Trajectory):
            trajectory = Trajectory(np.zeros(1), np.asarray(trajectory, dtype=np.float64).reshape(1, 1))
        vals = trajectory.positions
        if (vals <= 0).any():
            k = int(np.argmax(vals.reshape(-1) <= 0))
            raise InputError(f"area target {name or p}: knot {k} has area {vals.reshape(-1)[k]:.3g} m² (must be > 0)")
        self.log = bool(log)
        if self.log:
            trajectory = Trajectory(trajectory.times, np.log(vals))
        super().__init__(trajectory, weight, name or f"{self.skin_name} plane {p} {'log-' if self.log else ''}area")

    def target_area(self, t: float) -> float:
        """The target area (m²) at time t (s)."""
        v = float(self.trajectory.at(t)[0])
        return float(np.exp(v)) if self.log else v

    def check(self, model, skins=None):
        skins = skins or {}
        if skins and self.skin_name in skins and skins[self.skin_name] is not self.sections.skin:
            raise InputError(f"area target {self.name!r}: its sections are on another skin than the solver's "
                             f"{self.skin_name!r}")
        if skins and self.skin_name not in skins:
            raise InputError(f"area target {self.name!r}: the solver has no skin named {self.skin_name!r} "
                             f"(skins: {', '.join(skins) or 'none'})")

    def position(self, x, body_q, skin_points=None):
        a = self.sections.areas(x, body_q)[self.plane: self.plane + 1]
        return np.log(a) if self.log else a

    def jacobian(self, x, body_q, ndof):
        row = self.sections.jacobian(x, body_q, ndof)[self.plane]
        if self.log:
            row = row / float(self.sections.areas(x, body_q)[self.plane])
        return row


def area_targets(sections: SkinSections, times, areas, *, weights=None, planes=None, log: bool = False) -> list[AreaTarget]:
    """One :class:`AreaTarget` per plane: ``areas`` (k, P) m² at knot ``times`` (k,) s (columns: the planes
    ``planes``, default all of the sections'), ``weights`` (P,) (default ones), ``log`` as AreaTarget."""
    planes = list(range(len(sections))) if planes is None else [int(p) for p in planes]
    A = np.asarray(areas, dtype=np.float64)
    t = np.asarray(times, dtype=np.float64)
    if A.ndim != 2 or A.shape != (len(t), len(planes)):
        raise InputError(f"area targets: areas must be (k = {len(t)}, P = {len(planes)}), got {A.shape}")
    w = np.ones(len(planes)) if weights is None else np.asarray(weights, dtype=np.float64).reshape(-1)
    if w.shape != (len(planes),):
        raise InputError(f"area targets: {w.size} weights for {len(planes)} planes")
    return [AreaTarget(sections, p, Trajectory(t, A[:, j: j + 1]), weight=float(w[j]), log=log)
            for j, p in enumerate(planes)]
