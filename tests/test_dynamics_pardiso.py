"""MKL PARDISO (optional, skipped without pypardiso) for the step's KKT systems, against SciPy's direct
solves: the factorisation of a quasi-definite KKT matrix, the analysis kept across refactorisations, and
a StepSystem kept past its step still solved with its own step's matrix."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from warpskin.dynamics import pardiso

needs_pardiso = pytest.mark.skipif(not pardiso.available(), reason="pypardiso (MKL PARDISO) not installed")


def _kkt(rng, n=60, nc=15, eps=1e-10):
    B = sp.random(n, n, density=0.08, random_state=rng) + sp.eye(n)
    A = (B @ B.T + sp.eye(n)).tocsr()  # SPD
    G = sp.random(nc, n, density=0.2, random_state=rng) + sp.eye(nc, n)
    return sp.bmat([[A, G.T], [G, -eps * sp.eye(nc)]], format="csc")


@needs_pardiso
def test_ldl_of_a_kkt_matrix_matches_scipy():
    rng = np.random.default_rng(0)
    K = _kkt(rng)
    b = rng.standard_normal((K.shape[0], 3))
    cache = pardiso.SymmetricFactorCache(mtype=-2)
    ldl, Kc = cache.factor(K)
    assert ldl.perturbed == 0 and ldl.inertia == (60, 15)  # n positive, nc negative eigenvalues
    ref = spla.spsolve(K, b)
    assert np.abs(ldl.solve(b) - ref).max() < 1e-8 * np.abs(ref).max()
    # new values on the same pattern: refactorised without a new analysis
    K2 = K.copy()
    K2.data = K2.data * (1.0 + 0.1 * rng.random(K2.nnz))
    K2 = (K2 + K2.T) * 0.5
    ldl2, _ = cache.factor(K2)
    ref2 = spla.spsolve(K2.tocsc(), b)
    assert cache.analyses == 1
    assert np.abs(ldl2.solve(b) - ref2).max() < 1e-8 * np.abs(ref2).max()


@needs_pardiso
def test_constrained_order_factorises_exactly_and_switches_on_perturbed_pivots():
    """The KKT order with each constraint after some of its unknowns gives an unperturbed LDLᵀ that solves
    like SciPy; duplicated (redundant) constraint rows give −ε-sized pivots, and the cache switches to
    PARDISO's matching order for good."""
    rng = np.random.default_rng(3)
    K = _kkt(rng)
    b = rng.standard_normal(K.shape[0])
    cache = pardiso.SymmetricFactorCache(mtype=-2, constraints_from=60)
    ldl, _ = cache.factor(K)
    assert cache.mode == "constraints-after" and not ldl.matching and ldl.perturbed == 0
    ref = spla.spsolve(K, b)
    x = ldl.solve(b)
    x += ldl.solve(b - K @ x)  # one refinement step, as the step's residual check does
    assert np.abs(x - ref).max() < 1e-8 * np.abs(ref).max()
    A = K[:60, :60]
    G = sp.random(5, 60, density=0.3, random_state=4) + sp.eye(5, 60)
    G = sp.vstack([G, G[:1]])  # a repeated row: the KKT matrix is singular up to the −εI block
    Kr = sp.bmat([[A, G.T], [G, -1e-14 * sp.eye(6)]], format="csc")
    cache = pardiso.SymmetricFactorCache(mtype=-2, constraints_from=60)
    ldl, _ = cache.factor(Kr)
    assert cache.mode == "pardiso" and ldl.matching


@needs_pardiso
def test_kept_step_system_solves_its_own_step(wp):
    """The solver reuses one PARDISO handle; a StepSystem from step k, solved after step k + 1, still uses
    step k's matrix (it refactorises the handle), so it equals SuperLU's solve of that system."""
    from warpskin.dynamics.materials import MooneyRivlinMaterial
    from warpskin.dynamics.meshing import box_hex_mesh
    from warpskin.dynamics.model import ModelBuilder
    from warpskin.dynamics.solver import ImplicitEulerSolver

    X, el = box_hex_mesh((3, 2, 2), (0.03, 0.02, 0.02))
    b = ModelBuilder(gravity=(0, 0, -9.81))
    b.add_fem(X, el, MooneyRivlinMaterial(C10=1037.0, C20=486.0, kappa=10370.0), density=1040.0,
              incompressibility="element")
    b.fix_nodes(np.flatnonzero(X[:, 0] < 1e-9))
    m = b.finalize("cpu", scalar="float64")
    fast = ImplicitEulerSolver(m, integrator="trapezoidal", kkt_backend="pardiso")
    ref = ImplicitEulerSolver(m, integrator="trapezoidal", kkt_backend="superlu")
    s, s2, c = m.state(), m.state(), m.control()
    fast.step(s, s, c, 0.005)
    ref.step(s2, s2, c, 0.005)
    kept, kept_ref = fast.step_system, ref.step_system
    fast.step(s, s, c, 0.005)  # the handle now holds step 1's factorisation
    r = np.random.default_rng(1).standard_normal(kept.A.shape[0]) * 1e-3
    u, lam = kept.solve(r)
    u_ref, lam_ref = kept_ref.solve(r)
    assert np.abs(u - u_ref).max() < 1e-8 * np.abs(u_ref).max()
    assert np.abs(lam - lam_ref).max() < 1e-6 * np.abs(lam_ref).max()


