"""The step's constraint rows (joints + hard incompressibility) and the incompressibility drift projection.

Mixed into :class:`~warpskin.dynamics.solver.ImplicitEulerSolver`. Rows are stacked joints first, then
incompressibility (element rows, then nodal rows, per element set); speculative joint limits are appended
by the step. Targets c of G u⁺ = c:

* joints: 0 (their position error is projected after the step);
* incompressibility, ``stabilization="projection"`` (ArtiSynth): 0 with G at the start of the step, then
  a mass-weighted projection of the end-of-step positions onto φ = 0;
* incompressibility, ``stabilization="velocity"``: G_k u_k − φ_k/(θh) at the Newton iterate k, so that the
  linearised φ(x⁺) = 0 in the same solve.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from ..errors import InputError, SimulationError
from .incompressibility import IncompressibilityRows
from .rigid import quat_exp, quat_mul


class ConstraintMixin:
    def _build_incompressibility(self):
        m = self.model
        free = np.ones(m.node_count, bool)
        free[list(m.attachments.keys())] = False
        self._incomp = []
        for es, codes in zip(m.element_sets, m.element_incomp or []):
            if np.any(codes):
                rows = IncompressibilityRows(es, codes, free, self.ndof)
                if rows.count:
                    self._incomp.append(rows)
        self.incompressibility_count = sum(r.count for r in self._incomp)
        nc = self.incompressibility_count + sum(len(self._joint_rows_count(j)) for j in m.joints)
        if self._incomp and nc >= self.nred:
            raise InputError(f"hard incompressibility over-constrains the model: {nc} constraints on {self.nred} free "
                             "dofs (the mesh locks); use a finer mesh, incompressibility='nodal' for tets, or 'off'")

    @staticmethod
    def _joint_rows_count(j):
        n = {"fixed": 6, "spherical": 3, "revolute": 5, "planar": 3}.get(j["kind"], 0)
        return range(n)

    def _incomp_rows(self, x):
        """(G (nc, ndof), φ (nc,)) of all incompressibility constraints at node positions x (n, 3)."""
        if not self._incomp:
            return None, None
        self._x_dev.assign(x.astype(np.float32 if self.model.scalar == "float32" else np.float64))
        Gs, phis = zip(*(r.rows(self._x_dev) for r in self._incomp))
        if len(Gs) == 1:
            return Gs[0], phis[0]
        return sp.vstack(Gs).tocsr(), np.concatenate(phis)

    def _constraint_rows(self, x, bp, bq, u_k, u_n, h, first):
        """Rows G (nc, ndof) and targets c (nc,) of this Newton iterate's KKT solve (see module docstring)."""
        Gj, _ = self._joint_rows(bp, bq)
        if not self._incomp:
            return Gj, (None if Gj is None else np.zeros(Gj.shape[0]))
        cache = self._step_cache
        th = self.theta
        if self.stabilization == "projection":
            if first or "G_inc" not in cache:
                cache["G_inc"], cache["phi_inc"] = self._incomp_rows(x)
            Gi = cache["G_inc"]
            ci = np.zeros(Gi.shape[0])
        else:
            Gi, phi = self._incomp_rows(x)
            ci = Gi @ u_k - phi / (th * h)
            if first:
                cache["phi_inc"] = phi
        if Gj is None:
            return Gi, ci
        return sp.vstack([Gj, Gi]).tocsr(), np.concatenate([np.zeros(Gj.shape[0]), ci])

    def _project_incompressibility(self, x, bp, bq, s_in, kin, step, iterations=2):
        """Mass-weighted projection onto φ = 0 (ArtiSynth's GlobalMass position correction):
        [M̃ G̃ᵀ; G̃ 0] [Δũ; μ] = [0; −φ(x)], x += P Δũ (attached nodes re-placed); with a diagonal M̃ via
        the Schur complement (G̃ M̃⁻¹ G̃ᵀ) μ' = −φ (sparse direct), Δũ = M̃⁻¹ G̃ᵀ μ'."""
        for _ in range(iterations):
            G, phi = self._incomp_rows(x)
            scale = np.abs(np.concatenate([r.rest_volume for r in self._incomp])).max()
            if np.abs(phi).max() <= 1e-12 * scale:
                break
            P, Mt, minv = self._projection_mass(x, bp, bq)
            Gr = (G @ P).tocsr()
            reg = self._kkt_regularisation(Mt, Gr)
            try:
                if minv is not None:  # diagonal M̃: Schur complement G̃ M̃⁻¹ G̃ᵀ (SPD), factorised (sparse, nc × nc)
                    WG = Gr.T.multiply(minv[:, None]).tocsc()
                    if self.kkt_reuse > 1:  # PCG on G̃ M̃⁻¹ G̃ᵀ preconditioned by an earlier Cholesky of it
                        mu = self._schur_solve(Gr, WG, reg, -phi, step)
                    else:
                        mu = self._spd_solve((Gr @ WG - reg).tocsc(), -phi)
                    sol = np.asarray(WG @ mu).ravel()
                else:
                    K = sp.bmat([[Mt, Gr.T], [Gr, reg]], format="csc")
                    sol = spla.splu(K).solve(np.concatenate([np.zeros(self.nred), -phi]))[: self.nred]
            except RuntimeError as e:
                raise SimulationError(f"step {step}: the incompressibility projection is singular ({e}): the volume "
                                      "constraints are redundant for this mesh and its attachments") from e
            du = P @ sol
            x += du[: self.n3].reshape(-1, 3)
            for b in np.flatnonzero(self.dyn):
                d = self._body_dofs(b)
                bp[b] += du[d[:3]]
                bq[b] = quat_mul(quat_exp(du[d[3:]]), bq[b])
                bq[b] /= np.linalg.norm(bq[b])
            self._place_attached(x, bp, bq, s_in.node_q)

    def _projection_mass(self, x, bp, bq):
        """(P, M̃ = Pᵀ M P, 1/diag(M̃) when M̃ is diagonal else None), kept while P is constant and no body is
        dynamic (M̃ then depends on nothing that moves)."""
        cached = getattr(self, "_proj_mass", None)
        if cached is not None:
            return cached
        P = self._build_P(x, bp)
        Mt = self._mass_reduced(P, bq)
        mdiag = Mt.diagonal()
        minv = 1.0 / mdiag if (Mt - sp.diags(mdiag)).count_nonzero() == 0 else None
        out = (P, Mt, minv)
        if self._P_static and not np.any(self.dyn):
            self._proj_mass = out
        return out

    #: the projection's PCG (with ``kkt_reuse`` > 1): relative residual, and the iterations past which the
    #: Schur complement is refactorised (at the next solve; at once when PCG has not converged by 3× that)
    projection_rtol = 1e-10
    projection_refactor_iterations = 6

    def _spd_factor(self, S):
        """(factorisation with .solve, S as factorised) of the projection's SPD Schur complement."""
        if self._kkt_backend() == "pardiso":  # Cholesky, the pattern's analysis kept across calls
            from .pardiso import SymmetricFactorCache

            if getattr(self, "_pardiso_proj_cache", None) is None:
                self._pardiso_proj_cache = SymmetricFactorCache(mtype=2, threads=self.pardiso_threads)
            return self._pardiso_proj_cache.factor(S)
        return spla.splu(S, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0, options=dict(SymmetricMode=True)), S

    def _schur_solve(self, Gr, WG, reg, b, step):
        """S⁻¹ b for S = G̃ M̃⁻¹ G̃ᵀ − reg without forming S: PCG (matrix-free S v = G̃ (M̃⁻¹ G̃ᵀ v) − reg v) to
        ``projection_rtol``, preconditioned by the Cholesky of an earlier step's S (up to ``kkt_reuse`` steps
        old); S is formed and refactorised when the factorisation is that old, when the last PCG needed more
        than ``projection_refactor_iterations``, or when PCG stalls. ``projection_factorisations`` and
        ``projection_pcg_iterations`` count."""
        from .krylov import pcg

        c = getattr(self, "_schur_cache", None)
        if c is not None and c["n"] == Gr.shape[0] and step - c["step"] < self.kkt_reuse and not c["stale"]:
            rd = reg.diagonal()
            x, its, rel = pcg(lambda v: Gr @ (WG @ v) - rd * v, b, c["lu"].solve, rtol=self.projection_rtol,
                              max_iter=3 * self.projection_refactor_iterations)
            self.projection_pcg_iterations = getattr(self, "projection_pcg_iterations", 0) + its
            if rel <= self.projection_rtol:
                c["stale"] = its > self.projection_refactor_iterations
                return x
        S = (Gr @ WG - reg).tocsc()
        x = self._spd_solve(S, b)  # factorises S (PARDISO: the shared handle, kept as the preconditioner)
        self._schur_cache = dict(lu=self._last_spd_lu, n=Gr.shape[0], step=step, stale=False)
        self.projection_factorisations = getattr(self, "projection_factorisations", 0) + 1
        return x

    def _spd_solve(self, S, b):
        """S⁻¹ b for the projection's SPD Schur complement S (nc × nc): a sparse LDLᵀ (SuperLU, symmetric
        mode, no pivoting; or PARDISO's Cholesky with ``kkt_backend`` "pardiso") checked by the residual and refined; it replaces a Jacobi-CG that needed ~200
        iterations (the Q1-P0 Schur complement is ill-conditioned)."""
        lu, S = self._spd_factor(S)
        self._last_spd_lu = lu
        x = lu.solve(b)
        nb = np.linalg.norm(b)
        for _ in range(3):
            r = b - S @ x
            if not np.linalg.norm(r) > 1e-12 * nb:
                break
            x += lu.solve(r)
        return x

    def _mass_reduced(self, P, bq):
        m = self.model
        if getattr(self, "_M_nodes", None) is None:
            self._M_nodes = (m.consistent_mass if m.consistent_mass is not None
                             else sp.diags(np.repeat(m.node_mass, 3)))
        blocks = [self._M_nodes]
        from .rigid import quat_to_matrix

        for b, body in enumerate(m.bodies):
            R = quat_to_matrix(bq[b])
            Mb = np.zeros((6, 6))
            Mb[:3, :3] = body.mass * np.eye(3)
            Mb[3:, 3:] = R @ body.inertia @ R.T
            blocks.append(sp.csr_matrix(Mb))
        M = sp.block_diag(blocks, format="csr")
        return (P.T @ M @ P).tocsc()

    def _record_pressures(self, h):
        """``last_pressure`` (nc_inc,) Pa, positive in compression: p = −λ/h of the incompressibility rows."""
        if not self._incomp:
            return
        lam = self._step_cache.get("lambda")
        nj = sum(len(self._joint_rows_count(j)) for j in self.model.joints)
        if lam is None:
            self.last_pressure = np.zeros(self.incompressibility_count)
            return
        self.last_pressure = -np.asarray(lam[nj: nj + self.incompressibility_count]) / h

    def incompressibility_volumes(self, state):
        """(current, rest) volumes (m³) of the constrained elements (element rows) of every set, concatenated."""
        cur, rest = [], []
        for r in self._incomp:
            self._x_dev.assign(state.node_q.astype(np.float32 if self.model.scalar == "float32" else np.float64))
            v = r.volumes(self._x_dev)
            cur.append(v)
            rest.append(r.rest_volume)
        return (np.concatenate(cur), np.concatenate(rest)) if cur else (np.zeros(0), np.zeros(0))
