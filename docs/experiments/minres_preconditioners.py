"""Which SPD block preconditioner for MINRES on the tongue's KKT system? A float64 NumPy MINRES (the
Paige–Saunders recurrences of warpskin/dynamics/minres.py) on the KKT matrix and right-hand side of the
6th step (trapezoidal, 5 ms, GGP at 0.5, direct solver), cold start, stopping at ‖r‖_{M⁻¹} ≤ 1e-6 ‖b‖_{M⁻¹}:
iterations and errors against the LU solution for the dof block diag(Ã) or its 3×3 blocks D, and the
constraint block diag(G̃ D⁻¹ G̃ᵀ) or the exact G̃ D⁻¹ G̃ᵀ (LU; not a device option), float64 and float32.

    python docs/experiments/minres_preconditioners.py [DATA=../shared/data/artisynth-airway]
"""

import sys

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from warpskin.device import init_warp

data = sys.argv[1] if len(sys.argv) > 1 else "../shared/data/artisynth-airway"
init_warp()
from warpskin.dynamics.solver import ImplicitEulerSolver  # noqa: E402
from warpskin.dynamics.tongue import TONGUE_DT, TONGUE_INTEGRATOR, build_tongue  # noqa: E402

m = build_tongue(data).model
S = ImplicitEulerSolver(m, integrator=TONGUE_INTEGRATOR)
cap = {}
orig = S._make_solver


def grab(Ared, Gred, G, ub):
    solve = orig(Ared, Gred, G, ub)
    cr = -(G @ ub) + S._constraint_targets

    def wrapped(rr):
        cap.update(A=Ared.tocsr(), G=Gred.tocsr(), reg=S._kkt_regularisation(Ared, Gred), b=np.concatenate([rr, cr]))
        return solve(rr)
    for k in ("kkt", "many"):
        setattr(wrapped, k, getattr(solve, k))
    return wrapped


S._make_solver = grab
s, c = m.state(), m.control()
c.exciter_activation[m.exciter("GGP")] = 0.5
for _ in range(6):
    S.step(s, s, c, TONGUE_DT)
A, G, reg, b = cap["A"], cap["G"], cap["reg"], cap["b"]
n, nc = A.shape[0], G.shape[0]
K = sp.bmat([[A, G.T], [G, reg]]).tocsr()
ref = spla.spsolve(K.tocsc(), b)


def minres(P, rtol=1e-6, maxit=20000, dt=np.float64):
    Kd, bd = K.astype(dt), b.astype(dt)
    x = np.zeros_like(bd)
    r1 = bd.copy()
    y = P(r1).astype(dt)
    beta1 = beta = np.sqrt(r1 @ y)
    oldb = dbar = epsln = 0.0
    phibar, cs, sn = beta1, -1.0, 0.0
    w, w2, r2 = np.zeros_like(bd), np.zeros_like(bd), r1.copy()
    for it in range(1, maxit + 1):
        v = y / beta
        y = Kd @ v
        if it >= 2:
            y = y - (beta / oldb) * r1
        alfa = v @ y
        y = y - (alfa / beta) * r2
        r1, r2 = r2, y
        y = P(r2).astype(dt)
        oldb, beta = beta, np.sqrt(r2 @ y)
        oldeps = epsln
        delta, gbar = cs * dbar + sn * alfa, sn * dbar - cs * alfa
        epsln, dbar = sn * beta, -cs * beta
        gamma = max(np.hypot(gbar, beta), 1e-300)
        cs, sn = gbar / gamma, beta / gamma
        phi, phibar = cs * phibar, sn * phibar
        w2, w = w, (v - oldeps * w2 - delta * w) / gamma
        x = x + phi * w
        if phibar <= rtol * beta1:
            break
    return x.astype(np.float64), it


Ac = A.tocoo()
blk = Ac.row // 3 == Ac.col // 3
D = sp.csr_matrix((Ac.data[blk], (Ac.row[blk], Ac.col[blk])), shape=A.shape)
Dinv = sp.block_diag([np.linalg.inv(D[3 * i:3 * i + 3, 3 * i:3 * i + 3].toarray()) for i in range(n // 3)]).tocsr()
print(f"tongue KKT: {n} dofs, {nc} constraints, nnz {K.nnz}")
for dname, Dp in (("diag(A)", sp.diags(1.0 / A.diagonal())), ("3x3 blocks D", Dinv)):
    Sm = (G @ Dp @ G.T - reg).tocsc()
    Sd = sp.diags(1.0 / Sm.diagonal())
    lu = spla.splu(Sm)
    for sname, Ps in (("diag(S)", lambda v, Sd=Sd: Sd @ v), ("exact S", lu.solve)):
        for dt in (np.float64, np.float32):
            x, it = minres(lambda v, Dp=Dp, Ps=Ps: np.concatenate([Dp @ v[:n], Ps(v[n:])]), dt=dt)
            eu = np.linalg.norm(x[:n] - ref[:n]) / np.linalg.norm(ref[:n])
            el = np.linalg.norm(x[n:] - ref[n:]) / np.linalg.norm(ref[n:])
            res = np.linalg.norm(K @ x - b) / np.linalg.norm(b)
            print(f"{dname:13s} {sname:8s} {dt.__name__:8s} iterations {it:5d}  |du|/|u| {eu:.1e}  "
                  f"|dλ|/|λ| {el:.1e}  |b-Kx|/|b| {res:.1e}")

# the constraint block as k damped Jacobi-Richardson sweeps on S = G̃ D⁻¹ G̃ᵀ + εI from zero (a fixed odd-degree
# polynomial in D_S⁻¹S: SPD for odd k), ω relative to λmax(D_S⁻¹S); k = 1, ω = 1 is the block used
Sm = (G @ Dinv @ G.T - reg).tocsr()
ds = 1.0 / Sm.diagonal()
lmax = abs(spla.eigs(sp.diags(ds) @ Sm, k=1, which="LM", return_eigenvectors=False)[0])
print(f"λmax(D_S⁻¹ S) = {lmax:.3f}")
for k in (1, 3, 5):
    for om in (1.0, 1.5 / lmax, 1.0 / lmax):
        def Ps(v, k=k, om=om):
            z = om * ds * v
            for _ in range(k - 1):
                z = z + om * ds * (v - Sm @ z)
            return z
        x, it = minres(lambda v, Ps=Ps: np.concatenate([Dinv @ v[:n], Ps(v[n:])]))
        print(f"3x3 blocks D  Richardson k={k} ω={om:.3f}  iterations {it:5d}  "
              f"|du|/|u| {np.linalg.norm(x[:n] - ref[:n]) / np.linalg.norm(ref[:n]):.1e}")
