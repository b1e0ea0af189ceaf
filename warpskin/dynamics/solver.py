"""Linearised implicit backward Euler for FEM nodes and rigid bodies with bilateral joints.

Per step (h = dt), with generalised velocities u (module :mod:`~warpskin.dynamics.model`):

    (M + h C + h² K) u⁺ = M u + h f(x) [+ h² K u_k for extra Newton iterations],  C = α M + β K,

a Newton step of the backward-Euler residual (like ArtiSynth's ConstrainedBackwardEuler). Attachments
(node fixed to the world, to a body, or embedded in an element) are eliminated: u = P ũ + ū, where P
holds each attachment's G (e.g. [I −[r]×] for a body) and ū the prescribed (kinematic) velocities; the
reduced system Pᵀ A P ũ = Pᵀ(b − A ū) is solved together with the joints' velocity constraints
G u⁺ = 0 (KKT). Rigid-body gyroscopic terms use a momentum-consistent fixed point
I_w(q⁺) ω⁺ = I_w(q) ω + h τ (a few back-substitutions with the same factorisation). After the step,
joint position errors are projected out (the paper's eq. 1): (G W Gᵀ) μ = −φ, Δq = W Gᵀ μ.

Linear solvers: ``"direct"`` (SciPy SuperLU; ``direct_method`` "splu-sym" = MMD(AᵀA+A) ordering in
symmetric mode, or "superlu" = default COLAMD), ``"cg"`` (Warp-kernel block-Jacobi PCG, no joints) and
``"minres"`` (Warp-kernel preconditioned MINRES on the KKT system: hard incompressibility on the device,
no joints; :mod:`~warpskin.dynamics.minres`).
"""

from __future__ import annotations

import time

import numpy as np
import scipy.sparse as sp

from ..errors import InputError, SimulationError
from .assembly import AssemblyMixin
from .attachments import AttachmentMixin
from .forces import ForcesMixin
from .joints import JointsMixin
from .linear_solve import LinearSolveMixin, StepSystem
from .minres import minres_refusal
from .rigid import quat_exp, quat_mul, quat_to_matrix
from .step_constraints import ConstraintMixin

#: integrator name → θ of the θ-method (ArtiSynth's ConstrainedBackwardEuler and Trapezoidal)
INTEGRATORS = {"backward-euler": 1.0, "trapezoidal": 0.5}


