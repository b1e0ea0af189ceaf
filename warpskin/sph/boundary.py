"""Triangle-mesh boundaries of the liquid: rigid or deforming meshes that move every step.

A :class:`MeshBoundary` carries (i) boundary particles sampled on the mesh and bound to its faces by
barycentric coordinates (Akinci et al. 2012), so they move and deform with it, and (ii) a ``wp.Mesh``
(refit every sub-step) for the position-level guard and the leak count."""

from __future__ import annotations

import numpy as np

from ..errors import InputError
from ..io.trimesh import TriMesh
from .seeding import sample_surface


class MeshBoundary:
    """A wall of the liquid.

    mesh: the wall's TriMesh at the start (m), outward-oriented if closed.
    spacing: boundary particle spacing (m) (≈ 0.5–1 fluid dx).
    container: True if the liquid is inside the mesh, False for an obstacle it stays out of. The
    mesh must be closed for the inside checks, the guard and the leak counter; an open wall (e.g.
    channel plates) needs ``require_closed=False, guard=False`` and has boundary particles only.
    no_slip: the guard gives corrected particles the wall velocity (else it removes only the normal
    relative velocity). guard: run the position guard. guard_margin: distance (m) the guard keeps
    particles from the wall (default: a quarter of the fluid dx). two_way: accumulate fluid forces on
    the mesh vertices (see :meth:`WCSPHSolver.wall_vertex_forces`). recapture (closed meshes): at
    the end of every outer step, particles on the wrong side by the generalised winding number (ones
    the guard missed: e.g. through a self-intersecting fold of a skinned wall, after which the
    local guard no longer sees them) are put back ``guard_margin`` inside at the closest point with
    the wall's velocity; ``recaptured`` counts the recaptures over the run,
    ``recaptured_particles`` flags who, and :meth:`WCSPHSolver.count_leaks` counts what is still
    outside after that. Off by default: it moves particles, so a run that needs it should
    report it.
    """

    def __init__(self, mesh: TriMesh, *, spacing: float, container: bool = True, no_slip: bool = True,
                 guard: bool = True, guard_margin: float | None = None, require_closed: bool = True,
                 two_way: bool = False, recapture: bool = False, name: str | None = None):
        if not isinstance(mesh, TriMesh):
            raise InputError(f"MeshBoundary needs a TriMesh (got {type(mesh).__name__})")
        self.name = name or mesh.name
        self.closed = mesh.is_closed()
        if require_closed:
            mesh.require_closed(f"the SPH boundary {self.name!r} (inside/outside tests and leak counting)")
        if guard and not self.closed:
            mesh.require_closed(f"the position guard of SPH boundary {self.name!r} (pass guard=False for an open wall)")
        mesh.require_nondegenerate()
        self.mesh = mesh
        self.container = bool(container)
        self.no_slip = bool(no_slip)
        self.guard = bool(guard)
        self.guard_margin = guard_margin
        self.two_way = bool(two_way)
        if recapture and not self.closed:
            mesh.require_closed(f"recapturing escaped particles for SPH boundary {self.name!r}")
        self.recapture = bool(recapture)
        #: recaptures over the run (a particle put back twice counts twice), and which particles
        #: ((n,) bool, None until the first) were ever put back
        self.recaptured = 0
        self.recaptured_particles = None
        self.spacing = float(spacing)
        self.face, self.bary = sample_surface(mesh, spacing)
        self._target = None
        self._points = mesh.points.copy()

    @property
    def particle_count(self) -> int:
        return len(self.face)

    def sample_positions(self) -> np.ndarray:
        """Boundary particle positions (k, 3) (m) on the current mesh."""
        return np.einsum("kc,kcd->kd", self.bary, self._points[self.mesh.faces[self.face]])

    def keep_samples(self, mask):
        """Keep only the boundary particles where ``mask`` (k,) is true, e.g. to drop the duplicate
        samples on the far edges of a periodic wall. Call before building the solver."""
        mask = np.asarray(mask, dtype=bool)
        if mask.shape != self.face.shape:
            raise InputError(f"boundary {self.name!r}: keep_samples mask must have shape {self.face.shape}")
        if hasattr(self, "offset"):
            raise InputError(f"boundary {self.name!r}: keep_samples must be called before the solver is built")
        self.face = self.face[mask]
        self.bary = self.bary[mask]

    @property
    def points(self) -> np.ndarray:
        """Current mesh vertex positions (n, 3) (m)."""
        return self._points.copy()

    def set_target(self, points):
        """Vertex positions (n, 3) (m) the mesh reaches at the end of the next ``advance``; the
        sub-steps interpolate linearly from the current positions."""
        p = np.asarray(points, dtype=np.float64)
        if p.shape != self.mesh.points.shape:
            raise InputError(f"boundary {self.name!r}: target points must have shape {self.mesh.points.shape}, got {p.shape}")
        if not np.isfinite(p).all():
            bad = int(np.nonzero(~np.isfinite(p).all(1))[0][0])
            raise InputError(f"boundary {self.name!r}: target vertex {bad} is not finite")
        self._target = p

    # ----- device side (used by the solver) -------------------------------------------------------
    def _allocate(self, wp, device, offset: int):
        self.offset = offset
        self.device = device
        v = self._points.astype(np.float32)
        self.d_points = wp.array(v, dtype=wp.vec3, device=device)
        self.d_vel = wp.zeros(len(v), dtype=wp.vec3, device=device)
        self.d_begin = wp.array(v, dtype=wp.vec3, device=device)
        self.d_end = wp.array(v, dtype=wp.vec3, device=device)
        self.d_faces = wp.array(self.mesh.faces.ravel().astype(np.int32), dtype=wp.int32, device=device)
        self.d_face = wp.array(self.face, dtype=wp.int32, device=device)
        self.d_bary = wp.array(self.bary.astype(np.float32), dtype=wp.vec3, device=device)
        self.wmesh = wp.Mesh(points=self.d_points, indices=self.d_faces, velocities=self.d_vel,
                             support_winding_number=True)
        self.d_force = wp.zeros(len(v), dtype=wp.vec3, device=device)
        self.d_hits = wp.zeros(1, dtype=wp.int32, device=device)
