"""Reusing a factorisation as the preconditioner of the step's iterative solves (``kkt_reuse``, issue 12
item 5): GMRES on each step's own KKT system and CG on the projection's Schur complement, against the
direct solve of the same systems — the true residual of every reused solve ≤ ``kkt_rtol``, the states
equal to the direct path's; the refactorisation triggers; the refusals of bad option values."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from warpskin.dynamics import ModelBuilder, NeoHookeanMaterial, box_hex_mesh
from warpskin.dynamics.krylov import fgmres, pcg
from warpskin.dynamics.solver import ImplicitEulerSolver
from warpskin.errors import InputError


def _spd(n, seed):
    rng = np.random.default_rng(seed)
    B = sp.random(n, n, density=0.02, random_state=rng)
    return (B @ B.T + sp.eye(n) * 0.5).tocsc()


def test_fgmres_and_pcg_reach_the_true_residual_with_an_old_factor_as_preconditioner():
    """A saddle-point matrix K1 = [A1 Gᵀ; G −εI] preconditioned by the LU of K0 (A0 = A1 perturbed by 5 %):
    GMRES returns the true relative residual ≤ rtol in a few iterations and matches spsolve; CG likewise on
    an SPD matrix with an old Cholesky-like factor."""
    n, nc = 120, 30
    A1 = _spd(n, 0)
    G = sp.random(nc, n, density=0.1, random_state=np.random.default_rng(1)).tocsr()
    rng = np.random.default_rng(2)
    A0 = A1 + sp.diags(0.05 * A1.diagonal() * rng.uniform(-1, 1, n))
    reg = -1e-8 * sp.eye(nc)
    K1 = sp.bmat([[A1, G.T], [G, reg]], format="csc")
    K0 = sp.bmat([[A0, G.T], [G, reg]], format="csc")
    lu0 = spla.splu(K0)
    b = rng.standard_normal(n + nc)
    x, its, rel = fgmres(lambda v: K1 @ v, b, lu0.solve, rtol=1e-11)
    assert rel <= 1e-11 and np.linalg.norm(b - K1 @ x) <= 1e-11 * np.linalg.norm(b)
    assert 1 <= its <= 10
    xd = spla.spsolve(K1, b)
    assert np.abs(x - xd).max() <= 1e-7 * np.abs(xd).max()
    # a preconditioner that does not fit stalls: the iteration cap is honoured and the residual reported
    _, its2, rel2 = fgmres(lambda v: K1 @ v, b, lambda v: v, rtol=1e-11, max_iter=5)
    assert its2 == 5 and rel2 > 1e-11

    S1 = _spd(80, 3)
    S0 = S1 + sp.diags(0.05 * S1.diagonal())
    lu = spla.splu(S0.tocsc())
    c = rng.standard_normal(80)
    y, its, rel = pcg(lambda v: S1 @ v, c, lu.solve, rtol=1e-12)
    assert rel <= 1e-12 and its <= 12
    assert np.abs(y - spla.spsolve(S1.tocsc(), c)).max() <= 1e-9 * np.abs(y).max()


def _block():
    X, E = box_hex_mesh((3, 2, 2), (0.03, 0.02, 0.02))
    b = ModelBuilder(gravity=(0.0, 0.0, -9.81))
    fem = b.add_fem(X, E, NeoHookeanMaterial(mu=3000.0, kappa=3000.0), density=1000.0, rayleigh=(1.0, 0.01),
                    incompressibility="element")
    b.fix_nodes(fem.nodes(np.flatnonzero(X[:, 0] < 1e-9)))
    return b.finalize("cpu", scalar="float64"), X


def _run(model, X, steps, record=None, cls=ImplicitEulerSolver, **kw):
    """Steps of the clamped incompressible block under a sideways load that changes every step (so the
    stiffness changes); ``record`` collects (K, b, x) of every KKT solve."""
    sv = cls(model, integrator="trapezoidal", **kw)
    if record is not None:
        inner = sv._kkt_solver

        def spy(K, nc):
            f = inner(K, nc)

            def g(b):
                x = f(b)
                record.append((K, b, x))
                return x
            g.many = f.many
            return g
        sv._kkt_solver = spy
    s, c = model.state(), model.control()
    free = X[:, 0] > 0.02
    out = []
    for k in range(steps):
        load = np.zeros((model.node_count, 3))
        load[free] = [0.0, 3e-4 * np.sin(0.7 * k), 5e-4 * (1 + k % 3)]  # N per node
        c.generalized_forces = load.ravel()
        sv.step(s, s, c, 0.01)
        out.append(s.node_q.copy())
    return sv, np.array(out)


@pytest.mark.parametrize("backend", ["auto", "superlu"])
def test_reused_factorisation_solves_match_the_direct_solve(wp, backend):
    """kkt_reuse = 6 against refactorising every step (same backend, PARDISO when installed or SuperLU):
    every GMRES solve's true residual on
    its own step's KKT matrix ≤ kkt_rtol, and the positions equal to 1e-8 of the displacement over 12 steps;
    fewer factorisations than steps, for the KKT and the projection's Schur complement."""
    model, X = _block()
    direct_sv, xd = _run(model, X, 12, kkt_backend=backend)
    rec = []
    sv, xr = _run(model, X, 12, record=rec, kkt_reuse=6, kkt_backend=backend)
    assert sv.kkt_gmres_solves >= 6 and sv.kkt_factorisations < 12
    assert sv.projection_factorisations < 12 and sv.projection_pcg_iterations > 0
    for K, b, x in rec:
        assert np.linalg.norm(b - K @ x) <= sv.kkt_rtol * np.linalg.norm(b) * (1 + 1e-6)
    disp = np.abs(xd - X).max()
    assert disp > 1e-4  # it really moves
    assert np.abs(xr - xd).max() <= 1e-8 * disp
    assert getattr(direct_sv, "kkt_gmres_solves", 0) == 0