def test_unknown_kkt_backend_is_refused(wp):
    from warpskin.dynamics.meshing import box_hex_mesh
    from warpskin.dynamics.materials import MooneyRivlinMaterial
    from warpskin.dynamics.model import ModelBuilder
    from warpskin.dynamics.solver import ImplicitEulerSolver
    from warpskin.errors import InputError

    X, el = box_hex_mesh((1, 1, 1), (0.01, 0.01, 0.01))
    b = ModelBuilder()
    b.add_fem(X, el, MooneyRivlinMaterial(C10=1037.0, C20=486.0, kappa=10370.0), density=1040.0)
    with pytest.raises(InputError, match="kkt_backend must be 'auto', 'pardiso' or 'superlu', got 'mumps'"):
        ImplicitEulerSolver(b.finalize("cpu"), kkt_backend="mumps")


def test_without_pardiso_auto_is_superlu(wp, monkeypatch):
    """Without pypardiso (simulated) "auto" steps with SuperLU and "pardiso" is refused with the fix."""
    from warpskin.dynamics.materials import MooneyRivlinMaterial
    from warpskin.dynamics.meshing import box_hex_mesh
    from warpskin.dynamics.model import ModelBuilder
    from warpskin.dynamics.solver import ImplicitEulerSolver
    from warpskin.errors import InputError

    monkeypatch.setattr(pardiso, "_LIB", False)
    X, el = box_hex_mesh((2, 2, 2), (0.02, 0.02, 0.02))
    b = ModelBuilder(gravity=(0, 0, -9.81))
    b.add_fem(X, el, MooneyRivlinMaterial(C10=1037.0, C20=486.0, kappa=10370.0), density=1040.0,
              incompressibility="element")
    b.fix_nodes(np.flatnonzero(X[:, 2] < 1e-9))
    m = b.finalize("cpu", scalar="float64")
    with pytest.raises(InputError, match="pip install pypardiso"):
        ImplicitEulerSolver(m, kkt_backend="pardiso")
    sv = ImplicitEulerSolver(m, integrator="trapezoidal")
    s, c = m.state(), m.control()
    sv.step(s, s, c, 0.005)
    assert sv._kkt_backend() == "superlu" and sv.kkt_analyses == 0
    assert np.abs(s.node_q - m.node_rest).max() > 0  # it moved under gravity


def test_a_stalled_refinement_falls_back_to_superlu_and_stays_exact():
    """A right-hand side whose PARDISO refinement stalls above the tolerance (here a factor that is 50 %
    off, so 4 refinement steps leave 6e-2) is solved with this step's SuperLU factorisation instead;
    without a fallback it is a clear error naming both solvers."""
    from types import SimpleNamespace

    import scipy.sparse as sp
    import scipy.sparse.linalg as spla

    from warpskin.dynamics.linear_solve import _CheckedPardiso
    from warpskin.errors import SimulationError

    rng = np.random.default_rng(3)
    A = sp.random(40, 40, density=0.2, random_state=4)
    K = (A @ A.T + 40 * sp.identity(40)).tocsc()

    class HalfLDL:
        perturbed = 0

        def solve(self, b):
            return 0.5 * spla.spsolve(K, b)

    cache = SimpleNamespace(factor=lambda K_: (HalfLDL(), K_))
    b = rng.standard_normal(40)
    calls = []
    f = _CheckedPardiso(cache, K, 1e-10, fallback=lambda: calls.append(1) or (spla.splu(K), False))
    x = f.solve(b)
    assert calls == [1] and np.linalg.norm(K @ x - b) <= 1e-10 * np.linalg.norm(b)
    f.solve(rng.standard_normal((40, 3)))  # several right-hand sides; the SuperLU factor is made once
    assert calls == [1]
    with pytest.raises(SimulationError, match="did not converge .* with PARDISO and with SuperLU"):
        _CheckedPardiso(cache, K, 1e-10, fallback=lambda: (SimpleNamespace(solve=lambda r: 0.5 * spla.spsolve(K, r)), False)).solve(b)
