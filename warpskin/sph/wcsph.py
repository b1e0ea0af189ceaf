"""Weakly compressible SPH (Becker & Teschner 2007) with moving triangle-mesh boundaries.

One sub-step (time t → t + dt, the walls at their positions at t):

1. hash-grid the fluid; density ρ_i = Σ m W + Σ ψ_b W (summation, with Akinci boundary particles);
2. Tait pressure; pressure acceleration; Morris laminar viscosity (walls no-slip unless μ_wall = 0);
3. v += dt (a + g); XSPH advection velocity (optional); x += dt v̂ (wrapped on periodic axes);
4. the walls move to t + dt (linear interpolation of the mesh vertices over the outer step), their
   boundary particles follow, the BVHs refit and the boundary volumes are recomputed;
5. the position guard puts any particle that crossed (or came nearer than a margin to) a wall back
   inside and gives it the wall velocity.

:meth:`WCSPHSolver.advance` takes as many sub-steps as the CFL limit needs (including the walls'
speed). On CUDA they run as CUDA graphs of 1, 2, 4, … 64 sub-steps (n is split into such chunks):
the time step, the sub-step count and the index of the current sub-step live in device arrays, so
the few graphs captured on the first outer steps are replayed for every later one, whatever its
sub-step count.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import InputError, SimulationError
from . import terms as T
from .boundary import MeshBoundary
from .neighbors import NeighborGrid, NeighborLists, periodic_shifts
from .params import FluidParams


class FluidState:
    """Device arrays of the particles: x (n,) vec3 m, v (n,) vec3 m/s, rho (n,) kg/m³, p (n,) Pa."""

    def __init__(self, wp, positions, velocities, device):
        n = len(positions)
        self.x = wp.array(positions.astype(np.float32), dtype=wp.vec3, device=device)
        self.v = wp.array(velocities.astype(np.float32), dtype=wp.vec3, device=device)
        self.v_adv = wp.zeros(n, dtype=wp.vec3, device=device)
        self.a = wp.zeros(n, dtype=wp.vec3, device=device)
        self.rho = wp.zeros(n, dtype=float, device=device)
        self.p = wp.zeros(n, dtype=float, device=device)


class WCSPHSolver:
    """A WCSPH liquid of particles at ``positions`` (n, 3) (m) inside/around ``boundaries``.

    params: :class:`FluidParams`. velocities: (n, 3) m/s (default 0). period: (3,) periodic box
    lengths (m), 0 = not periodic, with ``domain_lo`` (3,) its lower corner. use_graph: capture the
    sub-steps in a CUDA graph (default: on CUDA devices). max_neighbors: fixed (fluid, wall)
    neighbour-list capacities per particle (default: sized from the seeded state with head-room
    and grown between outer steps; see :class:`~warpskin.sph.neighbors.NeighborLists`).
    neighbor_skin: the lists hold the neighbours within H·(1 + neighbor_skin) and are rebuilt only
    when the particles or walls have moved far enough to bring an unlisted pair within H (tested
    on the device every sub-step); 0 rebuilds them every sub-step. Results do not depend on it
    beyond float rounding: pairs beyond H contribute exactly zero.

    Raises InputError for non-finite positions, or particles outside a closed container boundary or
    inside a closed obstacle (listing the first offender).
    """

    def __init__(self, params: FluidParams, positions, *, boundaries=(), velocities=None, device="cpu",
                 period=None, domain_lo=None, use_graph=None, max_neighbors=None, neighbor_skin: float = 0.1):
        from ..device import init_warp, resolve_device

        self.wp = wp = init_warp()
        self.device = resolve_device(device)
        if not isinstance(params, FluidParams):
            raise InputError("WCSPHSolver: params must be a FluidParams")
        self.params = params
        x0 = np.asarray(positions, dtype=np.float64)
        if x0.ndim != 2 or x0.shape[1] != 3 or len(x0) == 0:
            raise InputError(f"WCSPHSolver: positions must be an (n, 3) array with n ≥ 1, got shape {x0.shape}")
        bad = ~np.isfinite(x0).all(1)
        if bad.any():
            raise InputError(f"WCSPHSolver: particle {int(np.nonzero(bad)[0][0])} has a non-finite position")
        v0 = np.zeros_like(x0) if velocities is None else np.asarray(velocities, dtype=np.float64)
        if v0.shape != x0.shape or not np.isfinite(v0).all():
            raise InputError(f"WCSPHSolver: velocities must be finite with shape {x0.shape}")
        self.boundaries = list(boundaries)
        for b in self.boundaries:
            if not isinstance(b, MeshBoundary):
                raise InputError(f"WCSPHSolver: boundaries must be MeshBoundary objects (got {type(b).__name__})")
        self._check_sides(x0)

        dev = self.device
        self.n = len(x0)
        self.mass = params.mass
        self.state = FluidState(wp, x0, v0, dev)
        # the kernels and wrappers read these names from the solver
        self.x, self.v, self.v_adv, self.a, self.rho, self.p = (
            self.state.x, self.state.v, self.state.v_adv, self.state.a, self.state.rho, self.state.p)
        self.period = wp.vec3(*(np.zeros(3) if period is None else np.asarray(period, dtype=np.float64)))
        self.lo = wp.vec3(*(np.zeros(3) if domain_lo is None else np.asarray(domain_lo, dtype=np.float64)))
        self.shifts = wp.array(periodic_shifts(period), dtype=wp.vec3, device=dev)
        if period is not None and (np.asarray(period) > 0).any():
            if np.asarray(period)[np.asarray(period) > 0].min() <= 2.0 * params.H:
                raise InputError(f"WCSPHSolver: a periodic length must exceed twice the support radius {params.H} m")
        self.dt = wp.zeros(1, dtype=float, device=dev)

        # boundary particles of all walls in one array
        offset = 0
        for b in self.boundaries:
            if hasattr(b, "offset"):
                raise InputError(f"WCSPHSolver: boundary {b.name!r} already belongs to another solver; make a new MeshBoundary")
            b._allocate(wp, dev, offset)
            offset += b.particle_count
        self.nb = offset
        self.xb = wp.zeros(max(1, self.nb), dtype=wp.vec3, device=dev)
        self.vb = wp.zeros(max(1, self.nb), dtype=wp.vec3, device=dev)
        self.psi = wp.zeros(max(1, self.nb), dtype=float, device=dev)
        self.fb = wp.zeros(max(1, self.nb), dtype=wp.vec3, device=dev)
        #: 1 for the boundary particles within H of the liquid (volumes of the others are not updated mid-step)
        self.near_fluid = wp.zeros(max(1, self.nb), dtype=wp.int32, device=dev)
        if not (0.0 <= neighbor_skin <= 1.0):
            raise InputError(f"WCSPHSolver: neighbor_skin must be in [0, 1] (a fraction of H), got {neighbor_skin!r}")
        #: list radius H (1 + skin) (m) beyond H; both grids use it as their cell width
        self.neighbor_skin = float(neighbor_skin) * params.H
        reach = params.H + self.neighbor_skin
        # the fluid's wp.HashGrid serves only the two-way walls' forces (and probes, made on demand)
        self.fgrid = NeighborGrid(self.x, reach, period=period, device=dev,
                                  hash_grid=any(b.two_way for b in self.boundaries))
        self.bgrid = NeighborGrid(self.xb, reach, period=period, device=dev)
        self.nlists = NeighborLists(self.fgrid, self.bgrid, self.n, reach, period=period, capacity=max_neighbors)
        self.x_built = wp.zeros(self.n, dtype=wp.vec3, device=dev)
        self.xb_built = wp.zeros(max(1, self.nb), dtype=wp.vec3, device=dev)
        self.moved = wp.zeros(2, dtype=float, device=dev)
        self.rebuild_lists = wp.ones(1, dtype=wp.int32, device=dev)
        self.list_builds = wp.zeros(1, dtype=wp.int32, device=dev)
        # flags and count of the particles outside a closed wall (the recapture's test)
        self._outside = wp.zeros(self.n, dtype=wp.int32, device=dev)
        self._outside_count = wp.zeros(1, dtype=wp.int32, device=dev)
        for b in self.boundaries:
            T.update_boundary_particles(wp, b, self.xb, self.vb)
        self._boundary_volumes()

        self._speed = wp.zeros(1, dtype=float, device=dev)
        self._bad = wp.zeros(1, dtype=wp.int32, device=dev)
        self._graphs = {}
        #: device-side schedule of the current outer step: sub-step index (0 … n−1), count n, 1/duration
        self.substep_index = wp.zeros(1, dtype=wp.int32, device=dev)
        self._substep_count = wp.ones(1, dtype=wp.int32, device=dev)
        self._inv_duration = wp.zeros(1, dtype=float, device=dev)
        self._start_index = wp.array([-1], dtype=wp.int32, device=dev)
        #: why graph capture was given up (None while it works or is not used)
        self.graph_error = None
        self.use_graph = self.device.is_cuda if use_graph is None else bool(use_graph)
        self.time = 0.0
        self.step_count = 0
        self.last_substeps = 0
        #: gravity (3,) m/s² and settling damping ζ (1/s) of the next advance() (may be changed between calls)
        self.gravity = tuple(float(g) for g in params.gravity)
        self.damping = 0.0
        # the density and pressure of the seeded state, for output before the first step; the
        # first build only counts neighbours (capacity 0 unless fixed), the lists are sized from it
        T.neighbor_lists(wp, self)
        if self.nlists.grow_if_needed(self._wall_crowding()):
            T.neighbor_lists(wp, self)
        self._check_lists("in the seeded state")
        T.density(wp, self, params)
        T.pressure(wp, self, params)

    # ----- checks ---------------------------------------------------------------------------------
    def _check_sides(self, x0):
        from .seeding import signed_distances

        for b in self.boundaries:
            if not b.closed:
                continue
            d = signed_distances(b.mesh, x0, device=self.device if hasattr(self, "device") else "cpu")
            wrong = d >= 0 if b.container else d <= 0
            if wrong.any():
                i = int(np.nonzero(wrong)[0][0])
                where = "outside" if b.container else "inside"
                raise InputError(
                    f"WCSPHSolver: {int(wrong.sum())} particles are seeded {where} boundary {b.name!r}; first is "
                    f"particle {i} at {x0[i].tolist()} m (signed distance {d[i]:.3g} m)")

    def _boundary_volumes(self, only_near_fluid: bool = False):
        if self.nb == 0:
            return
        self.bgrid.build()
        T.boundary_volumes(self.wp, self, self.params, only_near_fluid)

    # ----- speeds and time-step limits ------------------------------------------------------------
    def max_fluid_speed(self) -> float:
        """Largest particle speed (m/s) (host read)."""
        self._speed.zero_()
        from ..kernels import sph as K

        self.wp.launch(K.max_speed, dim=self.n, inputs=[self.v], outputs=[self._speed], device=self.device)
        return float(self._speed.numpy()[0])

    def max_wall_speed(self, duration: float) -> float:
        """Largest vertex speed (m/s) of the pending boundary moves over ``duration`` s."""
        u = 0.0
        for b in self.boundaries:
            if b._target is not None:
                u = max(u, float(np.linalg.norm(b._target - b._points, axis=1).max()) / duration)
        return u

    def dt_limit(self, duration: float | None = None) -> float:
        """CFL time-step limit (s) for the current fluid speed and the walls' speed over the next
        ``duration`` s."""
        u = self.max_fluid_speed()
        if duration:
            u = max(u, self.max_wall_speed(duration))
        return self._dt_limit(u)

    def _dt_limit(self, speed: float) -> float:
        return self.params.dt_limit(speed)

    # ----- stepping -------------------------------------------------------------------------------
    def step(self, dt: float):
        """One sub-step of ``dt`` s. Raises InputError if dt exceeds the CFL limit."""
        self.advance(dt, substeps=1)

    def advance(self, duration: float, *, substeps: int | None = None):
        """Advance ``duration`` s; walls with a target (:meth:`MeshBoundary.set_target`) move there
        linearly. ``substeps`` None: as many as the CFL limit needs; an explicit count whose dt
        exceeds the limit raises InputError."""
        if not (duration > 0 and math.isfinite(duration)):
            raise InputError(f"advance: duration must be a positive number of seconds (got {duration!r})")
        u_fluid = self.max_fluid_speed()
        if not math.isfinite(u_fluid) or u_fluid > self._speed_limit():
            raise SimulationError(
                f"SPH became unstable before step {self.step_count} (t = {self.time:.6g} s): the fastest particle "
                f"moves at {u_fluid:.3g} m/s, above the speed of sound {self.params.c0:.3g} m/s (lower dt or raise c0)")
        u = max(u_fluid + self._speed_growth(duration), self.max_wall_speed(duration))
        limit = self._dt_limit(u)
        if substeps is None:
            n = max(1, int(math.ceil(duration / limit * (1.0 - 1e-9))))
        else:
            n = int(substeps)
            if n < 1:
                raise InputError(f"advance: substeps must be ≥ 1 (got {substeps})")
            if duration / n > limit * (1.0 + 1e-6):
                raise InputError(
                    f"time step {duration / n:.4g} s is above the CFL limit {limit:.4g} s (speed of sound "
                    f"{self.params.c0:.3g} m/s, fastest particle/wall {u:.3g} m/s, h = {self.params.h:.3g} m)")
        moving = tuple(b._target is not None for b in self.boundaries)
        self._prepare(duration, n, moving)
        # on the CPU a graph records kernels but not mesh refits: moving walls step without one there
        if self.use_graph and not (self.device.is_cpu and any(moving)):
            for chunk in _chunks(n):
                graph = self._graph(chunk, moving)
                if graph is None:  # capture failed: plain launches from here on
                    self._substeps(chunk, moving)
                else:
                    self.wp.capture_launch(graph)
        else:
            self._substeps(n, moving)
        self._finish(duration, n, moving)

    def _graph(self, chunk: int, moving: tuple):
        """The CUDA graph of ``chunk`` sub-steps (captured on first use), or None once capture failed."""
        if not self.use_graph:
            return None
        key = (chunk, moving, self.gravity, self.damping)
        graph = self._graphs.get(key)
        if graph is None:
            # capturing runs nothing: the caller launches the graph
            try:
                with self.wp.ScopedCapture(device=self.device) as cap:
                    self._substeps(chunk, moving)
            except Exception as exc:  # a Warp build without capturable mesh refit / hash-grid build
                self.use_graph = False
                self.graph_error = f"{type(exc).__name__}: {exc}"
                return None
            graph = self._graphs[key] = cap.graph
        return graph

    def _speed_growth(self, duration: float) -> float:
        """Allowance (m/s) for the speed gained during the step (WCSPH: none, c0 dominates dt)."""
        return 0.0

    def _speed_limit(self) -> float:
        return self.params.c0

    def _prepare(self, duration, n, moving):
        wp = self.wp
        self.dt.fill_(duration / n)
        self.substep_index.zero_()
        self.nlists.reset_peaks()
        self._substep_count.fill_(n)
        self._inv_duration.fill_(1.0 / duration)
        for b, mv in zip(self.boundaries, moving):
            b.d_hits.zero_()
            b.d_force.zero_()
            if mv:
                wp.copy(b.d_begin, b.d_points)
                b.d_end.assign(b._target.astype(np.float32))
                # the wall velocity holds from the first sub-step on (positions unchanged at s = 0)
                T.interpolate_mesh(wp, b, self._start_index, self._substep_count, self._inv_duration, refit=False)
                T.update_boundary_particles(wp, b, self.xb, self.vb)

    def _substeps(self, n, moving):
        """Launch n sub-steps, starting at the device-side sub-step index (capturable)."""
        wp = self.wp
        p = self.params
        g = wp.vec3(*self.gravity)
        two_way = [b for b in self.boundaries if b.two_way]
        for k in range(n):
            T.refresh_neighbor_lists(wp, self, any(moving))
            T.density(wp, self, p)
            T.pressure(wp, self, p)
            T.pressure_viscous_acceleration(wp, self, p)
            if two_way:
                T.wall_forces(wp, self, p)
                for b in two_way:
                    T.scatter_wall_forces(wp, self, b)
            T.kick(wp, self, g, self.damping)
            v_adv = T.advection_velocity(wp, self, p)
            T.drift(wp, self, v_adv)
            self._walls_to(moving)

    def _walls_to(self, moving):
        """Move the walls to the end of the current sub-step, guard the particles against them, and
        advance the device-side sub-step index."""
        wp = self.wp
        p = self.params
        if any(moving):
            for b, mv in zip(self.boundaries, moving):
                if mv:
                    T.interpolate_mesh(wp, b, self.substep_index, self._substep_count, self._inv_duration)
                    T.update_boundary_particles(wp, b, self.xb, self.vb)
        for b in self.boundaries:
            if b.guard:
                m = b.guard_margin if b.guard_margin is not None else 0.25 * p.dx
                # a particle and a wall close in on each other by < 0.5 h per sub-step (WCSPH: dt (U_f + U_w)
                # ≤ 0.25 h·2U/(c0 + U); DFSPH: ≤ 0.2 dx·2U/U = 0.4 h), so m + 0.5 h would do for a clean
                # wall; the folded airway skin is not one (0.4 s of the 3 mm swallow: 33 recaptures with
                # m + 0.5 h, 27 with m + h), so the guard keeps twice that reach
                T.guard(wp, self, b, m, m + p.h)
        if any(moving):
            # after the guard, at the positions the next sub-step starts from: the volumes of the wall
            # particles within H of the liquid (all others are read by no term; all at the end, _finish)
            self._boundary_volumes(only_near_fluid=True)
        T.next_substep(wp, self)

    def _finish(self, duration, n, moving):
        from ..kernels import sph as K

        wp = self.wp
        for b, mv in zip(self.boundaries, moving):
            if mv:
                b._points = b._target
                b._target = None
                b.d_vel.zero_()
                # boundary particles keep their positions; their velocity is the wall's (now at rest
                # unless a new target is set)
                T.update_boundary_particles(wp, b, self.xb, self.vb)
            b.guard_hits = int(b.d_hits.numpy()[0])
            if b.recapture:
                self._recapture(b)
        if any(moving):
            self._boundary_volumes()  # every wall particle's volume at the walls' new rest
            # the next sub-steps test only the liquid's moves if the walls stay: start them from fresh lists
            self.rebuild_lists.fill_(1)
        self.time += duration
        self.step_count += n
        self.last_substeps = n
        self._bad.fill_(self.n)
        wp.launch(K.find_nonfinite, dim=self.n, inputs=[self.x, self.v], outputs=[self._bad], device=self.device)
        i = int(self._bad.numpy()[0])
        if i < self.n:
            raise SimulationError(
                f"SPH: particle {i} has a non-finite position or velocity after step {self.step_count} "
                f"(t = {self.time:.6g} s)")
        self._check_lists(f"in the sub-steps before step {self.step_count} (t = {self.time:.6g} s)")
        if self.nlists.grow_if_needed(self._wall_crowding() if any(moving) else 0):
            self._graphs.clear()  # the captured launches hold the old lists
            self.rebuild_lists.fill_(1)

    def _recapture(self, b):
        """Put particles on the wrong side of closed boundary b (winding number) back inside it."""
        from ..kernels import sph as K

        wp = self.wp
        out, cnt = self._outside, self._outside_count
        cnt.zero_()
        wp.launch(K.count_outside, dim=self.n, inputs=[b.wmesh.id, int(b.container), 1.0e6, self.x],
                  outputs=[out, cnt], device=self.device)
        c = int(cnt.numpy()[0])
        if c:
            m = b.guard_margin if b.guard_margin is not None else 0.25 * self.params.dx
            wp.launch(K.recapture_particles, dim=self.n, inputs=[b.wmesh.id, int(b.container), m, out],
                      outputs=[self.x, self.v], device=self.device)
            b.recaptured += c
            flags = out.numpy().astype(bool)
            b.recaptured_particles = flags if b.recaptured_particles is None else (b.recaptured_particles | flags)
            self.rebuild_lists.fill_(1)

    def _wall_crowding(self) -> int:
        """The most boundary particles within the list radius H (1 + skin) of any boundary particle
        (the wall grid must be built on their current positions); 0 without walls."""
        if self.nb == 0:
            return 0
        return int(self.bgrid.counts(self.xb).numpy()[: self.nb].max())

    def _check_lists(self, when: str):
        msg = self.nlists.overflow()
        if msg:
            raise SimulationError(
                f"SPH: the neighbour lists overflowed {when} ({msg}); the liquid is compressed far beyond a "
                f"weakly compressible liquid, or walls fold onto it. Pass max_neighbors=(fluid, wall) larger "
                f"than these counts, or check the time step and speed of sound")

    # ----- results --------------------------------------------------------------------------------
    @property
    def neighbor_list_builds(self) -> int:
        """How many times the neighbour lists were built so far (host read; compare with step_count)."""
        return int(self.list_builds.numpy()[0])

    def positions(self) -> np.ndarray:
        """(n, 3) float64 positions (m)."""
        return self.x.numpy().astype(np.float64)

    def velocities(self) -> np.ndarray:
        """(n, 3) float64 velocities (m/s)."""
        return self.v.numpy().astype(np.float64)

    def densities(self) -> np.ndarray:
        """(n,) densities (kg/m³) of the last sub-step's start."""
        return self.rho.numpy().astype(np.float64)

    def pressures(self) -> np.ndarray:
        """(n,) pressures (Pa) of the last sub-step's start."""
        return self.p.numpy().astype(np.float64)

    def probe_pressures(self, points) -> np.ndarray:
        """SPH-interpolated (Shepard-normalised) pressure (Pa) at points (k, 3) (m), from the
        current positions and the last computed densities and pressures."""
        pts = np.asarray(points, dtype=np.float32).reshape(-1, 3)
        probes = self.wp.array(pts, dtype=self.wp.vec3, device=self.device)
        out = self.wp.zeros(len(pts), dtype=float, device=self.device)
        self.fgrid.ensure_hash_grid()
        self.fgrid.build()
        T.probe_pressures(self.wp, self, self.params, probes, out)
        self.rebuild_lists.fill_(1)  # the lists' rows follow the grid's order: rebuild before the next sub-step
        return out.numpy().astype(np.float64)

    def count_leaks(self, boundary: MeshBoundary | None = None) -> int:
        """Particles now on the wrong side of the closed boundaries (outside a container, inside an
        obstacle); the per-particle flags of the last call are in ``self.leaked`` (n,) bool."""
        from ..kernels import sph as K

        wp = self.wp
        flags = np.zeros(self.n, bool)
        for b in [boundary] if boundary is not None else self.boundaries:
            if not b.closed:
                if boundary is not None:
                    raise InputError(f"count_leaks: boundary {b.name!r} is not a closed mesh")
                continue
            out = wp.zeros(self.n, dtype=wp.int32, device=self.device)
            cnt = wp.zeros(1, dtype=wp.int32, device=self.device)
            wp.launch(K.count_outside, dim=self.n, inputs=[b.wmesh.id, int(b.container), 1.0e6, self.x],
                      outputs=[out, cnt], device=self.device)
            flags |= out.numpy().astype(bool)
        self.leaked = flags
        return int(flags.sum())

    def wall_vertex_forces(self, boundary: MeshBoundary) -> np.ndarray:
        """Fluid force (N) on each vertex of a ``two_way`` boundary, averaged over the sub-steps of the
        last :meth:`advance`: pressure and viscous forces of the boundary particles, distributed to
        the vertices by their barycentric weights (pass through Gᵀ to reach the skin's masters)."""
        if not boundary.two_way:
            raise InputError(f"wall_vertex_forces: boundary {boundary.name!r} was not made with two_way=True")
        return boundary.d_force.numpy().astype(np.float64) / max(1, self.last_substeps)


def _chunks(n: int, largest: int = 64) -> list[int]:
    """Split n sub-steps into graph sizes: as many ``largest`` as fit, then the binary digits of the
    rest (n = 214 → 64, 64, 64, 16, 4, 2), so at most 7 distinct graphs ever exist."""
    out = [largest] * (n // largest)
    rest = n % largest
    bit = largest >> 1
    while rest:
        if rest & bit:
            out.append(bit)
            rest -= bit
        bit >>= 1
    return out
