"""Muscles: an activated Mooney–Rivlin block against the analytic homogeneous solution; exciters;
springs and Hill-type point muscles against static equilibria solved independently."""

import numpy as np
import pytest
from scipy.optimize import brentq, fsolve

from warpskin.dynamics.fem import element_quadrature
from warpskin.dynamics.materials import MooneyRivlinMaterial
from warpskin.dynamics.meshing import box_hex_mesh
from warpskin.dynamics.model import ModelBuilder
from warpskin.dynamics.solver import ImplicitEulerSolver

C10, C20, KAPPA, SMAX, ACT = 1000.0, 400.0, 1.0e6, 2.0e4, 0.5


def _mr_energy(lam, mu):
    """Independent W(F = diag(λ, μ, μ)) of the Mooney–Rivlin + bulk material (C01 = 0)."""
    J = lam * mu * mu
    I1 = lam ** 2 + 2 * mu ** 2
    b1 = J ** (-2.0 / 3.0) * I1 - 3
    return C10 * b1 + C20 * b1 ** 2 + 0.5 * KAPPA * (J - 1) ** 2


def _analytic_contraction(act):
    fl = lambda lam: 1 - 4 * (1 - lam) ** 2  # noqa: E731  Blemker f_L on 0.6 < λ < 1.4
    h = 1e-7

    def eqs(v):
        lam, mu = v
        dl = (_mr_energy(lam + h, mu) - _mr_energy(lam - h, mu)) / (2 * h)
        dm = (_mr_energy(lam, mu + h) - _mr_energy(lam, mu - h)) / (2 * h)
        return [dl + act * SMAX * fl(lam), dm]

    return fsolve(eqs, [0.9, 1.05], xtol=1e-12)


def _block(with_exciter=False):
    X, el = box_hex_mesh((3, 2, 2), (0.012, 0.01, 0.01))
    b = ModelBuilder(gravity=(0, 0, 0))
    fem = b.add_fem(X, el, MooneyRivlinMaterial(C10=C10, C20=C20, kappa=KAPPA), density=1000.0, rayleigh=(20.0, 0.0))
    half = np.arange(len(el)) < len(el) // 2
    b1 = b.add_bundle(fem, np.flatnonzero(half), (1, 0, 0), max_stress=SMAX, name="front")
    b2 = b.add_bundle(fem, np.flatnonzero(~half), (2, 0, 0), max_stress=SMAX, name="back")
    if with_exciter:
        b.add_exciter("both", [b1, b2], gains=[1.0, 1.0])
    return X, el, b.finalize("cpu", scalar="float64")


def _run(model, control, steps=15, ramp=1):
    """Run ``steps`` steps of 10 ms, ramping the activations up linearly over the first ``ramp`` steps."""
    s = model.state()
    solver = ImplicitEulerSolver(model, newton_iterations=2)
    full = {k: np.array(getattr(control, k)) for k in ("bundle_activation", "exciter_activation", "muscle_activation")}
    for i in range(steps):
        for k, v in full.items():
            getattr(control, k)[:] = v * min(1.0, (i + 1) / ramp)
        solver.step(s, s, control, 0.01)
    return s


def test_activated_mooney_rivlin_block_shortens_along_its_fibres_and_keeps_volume(wp):
    X, el, model = _block()
    c = model.control()
    c.bundle_activation[:] = ACT
    s = _run(model, c, 80, ramp=20)
    lam_ref, mu_ref = _analytic_contraction(ACT)
    # deformation gradient at every quadrature point (the free block may drift and turn a little)
    grad, wdet0, _ = element_quadrature(X, el)
    F = np.einsum("mai,mqaj->mqij", s.node_q[el], grad).reshape(-1, 3, 3)
    U, sv, Vt = np.linalg.svd(F)
    fibre_stretch = np.linalg.norm(F[:, :, 0], axis=1)  # |F a0|, a0 = x
    assert np.allclose(fibre_stretch, lam_ref, rtol=1e-4)  # homogeneous contraction along the fibres
    assert np.allclose(sv[:, 0], mu_ref, rtol=1e-4) and np.allclose(sv[:, 1], mu_ref, rtol=1e-4)  # bulging
    assert lam_ref < 0.7  # a real contraction
    _, wdet, _ = element_quadrature(s.node_q, el)
    assert abs(wdet.sum() / wdet0.sum() - 1) < 0.01  # volume kept within 1 %


def test_exciter_drives_its_bundles_like_direct_activation(wp):
    _, _, m_direct = _block()
    _, _, m_exc = _block(with_exciter=True)
    c1, c2 = m_direct.control(), m_exc.control()
    c1.bundle_activation[:] = 0.3
    c2.exciter_activation[m_exc.exciter("both")] = 0.3
    s1, s2 = _run(m_direct, c1, 10, 10), _run(m_exc, c2, 10, 10)
    assert np.abs(s1.node_q - s2.node_q).max() < 1e-12
    assert np.abs(s1.node_q - m_direct.node_rest).max() > 1e-5


def _hanging(kind, **kw):
    b = ModelBuilder(gravity=(0, 0, -9.81))
    b.add_body(mass=2.0, inertia=np.eye(3) * 1e-3, position=(0, 0, -0.1), linear_damping=20.0, angular_damping=20.0)
    pa, pb = b.point("world", local=(0, 0, 0)), b.point("body", 0, (0, 0, 0))
    if kind == "spring":
        b.add_spring(pa, pb, rest_length=0.1, **kw)
    else:
        b.add_muscle(pa, pb, optimal_length=0.1, **kw)
    return b.finalize("cpu")


def test_spring_and_hill_muscle_static_equilibrium(wp):
    m = _hanging("spring", stiffness=500.0, damping=2.0)
    s = _run(m, m.control(), 300)
    assert -s.body_q[0, 2] == pytest.approx(0.1 + 2.0 * 9.81 / 500.0, rel=1e-6)
    fmax, act = 40.0, 0.6
    m = _hanging("muscle", max_force=fmax, damping=1.0)
    c = m.control()
    c.muscle_activation[0] = act

    def tension(l):
        lt = l / 0.1
        fp = (np.exp(4 * (lt - 1) / 0.6) - 1) / (np.exp(4) - 1) if lt > 1 else 0.0
        return fmax * (act * np.exp(-((lt - 1) / 0.45) ** 2) + fp) - 2.0 * 9.81

    l_eq = brentq(tension, 0.05, 0.1)  # shorter than optimal: active tension exceeds the weight at 0.1 m
    s = _run(m, c, 400)
    assert -s.body_q[0, 2] == pytest.approx(l_eq, rel=1e-5)
