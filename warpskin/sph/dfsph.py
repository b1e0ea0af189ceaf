"""Divergence-free SPH (Bender & Koschier 2015): an incompressible solver on the same particles,
walls and sub-stepping as :class:`~warpskin.sph.wcsph.WCSPHSolver`.

One sub-step: densities and the factors α_i; a divergence-free projection of the velocities
(Jacobi iterations until the mean compression rate ·dt/ρ0 is below ``divergence_tolerance``);
viscosity and gravity; a constant-density projection (until the mean predicted compression
(ρ* − ρ0)/ρ0 is below ``density_tolerance``); x += dt v; walls moved and guarded. Both projections
test their convergence on the device (``wp.capture_while`` / ``wp.capture_if``), so on CUDA the
sub-steps replay as CUDA graphs with conditional nodes, like WCSPH's; every iteration reads the
neighbour lists built once per sub-step (the positions do not change during the projections). The time step is
limited by 0.2·dx/U instead of the speed of sound; the pressure output is ρ_i Σ κ_i over the
constant-density iterations (Pa). Two-way wall forces count the constant-density projection and
viscosity (not the divergence-free projection, which vanishes for a liquid at rest).
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError, SimulationError
from ..kernels import dfsph as KD
from . import terms as T
from .wcsph import WCSPHSolver


class DFSPHSolver(WCSPHSolver):
    """DFSPH liquid. Arguments as :class:`WCSPHSolver` (but neighbor_skin defaults to 0), plus
    density_tolerance (mean relative density error, default 5e-4 = 0.05 %), divergence_tolerance
    (default 1e-3) and max_iterations per projection (default 100)."""

    def __init__(self, params, positions, *, density_tolerance: float = 5e-4, divergence_tolerance: float = 1e-3,
                 max_iterations: int = 100, stored_gradients: bool | None = None, host_loop: bool | None = None,
                 **kwargs):
        # a DFSPH step moves particles up to 0.2 dx = 0.1 H (its CFL limit), so skinned lists would
        # be rebuilt every sub-step anyway and only lengthen every loop: no skin by default
        kwargs.setdefault("neighbor_skin", 0.0)
        if not (0 < density_tolerance < 0.1 and 0 < divergence_tolerance < 0.1):
            raise InputError("DFSPHSolver: tolerances must be in (0, 0.1)")
        if max_iterations < 2:
            raise InputError("DFSPHSolver: max_iterations must be ≥ 2")
        super().__init__(params, positions, **kwargs)
        wp = self.wp
        dev = self.device
        self.density_tolerance = float(density_tolerance)
        self.divergence_tolerance = float(divergence_tolerance)
        self.max_iterations = int(max_iterations)
        self.alpha = wp.zeros(self.n, dtype=float, device=dev)
        self.drho = wp.zeros(self.n, dtype=float, device=dev)
        self.kappa = wp.zeros(self.n, dtype=float, device=dev)
        self.kappa_sum = wp.zeros(self.n, dtype=float, device=dev)
        self.kappa_rho = wp.zeros(self.n, dtype=float, device=dev)  # κ/ρ (stored-gradient path)
        self._err = wp.zeros(1, dtype=float, device=dev)
        # device-side loop control of the projections and their record (iterations, error) × 2
        self._iteration = wp.zeros(1, dtype=wp.int32, device=dev)
        self._correct = wp.zeros(1, dtype=wp.int32, device=dev)
        self._again = wp.zeros(1, dtype=wp.int32, device=dev)
        self._record = wp.zeros(4, dtype=float, device=dev)
        #: store what the projections' iterations share once per sub-step — the listed fluid pairs'
        #: kernel gradients and two wall sums per particle (kernels.dfsph.dfsph_density_gradients_alpha) —
        #: instead of recomputing them every iteration (default: on the CPU; equal up to rounding)
        self.stored_gradients = self.device.is_cpu if stored_gradients is None else bool(stored_gradients)
        self.grad_fluid = None
        self.wall_grad = wp.zeros(self.n, dtype=wp.vec3, device=dev)
        self.wall_rate = wp.zeros(self.n, dtype=float, device=dev)
        #: run the projections' loop control on the host (the CPU default: the same decisions as
        #: kernels.dfsph.dfsph_convergence, in float32, without its launch and the flag reads; not
        #: capturable, so the device keeps its device-side loop)
        self.host_loop = self.device.is_cpu if host_loop is None else bool(host_loop)
        if self.host_loop and not self.device.is_cpu:
            raise InputError("DFSPHSolver: host_loop=True needs the CPU device (a CUDA graph needs the device-side loop)")
        self._recorded = {}
        #: iterations of the last sub-step's projections and the density error they reached
        self.last_iterations = (0, 0)
        self.last_density_error = 0.0

    def _dt_limit(self, speed: float) -> float:
        return self.params.dt_limit(speed, incompressible=True)

    def _speed_growth(self, duration: float) -> float:
        # dt ∝ 1/U here: allow for free fall during the outer step, so dt stays below the limit
        return float(np.linalg.norm(self.gravity)) * duration

    def _speed_limit(self) -> float:
        return 100.0 * max(self.params.max_speed, 1e-6)

    def _project(self, mode: int, tolerance: float, slot: int):
        """Jacobi iterations of one projection, controlled on the device (capturable: the loop is a
        conditional graph node under capture, a host-checked loop otherwise). The iterations done and
        the mean relative error reached go to self._record[slot], [slot + 1]."""
        wp = self.wp
        p = self.params
        self.kappa_sum.zero_()
        scale = 1.0 / (self.n * p.rho0)
        if self.host_loop and not self.device.is_capturing:  # (a CPU graph records the device-side loop)
            self._project_on_host(mode, tolerance, slot, scale)
            return
        self._iteration.zero_()
        self._again.fill_(1)

        def correct():
            if self.stored_gradients:
                T.dfsph_correct_velocity_stored(wp, self, p)
                return
            T.dfsph_correct_velocity(wp, self, p)
            wp.launch(KD.accumulate, dim=self.n, inputs=[self.kappa_sum, self.kappa], device=self.device)

        def iterate():
            self._err.zero_()
            if self.stored_gradients:
                T.density_rate_stiffness_stored(wp, self, p, mode)
            else:
                T.density_rate(wp, self, p)
                wp.launch(KD.dfsph_stiffness, dim=self.n,
                          inputs=[self.rho, self.drho, self.alpha, p.rho0, self.dt, mode],
                          outputs=[self.kappa, self._err], device=self.device)
            wp.launch(KD.dfsph_convergence, dim=1,
                      inputs=[self._err, scale, tolerance, self.max_iterations, self._iteration],
                      outputs=[self._correct, self._again, self._record, slot], device=self.device)
            wp.capture_if(self._correct, on_true=correct)

        wp.capture_while(self._again, iterate)

    def _project_on_host(self, mode: int, tolerance: float, slot: int, scale: float):
        """:meth:`_project` with the loop control of ``dfsph_convergence`` decided here (CPU device:
        the arrays are host memory, every launch has finished when it returns), in the same
        float32 arithmetic, so the iterations and results are those of the device-side loop."""
        p = self.params
        err = self._err.numpy()  # views of the device arrays (CPU memory)
        record = self._record.numpy()
        f32 = np.float32
        it = 0
        e = f32(0.0)
        while True:
            err[0] = 0.0
            if self.stored_gradients:
                self._replay("rate", lambda rec: T.density_rate_stiffness_stored(self.wp, self, p, mode, record=rec),
                             mode)
            else:
                T.density_rate(self.wp, self, p)
                self.wp.launch(KD.dfsph_stiffness, dim=self.n, inputs=[self.rho, self.drho, self.alpha, p.rho0, self.dt, mode],
                               outputs=[self.kappa, self._err], device=self.device)
            e = f32(err[0]) * f32(scale)
            if (it >= 1 and e <= f32(tolerance)) or not np.isfinite(e):
                break
            if self.stored_gradients:
                self._replay("correct", lambda rec: T.dfsph_correct_velocity_stored(self.wp, self, p, record=rec))
            else:
                T.dfsph_correct_velocity(self.wp, self, p)
                self.wp.launch(KD.accumulate, dim=self.n, inputs=[self.kappa_sum, self.kappa], device=self.device)
            it += 1
            if it >= self.max_iterations:
                break
        record[slot] = it
        record[slot + 1] = e

    def _replay(self, name: str, launch, key=None):
        """Launch through a recorded ``wp.Launch`` (its arguments packed once: these launches repeat
        every iteration with the same arrays), recorded on first use; the records are dropped when
        the lists or the stored gradients are re-allocated (:meth:`_prepare`)."""
        k = (name, key)
        cmd = self._recorded.get(k)
        if cmd is None:
            cmd = self._recorded[k] = launch(True)
        cmd.launch()

    def _substeps(self, n, moving):
        wp = self.wp
        p = self.params
        g = wp.vec3(*self.gravity)
        two_way = [b for b in self.boundaries if b.two_way]
        for k in range(n):
            T.refresh_neighbor_lists(wp, self, any(moving))
            if self.stored_gradients:
                T.dfsph_density_gradients_alpha(wp, self, p)  # ρ and the stored gradients in one pass
            else:
                T.density(wp, self, p)
                T.dfsph_alpha(wp, self, p)
            self._project(1, self.divergence_tolerance, 0)
            self.a.zero_()
            T.viscous_acceleration(wp, self, p)
            T.kick(wp, self, g, self.damping)
            self._project(0, self.density_tolerance, 2)
            # pressure (Pa) of the constant-density projection, p_i = ρ_i Σ_iterations κ_i, for output
            wp.launch(KD.multiply, dim=self.n, inputs=[self.kappa_sum, self.rho], outputs=[self.p], device=self.device)
            if two_way:
                # the walls' share of that projection (ψ_b κ_i/ρ_i ∇W_ib = ψ_b p_i/ρ_i² ∇W_ib) and viscosity
                T.wall_forces(wp, self, p)
                for b in two_way:
                    T.scatter_wall_forces(wp, self, b)
            v_adv = T.advection_velocity(wp, self, p)
            T.drift(wp, self, v_adv)
            self._walls_to(moving)

    def _prepare(self, duration, n, moving):
        super()._prepare(duration, n, moving)
        self._recorded = {}  # arrays may have been re-allocated (lists grown): record the launches anew
        if self.stored_gradients:
            self._gradient_arrays()

    def _gradient_arrays(self):
        """(Re-)allocate the stored gradients to the lists' current capacities (they change only
        between outer steps)."""
        nl = self.nlists.lists
        if self.grad_fluid is None or self.grad_fluid.shape != nl.fluid.shape:
            self.grad_fluid = self.wp.zeros(nl.fluid.shape[0], dtype=self.wp.vec3, device=self.device)

    def _finish(self, duration, n, moving):
        it_div, _, it_rho, err = self._record.numpy().tolist()
        self.last_iterations = (int(it_div), int(it_rho))
        self.last_density_error = float(err)
        if err != err:
            raise SimulationError(f"DFSPH: non-finite density error in the sub-steps before t = {self.time + duration:.6g} s")
        super()._finish(duration, n, moving)
