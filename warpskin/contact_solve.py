"""The contact solve of :class:`~warpskin.coupling.CoupledSolver`: tangents, the Schur-complement
responses Y = A⁻¹ Nᵀ, projected Gauss–Seidel on the contact LCP (on an active set of the contacts),
and the contact arrays."""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp


def _tangents(n):
    """Two unit tangents (k, 3) each, orthogonal to the unit normals n (k, 3) and to each other."""
    a = np.where(np.abs(n[:, :1]) < 0.9, np.array([[1.0, 0.0, 0.0]]), np.array([[0.0, 1.0, 0.0]]))
    t1 = np.cross(n, a)
    t1 /= np.linalg.norm(t1, axis=1, keepdims=True)
    return t1, np.cross(n, t1)



def _contact_responses(base, Nred, nred):
    """Y = A⁻¹ Nredᵀ (nred, rows): the velocity response to a unit impulse on each contact row, from
    the affine solve ``base`` (y = A⁻¹ r + y0). A row touches only the reduced dofs of the few nodes
    or bodies of its contact, so when the contacts touch fewer dofs than there are rows (many
    contacts on a few faces), Y = Z N_Sᵀ with Z = A⁻¹ E_S the solves for the touched dofs S only."""
    y0 = base(np.zeros(nred))
    Nc = Nred.tocsc()
    touched = np.flatnonzero(np.diff(Nc.indptr))
    rows = Nred.shape[0]
    many = getattr(base, "many", None)  # a multi-RHS solve of the same (KKT) system, when the base offers one
    if len(touched) < rows and many is not None:
        E = np.zeros((nred, len(touched)))
        E[touched, np.arange(len(touched))] = 1.0
        Z = many(E) - y0[:, None]
        return np.asarray((Nc[:, touched] @ Z.T).T)
    if many is not None:
        return many(Nred.toarray().T) - y0[:, None]
    if len(touched) < rows:
        Z = np.empty((nred, len(touched)))
        e = np.zeros(nred)
        for j, c in enumerate(touched):
            e[c] = 1.0
            Z[:, j] = base(e) - y0
            e[c] = 0.0
        return np.asarray((Nc[:, touched] @ Z.T).T)
    dense = Nred.toarray()
    return np.stack([base(dense[i]) - y0 for i in range(rows)], axis=1)


