"""Implicit solver: direct (two orderings) and Warp PCG agree, against a separately assembled SciPy
reference; NaN/inversion stop a run with SimulationError naming the step and element."""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from warpskin.errors import InputError, SimulationError
from warpskin.dynamics.fem import element_quadrature
from warpskin.dynamics.materials import LinearMaterial, MooneyRivlinMaterial
from warpskin.dynamics.meshing import box_hex_mesh, box_tet_mesh
from warpskin.dynamics.model import ModelBuilder
from warpskin.dynamics.solver import ImplicitEulerSolver


def _beam(kind="hex", material=None, scalar="float64", rayleigh=(2.0, 0.01)):
    X, el = (box_hex_mesh if kind == "hex" else box_tet_mesh)((6, 2, 2), (0.3, 0.05, 0.05))
    b = ModelBuilder(gravity=(0, 0, -9.81))
    b.add_fem(X, el, material or LinearMaterial(1e5, 0.3), density=1000.0, rayleigh=rayleigh)
    fixed = np.flatnonzero(X[:, 0] < 1e-9)
    b.fix_nodes(fixed)
    return X, el, fixed, b.finalize("cpu", scalar=scalar)


def _reference_linear_step(X, el, fixed, E, nu, rho, alpha, beta, h, g):
    """Independent float64 NumPy/SciPy assembly of one linear backward-Euler step from rest."""
    grad, wdet, shape = element_quadrature(X, el)
    mu, lam = E / (2 * (1 + nu)), E * nu / ((1 + nu) * (1 - 2 * nu))
    n = len(X)
    rows, cols, vals = [], [], []
    for e in range(len(el)):
        Ke = np.zeros((3 * el.shape[1], 3 * el.shape[1]))
        for q in range(grad.shape[1]):
            G = grad[e, q]  # (nn, 3)
            # B: strain (Voigt, engineering shear) from nodal displacements
            B = np.zeros((6, 3 * len(G)))
            for a, gv in enumerate(G):
                B[0, 3 * a], B[1, 3 * a + 1], B[2, 3 * a + 2] = gv
                B[3, 3 * a], B[3, 3 * a + 1] = gv[1], gv[0]
                B[4, 3 * a + 1], B[4, 3 * a + 2] = gv[2], gv[1]
                B[5, 3 * a], B[5, 3 * a + 2] = gv[2], gv[0]
            D = np.zeros((6, 6))
            D[:3, :3] = lam
            D[np.arange(3), np.arange(3)] += 2 * mu
            D[np.arange(3, 6), np.arange(3, 6)] = mu
            Ke += wdet[e, q] * B.T @ D @ B
        dofs = (3 * el[e][:, None] + np.arange(3)).ravel()
        rows.append(np.repeat(dofs, len(dofs)))
        cols.append(np.tile(dofs, len(dofs)))
        vals.append(Ke.ravel())
    K = sp.coo_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))), shape=(3 * n, 3 * n)).tocsr()
    mass = np.zeros(n)
    np.add.at(mass, el, rho * np.einsum("mq,qa->ma", wdet, shape))
    M = sp.diags(np.repeat(mass, 3))
    free = np.setdiff1d(np.arange(n), fixed)
    fd = (3 * free[:, None] + np.arange(3)).ravel()
    A = ((1 + h * alpha) * M + (h * h + h * beta) * K).tocsr()[fd][:, fd]
    f = (np.repeat(mass, 3).reshape(-1, 3) * g).ravel()[fd]
    u = spla.spsolve(A.tocsc(), h * f)
    x = X.copy()
    x[free] += h * u.reshape(-1, 3)
    return x


@pytest.mark.parametrize("kind", ["hex", "tet"])
def test_one_step_matches_independent_scipy_assembly(wp, kind):
    X, el, fixed, model = _beam(kind)
    ref = _reference_linear_step(X, el, fixed, 1e5, 0.3, 1000.0, 2.0, 0.01, 0.01, np.array([0, 0, -9.81]))
    for kw in (dict(direct_method="splu-sym"), dict(direct_method="superlu"), dict(linear_solver="cg", cg_rtol=1e-7)):
        s = model.state()
        ImplicitEulerSolver(model, **kw).step(s, s, model.control(), 0.01)
        tol = 1e-12 if "direct_method" in kw else 1e-5
        assert np.abs(s.node_q - ref).max() <= tol * np.abs(ref - X).max(), kw


