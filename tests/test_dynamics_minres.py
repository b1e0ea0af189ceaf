"""The device saddle-point solve (``linear_solver="minres"``: Warp-kernel preconditioned MINRES on the KKT
system of hard incompressibility) on Warp's CPU device, against the direct float64 KKT solve (SciPy
SuperLU) of the same step: the step's velocities and pressures, the kept volume, the tongue (skips
without the airway data), the clear errors of a solve that does not converge, and the refusals."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from warpskin.dynamics import ModelBuilder, NeoHookeanMaterial, box_hex_mesh
from warpskin.dynamics.incompressibility import IncompressibilityRows
from warpskin.dynamics.minres import WarpMINRES
from warpskin.dynamics.solver import ImplicitEulerSolver
from warpskin.errors import InputError, SimulationError

RTOL = 1e-6


def _block(counts=(3, 3, 3), gravity=(60.0, 0.0, -30.0), scalar="float32"):
    X, E = box_hex_mesh(counts, (0.02,) * 3)
    b = ModelBuilder(gravity=gravity)
    fem = b.add_fem(X, E, NeoHookeanMaterial(mu=3000.0, kappa=3000.0), density=1000.0, rayleigh=(1.0, 0.01),
                    incompressibility="element")
    b.fix_nodes(fem.nodes(np.flatnonzero(X[:, 2] < 1e-9)))
    return b.finalize("cpu", scalar=scalar)


def _volume(wp, model, s):
    es = model.element_sets[0]
    r = IncompressibilityRows(es, np.ones(es.count), np.ones(model.node_count, bool), model.dof_count)
    return r.volumes(wp.array(s.node_q.astype(np.float32), dtype=wp.vec3)).sum(), r.rest_volume.sum()


def test_minres_kernel_solves_a_random_saddle_point_system(wp):
    """WarpMINRES alone on [A Bᵀ; B −εI] (A SPD block-banded, B full row rank) against a float64 LU:
    the recurrence's residual estimate matches the recomputed one, and the error is at the tolerance."""
    rng = np.random.default_rng(1)
    n, nc = 60, 12
    L = sp.random(n, n, density=0.1, random_state=2) + sp.eye(n)
    A = (L @ L.T + 5 * sp.eye(n)).tocsr()
    B = sp.random(nc, n, density=0.3, random_state=3) + sp.hstack([sp.eye(nc), sp.csr_matrix((nc, n - nc))])
    K = sp.bmat([[A, B.T], [B, -1e-8 * sp.eye(nc)]], format="csr")
    K.sort_indices()
    b = rng.standard_normal(n + nc)
    ref = spla.spsolve(K.tocsc(), b)
    mr = WarpMINRES(K.indptr, K.indices, n, nc, device=wp.get_device("cpu"), check_every=5)
    mr.set_matrix(K)
    x = mr.solve(b, rtol=RTOL, max_iter=2000)
    assert mr.residual <= RTOL and mr.true_residual <= 10 * RTOL
    assert 0 < mr.iterations < n + nc + 50
    assert np.linalg.norm(x - ref) / np.linalg.norm(ref) < 1e-4
    assert np.linalg.norm(K @ x - b) / np.linalg.norm(b) < 1e-4
    # one iteration only: not converged, and the estimate agrees with the recomputed residual
    mr.check_every = 1
    mr.graph = None
    mr.solve(b, rtol=RTOL, max_iter=1)
    assert mr.residual > 1e-2 and abs(mr.true_residual - mr.residual) < 1e-3 * mr.residual + 1e-6