class ContactLCP:
    """The contact problem of one step: 0 ≤ λ ⊥ N (u0 + Y λ) + c0 − b ≥ 0 with Y = A⁻¹ Nᵀ.

    ``base`` the step's affine solve (y = A⁻¹ r + y0, with ``.many`` for several right-hand sides);
    ``Nred`` (rows, nred) the contact rows on the reduced dofs (k normal rows, then 2k friction rows
    when ``mu`` > 0); ``c0`` (rows,) N ū; ``b`` (rows,) the target velocities (m/s).

    With ``active_set`` (default) only the contacts that the solution needs get response columns:
    the working set starts with a seed (the previous step's closed contacts) and the most violated
    normal rows (w < 0 without contact impulses), PGS solves it, and the rows still violated by the
    resulting velocity join it, until none is (each round adds rows, so it ends; the solution is the
    full LCP's: the rows left out have λ = 0 and w ≥ 0). The
    full LCP (``active_set=False``) computes a response column for every candidate contact, which on
    the swallow's ~2000 candidates is thousands of solves a step. ``Y``/``D``/``set`` hold the last
    working set's responses (nred, |set|), Schur complement and row indices (sorted). Each round
    checks that the working set's D is positive semi-definite (A positive definite along the rows'
    responses; else the LCP has no solution and PGS diverges) and raises a SimulationError saying
    why (``explain``, set by the solver) when it is not."""

    def __init__(self, base, Nred, c0, b, nred, k, *, mu=0.0, iterations=500, tol=1e-10, active_set=True):
        self.base, self.Nred, self.c0, self.b, self.nred, self.k = base, Nred.tocsr(), c0, b, nred, k
        self.mu, self.iterations, self.tol, self.active_set = float(mu), int(iterations), float(tol), bool(active_set)
        self.rows = Nred.shape[0]
        self._cols = {}  # row -> response column A⁻¹ N_rowᵀ, for this factorisation
        self.set = np.zeros(0, np.int64)
        self.Y = np.zeros((nred, 0))
        self.D = np.zeros((0, 0))
        self.rounds = 0

    def __getitem__(self, key):  # the mapping view used by the tracking controller
        return dict(base=self.base, Nred=self.Nred, Y=self.Y, D=self.D, rows=self.k)[key]

    def _rows_of(self, contacts):
        c = np.asarray(contacts, np.int64)
        return np.concatenate([c, self.k + c, 2 * self.k + c]) if self.mu > 0 else c

    def responses(self, rows):
        """Y (nred, len(rows)): the response columns of these rows (computed once per factorisation)."""
        new = [int(r) for r in rows if int(r) not in self._cols]
        if new:
            Ynew = _contact_responses(self.base, self.Nred[new], self.nred)
            for r, col in zip(new, Ynew.T):
                self._cols[r] = np.ascontiguousarray(col)
        if not len(rows):
            return np.zeros((self.nred, 0))
        return np.stack([self._cols[int(r)] for r in rows], axis=1)

    #: ``explain(row, y)`` -> text: why row ``row``'s response y = A⁻¹ N_rowᵀ (nred,) has N_row y ≤ 0 (set by the solver)
    explain = None

    def _check_definite(self, R, Y, D):
        """The working set's D = N A⁻¹ Nᵀ must be positive semi-definite (A positive definite on the free
        dofs); else the LCP has no meaning and projected Gauss–Seidel diverges: raise, saying along which
        rows and why (``explain``)."""
        from .errors import SimulationError

        if not len(R):
            return
        Ds = 0.5 * (D + D.T)
        if np.isfinite(Ds).all():
            # a Cholesky factorisation of Ds shifted by the tolerance exists iff no eigenvalue is below
            # −1e-9 · scale (≈ 10× cheaper than the eigen-decomposition, which only a failure needs)
            shift = 1e-9 * max(float(np.abs(np.diag(Ds)).max()), 1e-300)
            try:
                np.linalg.cholesky(Ds + shift * np.eye(len(R)))
                return
            except np.linalg.LinAlgError:
                pass
        w, Z = np.linalg.eigh(Ds) if np.isfinite(Ds).all() else (np.array([-np.inf]), np.eye(len(R))[:, :1])
        scale = max(float(np.abs(w).max()) if np.isfinite(w).all() else 0.0, 1e-300)
        if w[0] >= -1e-9 * scale:
            return
        z = Z[:, 0]
        i = int(np.argmax(np.abs(z)))
        why = self.explain(int(R[i]), Y @ z) if self.explain is not None else ""
        raise SimulationError(f"contact rows: N A⁻¹ Nᵀ has an eigenvalue {w[0]:.4g} < 0 (largest on row {int(R[i])}; "
                              f"its diagonal there {np.diag(D)[i]:.4g}), so the step's matrix A is not positive "
                              f"definite and the contact problem has no solution{why}")

    def solve(self, u0, warm=None, seed=None):
        """(u (nred,), λ (rows,) impulses N·s) for the unconstrained step velocity ``u0``.

        ``seed``: contact indices to start the working set with (e.g. the previous step's closed
        contacts); the set starts with them and the most violated of the other rows (as many again,
        at least 8), and each round adds every row still violated."""
        k = self.k
        w0 = self.Nred @ u0 + self.c0 - self.b
        if self.active_set:
            seed = np.zeros(0, np.int64) if seed is None else np.asarray(seed, np.int64)
            viol = np.flatnonzero(w0[:k] < 0.0)
            viol = viol[np.argsort(w0[viol])][: max(8, len(seed))]
            C = np.union1d(seed, viol)
        else:
            C = np.arange(k)
        eps = 1e-9 * max(float(np.abs(w0).max()) if len(w0) else 0.0, 1e-6)
        warm = None if warm is None or len(warm) != self.rows else np.maximum(warm, 0.0)
        for self.rounds in range(1, k + 2):
            R = self._rows_of(C)
            Y = self.responses(R)
            D = np.asarray(self.Nred[R] @ Y)
            self._check_definite(R, Y, D)
            nof = np.full(len(R), -1, np.int32)
            if self.mu > 0:
                nc = len(C)
                nof[nc:] = np.concatenate([np.arange(nc), np.arange(nc)])
            lamR = _pgs(D, w0[R], self.iterations, self.tol, warm=None if warm is None else warm[R],
                        normal_of=nof, mu=self.mu) if len(R) else np.zeros(0)
            u = u0 + Y @ lamR
            if not self.active_set:
                break
            w = self.Nred[:k] @ u + self.c0[:k] - self.b[:k]
            add = np.setdiff1d(np.flatnonzero(w < -eps), C)
            if not len(add):
                break
            C = np.union1d(C, add)
        lam = np.zeros(self.rows)
        lam[R] = lamR
        self.set, self.Y, self.D = R, Y, D
        return u, lam


