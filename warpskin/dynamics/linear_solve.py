"""The step's linear solve: the reduced system Ã ũ = r̃, or the KKT system
[Ã Gᵀ; G 0] [ũ; λ] = [r̃; c] with constraint rows G (joints, limits, incompressibility).

Mixed into :class:`~warpskin.dynamics.solver.ImplicitEulerSolver`. Direct: SciPy SuperLU; iterative:
Warp-kernel block-Jacobi PCG (SPD systems only).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import SimulationError
from .cg import WarpCG
from .minres import make_minres_solver



def _lu_solve(lu, b):
    """``lu.solve(b)`` for b (n,) or (n, k). SciPy's SuperLU solves several right-hand sides together
    3–6× slower per column than one at a time (measured with SciPy 1.17 on a 3375-dof 3-D system:
    35 against 5.6 ms a column for 27 columns), so its columns go one by one; PARDISO takes them together."""
    if isinstance(lu, spla.SuperLU) and b.ndim == 2 and b.shape[1] > 1:
        out = np.empty(b.shape, dtype=np.result_type(b.dtype, np.float64))
        for j in range(b.shape[1]):
            out[:, j] = lu.solve(np.ascontiguousarray(b[:, j]))
        return out
    return lu.solve(b)


@dataclass
class StepSystem:
    """The linear system of a solver's last Newton solve, kept for extra right-hand sides (e.g. an
    inverse-tracking controller's response columns) without refactorising.

    ``A`` (ndof, ndof) CSR: M + θh C + θ²h² K at the step's configuration; ``P`` (ndof, nred) the
    attachment map (u = P ũ + ū); ``ub`` (ndof,) the prescribed velocities ū; ``G`` (nc, ndof) the
    constraint rows (joints, incompressibility, active limits) or None; ``targets`` (nc,) their c in
    G u = c; ``rhs`` (ndof,) the step's right-hand side; ``h`` (s), ``theta`` the θ of the θ-method;
    ``kkt(rr, cr) -> (ũ, λ)`` the factorised reduced system.
    """

    A: object
    P: object
    ub: np.ndarray
    G: object
    targets: np.ndarray
    rhs: np.ndarray
    h: float
    theta: float
    kkt: object
    nred: int

    def solve(self, rhs, constraint_rhs=None, *, prescribed: bool = False):
        """Solve A u = rhs − Gᵀλ, G u = constraint_rhs with the step's factorisation.

        ``rhs`` (ndof,) or (ndof, k) in momentum units (N·s, e.g. h × a force column); ``constraint_rhs``
        (nc,) / (nc, k), default 0 (homogeneous constraints: the response of the constrained system);
        ``prescribed`` adds the prescribed velocities ū (False: pure response, ū = 0). Returns
        (u (ndof[, k]), λ (nc[, k]) impulses). The step's own solution is ``solve(step_system.rhs,
        step_system.targets, prescribed=True)`` (before gyroscopic corrections of rigid bodies)."""
        if self.kkt is None:
            raise SimulationError("this solver's last step kept no factorisation (frozen or device path)")
        rhs = np.asarray(rhs, dtype=np.float64)
        cols = rhs.reshape(rhs.shape[0], -1)
        nc = 0 if self.G is None else self.G.shape[0]
        cr = np.zeros((nc, cols.shape[1])) if constraint_rhs is None else \
            np.asarray(constraint_rhs, np.float64).reshape(nc, -1)
        U, L = [], []
        for j in range(cols.shape[1]):
            r = cols[:, j]
            c = cr[:, j]
            if prescribed:
                r = r - self.A @ self.ub
                if nc:
                    c = c - self.G @ self.ub
            ur, lam = self.kkt(self.P.T @ r, c)
            u = self.P @ ur + (self.ub if prescribed else 0.0)
            U.append(u)
            L.append(lam)
        U, L = np.stack(U, axis=1), np.stack(L, axis=1)
        if rhs.ndim == 1:
            return U[:, 0], L[:, 0]
        return U, L


class _CheckedPardiso:
    """x = K⁻¹ b with a shared PARDISO handle (:class:`~warpskin.dynamics.pardiso.SymmetricFactorCache`),
    exact to ``rtol``: the true residual of every solve is checked and refined (4 steps at most), else
    SimulationError. The handle holds one matrix's factorisation at a time; a solve with an older step's
    object refactorises it for that step's K (a StepSystem kept past its step stays exact)."""

    def __init__(self, cache, K, rtol, fallback=None):
        self.cache, self.rtol = cache, rtol
        self.ldl, self.K = cache.factor(K)
        cache.owner = self
        #: () -> (factor with .solve, refine): the SuperLU factorisation of K, used for a right-hand side whose
        #: refinement stalls above rtol (an ill-conditioned step); made once, when first needed
        self.fallback, self._lu = fallback, None

    def raw_solve(self, b):
        """K⁻¹ b from the factorisation alone (no residual check): a preconditioner."""
        if getattr(self.cache, "owner", None) is not self:
            self.ldl, self.K = self.cache.factor(self.K)
            self.cache.owner = self
        return self.ldl.solve(b)

    def solve(self, b):
        if getattr(self.cache, "owner", None) is not self:
            self.ldl, self.K = self.cache.factor(self.K)
            self.cache.owner = self
        ldl = self.ldl
        x = ldl.solve(b)
        nb = np.linalg.norm(b, axis=0)
        for _ in range(4):
            r = b - self.K @ x
            if np.all(np.linalg.norm(r, axis=0) <= self.rtol * nb):
                return x
            x += ldl.solve(r)
        bad = float(np.max(np.linalg.norm(b - self.K @ x, axis=0) / np.where(nb > 0, nb, 1.0)))
        if bad <= self.rtol:
            return x
        if self.fallback is not None:  # refinement stalled: this step's SuperLU factorisation, refined
            if self._lu is None:
                self._lu = self.fallback()
            lu, _ = self._lu
            y = _lu_solve(lu, b)
            for _ in range(3):
                y += _lu_solve(lu, b - self.K @ y)
            bad2 = float(np.max(np.linalg.norm(b - self.K @ y, axis=0) / np.where(nb > 0, nb, 1.0)))
            if bad2 <= max(self.rtol, 1e-9):  # the SuperLU path's own acceptance (LinearSolveMixin._superlu_kkt)
                return y
            bad = min(bad, bad2)
        raise SimulationError(f"the KKT solve did not converge (relative residual {bad:.3g} > {self.rtol:g} after "
                              f"refinement with PARDISO and with SuperLU; {ldl.perturbed} perturbed pivots): the step's "
                              "matrix is too ill-conditioned (a near-singular element or contact)")


