"""Thin launch wrappers, one per SPH kernel (the solver orders them; see :mod:`warpskin.kernels.sph`)."""

from __future__ import annotations

from ..kernels import sph as K


def update_boundary_particles(wp, b, xb, vb):
    """Boundary particles of boundary ``b`` from its mesh's current vertices and velocities."""
    wp.launch(K.boundary_from_mesh, dim=b.particle_count,
              inputs=[b.d_points, b.d_vel, b.d_faces, b.d_face, b.d_bary, b.offset], outputs=[xb, vb], device=b.device)


def interpolate_mesh(wp, b, step, substeps, inv_duration, refit: bool = True):
    """Mesh of boundary ``b`` at the end of sub-step ``step[0]`` of ``substeps[0]`` of its move lasting
    1/inv_duration[0] s (device arrays, read by the kernel); refits its BVH."""
    wp.launch(K.interpolate_points, dim=len(b._points),
              inputs=[b.d_begin, b.d_end, step, substeps, inv_duration], outputs=[b.d_points, b.d_vel], device=b.device)
    if refit:
        b.wmesh.refit()


def next_substep(wp, s):
    """Advance the solver's device-side sub-step counter."""
    wp.launch(K.next_substep, dim=1, inputs=[s.substep_index], device=s.device)


def boundary_volumes(wp, s, p):
    """ψ_b = γ ρ0 V_b of all boundary particles (needs s.bgrid built)."""
    wp.launch(K.boundary_psi, dim=s.nb, inputs=[s.bgrid.grid.id, s.xb, p.rho0 * p.wall_scale, p.H, p.kind, s.shifts], outputs=[s.psi], device=s.device)


def density(wp, s, p):
    wp.launch(K.fluid_density, dim=s.n,
              inputs=[s.fgrid.grid.id, s.x, s.mass, s.bgrid.grid.id, s.xb, s.psi, s.nb, p.H, p.kind, s.shifts],
              outputs=[s.rho], device=s.device)


def pressure(wp, s, p):
    wp.launch(K.tait_pressure, dim=s.n, inputs=[s.rho, p.rho0, p.stiffness, p.gamma, int(p.clamp_pressure)],
              outputs=[s.p], device=s.device)


def pressure_acceleration(wp, s, p):
    wp.launch(K.pressure_accel, dim=s.n,
              inputs=[s.fgrid.grid.id, s.x, s.rho, s.p, s.mass, s.bgrid.grid.id, s.xb, s.psi, s.nb, p.wall_kappa, p.H,
                      p.kind, s.shifts],
              outputs=[s.a], device=s.device)


def viscous_acceleration(wp, s, p):
    if p.viscosity <= 0.0 and p.mu_wall <= 0.0:
        return
    wp.launch(K.viscosity_accel, dim=s.n,
              inputs=[s.fgrid.grid.id, s.x, s.v, s.rho, s.mass, p.viscosity, s.bgrid.grid.id, s.xb, s.vb, s.psi, s.nb,
                      p.mu_wall, p.rho0, p.H, p.kind, s.shifts],
              outputs=[s.a], device=s.device)


def advection_velocity(wp, s, p):
    """XSPH-smoothed advection velocity into s.v_adv (or s.v itself when XSPH is off)."""
    if p.xsph <= 0.0:
        return s.v
    wp.launch(K.xsph_velocity, dim=s.n,
              inputs=[s.fgrid.grid.id, s.x, s.v, s.rho, s.mass, p.xsph, p.H, p.kind, s.shifts], outputs=[s.v_adv], device=s.device)
    return s.v_adv


def kick(wp, s, gravity, damping: float):
    wp.launch(K.integrate_velocity, dim=s.n, inputs=[s.v, s.a, gravity, damping, s.dt], outputs=[], device=s.device)


def drift(wp, s, v_adv):
    wp.launch(K.integrate_position, dim=s.n, inputs=[s.x, v_adv, s.dt, s.lo, s.period], outputs=[], device=s.device)


def guard(wp, s, b, margin: float, max_dist: float):
    wp.launch(K.mesh_guard, dim=s.n,
              inputs=[b.wmesh.id, int(b.container), margin, max_dist, int(b.no_slip), s.x, s.v], outputs=[b.d_hits], device=s.device)


def wall_forces(wp, s, p):
    wp.launch(K.wall_forces, dim=s.nb,
              inputs=[s.bgrid.grid.id, s.xb, s.vb, s.psi, s.x, s.v, s.rho, s.p, s.fgrid.grid.id, s.mass, p.viscosity,
                      p.mu_wall, p.rho0, p.wall_kappa, p.H, p.kind, s.shifts],
              outputs=[s.fb], device=s.device)


def scatter_wall_forces(wp, s, b):
    wp.launch(K.scatter_to_vertices, dim=b.particle_count, inputs=[b.d_faces, b.d_face, b.d_bary, s.fb, b.offset],
              outputs=[b.d_force], device=s.device)


def probe_pressures(wp, s, p, probes, out):
    """SPH-interpolated pressure at probe points (needs s.fgrid built on the current positions)."""
    wp.launch(K.probe_pressure, dim=len(probes),
              inputs=[s.fgrid.grid.id, s.x, s.rho, s.p, s.mass, p.H, p.kind, s.shifts, probes], outputs=[out],
              device=s.device)
