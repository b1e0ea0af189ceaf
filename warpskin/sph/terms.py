"""Thin launch wrappers, one per SPH kernel (the solver orders them; see :mod:`warpskin.kernels.sph`)."""

from __future__ import annotations

from ..kernels import dfsph as KD
from ..kernels import sph as K


def block_dim(n: int) -> int:
    """CUDA block size for a launch over n particles: small problems (the 5213-particle bolus) in
    small blocks, so that their latency-bound neighbour loops spread over every SM instead of the
    20-odd that 256-thread blocks would fill."""
    return 32 if n < 20_000 else 64 if n < 100_000 else 128 if n < 400_000 else 256


def _launch(wp, kernel, dim, **kwargs):
    wp.launch(kernel, dim=dim, block_dim=block_dim(dim), **kwargs)


def update_boundary_particles(wp, b, xb, vb):
    """Boundary particles of boundary ``b`` from its mesh's current vertices and velocities."""
    _launch(wp, K.boundary_from_mesh, b.particle_count,
              inputs=[b.d_points, b.d_vel, b.d_faces, b.d_face, b.d_bary, b.offset], outputs=[xb, vb], device=b.device)


def interpolate_mesh(wp, b, step, substeps, inv_duration, refit: bool = True):
    """Mesh of boundary ``b`` at the end of sub-step ``step[0]`` of ``substeps[0]`` of its move lasting
    1/inv_duration[0] s (device arrays, read by the kernel); refits its BVH."""
    _launch(wp, K.interpolate_points, len(b._points),
              inputs=[b.d_begin, b.d_end, step, substeps, inv_duration], outputs=[b.d_points, b.d_vel], device=b.device)
    if refit:
        b.wmesh.refit()


def next_substep(wp, s):
    """Advance the solver's device-side sub-step counter."""
    _launch(wp, K.next_substep, 1, inputs=[s.substep_index], device=s.device)


def boundary_volumes(wp, s, p, only_near_fluid: bool = False):
    """ψ_b = γ ρ0 V_b of the boundary particles (needs s.bgrid built): all of them, or only those
    within H of the liquid's current positions (``only_near_fluid``)."""
    if only_near_fluid:
        s.near_fluid.zero_()
        _launch(wp, K.mark_walls_near_fluid, s.n, inputs=[s.bgrid.grid.id, s.xb, s.x, p.H, s.shifts],
                outputs=[s.near_fluid], device=s.device)
    _launch(wp, K.boundary_psi, s.nb,
            inputs=[s.bgrid.grid.id, s.xb, p.rho0 * p.wall_scale, p.H, p.kind, s.shifts, s.near_fluid,
                    int(only_near_fluid)],
            outputs=[s.psi], device=s.device)


def neighbor_lists(wp, s):
    """Re-bin the fluid and fill the neighbour lists (the wall grid must be built on the walls'
    current positions); with a skin, remember the positions they were built at."""
    s.fgrid.build()
    s.nlists.build(s.x, s.xb, s.nb, s.shifts, block_dim=block_dim(s.n))
    if s.neighbor_skin > 0.0:  # only the skinned lists test how far things moved since the build
        wp.copy(s.x_built, s.x)
        if s.nb:
            wp.copy(s.xb_built, s.xb)
        s.rebuild_lists.zero_()
    _launch(wp, K.next_substep, 1, inputs=[s.list_builds], device=s.device)  # a counter, for diagnostics


def refresh_neighbor_lists(wp, s, walls_move: bool):
    """Rebuild the lists only when they may miss a pair (capturable: the test runs on the device and
    the rebuild is a conditional graph node). With no skin, every call rebuilds."""
    if s.neighbor_skin <= 0.0:
        neighbor_lists(wp, s)
        return
    s.moved.zero_()
    _launch(wp, K.max_displacement, s.n, inputs=[s.x, s.x_built, 0], outputs=[s.moved], device=s.device)
    if walls_move and s.nb:
        _launch(wp, K.max_displacement, s.nb, inputs=[s.xb, s.xb_built, 1], outputs=[s.moved], device=s.device)
    _launch(wp, K.lists_stale, 1, inputs=[s.moved, s.neighbor_skin], outputs=[s.rebuild_lists], device=s.device)
    wp.capture_if(s.rebuild_lists, on_true=lambda: neighbor_lists(wp, s))


def density(wp, s, p):
    _launch(wp, K.fluid_density, s.n, inputs=[s.nlists.lists, s.x, s.mass, s.xb, s.psi, p.H, p.kind],
            outputs=[s.rho], device=s.device)


def pressure(wp, s, p):
    _launch(wp, K.tait_pressure, s.n, inputs=[s.rho, p.rho0, p.stiffness, p.gamma, int(p.clamp_pressure)],
              outputs=[s.p], device=s.device)


def pressure_viscous_acceleration(wp, s, p):
    """Pressure and viscous accelerations into s.a (overwritten) in one pass over the neighbours."""
    _launch(wp, K.pressure_viscosity_accel, s.n,
            inputs=[s.nlists.lists, s.x, s.v, s.rho, s.p, s.mass, p.viscosity, s.xb, s.vb, s.psi, p.wall_kappa,
                    p.mu_wall, p.rho0, p.H, p.kind],
            outputs=[s.a], device=s.device)