class LinearSolveMixin:
    #: relative size of the −εI block that keeps the KKT system solvable when constraint rows are redundant
    #: (e.g. Q1-P0 checkerboard pressure modes of a confined hex mesh); like Pardiso's perturbed pivots in
    #: ArtiSynth. ε = kkt_regularisation × mean ‖G̃ row‖² / mean diag(Ã) (the scale of the Schur complement
    #: G̃ Ã⁻¹ G̃ᵀ), so it perturbs the multipliers by ~1e-10 relative. 0 disables it (redundant rows then fail with SimulationError).
    kkt_regularisation = 1e-8

    def _kkt_regularisation(self, Ared, Gred):
        if not self.kkt_regularisation or not getattr(self, "_incomp", None):
            return None  # joints only: exact, as before
        nc = Gred.shape[0]
        dA = np.abs(Ared.diagonal()).mean() if Ared.shape[0] else 1.0
        if sp.isspmatrix_csr(Gred):  # ‖row‖² straight from the CSR arrays (no product matrix)
            g2 = np.bincount(np.repeat(np.arange(nc), np.diff(Gred.indptr)), weights=Gred.data ** 2, minlength=nc)
        else:
            g2 = np.asarray(Gred.multiply(Gred).sum(axis=1)).ravel()
        g2 = g2[g2 > 0].mean() if np.any(g2 > 0) else 1.0
        return sp.diags(np.full(nc, -self.kkt_regularisation * g2 / dA))

    def _factor(self, K):
        if self.direct_method == "splu-sym" and K is not None:
            return spla.splu(K.tocsc(), permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                             options=dict(SymmetricMode=True))
        return spla.splu(K.tocsc())

    #: reuse a KKT factorisation for up to this many steps as the preconditioner of GMRES on the current
    #: system (exact to ``kkt_rtol``; refactorised when GMRES stalls); 1 refactorises every solve
    kkt_reuse = 1
    #: relative true residual ‖b − K x‖/‖b‖ of the reused-factorisation GMRES solves
    kkt_rtol = 1e-9
    #: a GMRES solve needing more iterations than this marks the factorisation for refactorisation next step
    kkt_refactor_iterations = 8
    #: GMRES gives up after this many iterations (the step then refactorises and solves directly)
    kkt_max_iterations = 30
    #: linear_solver="minres": restarts from the last iterate when float32 rounding left the true residual
    #: above 10 × cg_rtol (warpskin/dynamics/minres.py)
    minres_restarts = 2

    #: direct solver of the KKT systems with hard incompressibility: "pardiso" (MKL PARDISO LDLᵀ, the pattern's
    #: analysis done once and only the numeric factorisation per step; needs pypardiso), "superlu" (SciPy
    #: SuperLU, ordered and factorised every step: the reference) or "auto" (PARDISO when it is installed)
    kkt_backend = "auto"
    #: MKL threads of the PARDISO factorisations and solves (1: the step on one core, as issue 12 asks; set
    #: it before the first step, e.g. to the cores of a machine that has them free)
    pardiso_threads = 1

    def _kkt_backend(self):
        if self.kkt_backend == "auto":
            from . import pardiso

            return "pardiso" if pardiso.available() else "superlu"
        return self.kkt_backend

    def _factor_kkt(self, K, nc):
        """Factorisation of a KKT matrix → (object with .solve, refine). With hard incompressibility:
        PARDISO (``kkt_backend``; residual-checked, see :class:`_CheckedPardiso`) or SuperLU in symmetric
        mode with MMD ordering and no pivoting (the −εI block keeps it quasi-definite) checked by iterative
        refinement, else SuperLU with partial pivoting. Joint-only systems (no −εI block) keep SuperLU's
        default."""
        if getattr(self, "_incomp", None) and self._kkt_backend() == "pardiso":
            f = self._pardiso_kkt(K, nc)
            if f.ldl.perturbed == 0:
                return f, False
            # perturbed pivots (redundant constraints, e.g. a confined mesh's checkerboard pressure modes):
            # refinement would fix the residual but not the multipliers' component along the near-null modes,
            # which the −εI block sets; SuperLU's unperturbed LDLᵀ below resolves it
            self.kkt_fallbacks = getattr(self, "kkt_fallbacks", 0) + 1
        if not getattr(self, "_incomp", None):
            try:
                return spla.splu(K), False
            except RuntimeError as e:
                raise SimulationError(f"the step's KKT system ({self.nred} dofs, {nc} constraints) is singular "
                                      f"({e}): redundant joint constraints") from e
        return self._superlu_kkt(K, nc)

    def _superlu_kkt(self, K, nc):
        """SuperLU factorisation of a KKT matrix with hard incompressibility → (factor, refine): symmetric mode,
        MMD ordering and no pivoting (quasi-definite with the −εI block) if a probe solve refines to 1e-9,
        else partial pivoting."""
        try:
            lu = spla.splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True))
            probe = np.random.default_rng(0).standard_normal(K.shape[0])
            x = lu.solve(probe)
            for _ in range(3):
                x += lu.solve(probe - K @ x)
            if np.abs(K @ x - probe).max() <= 1e-9 * np.abs(probe).max():
                return lu, True
        except RuntimeError:
            pass
        try:
            return spla.splu(K, permc_spec="COLAMD", diag_pivot_thresh=0.1, options=dict(SymmetricMode=True)), False
        except RuntimeError as e:
            raise SimulationError(f"the step's KKT system ({self.nred} dofs, {nc} constraints) is singular ({e}):"
                                  " redundant constraints (joints, or volume constraints of elements whose free"
                                  " dofs are shared)") from e

    def _pardiso_kkt(self, K, nc):
        """This step's PARDISO factorisation of K (symmetric): the pattern's analysis is kept across steps
        (redone when the pattern changes; ``kkt_analyses`` counts them)."""
        from .pardiso import SymmetricFactorCache

        cache = getattr(self, "_pardiso_kkt_cache", None)
        if cache is None:
            cache = self._pardiso_kkt_cache = SymmetricFactorCache(mtype=-2, threads=self.pardiso_threads,
                                                                   constraints_from=self.nred)
        try:
            def fallback():
                self.kkt_fallbacks = getattr(self, "kkt_fallbacks", 0) + 1
                return self._superlu_kkt(K, nc)
            return _CheckedPardiso(cache, K, min(self.kkt_rtol, 1e-10), fallback=fallback)
        except SimulationError as e:
            raise SimulationError(f"the step's KKT system ({self.nred} dofs, {nc} constraints): {e}") from e

    @property
    def kkt_analyses(self):
        """How many PARDISO symbolic analyses the KKT solves needed (1 while the pattern stays)."""
        c = getattr(self, "_pardiso_kkt_cache", None)
        return 0 if c is None else c.analyses

    def _kkt_solver(self, K, nc):
        """b ↦ K⁻¹ b for this step's KKT matrix: a fresh factorisation (refined), or, with kkt_reuse > 1,
        GMRES (:func:`~warpskin.dynamics.krylov.fgmres`) on K preconditioned by the factorisation of an
        earlier step's K, to the true relative residual ``kkt_rtol``. Refactorised (this step's K) when the
        factorisation is ``kkt_reuse`` steps old, when the last solve needed more than
        ``kkt_refactor_iterations`` (then at the next step), or at once when GMRES does not reach
        ``kkt_rtol`` within ``kkt_max_iterations``; every step while a ``step_hook`` is set. Counters: ``last_kkt_gmres_iterations``,
        ``kkt_gmres_iterations`` (sum), ``kkt_gmres_solves``, ``kkt_factorisations``."""
        from .krylov import fgmres

        step = getattr(self, "_current_step", 0)
        cache = getattr(self, "_kkt_cache", None)
        # a step hook (the tracking controller) takes many solves of the step's system (its H columns): those
        # stay direct solves with this step's own factorisation, as without reuse
        reuse = self.kkt_reuse > 1 and cache is not None and cache["shape"] == K.shape and \
            step - cache["step"] < self.kkt_reuse and not cache.get("stale", False) and \
            getattr(self, "step_hook", None) is None
        st = {"K": K}  # this step's own factorisation, once made

        def refactor():
            lu, refine = self._factor_kkt(K, nc)
            self._kkt_cache = dict(lu=lu, refine=refine, shape=K.shape, step=step, K=K)
            self.kkt_factorisations = getattr(self, "kkt_factorisations", 0) + 1
            st["lu"], st["refine"] = lu, refine

        def direct(b):
            lu, refine = st["lu"], st["refine"]
            x = _lu_solve(lu, b)
            if refine:
                for _ in range(2):
                    x += _lu_solve(lu, b - K @ x)
            return x

        if not reuse:
            refactor()
            direct.many = direct
            return direct
        lu0 = cache["lu"]
        prec = getattr(lu0, "raw_solve", lu0.solve)  # the old factor alone (no refinement against the old K)

        def iterative(b):
            if "lu" in st:  # this step already refactorised (GMRES stalled on an earlier right-hand side)
                return direct(b)
            x, its, rel = fgmres(lambda v: K @ v, b, prec, rtol=self.kkt_rtol, max_iter=self.kkt_max_iterations)
            self.last_kkt_gmres_iterations = its
            self.kkt_gmres_iterations = getattr(self, "kkt_gmres_iterations", 0) + its
            self.kkt_gmres_solves = getattr(self, "kkt_gmres_solves", 0) + 1
            if not rel <= self.kkt_rtol:  # stalled: refactorise this step's matrix and solve directly
                refactor()
                return direct(b)
            if its > self.kkt_refactor_iterations:
                cache["stale"] = True  # converged, but the factorisation is getting old: refactorise next step
            return x

        def many(B):  # several right-hand sides: the direct solve with this step's own factorisation
            if "lu" not in st:
                refactor()
            return direct(B)

        iterative.many = many
        return iterative

    def _kkt_matrix(self, Ared, Gred, reg):
        """K = [Ã G̃ᵀ; G̃ reg] (CSC). While the patterns of Ã and G̃ repeat (every step of a model whose
        attachments are fixed), K's pattern is reused and only its values are gathered (no sp.bmat)."""
        if reg is None:
            return sp.bmat([[Ared, Gred.T], [Gred, None]], format="csc")
        Ared = Ared.tocsr()
        Gred = Gred.tocsr()
        keys = (Ared.indptr, Ared.indices, Gred.indptr, Gred.indices)
        c = getattr(self, "_kkt_pattern", None)
        if c is None or len(c["keys"]) != len(keys) or not all(
                a.shape == b.shape and np.array_equal(a, b) for a, b in zip(c["keys"], keys)):
            na, ng = Ared.nnz, Gred.nnz
            # the pattern with each entry's source index + 1 as its value (no entry is zero, none is dropped)
            ia = sp.csr_matrix((np.arange(1, na + 1, dtype=np.float64), Ared.indices, Ared.indptr), shape=Ared.shape)
            ig = sp.csr_matrix((np.arange(na + 1, na + ng + 1, dtype=np.float64), Gred.indices, Gred.indptr),
                               shape=Gred.shape)
            ir = sp.diags(np.arange(na + ng + 1, na + ng + Gred.shape[0] + 1, dtype=np.float64))
            Ki = sp.bmat([[ia, ig.T], [ig, ir]], format="csc")
            Ki.sort_indices()
            self._kkt_pattern = c = dict(keys=tuple(k.copy() for k in keys), src=Ki.data.astype(np.int64) - 1,
                                         indices=Ki.indices, indptr=Ki.indptr, shape=Ki.shape)
        data = np.concatenate([Ared.data, Gred.data, reg.diagonal()])[c["src"]]
        K = sp.csc_matrix((data, c["indices"], c["indptr"]), shape=c["shape"])
        K.has_sorted_indices = True
        return K

    def _make_solver(self, Ared, Gred, G, ub):
        if self.linear_solver == "minres":  # device saddle-point solve (warpskin/dynamics/minres.py)
            return make_minres_solver(self, Ared, Gred, G, ub)
        if Gred is not None and Gred.shape[0]:
            nc = Gred.shape[0]
            K = self._kkt_matrix(Ared, Gred, self._kkt_regularisation(Ared, Gred))
            kkt_solve = self._kkt_solver(K, nc)
            cr = -(G @ ub)
            targets = getattr(self, "_constraint_targets", None)
            if targets is not None:
                cr = cr + targets

            def kkt(rr, c):
                sol = kkt_solve(np.concatenate([rr, c]))
                return sol[: self.nred], sol[self.nred:]

            def solve(rr):
                ur, lam = kkt(rr, cr)
                self._last_lambda = lam
                return ur

            def many(R):
                """ũ (nred, k) for right-hand sides R (nred, k), one multi-RHS direct solve (contact responses)."""
                B = np.vstack([R, np.repeat(cr[:, None], R.shape[1], axis=1)])
                return kkt_solve.many(B)[: self.nred]
            solve.kkt = kkt
            solve.many = many
            return solve
        self._last_lambda = None
        if self.nred == 0:
            return lambda rr: np.zeros(0)
        if self.linear_solver == "direct":
            lu = self._factor(Ared)

            def solve(rr):
                return lu.solve(rr)
            solve.kkt = lambda rr, c: (lu.solve(rr), np.zeros(0))
            return solve
        # Warp PCG
        Ared.sort_indices()
        if self._cg is None or self._cg.n != self.nred:
            self._cg = WarpCG(Ared.indptr, Ared.indices, self.nred, device=self.model.device)
            self._cg_x = np.zeros(self.nred)
        diag = np.zeros((self.nred // 3, 3, 3))
        Ac = Ared.tocoo()
        blk = (Ac.row // 3 == Ac.col // 3)
        np.add.at(diag, (Ac.row[blk] // 3, Ac.row[blk] % 3, Ac.col[blk] % 3), Ac.data[blk])
        self._cg.set_matrix(Ared.data, diag)

        def solve(rr):
            x = self._cg.solve(rr, self._cg_x, rtol=self.cg_rtol, max_iter=self.cg_max_iter)
            self.last_cg_iterations = self._cg.iterations
            self._cg_x = x
            return x
        return solve