def test_newton_iterations_converge_to_the_nonlinear_backward_euler_solution(wp):
    # β = 0: with stiffness damping the (ArtiSynth-like) Jacobian omits dK/dx·u and convergence is linear
    X, el, fixed, model = _beam(material=MooneyRivlinMaterial(C10=2000, C20=500, kappa=50000), rayleigh=(2.0, 0.0))
    h = 0.05
    s1, s3, s6 = model.state(), model.state(), model.state()
    ImplicitEulerSolver(model, newton_iterations=1).step(s1, s1, model.control(), h)
    ImplicitEulerSolver(model, newton_iterations=3).step(s3, s3, model.control(), h)
    ImplicitEulerSolver(model, newton_iterations=6).step(s6, s6, model.control(), h)
    e1 = np.abs(s1.node_q - s6.node_q).max()
    e3 = np.abs(s3.node_q - s6.node_q).max()
    assert e3 < 1e-3 * e1  # quadratic convergence of the extra Newton iterations


def test_inversion_during_a_run_names_step_and_element(wp):
    X, el, fixed, model = _beam(material=MooneyRivlinMaterial(C10=1000, kappa=10000), scalar="float32")
    s = model.state()
    solver = ImplicitEulerSolver(model)
    solver.step(s, s, model.control(), 1e-3)
    # crush element 5 through itself: move one of its nodes past the opposite face
    e = 5
    nodes = model.element_sets[0].elements_np[e]
    s.node_q[nodes[6]] = s.node_q[nodes[0]] - 0.01
    with pytest.raises(SimulationError, match=r"step 1: hex element \d+ .*inverted"):
        solver.step(s, s, model.control(), 1e-3)


def test_nan_state_is_reported(wp):
    X, el, fixed, model = _beam(scalar="float32")
    s = model.state()
    s.node_qd[-1, 0] = np.nan  # a free node
    with pytest.raises(SimulationError, match="step 0"):
        ImplicitEulerSolver(model).step(s, s, model.control(), 1e-3)


def test_bad_solver_options(wp):
    X, el, fixed, model = _beam(scalar="float32")
    with pytest.raises(InputError):
        ImplicitEulerSolver(model, linear_solver="pardiso")
    with pytest.raises(InputError):
        ImplicitEulerSolver(model).step(model.state(), model.state(), model.control(), 0.0)
    b = ModelBuilder()
    with pytest.raises(InputError, match="unknown node id 999"):
        b.add_fem(X, el, LinearMaterial(1e5, 0.3), density=1000.0)
        b.fix_nodes([999])


def test_frozen_factorisation_stays_close_to_full_newton(wp):
    """A soft beam swinging down through large rotations (0.2 m tip motion on 0.3 m)."""
    X, el, fixed, model = _beam(material=MooneyRivlinMaterial(C10=2000, C20=500, kappa=20000), scalar="float64")
    s_full = model.state()
    full = ImplicitEulerSolver(model)
    for _ in range(20):
        full.step(s_full, s_full, model.control(), 0.01)
    moved = np.abs(s_full.node_q - X).max()
    assert moved > 0.1
    errs = []
    for every in (10, 2):
        s = model.state()
        frozen = ImplicitEulerSolver(model, refactor_every=every)
        for _ in range(20):
            frozen.step(s, s, model.control(), 0.01)
        errs.append(np.abs(s.node_q - s_full.node_q).max())
    assert errs[1] < 0.5 * errs[0] and errs[0] < 0.05 * moved
    with pytest.raises(InputError, match="refactor_every"):
        ImplicitEulerSolver(model, refactor_every=0)


def test_device_assembly_matches_host_assembly(wp):
    """The device-side assembly + PCG path (what runs on CUDA) against the host SciPy path, on the CPU."""
    X, el = box_hex_mesh((6, 2, 2), (0.3, 0.05, 0.05))
    b = ModelBuilder(gravity=(0, 0, -9.81))
    fem = b.add_fem(X, el, MooneyRivlinMaterial(C10=5000, C20=500, kappa=50000), density=1000.0, rayleigh=(2.0, 0.01))
    b.fix_nodes(np.flatnonzero(X[:, 0] < 1e-9))
    b.add_bundle(fem, np.arange(12), (1, 0, 0), max_stress=1e4)
    model = b.finalize("cpu")
    s_host, s_dev = model.state(), model.state()
    c = model.control()
    c.bundle_activation[0] = 0.5
    host = ImplicitEulerSolver(model)
    dev = ImplicitEulerSolver(model, linear_solver="cg", assembly="device", cg_rtol=1e-6)
    for _ in range(5):
        host.step(s_host, s_host, c, 0.01)
        dev.step(s_dev, s_dev, c, 0.01)
    moved = np.abs(s_host.node_q - X).max()
    assert moved > 1e-3
    assert np.abs(s_dev.node_q - s_host.node_q).max() < 1e-4 * moved
    with pytest.raises(InputError):
        ImplicitEulerSolver(model, assembly="device")  # needs the CG solver