def _pgs(D, w0, iterations, tol, warm=None, normal_of=None, mu=0.0):
    """Projected Gauss–Seidel for the contact LCP (a Warp kernel, one thread on the CPU); see
    :func:`warpskin.kernels.contact.pgs_solve` for the rows and bounds."""
    import warp as wp

    from .kernels.contact import pgs_solve

    n = len(w0)
    lam0 = np.zeros(n) if warm is None or len(warm) != n else np.maximum(warm, 0.0)
    Dw = wp.array(np.ascontiguousarray(D, np.float64), dtype=wp.float64, device="cpu")
    ww = wp.array(np.asarray(w0, np.float64), dtype=wp.float64, device="cpu")
    lam = wp.array(lam0, dtype=wp.float64, device="cpu")
    sweeps = wp.zeros(1, dtype=wp.int32, device="cpu")
    nof = np.full(n, -1, np.int32) if normal_of is None else np.asarray(normal_of, np.int32)
    nof_w = wp.array(nof, dtype=wp.int32, device="cpu")
    wp.launch(pgs_solve, 1, inputs=[Dw, ww, nof_w, float(mu), int(iterations), float(tol)], outputs=[lam, sweeps], device="cpu")
    return lam.numpy()


_CONTACT_FIELDS = {"pair": (np.int64, ()), "vertex": (np.int64, ()), "face": (np.int64, ()), "normal": (np.float64, (3,)),
                   "gap": (np.float64, ()), "point": (np.float64, (3,)), "tangent1": (np.float64, (3,)),
                   "tangent2": (np.float64, (3,))}


def _empty_contacts():
    """Contacts as arrays: pair index, vertex of A, face of B, normal (k, 3), gap (m), point on B (k, 3),
    impulse (k,) N·s and force (k, 3) N on A."""
    out = {k: np.zeros((0, *shape), dt) for k, (dt, shape) in _CONTACT_FIELDS.items()}
    out.update(impulse=np.zeros(0), force=np.zeros((0, 3)))
    return out


def explain_indefinite(solver, row, y):
    """For a :class:`~warpskin.coupling.CoupledSolver`'s step: why the response y = A⁻¹ Nᵀ z (nred,)
    of a combination z of contact rows (largest on ``row``) has zᵀ N y < 0: the contact, yᵀ A y
    (= zᵀ N y) split into the step matrix's parts (ImplicitEulerSolver._matrix_parts: mass,
    θ²h²K, θhβK, other damping) and the node where y is largest."""
    c = solver._contacts
    who = solver._contact_name(int(c["pair"][row % len(c["pair"])]))
    parts = getattr(solver, "_matrix_parts", None)
    yf = solver._P @ y
    txt = f" (contact {who}, vertex/edge {int(c['vertex'][row % len(c['pair'])])})"
    if parts:
        shape = (solver.ndof, solver.ndof)
        q = {name: float(yf @ (sp.csr_matrix((v, solver._A_indices, solver._A_indptr), shape=shape) @ yf))
             for name, v in parts.items()}
        txt += "; along y = A⁻¹ Nᵀ, yᵀ A y = " + ", ".join(f"{v:.3g} ({k})" for k, v in q.items())
        neg = [k for k, v in q.items() if v < 0]
        if neg:
            txt += f": negative in {' and '.join(neg)}, an indefinite tangent stiffness K"
            if "stiffness damping θhβK" in neg:
                txt += " amplified by the stiffness-proportional damping β K"
    if solver.n3:
        node = int(np.argmax(np.linalg.norm(yf[: solver.n3].reshape(-1, 3), axis=1)))
        txt += f"; y is largest at node {node}{solver._element_of(node)}"
        jm = [float(es.jmin.numpy().min()) for es in solver.model.element_sets if hasattr(es, "jmin")]
        if jm:
            txt += f"; smallest det F of any element {min(jm):.3g}"
    return txt
