"""ArtiSynth's integrators (ConstrainedBackwardEuler and Trapezoidal) and Newton iterations to a tolerance:
energy of an undamped oscillator (trapezoidal conserves it, backward Euler dissipates it), the order of
convergence against the analytic solution (1 and 2), Newton convergence on a nonlinear FEM step, and the
message of a step that does not converge."""

import numpy as np
import pytest

from warpskin.dynamics import ModelBuilder, NeoHookeanMaterial, box_hex_mesh
from warpskin.dynamics.solver import ImplicitEulerSolver
from warpskin.errors import InputError, SimulationError

MASS, K, X0 = 0.5, 200.0, 0.01  # kg, N/m, m (initial stretch)


def _oscillator():
    """A body on a spring to a world point, no gravity, no damping: x(t) = X0 cos(ω t), ω = √(k/m)."""
    b = ModelBuilder(gravity=(0.0, 0.0, 0.0))
    body = b.add_body(mass=MASS, inertia=np.eye(3) * 1e-3, position=(0.1 + X0, 0.0, 0.0))
    b.add_spring(b.point("body", body), b.point("world", local=(0.0, 0.0, 0.0)), stiffness=K, rest_length=0.1)
    return b.finalize("cpu", scalar="float64")


def _run(integrator, h, T):
    model = _oscillator()
    solver = ImplicitEulerSolver(model, integrator=integrator)
    s, c = model.state(), model.control()
    energy = []
    for _ in range(int(round(T / h))):
        solver.step(s, s, c, h)
        x = s.body_q[0, 0] - 0.1
        energy.append(0.5 * MASS * s.body_qd[0, 0] ** 2 + 0.5 * K * x ** 2)
    return s.body_q[0, 0] - 0.1, np.array(energy)


def test_trapezoidal_conserves_and_backward_euler_dissipates_energy(wp):
    w = np.sqrt(K / MASS)
    period = 2 * np.pi / w
    e0 = 0.5 * K * X0 ** 2
    _, e_trap = _run("trapezoidal", period / 20, 5 * period)
    _, e_be = _run("backward-euler", period / 20, 5 * period)
    assert np.abs(e_trap / e0 - 1).max() < 1e-9  # linear system: the trapezoidal rule conserves energy exactly
    assert e_be[-1] < 0.2 * e0  # backward Euler: numerical damping, ~(1 + (ωh)²)^(−n)
    assert np.all(np.diff(e_be) < 0)


def test_convergence_orders(wp):
    w = np.sqrt(K / MASS)
    T = 0.3
    exact = X0 * np.cos(w * T)
    for integrator, order in (("backward-euler", 1), ("trapezoidal", 2)):
        errs = [abs(_run(integrator, h, T)[0] - exact) for h in (T / 60, T / 120, T / 240)]
        rates = np.log2(np.array(errs[:-1]) / np.array(errs[1:]))
        assert np.all(np.abs(rates - order) < 0.15), (integrator, rates)



def _one_step_map(integrator, k, c, h):
    """The solver's one-step map (x, v) → (x', v') of a body on a damped spring (k N/m, c N s/m), measured from
    two independent starts (the system is linear, so one linearised solve is exact)."""
    cols = []
    for x0, v0 in ((1e-4, 0.0), (0.0, 1e-2)):
        b = ModelBuilder(gravity=(0.0, 0.0, 0.0))
        body = b.add_body(mass=MASS, inertia=np.eye(3) * 1e-3, position=(0.1 + x0, 0.0, 0.0))
        b.add_spring(b.point("body", body), b.point("world", local=(0.0, 0.0, 0.0)), stiffness=k, rest_length=0.1,
                     damping=c)
        model = b.finalize("cpu", scalar="float64")
        s, ctl = model.state(), model.control()
        s.body_qd[0, 0] = v0
        ImplicitEulerSolver(model, integrator=integrator).step(s, s, ctl, h)
        cols.append([(s.body_q[0, 0] - 0.1) / (x0 or 1.0) if x0 else (s.body_q[0, 0] - 0.1) / v0,
                     s.body_qd[0, 0] / (x0 or 1.0) if x0 else s.body_qd[0, 0] / v0])
    return np.array(cols).T


