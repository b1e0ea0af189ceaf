"""Krylov solves preconditioned by an older factorisation (issue 12 item 5: reuse, not refactorise).

* :func:`fgmres` — right-preconditioned restarted GMRES (the flexible form, keeping Z = M⁻¹V) for the
  step's KKT system K [ũ; λ] = [r̃; c]. K is symmetric *indefinite* (n positive, nc negative eigenvalues:
  the −εI block), so CG does not apply; MINRES would need an SPD preconditioner, and the preconditioner
  here is an older step's LDLᵀ of K itself, which is indefinite like K. GMRES takes any preconditioner;
  with M⁻¹ = K_old⁻¹ the preconditioned operator K M⁻¹ = I + (K − K_old) K_old⁻¹ is a small perturbation of
  the identity, so a few iterations suffice (3–4 on the tongue's swallow at a lag of 1–8 steps) and the
  Krylov basis stays short (its storage is no concern). Each restart recomputes the true residual
  b − K x, so the returned relative residual is the true one, not the recurrence's estimate.
* :func:`pcg` — preconditioned conjugate gradients for an SPD system (the incompressibility projection's
  Schur complement G̃ M̃⁻¹ G̃ᵀ), preconditioned by an older Cholesky factorisation of it.
"""

from __future__ import annotations

import numpy as np


def fgmres(matvec, b, prec, *, rtol: float, x0=None, restart: int = 20, max_iter: int = 40):
    """Solve K x = b to ‖b − K x‖ ≤ rtol ‖b‖ (true residual).

    ``matvec(v)`` = K v, ``prec(v)`` ≈ K⁻¹ v (any fixed or varying operator), ``b`` (n,), ``x0`` the start
    (default prec(b)); ``restart`` the basis size, ``max_iter`` the most preconditioner applications in all.
    Returns (x (n,), iterations = preconditioner applications after the start, relative true residual)."""
    b = np.asarray(b, dtype=np.float64)
    nb = float(np.linalg.norm(b))
    if nb == 0.0:
        return np.zeros_like(b), 0, 0.0
    x = prec(b) if x0 is None else np.array(x0, dtype=np.float64)
    its = 0
    while True:
        r = b - matvec(x)
        beta = float(np.linalg.norm(r))
        if beta <= rtol * nb or its >= max_iter:
            return x, its, beta / nb
        m = min(restart, max_iter - its)
        V = np.empty((m + 1, len(b)))
        Z = np.empty((m, len(b)))
        H = np.zeros((m + 1, m))
        V[0] = r / beta
        y = np.zeros(0)
        for j in range(m):
            Z[j] = prec(V[j])
            w = matvec(Z[j])
            its += 1
            for _ in range(2):  # modified Gram–Schmidt, twice (the basis stays orthonormal to rounding)
                for i in range(j + 1):
                    hij = float(w @ V[i])
                    H[i, j] += hij
                    w -= hij * V[i]
            H[j + 1, j] = float(np.linalg.norm(w))
            e1 = np.zeros(j + 2)
            e1[0] = beta
            y = np.linalg.lstsq(H[: j + 2, : j + 1], e1, rcond=None)[0]
            est = float(np.linalg.norm(H[: j + 2, : j + 1] @ y - e1))
            if H[j + 1, j] <= 1e-300 or est <= 0.5 * rtol * nb:
                break
            V[j + 1] = w / H[j + 1, j]
        x = x + Z[: len(y)].T @ y


def pcg(matvec, b, prec, *, rtol: float, x0=None, max_iter: int = 50):
    """Solve S x = b (S SPD) to ‖b − S x‖ ≤ rtol ‖b‖ with preconditioned CG (``prec`` SPD ≈ S⁻¹; start
    ``x0``, default prec(b)). Returns (x, iterations, relative residual of the recurrence, checked at the
    end against the true one: the larger of the two)."""
    b = np.asarray(b, dtype=np.float64)
    nb = float(np.linalg.norm(b))
    if nb == 0.0:
        return np.zeros_like(b), 0, 0.0
    x = prec(b) if x0 is None else np.array(x0, dtype=np.float64)
    r = b - matvec(x)
    its = 0
    z = prec(r)
    p = z.copy()
    rz = float(r @ z)
    while np.linalg.norm(r) > rtol * nb and its < max_iter:
        q = matvec(p)
        alpha = rz / float(p @ q)
        x += alpha * p
        r -= alpha * q
        its += 1
        z = prec(r)
        rz_new = float(r @ z)
        p = z + (rz_new / rz) * p
        rz = rz_new
    true = float(np.linalg.norm(b - matvec(x))) / nb
    return x, its, true