def viscous_acceleration(wp, s, p):
    if p.viscosity <= 0.0 and p.mu_wall <= 0.0:
        return
    _launch(wp, K.viscosity_accel, s.n,
              inputs=[s.nlists.lists, s.x, s.v, s.rho, s.mass, p.viscosity, s.xb, s.vb, s.psi, p.mu_wall, p.rho0,
                      p.H, p.kind],
              outputs=[s.a], device=s.device)


def advection_velocity(wp, s, p):
    """XSPH-smoothed advection velocity into s.v_adv (or s.v itself when XSPH is off)."""
    if p.xsph <= 0.0:
        return s.v
    _launch(wp, K.xsph_velocity, s.n,
              inputs=[s.nlists.lists, s.x, s.v, s.rho, s.mass, p.xsph, p.H, p.kind], outputs=[s.v_adv], device=s.device)
    return s.v_adv


def kick(wp, s, gravity, damping: float):
    _launch(wp, K.integrate_velocity, s.n, inputs=[s.v, s.a, gravity, damping, s.dt], outputs=[], device=s.device)


def drift(wp, s, v_adv):
    _launch(wp, K.integrate_position, s.n, inputs=[s.x, v_adv, s.dt, s.lo, s.period], outputs=[], device=s.device)


def guard(wp, s, b, margin: float, max_dist: float):
    _launch(wp, K.mesh_guard, s.n,
              inputs=[b.wmesh.id, int(b.container), margin, max_dist, int(b.no_slip), s.x, s.v], outputs=[b.d_hits], device=s.device)


def wall_forces(wp, s, p):
    _launch(wp, K.wall_forces, s.nb,
              inputs=[s.bgrid.grid.id, s.xb, s.vb, s.psi, s.x, s.v, s.rho, s.p, s.fgrid.grid.id, s.mass, p.viscosity,
                      p.mu_wall, p.rho0, p.wall_kappa, p.H, p.kind, s.shifts],
              outputs=[s.fb], device=s.device)


def scatter_wall_forces(wp, s, b):
    _launch(wp, K.scatter_to_vertices, b.particle_count, inputs=[b.d_faces, b.d_face, b.d_bary, s.fb, b.offset],
              outputs=[b.d_force], device=s.device)


def probe_pressures(wp, s, p, probes, out):
    """SPH-interpolated pressure at probe points (needs s.fgrid built on the current positions)."""
    _launch(wp, K.probe_pressure, len(probes),
              inputs=[s.fgrid.grid.id, s.x, s.rho, s.p, s.mass, p.H, p.kind, s.shifts, probes], outputs=[out],
              device=s.device)


def dfsph_alpha(wp, s, p):
    _launch(wp, KD.dfsph_alpha, s.n, inputs=[s.nlists.lists, s.x, s.rho, s.mass, s.xb, s.psi, p.H, p.kind],
            outputs=[s.alpha], device=s.device)


def density_rate(wp, s, p):
    _launch(wp, KD.density_rate, s.n, inputs=[s.nlists.lists, s.x, s.v, s.mass, s.xb, s.vb, s.psi, p.H, p.kind],
            outputs=[s.drho], device=s.device)


def dfsph_correct_velocity(wp, s, p):
    _launch(wp, KD.dfsph_correct_velocity, s.n,
            inputs=[s.nlists.lists, s.x, s.rho, s.kappa, s.mass, s.xb, s.psi, s.dt, p.H, p.kind], outputs=[s.v],
            device=s.device)


def dfsph_density_gradients_alpha(wp, s, p):
    """ρ (as :func:`density`), α_i, the listed fluid pairs' kernel gradients (s.grad_fluid) and the
    wall sums G_i, c_i (s.wall_grad, s.wall_rate) of the projections' CPU path, in one pass."""
    _launch(wp, KD.dfsph_density_gradients_alpha, s.n,
            inputs=[s.nlists.lists, s.x, s.mass, s.xb, s.vb, s.psi, p.H, p.kind],
            outputs=[s.rho, s.grad_fluid, s.wall_grad, s.wall_rate, s.alpha], device=s.device)


def density_rate_stiffness_stored(wp, s, p, mode: int, record: bool = False):
    """Dρ/Dt from the stored gradients and the stiffness κ of the same iteration (err += its error);
    ``record``: return the recorded launch instead of launching."""
    return wp.launch(KD.density_rate_stiffness_stored, dim=s.n, block_dim=block_dim(s.n),
                     inputs=[s.nlists.lists, s.grad_fluid, s.wall_grad, s.wall_rate, s.v, s.mass, s.rho, s.alpha, p.rho0,
                             s.dt, mode],
                     outputs=[s.drho, s.kappa, s.kappa_rho, s._err], device=s.device, record_cmd=record)


def dfsph_correct_velocity_stored(wp, s, p, record: bool = False):
    """The velocity correction from the stored gradients, with kappa_sum += κ in the same pass;
    ``record``: return the recorded launch instead of launching."""
    return wp.launch(KD.dfsph_correct_velocity_stored, dim=s.n, block_dim=block_dim(s.n),
                     inputs=[s.nlists.lists, s.grad_fluid, s.wall_grad, s.kappa_rho, s.kappa, s.mass, s.dt],
                     outputs=[s.v, s.kappa_sum], device=s.device, record_cmd=record)
