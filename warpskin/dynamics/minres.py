"""Preconditioned MINRES on the step's KKT (saddle-point) system, written with Warp kernels (CPU or CUDA):
the device path of hard incompressibility (``ImplicitEulerSolver(model, linear_solver="minres")``).

The system K [ũ; λ] = [r̃; c], K = [Ã G̃ᵀ; G̃ −εI] (Ã = Pᵀ(M + θhC + θ²h²K)P SPD, G̃ the constraint rows,
ε the solver's ``kkt_regularisation``) is symmetric and indefinite (n positive, nc negative eigenvalues),
so CG does not apply. MINRES (Paige & Saunders 1975) is the short-recurrence Krylov method for symmetric
indefinite matrices: one K-product, one preconditioner application and two dot products an iteration,
fixed storage, and a residual norm that decreases monotonically and is known from the recurrence
(no extra product to check it). It needs a symmetric positive-definite preconditioner; here the block
diagonal M = diag(D, S) of Elman, Silvester & Wathen (2014, ch. 4): D the 3×3 diagonal blocks of Ã,
S_jj = g̃_jᵀ D⁻¹ g̃_j + ε the diagonal of the block-Jacobi Schur complement G̃ D⁻¹ G̃ᵀ + εI. (GMRES
would need a vector per iteration; MINRES with an exact Schur complement halves the iterations on the
tongue, see docs/dynamics.md, but needs a factorisation.)

All vectors and the recurrence scalars live on the model's device (float32, like :class:`~warpskin.
dynamics.cg.WarpCG`); the host uploads the matrix values, reads the residual estimate every
``check_every`` iterations (on CUDA the block of iterations is captured once as a graph and replayed),
and at the end reads the true residual ‖b − K x‖_{M⁻¹}, computed on the device.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import SimulationError


class WarpMINRES:
    """MINRES for an (n + nc)-square symmetric CSR matrix whose first n rows are dofs (n divisible by 3,
    3×3 block-Jacobi) and whose last nc rows are constraints (diagonal Schur preconditioner)."""

    def __init__(self, indptr, indices, n: int, nc: int, *, device, check_every: int = 25):
        import warp as wp

        from ..kernels import fem as kf
        from ..kernels import minres as km

        if n % 3:
            raise ValueError("WarpMINRES needs a dof count divisible by 3 (3x3 block-Jacobi)")
        self.wp, self.kf, self.km, self.device = wp, kf, km, device
        self.n, self.nc, self.N = n, nc, n + nc
        self.check_every = max(1, int(check_every))
        self.data = None
        self._set_pattern(indptr, indices)
        self.inv_blocks = wp.zeros(n // 3, dtype=wp.mat33, device=device)
        self.inv_sdiag = wp.zeros(max(nc, 1), dtype=float, device=device)
        z = lambda: wp.zeros(self.N, dtype=float, device=device)  # noqa: E731
        self.b, self.x, self.y, self.v, self.r1, self.r2, self.w, self.w2, self.tmp = (z() for _ in range(9))
        self.scal = wp.zeros(km.NSCAL, dtype=float, device=device)
        self.graph = None
        self.iterations = 0
        self.residual = 0.0  # recurrence estimate ‖r‖_{M⁻¹}/‖b‖_{M⁻¹}
        self.true_residual = 0.0
        self.dot_threads = max(1, min(self.N, 4096)) if device.is_cuda else max(1, self.N // 256)

    def _set_pattern(self, indptr, indices):
        wp = self.wp
        self._indptr_np = np.asarray(indptr, dtype=np.int32).copy()
        self._indices_np = np.asarray(indices, dtype=np.int32).copy()
        self.indptr = wp.array(self._indptr_np, dtype=wp.int32, device=self.device)
        self.indices = wp.array(self._indices_np, dtype=wp.int32, device=self.device)
        self.data = wp.zeros(len(indices), dtype=float, device=self.device)
        self.graph = None

    def set_matrix(self, K):
        """Values of K (scipy CSR with sorted indices); a changed pattern is re-uploaded. The preconditioner
        (3×3 block inverses, Schur diagonal) is rebuilt on the device."""
        wp, kf, km, dev = self.wp, self.kf, self.km, self.device
        if not (np.array_equal(K.indptr, self._indptr_np) and np.array_equal(K.indices, self._indices_np)):
            self._set_pattern(K.indptr, K.indices)
        self.data.assign(np.asarray(K.data, dtype=np.float32))
        wp.launch(kf.diag_block_inverse, self.n // 3, inputs=[self.indptr, self.indices, self.data],
                  outputs=[self.inv_blocks], device=dev)
        if self.nc:
            wp.launch(km.schur_diag_inverse, self.nc, inputs=[self.indptr, self.indices, self.data, self.inv_blocks,
                                                              self.n], outputs=[self.inv_sdiag], device=dev)

    def _prec(self, r, z):
        self.wp.launch(self.km.saddle_prec_apply, self.n // 3 + self.nc,
                       inputs=[self.inv_blocks, self.inv_sdiag, self.n // 3, r], outputs=[z], device=self.device)

    def _dot(self, a, b, slot):
        self.wp.launch(self.kf.dot_accumulate, self.dot_threads, inputs=[a, b, self.scal, slot, self.N,
                                                                          self.dot_threads], device=self.device)

    def _iterate(self):
        wp, kf, km, dev, N = self.wp, self.kf, self.km, self.device, self.N
        for _ in range(self.check_every):
            wp.launch(km.minres_lanczos_v, N, inputs=[self.scal, self.y], outputs=[self.v], device=dev)
            wp.launch(kf.csr_mv, N, inputs=[self.indptr, self.indices, self.data, self.v], outputs=[self.y],
                      device=dev)
            wp.launch(km.minres_lanczos_a, N, inputs=[self.scal, self.r1], outputs=[self.y], device=dev)
            self._dot(self.v, self.y, km.ALFA)
            wp.launch(km.minres_lanczos_b, N, inputs=[self.scal], outputs=[self.y, self.r1, self.r2], device=dev)
            self._prec(self.r2, self.y)
            self._dot(self.r2, self.y, km.BETA2)
            wp.launch(km.minres_rotation, 1, inputs=[self.scal], device=dev)
            wp.launch(km.minres_update_x, N, inputs=[self.scal, self.v], outputs=[self.w2, self.w, self.x],
                      device=dev)

    def solve(self, b: np.ndarray, x0: np.ndarray | None = None, *, rtol: float = 1e-6, max_iter: int = 5000):
        """Solve K x = b on the device (float32) from x0 (warm start); returns x (float64 host copy). Stops
        when ‖b − K x‖_{M⁻¹} ≤ rtol ‖b‖_{M⁻¹} (the recurrence's estimate, read every ``check_every``
        iterations) or after max_iter (rounded up to check_every); then ``iterations``, ``residual``
        (estimate) and ``true_residual`` (recomputed from x) are set."""
        wp, kf, km, dev, N = self.wp, self.kf, self.km, self.device, self.N
        self.b.assign(np.asarray(b, dtype=np.float32))
        self.x.assign(np.zeros(N, np.float32) if x0 is None else np.asarray(x0, dtype=np.float32))
        self.scal.zero_()
        self._prec(self.b, self.tmp)
        self._dot(self.b, self.tmp, km.BREF)
        wp.launch(kf.csr_mv, N, inputs=[self.indptr, self.indices, self.data, self.x], outputs=[self.tmp], device=dev)
        wp.launch(kf.residual, N, inputs=[self.b, self.tmp], outputs=[self.r1], device=dev)
        wp.copy(self.r2, self.r1)
        self._prec(self.r1, self.y)
        self._dot(self.r1, self.y, km.BETA2)
        wp.launch(km.minres_init, 1, inputs=[self.scal], device=dev)
        self.w.zero_()
        self.w2.zero_()
        s = self.scal.numpy()
        bref = max(float(s[km.BREF]), 0.0)
        target = rtol * np.sqrt(bref)
        it = 0
        while it < max_iter and bref > 0 and s[km.PHIBAR] > target:
            if dev.is_cuda:
                if self.graph is None:
                    with wp.ScopedCapture(device=dev) as cap:
                        self._iterate()
                    self.graph = cap.graph
                wp.capture_launch(self.graph)
            else:
                self._iterate()
            it += self.check_every
            s = self.scal.numpy()
            if not np.isfinite(s[km.PHIBAR]):
                break
        self.iterations = it
        self.residual = float(s[km.PHIBAR] / np.sqrt(bref)) if bref > 0 else 0.0
        # the true residual (float32 rounding makes the recurrence drift from it)
        wp.launch(kf.csr_mv, N, inputs=[self.indptr, self.indices, self.data, self.x], outputs=[self.tmp], device=dev)
        wp.launch(kf.residual, N, inputs=[self.b, self.tmp], outputs=[self.r1], device=dev)
        self._prec(self.r1, self.y)
        self._dot(self.r1, self.y, km.TRUE)
        t = float(self.scal.numpy()[km.TRUE])
        self.true_residual = float(np.sqrt(max(t, 0.0) / bref)) if bref > 0 else 0.0
        if not np.isfinite(t):
            self.true_residual = float("nan")
        return self.x.numpy().astype(np.float64)


def minres_refusal(model, *, assembly: str, refactor_every: int, kkt_reuse: int) -> str | None:
    """None if ``linear_solver="minres"`` handles this model and these options, else why not (one line)."""
    if model.joints:
        return ("linear_solver='minres' does not handle joints (their rows, limits and position projection need "
                "rigid bodies in the device solve); use linear_solver='direct'")
    if any(b.kind == "dynamic" for b in model.bodies):
        return ("linear_solver='minres' handles FEM nodes only (dynamic rigid bodies are not in its block "
                "preconditioner); use linear_solver='direct'")
    if assembly != "host":
        return "linear_solver='minres' needs assembly='host' (the KKT matrix is assembled on the host)"
    if refactor_every != 1 or kkt_reuse != 1:
        return ("refactor_every and kkt_reuse reuse a direct factorisation; linear_solver='minres' has none "
                "(leave them at 1)")
    return None


def make_minres_solver(solver, Ared, Gred, G, ub):
    """The step's ``solve(rr) -> ũ`` (with ``.kkt(rr, c) -> (ũ, λ)`` and ``.many``) for
    :class:`~warpskin.dynamics.solver.ImplicitEulerSolver` with ``linear_solver="minres"``: K assembled on
    the host (float32 values), solved by :class:`WarpMINRES` on the model's device, warm-started from the
    last step's (ũ, λ). When the recurrence has converged but the true residual exceeds 10 × ``cg_rtol``
    (float32 rounding), it restarts from x (up to ``solver.minres_restarts`` times). Non-convergence
    within ``cg_max_iter`` iterations, or a true residual still over 10 × ``cg_rtol``, raises
    SimulationError with the step and the residual."""
    n = solver.nred
    nc = 0 if Gred is None else Gred.shape[0]
    if n == 0:
        solver._last_lambda = None
        return lambda rr: np.zeros(0)
    if nc:
        reg = solver._kkt_regularisation(Ared, Gred)
        if reg is None:
            reg = sp.csr_matrix((nc, nc))
        K = sp.bmat([[Ared, Gred.T], [Gred, reg]], format="csr")
    else:
        K = sp.csr_matrix(Ared)
    K.sort_indices()
    mr = getattr(solver, "_minres", None)
    if mr is None or mr.n != n or mr.nc != nc:
        mr = solver._minres = WarpMINRES(K.indptr, K.indices, n, nc, device=solver.model.device)
        solver._minres_x = np.zeros(n + nc)
    mr.set_matrix(K)
    step = getattr(solver, "_current_step", 0)
    cr = -(G @ ub) if nc else np.zeros(0)
    targets = getattr(solver, "_constraint_targets", None)
    if targets is not None and nc:
        cr = cr + targets

    def kkt(rr, c, x0=None):
        b = np.concatenate([rr, c])
        x = solver._minres_x if x0 is None else x0
        its = 0
        for _ in range(1 + solver.minres_restarts):
            # a restart from x re-syncs the recurrence with the true residual (float32 drift)
            x = mr.solve(b, x, rtol=solver.cg_rtol, max_iter=solver.cg_max_iter - its)
            its += mr.iterations
            if mr.true_residual <= 10.0 * solver.cg_rtol or not mr.residual <= solver.cg_rtol:
                break
        mr.iterations = its
        solver.last_cg_iterations = its
        solver.last_minres_residual = mr.true_residual
        if not (mr.residual <= solver.cg_rtol and mr.true_residual <= 10.0 * solver.cg_rtol):
            raise SimulationError(
                f"step {step}: the MINRES saddle-point solve ({n} dofs, {nc} constraints) did not converge in "
                f"{mr.iterations} iterations: relative residual {mr.true_residual:.3g} (recurrence estimate "
                f"{mr.residual:.3g}) > cg_rtol {solver.cg_rtol:g}; raise cg_max_iter or cg_rtol (float32 reaches "
                "~1e-6), or use linear_solver='direct'")
        return x[:n], x[n:]

    def solve(rr):
        ur, lam = kkt(rr, cr)
        solver._minres_x = np.concatenate([ur, lam])
        solver._last_lambda = lam if nc else None
        return ur

    def many(R):
        """ũ (n, k) for right-hand sides R (n, k), one MINRES solve each (cold start)."""
        return np.stack([kkt(R[:, j], cr, np.zeros(n + nc))[0] for j in range(R.shape[1])], axis=1)

    solve.kkt = lambda rr, c: kkt(rr, c, np.zeros(n + nc))
    solve.many = many
    return solve