def test_trapezoidal_does_not_damp_stiff_heavily_damped_modes(wp):
    """On a stiff, heavily damped mode the trapezoidal rule's amplification factor tends to −1 (the mode rings
    at the Nyquist frequency, undamped), backward Euler's to 0: the solver's own step against the analytic
    θ-method maps R = (I − θhA)⁻¹ (I + (1 − θ)hA) of x' = v, m v' = −k x − c v. Why the tongue's soft-tip
    modes (Rayleigh β K: stiffer means more damped) ring under ArtiSynth's Trapezoidal (docs/dynamics.md)."""
    h, k, c = 0.005, 2e5, 2e4  # s, N/m, N s/m: h c/m = 200, h² k/m = 10, ζ = c / (2 √(k m)) ≈ 32
    A = np.array([[0.0, 1.0], [-k / MASS, -c / MASS]])
    for integrator, th in (("trapezoidal", 0.5), ("backward-euler", 1.0)):
        R = _one_step_map(integrator, k, c, h)
        exact = np.linalg.solve(np.eye(2) - th * h * A, np.eye(2) + (1 - th) * h * A)
        assert np.allclose(R, exact, rtol=1e-8, atol=1e-12), (integrator, R, exact)
        lam = np.sort(np.linalg.eigvals(R).real)
        if integrator == "trapezoidal":
            # fast mode (λ ≈ −c/m): (1 + hλ/2)/(1 − hλ/2) ≈ −0.99; the slow one (λ ≈ −k/c) is damped as it should be
            assert -1.0 < lam[0] < -0.98 and 0.9 < lam[1] < 0.96, lam
        else:
            assert 0.0 < lam[0] < 0.01 and 0.9 < lam[1] < 0.96, lam

def _fem_block():
    X, E = box_hex_mesh((2, 1, 1), (0.04, 0.02, 0.02))
    b = ModelBuilder(gravity=(0.0, 0.0, -9.81))
    fem = b.add_fem(X, E, NeoHookeanMaterial(mu=2000.0, kappa=20000.0), density=1000.0, rayleigh=(0.0, 0.0))
    b.fix_nodes(fem.nodes(np.flatnonzero(X[:, 0] < 1e-9)))
    return b.finalize("cpu", scalar="float64")


@pytest.mark.parametrize("integrator", ["backward-euler", "trapezoidal"])
def test_newton_iterates_to_tolerance(wp, integrator):
    """A soft cantilever drooping 3 mm in one 20 ms step (nonlinear): Newton reaches 1e-9 in a few solves,
    and the converged step is independent of how many more solves are allowed."""
    model = _fem_block()
    out = []
    for n in (8, 20):
        solver = ImplicitEulerSolver(model, integrator=integrator, newton_iterations=n, newton_tol=1e-9)
        s = model.state()
        solver.step(s, s, model.control(), 0.02)
        assert solver.last_newton_residual <= 1e-9
        assert 2 <= solver.last_newton_iterations <= 8
        out.append(s.node_q.copy())
    one = ImplicitEulerSolver(model, integrator=integrator)
    s1 = model.state()
    one.step(s1, s1, model.control(), 0.02)
    assert np.abs(out[0] - out[1]).max() < 1e-9
    assert np.abs(s1.node_q - out[0]).max() > 1e-6  # a single linearised solve is not the converged step


def test_newton_non_convergence_names_step_residual_and_element(wp):
    model = _fem_block()
    solver = ImplicitEulerSolver(model, newton_iterations=1, newton_tol=1e-12)
    s = model.state()
    with pytest.raises(SimulationError, match=r"step 0: Newton did not converge in 1 iterations \(relative residual "
                                              r".*largest at node \d+ \(in hex element \d\)"):
        solver.step(s, s, model.control(), 0.05)


def test_integrator_options_are_checked(wp):
    model = _fem_block()
    with pytest.raises(InputError, match="integrator must be one of"):
        ImplicitEulerSolver(model, integrator="rk4")
    with pytest.raises(InputError, match="newton_tol"):
        ImplicitEulerSolver(model, newton_tol=0.0)
    with pytest.raises(InputError, match="supports only backward Euler"):
        ImplicitEulerSolver(model, integrator="trapezoidal", refactor_every=5)
    with pytest.raises(InputError, match="kkt_reuse must be"):
        ImplicitEulerSolver(model, kkt_reuse=0)