def test_refactor_triggers(wp):
    """kkt_refactor_iterations = 0: every reused solve marks the factorisation stale, so the steps alternate
    factorise / GMRES; a GMRES that cannot reach kkt_rtol (kkt_max_iterations = 1) refactorises that very
    step, and the answer is the direct one."""
    model, X = _block()
    _, xd = _run(model, X, 8)
    sv, x0 = _run(model, X, 8, kkt_reuse=8, kkt_refactor_iterations=0)
    assert sv.kkt_factorisations == 4 and sv.kkt_gmres_solves == 4
    assert np.abs(x0 - xd).max() <= 1e-8 * np.abs(xd - X).max()

    class Capped(ImplicitEulerSolver):
        kkt_max_iterations = 1

    sv2 = Capped(model, integrator="trapezoidal", kkt_reuse=8)
    s, c = model.state(), model.control()
    free = X[:, 0] > 0.02
    for k in range(8):
        load = np.zeros((model.node_count, 3))
        load[free] = [0.0, 3e-4 * np.sin(0.7 * k), 5e-4 * (1 + k % 3)]
        c.generalized_forces = load.ravel()
        sv2.step(s, s, c, 0.01)
    assert sv2.kkt_factorisations == 8 and sv2.kkt_gmres_solves == 7  # every GMRES stalled → refactorised
    assert np.abs(s.node_q - xd[-1]).max() <= 1e-10 * np.abs(xd - X).max()


@pytest.mark.parametrize("bad,match", [
    (dict(kkt_reuse=0), "kkt_reuse must be an integer >= 1"),
    (dict(kkt_reuse=2.5), "kkt_reuse must be an integer >= 1"),
    (dict(kkt_reuse="5"), "kkt_reuse must be an integer >= 1"),
    (dict(kkt_rtol=0.0), "kkt_rtol must be a relative residual"),
    (dict(kkt_rtol=1e-3), "kkt_rtol must be a relative residual"),
    (dict(kkt_refactor_iterations=-1), "kkt_refactor_iterations must be an integer >= 0"),
])
def test_bad_reuse_options_are_refused(wp, bad, match):
    model, _ = _block()
    with pytest.raises(InputError, match=match):
        ImplicitEulerSolver(model, **bad)


@pytest.mark.parametrize("drive", ["swallow", "constant"])
def test_tongue_reuse_matches_the_direct_step(wp, airway_data, drive):
    """The ArtiSynth tongue (hard incompressibility, trapezoidal, 5 ms) for 16 steps, driven by ArtiSynth's
    swallow excitations (activations and stiffening change every step) or by GGP held at 0.5: kkt_reuse = 10
    against the default direct step in the same process. Every GMRES solve's true relative residual
    ≤ 1e-9 on its own KKT matrix; the nodes agree to 1e-8 of the largest displacement; it refactorised
    less often than every step."""
    from warpskin.dynamics.tongue import TONGUE_DT, TONGUE_INTEGRATOR, build_tongue
    from warpskin.io.swallow_probe import PROBE_FILE, read_swallow_excitations

    m = build_tongue(airway_data, scalar="float64").model
    sched = read_swallow_excitations(airway_data / PROBE_FILE, m.exciter_names)
    ref = ImplicitEulerSolver(m, integrator=TONGUE_INTEGRATOR)
    sv = ImplicitEulerSolver(m, integrator=TONGUE_INTEGRATOR, kkt_reuse=10)
    rec = []
    inner = sv._kkt_solver

    def spy(K, nc):
        f = inner(K, nc)

        def g(b):
            x = f(b)
            rec.append(np.linalg.norm(b - K @ x) / np.linalg.norm(b))
            return x
        g.many = f.many
        return g
    sv._kkt_solver = spy
    s_ref, s, c = m.state(), m.state(), m.control()
    diff = scale = 0.0
    for _ in range(16):
        if drive == "swallow":
            c.exciter_activation[:] = sched.at(s.time + TONGUE_DT)
        else:
            c.exciter_activation[list(m.exciter_names).index("GGP")] = 0.5
        ref.step(s_ref, s_ref, c, TONGUE_DT)
        sv.step(s, s, c, TONGUE_DT)
        diff = max(diff, float(np.abs(s.node_q - s_ref.node_q).max()))
        scale = max(scale, float(np.abs(s_ref.node_q - m.node_rest).max()))
    assert max(rec) <= 1e-9
    assert scale > 1e-5 and diff <= 1e-8 * scale
    assert sv.kkt_gmres_solves >= 8 and sv.kkt_factorisations <= 8


def test_a_step_hook_keeps_direct_solves(wp):
    """With a step hook (the tracking controller's H columns come from many solves of the step's system),
    kkt_reuse leaves the KKT solves direct with the step's own factorisation: no GMRES, the same states as
    refactorising every step (to rounding), while the projection still reuses its Cholesky."""
    model, X = _block()
    _, xd = _run(model, X, 6)
    seen = []

    class Hooked(ImplicitEulerSolver):
        def __init__(self, *a, **k):
            super().__init__(*a, **k)
            self.step_hook = lambda **kw: seen.append(kw["step"])

    sv, xh = _run(model, X, 6, cls=Hooked, kkt_reuse=6)
    assert seen == list(range(6))
    assert getattr(sv, "kkt_gmres_solves", 0) == 0 and sv.kkt_factorisations == 6
    assert sv.projection_factorisations < 6
    assert np.abs(xh - xd).max() <= 1e-10 * np.abs(xd - X).max()