def test_minres_step_equals_the_direct_kkt_step(wp):
    """A clamped hex block with element incompressibility pushed sideways (6 g): from the same states, the
    MINRES step's velocities (on the trajectory's speed scale) and pressures equal the direct (float64 LU)
    step's to ~the solver tolerance,
    and over 30 steps the volume stays within 1e-3 (as with the direct solve)."""
    m = _block()
    direct = ImplicitEulerSolver(m)
    mr = ImplicitEulerSolver(m, linear_solver="minres", cg_rtol=RTOL)
    s, c = m.state(), m.control()
    worst_u = worst_p = worst_v = speed = 0.0
    for k in range(30):
        a, b = s.copy(), s.copy()
        direct.step(s, a, c, 0.005)
        mr.step(s, b, c, 0.005)
        assert mr.last_cg_iterations > 0 and mr.last_minres_residual <= 10 * RTOL
        speed = max(speed, np.abs(a.node_qd).max())
        worst_u = max(worst_u, np.abs(a.node_qd - b.node_qd).max())
        worst_p = max(worst_p, np.abs(direct.last_pressure - mr.last_pressure).max()
                      / np.abs(direct.last_pressure).max())
        v, v0 = _volume(wp, m, b)
        worst_v = max(worst_v, abs(v - v0) / v0)
        s = a
    assert np.abs(s.node_q - m.node_rest).max() > 1e-3  # it really deforms (> 1 mm)
    # the solve is relative to the step's momentum: velocities on the trajectory's speed scale (it comes to
    # rest, where a step's own velocity is 1e-4 of that), pressures on each step's own scale
    assert worst_u < 50 * RTOL * speed and worst_p < 50 * RTOL
    assert worst_v < 1e-3
    # and its own trajectory keeps the volume
    s = m.state()
    for _ in range(30):
        mr.step(s, s, c, 0.005)
    v, v0 = _volume(wp, m, s)
    assert abs(v - v0) / v0 < 1e-3


def test_minres_non_convergence_names_the_step_and_the_residual(wp):
    m = _block()
    mr = ImplicitEulerSolver(m, linear_solver="minres", cg_rtol=RTOL, cg_max_iter=10)
    s, c = m.state(), m.control()
    with pytest.raises(SimulationError, match=r"step 0: the MINRES saddle-point solve .* did not converge in 25 "
                                              r"iterations: relative residual [0-9.e-]+ .*> cg_rtol 1e-06"):
        mr.step(s, s, c, 0.005)
    # asking for more than float32 can give: the true residual check says so instead of trusting the estimate
    tight = ImplicitEulerSolver(m, linear_solver="minres", cg_rtol=1e-12, cg_max_iter=400)
    with pytest.raises(SimulationError, match="did not converge.*float32"):
        tight.step(m.state(), m.state(), c, 0.005)


def test_minres_refusals(wp):
    m = _block()
    with pytest.raises(InputError, match="saddle-point.*'minres'"):
        ImplicitEulerSolver(m, linear_solver="cg")
    with pytest.raises(InputError, match="kkt_reuse"):
        ImplicitEulerSolver(m, linear_solver="minres", kkt_reuse=4)
    with pytest.raises(InputError, match="assembly='host'"):
        ImplicitEulerSolver(m, linear_solver="minres", assembly="device")
    with pytest.raises(InputError, match="one of|'direct', 'cg' or 'minres'"):
        ImplicitEulerSolver(m, linear_solver="gmres")


def test_minres_tongue_step_equals_the_direct_step(wp, airway_data):
    """The ArtiSynth tongue as ArtiSynth builds it (element incompressibility, trapezoidal, 5 ms), GGP at
    0.5: three steps from the direct solve's states, MINRES velocities within 50 × rtol of the direct ones."""
    from warpskin.dynamics.tongue import TONGUE_DT, TONGUE_INTEGRATOR, build_tongue

    m = build_tongue(airway_data).model
    direct = ImplicitEulerSolver(m, integrator=TONGUE_INTEGRATOR)
    mr = ImplicitEulerSolver(m, integrator=TONGUE_INTEGRATOR, linear_solver="minres", cg_rtol=RTOL)
    s, c = m.state(), m.control()
    c.exciter_activation[m.exciter("GGP")] = 0.5
    for _ in range(3):
        a, b = s.copy(), s.copy()
        direct.step(s, a, c, TONGUE_DT)
        mr.step(s, b, c, TONGUE_DT)
        assert mr.last_cg_iterations > 100  # a real saddle-point solve (~1000 iterations here)
        assert np.abs(a.node_qd - b.node_qd).max() < 50 * RTOL * np.abs(a.node_qd).max()
        s = a