class ImplicitEulerSolver(AssemblyMixin, AttachmentMixin, ForcesMixin, JointsMixin, ConstraintMixin,
                          LinearSolveMixin):
    """``solver.step(state_in, state_out, control, dt)`` advances one implicit step.

    Options: ``integrator`` "backward-euler" (default; ArtiSynth's ConstrainedBackwardEuler) or
    "trapezoidal" (ArtiSynth's Trapezoidal); ``newton_iterations`` (solves per step; with ``newton_tol``
    the most, iterating until the relative residual ≤ newton_tol, else SimulationError naming the step,
    residual and element); ``stabilization`` of hard-incompressibility drift, "projection" (ArtiSynth's
    GlobalMass) or "velocity" (−φ/(θh) in the velocity rows); ``kkt_reuse`` k > 1 reuses a KKT
    (constraint) factorisation for up to k steps as the preconditioner of GMRES on each step's own system
    (solved to the true relative residual ``kkt_rtol`` = 1e-9, so the step is unchanged to that tolerance;
    refactorised the step after a solve needs more than ``kkt_refactor_iterations`` = 8 GMRES iterations, and at
    once when GMRES stalls), and with hard incompressibility the projection's Schur-complement Cholesky likewise
    as the preconditioner of CG (:mod:`~warpskin.dynamics.krylov`);
    ``kkt_backend`` the KKT factorisation with hard incompressibility: "pardiso" (MKL PARDISO LDLᵀ, symbolic
    analysis once, numeric factorisation per step; optional dependency pypardiso), "superlu" (SciPy, ordered and
    factorised every step) or "auto" (PARDISO when installed).

    After a step, ``solver.step_system`` (:class:`~warpskin.dynamics.linear_solve.StepSystem`) holds
    that step's factorised system (for extra right-hand sides) and :meth:`exciter_force_columns` the
    generalised force of each exciter; ``last_pressure`` the incompressibility pressures (Pa).
    """

    def __init__(self, model, *, linear_solver: str = "direct", direct_method: str = "splu-sym",
                 newton_iterations: int = 1, gyro_iterations: int = 4, projection_iterations: int = 4,
                 cg_rtol: float = 1e-6, cg_max_iter: int = 5000, check_inversion: bool = True,
                 refactor_every: int = 1, assembly: str = "host", integrator: str = "backward-euler",
                 newton_tol: float | None = None, stabilization: str = "projection", kkt_reuse: int = 1,
                 kkt_backend: str = "auto", kkt_rtol: float = 1e-9, kkt_refactor_iterations: int = 8):
        if kkt_backend not in ("auto", "pardiso", "superlu"):
            raise InputError(f"kkt_backend must be 'auto', 'pardiso' or 'superlu', got {kkt_backend!r}")
        if kkt_backend == "pardiso":
            from .pardiso import available

            if not available():
                raise InputError("kkt_backend='pardiso' needs MKL PARDISO: pip install pypardiso (warpskin[fast]), "
                                 "or use kkt_backend='superlu'")
        self.kkt_backend = kkt_backend
        if isinstance(kkt_reuse, bool) or not isinstance(kkt_reuse, (int, np.integer)) or kkt_reuse < 1:
            raise InputError(f"kkt_reuse must be an integer >= 1 (steps a KKT factorisation serves), got {kkt_reuse!r}")
        if not (isinstance(kkt_rtol, (int, float)) and 0 < kkt_rtol <= 1e-6):
            raise InputError(f"kkt_rtol must be a relative residual in (0, 1e-6] (the reused-factorisation GMRES solves "
                             f"are exact to it), got {kkt_rtol!r}")
        if isinstance(kkt_refactor_iterations, bool) or not isinstance(kkt_refactor_iterations, (int, np.integer)) \
                or kkt_refactor_iterations < 0:
            raise InputError(f"kkt_refactor_iterations must be an integer >= 0 (GMRES iterations past which a reused "
                             f"factorisation is refreshed), got {kkt_refactor_iterations!r}")
        self.kkt_rtol = float(kkt_rtol)
        self.kkt_refactor_iterations = int(kkt_refactor_iterations)
        if integrator not in INTEGRATORS:
            raise InputError(f"integrator must be one of {', '.join(map(repr, INTEGRATORS))}, got {integrator!r}")
        self.integrator = integrator
        self.theta = INTEGRATORS[integrator]
        if newton_tol is not None and not newton_tol > 0:
            raise InputError(f"newton_tol must be > 0 (relative residual) or None, got {newton_tol!r}")
        self.newton_tol = None if newton_tol is None else float(newton_tol)
        if stabilization not in ("projection", "velocity"):
            raise InputError(f"stabilization must be 'projection' or 'velocity', got {stabilization!r}")
        self.stabilization = stabilization
        has_incomp = any(np.any(c) for c in (model.element_incomp or []))
        if has_incomp and linear_solver == "cg":
            raise InputError("hard incompressibility makes the step a saddle-point (KKT) system, which the CG solver "
                             "does not handle; use linear_solver='minres' (device) or 'direct'")
        if linear_solver == "minres":
            why = minres_refusal(model, assembly=assembly, refactor_every=refactor_every, kkt_reuse=kkt_reuse)
            if why:
                raise InputError(why)
        if (has_incomp or self.theta != 1.0) and assembly != "host":
            raise InputError("assembly='device' supports only backward Euler without hard incompressibility; "
                             "use assembly='host'")
        if self.theta != 1.0 and refactor_every != 1 and not has_incomp:  # (incompressible: mapped below)
            raise InputError("refactor_every > 1 (frozen matrix) supports only backward Euler; use kkt_reuse to reuse "
                             "factorisations with the trapezoidal integrator")
        if has_incomp and refactor_every > 1:
            # a frozen matrix would also freeze the volume constraints: reuse the factorisation instead, as the
            # preconditioner of an exact (GMRES) solve of each step's own KKT system; with PARDISO a fresh
            # factorisation is cheaper than that GMRES (tongue swallow: 8-18 iterations at lag 1-4, stalling
            # past 30 every ~2 steps; docs/dynamics.md), so the step then refactorises
            from .pardiso import available

            if not (kkt_backend == "pardiso" or (kkt_backend == "auto" and available())):
                kkt_reuse = max(int(kkt_reuse), int(refactor_every))
            refactor_every = 1
        if linear_solver not in ("direct", "cg", "minres"):
            raise InputError(f"linear_solver must be 'direct', 'cg' or 'minres', got {linear_solver!r}")
        if direct_method not in ("splu-sym", "superlu"):
            raise InputError(f"direct_method must be 'splu-sym' or 'superlu', got {direct_method!r}")
        if newton_iterations < 1:
            raise InputError("newton_iterations must be >= 1")
        if linear_solver == "cg" and model.joints:
            raise InputError("the CG solver does not handle joints (KKT systems are indefinite); use 'direct'")
        if refactor_every < 1:
            raise InputError("refactor_every must be >= 1")
        if refactor_every > 1 and (model.joints or any(b.kind == "dynamic" for b in model.bodies)):
            raise InputError("refactor_every > 1 (frozen system matrix) is only for models without dynamic bodies"
                             " or joints")
        self.refactor_every = int(refactor_every)
        self.kkt_reuse = int(kkt_reuse)
        if assembly not in ("host", "device"):
            raise InputError(f"assembly must be 'host' or 'device', got {assembly!r}")
        if assembly == "device" and (linear_solver != "cg" or newton_iterations != 1 or refactor_every != 1):
            raise InputError("assembly='device' needs linear_solver='cg', newton_iterations=1, refactor_every=1")
        self.assembly = assembly
        self._frozen = None  # (A, P, solve, step) of the last factorisation
        self.model = model
        self.linear_solver, self.direct_method = linear_solver, direct_method
        self.newton_iterations, self.gyro_iterations = newton_iterations, gyro_iterations
        self.projection_iterations = projection_iterations
        self.cg_rtol, self.cg_max_iter = cg_rtol, cg_max_iter
        self.check_inversion = check_inversion
        import warp as wp

        self.wp = wp
        m = model
        self.n3 = 3 * m.node_count
        self.ndof = m.dof_count
        self.dyn = np.array([b.kind == "dynamic" for b in m.bodies], dtype=bool)
        self._vec3 = wp.vec3 if m.scalar == "float32" else wp.vec3d
        self._x_dev = wp.zeros(m.node_count, dtype=self._vec3, device=m.device)
        self._build_patterns()
        self._build_reduction_static()
        self._build_incompressibility()
        self._has_limits = any(j["kind"] == "revolute" and j.get("limits") is not None for j in m.joints)
        self.step_system = None
        self.last_pressure = np.zeros(0)
        self.last_newton_iterations = 0
        self.last_newton_residual = None
        self._cg = None
        self._device_step = None
        if assembly == "device":
            from .device_step import DeviceFemStep

            self._device_step = DeviceFemStep(model, rtol=cg_rtol, max_iter=cg_max_iter)
        self.timings = {}
        #: wall time (s) per phase of the assembled step, summed over steps: "forces" (FEM element kernel,
        #: fibres, springs, muscles), "assembly" (A, Pᵀ A P, constraint rows), "factor" (KKT / system
        #: factorisation), "solve" (back-substitutions), "projection" (incompressibility drift); reset freely
        self.phase_times = dict.fromkeys(("forces", "assembly", "factor", "solve", "projection"), 0.0)
        self.last_cg_iterations = 0
        #: optional callable(**system) -> (ndof,) generalised force (N) or None, called once per linear
        #: solve of a step, after the system is factorised and before it is solved, with the step's
        #: system: ``solver``, ``solve`` (reduced rhs -> reduced u; affine), ``A`` (ndof × ndof), ``P``
        #: (ndof × nred), ``ub`` (ndof,), ``rhs`` (ndof,), ``x``, ``bp``, ``bq`` (the configuration), ``h``,
        #: ``force_scale`` (how an end-of-step force enters ``rhs``: θ h, i.e. h for backward Euler), ``control``, ``step``; ``force_scale`` ×
        #: what it returns is added to ``rhs`` (u = P solve(Pᵀ(rhs − A ub)) + ub). Used by
        #: :class:`warpskin.dynamics.tracking.TrackingController` (H from this factorisation).
        self.step_hook = None

    def step(self, state_in, state_out, control, dt: float):
        """Advance ``state_in`` by ``dt`` (s) into ``state_out`` (may be the same object)."""
        m = self.model
        h = float(dt)
        if not h > 0:
            raise InputError(f"time step must be > 0 s, got {dt}")
        if self._device_step is not None:
            if getattr(control, "generalized_forces", None) is not None:
                raise InputError("the device (matrix-free) step does not take control.generalized_forces; "
                                 "use the default assembled solver for nodal loads")
            self._apply_bundle_activations(control)
            self._device_step.step(state_in, state_out, h)
            self.last_cg_iterations = self._device_step.iterations
            return
        s_in = state_in
        step = s_in.step
        self._current_step = step
        t1 = s_in.time + h
        th = self.theta
        kin = {}
        for b, body in enumerate(m.bodies):
            if body.kind == "kinematic":
                kin[b] = body.path.velocity(s_in.time, t1)
        self._apply_bundle_activations(control)
        if m.stiffening is not None and m.stiffening(m, control):
            self._frozen = None  # material changed: refactorise
        u_n = np.concatenate([s_in.node_qd.ravel(), s_in.body_qd.ravel()])
        # first Newton iterate: the one whose end-of-step configuration is the start (x0 + h(θu + (1−θ)u_n) = x0)
        u = -(1.0 - th) / th * u_n
        u_prev = u
        self._step_cache = {}
        tol = self.newton_tol
        n_solves = self.newton_iterations
        self.last_newton_iterations = 0
        self.last_newton_residual = None
        for it in range(n_solves + (1 if tol is not None else 0)):
            check_only = tol is not None and it == n_solves
            for backtrack in range(6):
                if it == 0:
                    x, bp, bq = s_in.node_q.copy(), s_in.body_q[:, :3].copy(), s_in.body_q[:, 3:].copy()
                    self._place_attached(x, bp, bq, s_in.node_q)
                else:
                    x, bp, bq = self._poses_from(s_in, th * u + (1.0 - th) * u_n, h, kin)
                try:
                    u_new, res = self._solve_once(s_in, u_n, u, x, bp, bq, kin, control, h, step,
                                                  check=self.check_inversion, first=it == 0,
                                                  residual=tol is not None and it > 0, solve=not check_only)
                    break
                except SimulationError:
                    if it == 0 or backtrack == 5:
                        raise
                    u = 0.5 * (u_prev + u)  # the Newton iterate inverted an element: halve the update
            if res is not None:
                self.last_newton_residual = res[0]
                if res[0] <= tol:
                    break
                if check_only:
                    raise SimulationError(
                        f"step {step}: Newton did not converge in {n_solves} iterations (relative residual "
                        f"{res[0]:.3g} > newton_tol {tol:g}; largest at node {res[1]}{res[2]}); reduce dt or raise "
                        "newton_iterations")
            u_prev, u = u, u_new
            self.last_newton_iterations = it + 1
        # update the state: x⁺ = x + h (θ u⁺ + (1 − θ) u)
        x, bp, bq = self._poses_from(s_in, th * u + (1.0 - th) * u_n, h, kin)
        self._project_positions(bp, bq)
        self._place_attached(x, bp, bq, s_in.node_q)
        if self._incomp and self.stabilization == "projection":
            t0 = time.perf_counter()
            self._project_incompressibility(x, bp, bq, s_in, kin, step)
            self.phase_times["projection"] += time.perf_counter() - t0
        self._record_pressures(h)
        vn = u[: self.n3].reshape(-1, 3).copy()
        for nd, a in m.attachments.items():
            if a[0] == "body":
                b = a[1]
                d = self._body_dofs(b)
                vn[nd] = u[d[:3]] + np.cross(u[d[3:]], x[nd] - bp[b])
            elif a[0] == "world":
                vn[nd] = 0.0
        for nd in self._embedded:
            a = m.attachments[nd]
            vn[nd] = a[3] @ vn[a[2]]
        if not (np.all(np.isfinite(x)) and np.all(np.isfinite(u))):
            bad = np.flatnonzero(~np.isfinite(x).all(axis=1))
            where = f"node {int(bad[0])}" if len(bad) else "a rigid body"
            raise SimulationError(f"step {step}: the solution is not finite at {where} (unstable: reduce dt)")
        state_out.node_q = x
        state_out.node_qd = vn
        state_out.body_q = np.hstack([bp, bq]) if m.body_count else np.zeros((0, 7))
        state_out.body_qd = u[self.n3:].reshape(-1, 6).copy()
        for b in kin:
            state_out.body_qd[b, :3], state_out.body_qd[b, 3:] = kin[b][0], kin[b][1]
        state_out.time = t1
        state_out.step = step + 1

    def _apply_bundle_activations(self, control):
        """FEM bundle activations (direct + exciters), clamped to [0, 1], into the fibre sets."""
        m = self.model
        if m.fibre_sets:
            act = np.asarray(control.bundle_activation, dtype=np.float64)
            if len(m.exciter_names):
                act = act + m.exciter_gains @ np.asarray(control.exciter_activation, dtype=np.float64)
            for fs, a in zip(m.fibre_sets, np.clip(act, 0.0, 1.0)):
                fs.act.fill_(float(a))

    def _solve_once(self, s_in, u_n, u_k, x, bp, bq, kin, control, h, step, check, first=True, residual=False,
                    solve=True):
        """One Newton solve of the θ-method about the iterate u_k (configuration x = x0 + h(θ u_k + (1−θ) u_n)):

            [M + hθ C + hθ² h K] u = M u_n + hθ f(x) + h(1−θ) f(x0) − h(1−θ) C u_n + θ² h² K u_k,
            G u = c (joints 0, limits, incompressibility),

        with f the elastic, fibre, muscle, spring, external and gravity forces (damping C u is implicit).
        Returns (u_full, residual info or None); ``residual`` also returns the relative residual of u_k
        (‖Pᵀ(A u_k − rhs) + G̃ᵀλ_prev‖ / max(‖Pᵀ h f‖, ‖Pᵀ M u_n‖)) with the node where it is largest."""
        m = self.model
        th = self.theta
        frozen = self._frozen is not None and step - self._frozen[3] < self.refactor_every
        pt = self.phase_times
        t0 = time.perf_counter()
        f, kvals = self._fem_forces(x, step, check, stiffness=not frozen)
        if frozen:  # modified Newton: reuse the last factorised matrix, forces only (backward Euler only)
            A, P, solve_, _ = self._frozen
            fb = np.zeros(self.ndof)
            fb[: self.n3] = f + (np.repeat(m.node_mass, 3).reshape(-1, 3) * m.gravity).ravel()
            self._line_forces(x, bp, bq, control, fb, h)
            if m.consistent_mass is not None:
                Mu = m.consistent_mass @ u_n[: self.n3]
            else:
                Mu = np.repeat(m.node_mass, 3) * u_n[: self.n3]
            rhs = np.zeros(self.ndof)
            rhs[: self.n3] = Mu
            rhs += h * fb
            ub = self._ubar(x, bp, kin)
            rhs = self._hooked_rhs(solve_, A, P, ub, rhs, x, bp, bq, h, h, control, step)
            return P @ solve_(P.T @ (rhs - A @ ub)) + ub, None
        fb = np.zeros(self.ndof)
        fb[: self.n3] = f
        fb[: self.n3] += (np.repeat(m.node_mass, 3).reshape(-1, 3) * m.gravity).ravel() if m.node_count else 0.0
        line = self._line_forces(x, bp, bq, control, fb, h)
        t1 = time.perf_counter()
        pt["forces"] += t1 - t0
        self._force_config = (x.copy(), bp.copy(), bq.copy())
        a_h = th * h  # ∂x⁺/∂u⁺
        # triplet values: kau (θ² h² K, for the Newton right-hand side), dv (damping C) and mb (mass and body
        # inertia, on the mass/body triplets only); the matrix is mb + kau + θh dv, summed per CSR entry by T
        T, T_mb, mb_slices = self._triplet_sums()
        kau = np.zeros(len(self._trip_rows))
        dv = np.zeros(len(self._trip_rows))
        mb = np.empty(T_mb.shape[1])
        Iw_n = {}
        Mu_n = np.zeros(self.ndof)
        for tag, a, b in self._groups:
            if tag == "mass":
                mb[mb_slices[tag]] = self._mass_vals
                dv[a:b] = self._alpha_trip * self._mass_vals
            elif tag[0] in ("fem", "fibre"):
                kv = kvals[tag]
                beta = self._beta_trip[tag[1] if tag[0] == "fem" else tag]
                kau[a:b] = th * h * a_h * kv
                dv[a:b] = beta * kv
            elif tag[0] == "body":
                bi = tag[1]
                body = m.bodies[bi]
                R = quat_to_matrix(s_in.body_q[bi, 3:])
                Iw = R @ body.inertia @ R.T
                Iw_n[bi] = Iw
                Db = np.zeros((6, 6))
                Db[:3, :3] = body.mass * body.linear_damping * np.eye(3)
                Db[3:, 3:] = body.angular_damping * Iw
                Mb = np.zeros((6, 6))
                Mb[:3, :3] = body.mass * np.eye(3)
                Mb[3:, 3:] = Iw
                mb[mb_slices[tag]] = Mb.ravel()
                dv[a:b] = Db.ravel()
                d = self._body_dofs(bi)
                Mu_n[d[:3]] = body.mass * u_n[d[:3]]
                Mu_n[d[3:]] = Iw @ u_n[d[3:]]
                fb[d[:3]] += body.mass * m.gravity
            else:
                K, D = line[tag]
                kau[a:b] = th * h * a_h * K
                dv[a:b] = D
        if m.consistent_mass is not None:
            Mu_n[: self.n3] = (1.0 * m.consistent_mass) @ u_n[: self.n3]
        else:
            Mu_n[: self.n3] = np.repeat(m.node_mass, 3) * u_n[: self.n3]
        Kd = T @ kau  # θ² h² K per CSR entry
        Dd = T @ dv  # C per CSR entry
        data = Kd + th * h * Dd + T_mb @ mb
        A = sp.csr_matrix((data, self._A_indices, self._A_indptr), shape=(self.ndof, self.ndof))
        # the matrix's parts per CSR entry of A (for messages on an indefinite step matrix): mass, θ² h² K,
        # θ h β K (the FEM's stiffness-proportional damping) and the rest of θ h C
        dv_beta = np.zeros(len(dv))
        for tag, a, b in self._groups:
            if tag != "mass" and tag[0] in ("fem", "fibre"):
                dv_beta[a:b] = dv[a:b]
        Db = T @ dv_beta
        self._matrix_parts = {"mass": T_mb @ mb, "stiffness θ²h²K": Kd, "stiffness damping θhβK": th * h * Db,
                              "other damping": th * h * (Dd - Db)}
        cache = self._step_cache
        if first:
            cache["f0"] = fb.copy()
            cache["Cu0"] = (sp.csr_matrix((Dd, self._A_indices, self._A_indptr), shape=A.shape) @ u_n
                            if th < 1.0 else None)
        rhs = Mu_n + th * h * fb
        if th < 1.0:
            rhs += (1.0 - th) * h * (cache["f0"] - cache["Cu0"])
        if np.any(u_k):
            rhs += sp.csr_matrix((Kd, self._A_indices, self._A_indptr), shape=A.shape) @ u_k
        P = self._build_P(x, bp)
        ub = self._ubar(x, bp, kin)
        Ared = self._reduce(A, P)
        G, targets = self._constraint_rows(x, bp, bq, u_k, u_n, h, first)
        res = None
        if residual:
            r = P.T @ (A @ u_k - rhs)
            lam = cache.get("lambda")
            if G is not None and lam is not None and len(lam) == G.shape[0]:
                r += (G @ P).T @ lam
            scale = max(np.linalg.norm(P.T @ (h * fb)), np.linalg.norm(P.T @ Mu_n), 1e-300)
            full = np.abs(P @ r)[: self.n3].reshape(-1, 3).sum(axis=1) if self.n3 else np.zeros(0)
            node = int(np.argmax(full)) if len(full) else -1
            res = (float(np.linalg.norm(r) / scale), node, self._element_of(node))
        if not solve:
            return None, res
        dyn_bodies = [b for b in np.flatnonzero(self.dyn)]
        self._constraint_targets = targets
        Gred = None if G is None else G @ P
        t2 = time.perf_counter()
        pt["assembly"] += t2 - t1
        solve_ = self._make_solver(Ared, Gred, G, ub)
        t3 = time.perf_counter()
        pt["factor"] += t3 - t2
        # the end-of-step forces enter the right-hand side with θ h (h for backward Euler)
        rhs = self._hooked_rhs(solve_, A, P, ub, rhs, x, bp, bq, h, th * h, control, step)
        t4 = time.perf_counter()
        u_full = self._gyro_solves(solve_, rhs, A, P, ub, s_in, u_n, Iw_n, dyn_bodies, h)
        pt["solve"] += time.perf_counter() - t4
        if self._has_limits:
            lim = self._violated_limits(bq, theta_rate=lambda row: row @ (th * u_full + (1 - th) * u_n), h=h)
            if lim:  # speculative unilateral limits: stop exactly at the limit this step
                rows = sp.csr_matrix(np.array([r for _, r, _, _ in lim]))
                G = rows if G is None else sp.vstack([G, rows]).tocsr()
                lt = [((v - ang) / h - (1 - th) * (r @ u_n)) / th for _, r, v, ang in lim]
                targets = np.concatenate([np.zeros(0) if targets is None else targets, lt])
                self._constraint_targets = targets
                solve_ = self._make_solver(Ared, G @ P, G, ub)
                u_full = self._gyro_solves(solve_, rhs, A, P, ub, s_in, u_n, Iw_n, dyn_bodies, h)
        self._constraint_targets = None
        cache["lambda"] = getattr(self, "_last_lambda", None)
        self.step_system = StepSystem(A=A, P=P, ub=ub, G=G, targets=targets, rhs=rhs, h=h, theta=th,
                                      kkt=getattr(solve_, "kkt", None), nred=self.nred)
        if self.refactor_every > 1:
            self._frozen = (A, P, solve_, step)
        return u_full, res

    def _triplet_sums(self):
        """(T (nnz(A), triplets) CSR with T @ w = the per-entry sums of triplet values w, T restricted to the
        mass and body triplets, {tag: slice of those columns}), built once."""
        if getattr(self, "_trip_T", None) is None:
            n = len(self._trip_rows)
            T = sp.csr_matrix((np.ones(n), (self._trip_map, np.arange(n))), shape=(len(self._A_indices), n))
            cols, slices, k = [], {}, 0
            for tag, a, b in self._groups:
                if tag == "mass" or tag[0] == "body":
                    cols.append(np.arange(a, b))
                    slices[tag] = slice(k, k + b - a)
                    k += b - a
            idx = np.concatenate(cols) if cols else np.zeros(0, np.int64)
            self._trip_T = (T, T.tocsc()[:, idx].tocsr(), slices)
        return self._trip_T

    def _element_of(self, node):
        """", element e of set k" naming an element that contains ``node`` (for messages), or ""."""
        for k, es in enumerate(self.model.element_sets):
            hit = np.flatnonzero((es.elements_np == node).any(axis=1))
            if len(hit):
                return f" (in {es.kind} element {int(hit[0])})"
        return ""

    def _hooked_rhs(self, solve, A, P, ub, rhs, x, bp, bq, h, force_scale, control, step):
        """rhs plus what ``step_hook`` adds (see its attribute docstring)."""
        if self.step_hook is None:
            return rhs
        extra = self.step_hook(solver=self, solve=solve, A=A, P=P, ub=ub, rhs=rhs, x=x, bp=bp, bq=bq, h=h,
                               force_scale=force_scale, control=control, step=step)
        return rhs if extra is None else rhs + force_scale * extra

    def _gyro_solves(self, solve, rhs, A, P, ub, s_in, u_n, Iw_n, dyn_bodies, h):
        m = self.model
        u_full = None
        omega = {b: u_n[self._body_dofs(b)[3:]] for b in dyn_bodies}
        for g in range(max(1, self.gyro_iterations if dyn_bodies else 1)):
            r = rhs.copy()
            for b in dyn_bodies:
                qn = s_in.body_q[b, 3:]
                q1 = quat_mul(quat_exp(h * (self.theta * omega[b] + (1 - self.theta) * u_n[self._body_dofs(b)[3:]])), qn)
                R1 = quat_to_matrix(q1)
                Iw1 = R1 @ m.bodies[b].inertia @ R1.T
                r[self._body_dofs(b)[3:]] -= (Iw1 - Iw_n[b]) @ omega[b]
            rr = P.T @ (r - A @ ub)
            ured = solve(rr)
            u_full = P @ ured + ub
            for b in dyn_bodies:
                omega[b] = u_full[self._body_dofs(b)[3:]]
        return u_full
