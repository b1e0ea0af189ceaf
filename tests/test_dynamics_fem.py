"""FEM elements and materials: tangent = finite differences of forces, force = −∇ energy (FD),
rigid-motion invariance, patch tests, the hex cantilever against Euler–Bernoulli, and bad input."""

import numpy as np
import pytest

from warpskin.errors import InputError, MeshError
from warpskin.dynamics.fem import ElementSet, element_quadrature
from warpskin.dynamics.materials import (CorotatedLinearMaterial, LinearMaterial, MooneyRivlinMaterial,
                                         NeoHookeanMaterial)
from warpskin.dynamics.meshing import box_hex_mesh, box_tet_mesh
from warpskin.dynamics.model import ModelBuilder
from warpskin.dynamics.rigid import quat_exp, quat_to_matrix
from warpskin.dynamics.solver import ImplicitEulerSolver

TET = (np.array([[0, 1, 2, 3]]), np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1.0]]))
HEX = (np.array([[0, 1, 2, 3, 4, 5, 6, 7]]),
       np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1.0]]) * 0.01)
MATERIALS = [LinearMaterial(1e4, 0.3), CorotatedLinearMaterial(1e4, 0.3),
             MooneyRivlinMaterial(C10=1037, C01=200, C20=486, C11=50, C02=30, kappa=10370),
             NeoHookeanMaterial(mu=3000, kappa=30000),
             MooneyRivlinMaterial(C10=1037, C01=200, C20=486, C11=50, C02=30, kappa=10370, bulk="element")]


def _element_set(wp, geom, mat, fibre=False):
    el, X = geom
    g, w, _ = element_quadrature(X, el)
    kw = {}
    if fibre:
        kw = dict(fibre=np.array([[0.6, 0.8, 0.0]]), fibre_par=np.array([[5e3, 0.05, 6.6, 1.4]]))
    es = ElementSet(el, g, w, mat.row()[None], device="cpu", scalar="float64", **kw)
    if fibre:
        es.act.assign(np.array([0.7]))
    return es


def _eval(wp, es, x):
    es.eval_force_stiffness(wp.array(x, dtype=wp.vec3d))
    nn = es.nn
    f = es.f_elem.numpy().ravel().copy()
    K = es.k_elem.numpy().reshape(nn, nn, 3, 3).transpose(0, 2, 1, 3).reshape(3 * nn, 3 * nn).copy()
    return f, K


@pytest.mark.parametrize("geom", [TET, HEX], ids=["tet", "hex"])
@pytest.mark.parametrize("mi", range(len(MATERIALS)), ids=["linear", "corotated", "mooney-rivlin", "neo-hookean",
                                                       "mooney-rivlin-mean-bulk"])
def test_stiffness_matches_finite_differences_and_force_is_minus_energy_gradient(wp, geom, mi):
    mat = MATERIALS[mi]
    el, X = geom
    rng = np.random.default_rng(mi)
    x = X + 0.08 * np.ptp(X) * rng.standard_normal(X.shape)
    h = 1e-7 * np.ptp(X)
    for fibre in (False, True):
        es = _element_set(wp, geom, mat, fibre)
        f, K = _eval(wp, es, x)
        Kfd = np.zeros_like(K)
        gfd = np.zeros(K.shape[0])
        for j in range(K.shape[0]):
            xp, xm = x.copy().ravel(), x.copy().ravel()
            xp[j] += h
            xm[j] -= h
            fp, _ = _eval(wp, es, xp.reshape(-1, 3))
            fm, _ = _eval(wp, es, xm.reshape(-1, 3))
            Kfd[:, j] = -(fp - fm) / (2 * h)
            if not fibre:
                ep = es.eval_energy(wp.array(xp.reshape(-1, 3), dtype=wp.vec3d)).sum()
                em = es.eval_energy(wp.array(xm.reshape(-1, 3), dtype=wp.vec3d)).sum()
                gfd[j] = (ep - em) / (2 * h)
        assert np.abs(K - Kfd).max() <= 1e-6 * np.abs(K).max()
        if not fibre:
            assert np.abs(f + gfd).max() <= 1e-6 * np.abs(f).max()
            assert np.abs(K - K.T).max() <= 1e-10 * np.abs(K).max()  # hyperelastic: symmetric tangent


@pytest.mark.parametrize("geom", [TET, HEX], ids=["tet", "hex"])
def test_no_force_under_rigid_motion_for_nonlinear_materials(wp, geom):
    el, X = geom
    R = quat_to_matrix(quat_exp(np.array([0.7, -1.1, 0.4])))
    x = X @ R.T + np.array([0.3, -0.2, 0.5])
    for mat in MATERIALS[1:]:
        f, K = _eval(wp, _element_set(wp, geom, mat), x)
        # force scale: the same element stretched by 1 %
        fs, _ = _eval(wp, _element_set(wp, geom, mat), X * 1.01)
        assert np.abs(f).max() <= 1e-10 * np.abs(fs).max()
    f_lin, _ = _eval(wp, _element_set(wp, geom, MATERIALS[0]), x)
    assert np.abs(f_lin).max() > 1e-3 * np.abs(fs).max()  # small-strain linear is not rotation invariant


def _distorted_box(kind):
    X, el = (box_hex_mesh if kind == "hex" else box_tet_mesh)((3, 3, 3), (1.0, 1.0, 1.0))
    rng = np.random.default_rng(3)
    inner = np.all((X > 1e-9) & (X < 1 - 1e-9), axis=1)
    X = X.copy()
    X[inner] += 0.08 * rng.uniform(-1, 1, (inner.sum(), 3))
    return X, el, inner


@pytest.mark.parametrize("kind", ["tet", "hex"])
def test_patch_test_homogeneous_deformation_gives_no_interior_force(wp, kind):
    """Any material: a homogeneous F on a distorted mesh leaves interior nodes in equilibrium."""
    X, el, inner = _distorted_box(kind)
    g, w, _ = element_quadrature(X, el)
    F0 = np.array([[1.05, 0.02, -0.01], [0.03, 0.97, 0.02], [-0.02, 0.01, 1.02]])
    x = X @ F0.T
    for mat in MATERIALS:
        es = ElementSet(el, g, w, np.repeat(mat.row()[None], len(el), 0), device="cpu", scalar="float64")
        es.eval_force_stiffness(wp.array(x, dtype=wp.vec3d), stiffness=False)
        fe = es.f_elem.numpy().reshape(len(el), -1, 3)
        f = np.zeros((len(X), 3))
        np.add.at(f, el, fe)
        assert np.abs(f[inner]).max() <= 1e-9 * np.abs(f[~inner]).max()


@pytest.mark.parametrize("kind", ["tet", "hex"])
def test_patch_test_linear_displacement_is_reproduced_by_the_solver(wp, kind):
    X, el, inner = _distorted_box(kind)
    b = ModelBuilder(gravity=(0, 0, 0))
    b.add_fem(X, el, LinearMaterial(1e5, 0.3), density=1.0)
    b.fix_nodes(np.flatnonzero(~inner))
    model = b.finalize("cpu", scalar="float64")
    s = model.state()
    eps = np.array([[1e-3, 2e-4, 0], [2e-4, -5e-4, 1e-4], [0, 1e-4, 3e-4]])
    s.node_q[~inner] = X[~inner] + X[~inner] @ eps.T
    solver = ImplicitEulerSolver(model)
    for _ in range(4):  # huge steps: quasi-static
        solver.step(s, s, model.control(), 1e4)
    exact = X + X @ eps.T
    assert np.abs(s.node_q[inner] - exact[inner]).max() < 1e-10


def test_hex_cantilever_under_gravity_converges_to_euler_bernoulli(wp):
    E, rho, g = 1e8, 1000.0, 9.81
    L, W, H = 1.0, 0.1, 0.1
    q = rho * g * W * H
    d_eb = q * L ** 4 / (8 * E * W * H ** 3 / 12)
    ratios = []
    for n in (1, 2, 4):
        X, el = box_hex_mesh((10 * n, n, n), (L, W, H))
        b = ModelBuilder(gravity=(0, 0, -g))
        b.add_fem(X, el, LinearMaterial(E, 0.0), density=rho)
        b.fix_nodes(np.flatnonzero(X[:, 0] < 1e-9))
        model = b.finalize("cpu", scalar="float64")
        s = model.state()
        solver = ImplicitEulerSolver(model)
        for _ in range(3):
            solver.step(s, s, model.control(), 1e3)
        tip = X[:, 0] > L - 1e-9
        ratios.append((X[tip, 2] - s.node_q[tip, 2]).mean() / d_eb)
    assert ratios[0] < ratios[1] < ratios[2]  # converges from below (stiff trilinear hexes)
    assert abs(ratios[-1] - 1) < 0.05


def test_lumped_and_consistent_mass_total_equals_density_times_volume(wp):
    X, el = box_hex_mesh((2, 2, 1), (0.2, 0.1, 0.05))
    for mode in ("lumped", "consistent"):
        b = ModelBuilder()
        b.add_fem(X, el, LinearMaterial(1e4, 0.3), density=1200.0, mass=mode)
        m = b.finalize("cpu")
        total = m.node_mass.sum() if mode == "lumped" else m.consistent_mass.sum() / 3
        assert total == pytest.approx(1200.0 * 0.2 * 0.1 * 0.05, rel=1e-12)


def test_bad_elements_are_refused_naming_the_element():
    X, el = box_hex_mesh((2, 1, 1), (1, 1, 1))
    inverted = el.copy()
    inverted[1] = inverted[1][[4, 5, 6, 7, 0, 1, 2, 3]]
    with pytest.raises(MeshError, match="element 1 .*inverted"):
        element_quadrature(X, inverted)
    Xt = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [1, 1, 0.0]])
    with pytest.raises(MeshError, match="element 0 .*degenerate"):
        element_quadrature(Xt, np.array([[0, 1, 2, 3]]))
    with pytest.raises(InputError, match="element 0 refers to unknown node"):
        element_quadrature(X, np.array([[0, 1, 2, 99]]))
    with pytest.raises(MeshError, match="repeats a node"):
        element_quadrature(X, np.array([[0, 1, 1, 2]]))
    with pytest.raises(InputError, match="shape"):
        element_quadrature(X, np.array([[0, 1, 2]]))


@pytest.mark.parametrize("mode", ["lumped", "consistent"])
def test_free_block_falls_with_g_and_keeps_its_shape(wp, mode):
    """Uniform translation gives no elastic force: backward Euler gives v = n h g exactly, any mass matrix."""
    X, el = box_tet_mesh((2, 1, 1), (0.2, 0.1, 0.1))
    b = ModelBuilder(gravity=(0, 0, -9.81))
    b.add_fem(X, el, NeoHookeanMaterial(mu=1e4, kappa=1e5), density=900.0, mass=mode, rayleigh=(0.0, 0.01))
    model = b.finalize("cpu", scalar="float64")
    s = model.state()
    solver = ImplicitEulerSolver(model)
    for _ in range(10):
        solver.step(s, s, model.control(), 0.01)
    assert np.allclose(s.node_qd, [0, 0, -9.81 * 0.1], rtol=0, atol=1e-9)
    assert np.abs((s.node_q - s.node_q[0]) - (X - X[0])).max() < 1e-10


def test_element_mean_bulk_is_artisynths_one_pressure_per_element(wp):
    """bulk="element": p = κ (V/V0 − 1) once per element (ArtiSynth's soft ELEMENT incompressibility).
    Under a homogeneous stretch (J the same at every Gauss point) its force, and its tangent along
    homogeneous increments, equal those of the per-point bulk κ/2 (J−1)²;
    under a volume-preserving non-homogeneous (hourglass) deformation its force vanishes while the
    per-point bulk still resists the intra-element variation of J."""
    el, X = HEX
    kw = dict(C10=1037, C20=486, kappa=10370)
    gauss = _element_set(wp, HEX, MooneyRivlinMaterial(**kw))
    mean = _element_set(wp, HEX, MooneyRivlinMaterial(**kw, bulk="element"))
    dev = _element_set(wp, HEX, MooneyRivlinMaterial(**{**kw, "kappa": 0.0}))
    x = X @ np.diag([1.1, 0.95, 1.02]).T  # homogeneous, J = 1.0659
    fg, Kg = _eval(wp, gauss, x)
    fm, Km = _eval(wp, mean, x)
    assert np.abs(fm - fg).max() <= 1e-9 * np.abs(fg).max()
    # the tangents differ (rank-1 κ/V0 ∇V∇Vᵀ against κ Σ_q ∇J_q∇J_qᵀ) but agree on homogeneous increments
    for A in (np.eye(3), np.random.default_rng(3).standard_normal((3, 3))):
        du = (X @ A.T).ravel()
        assert np.abs(Km @ du - Kg @ du).max() <= 1e-9 * np.abs(Kg @ du).max()
    # hourglass mode u_a = s · ξη ζ-sign pattern along x: zero mean dilatation to first order; project the
    # remaining volume change out by a uniform scaling so V = V0 exactly
    hg = np.array([1, -1, 1, -1, -1, 1, -1, 1.0])
    x = X.copy()
    x[:, 0] += 0.002 * hg
    vol = lambda y: element_quadrature(y, el)[1].sum()  # noqa: E731
    c = X.mean(axis=0)
    x = c + (x - c) * (vol(X) / vol(x)) ** (1 / 3)
    assert abs(vol(x) / vol(X) - 1) < 1e-12
    fg, _ = _eval(wp, gauss, x)
    fm, _ = _eval(wp, mean, x)
    fd, _ = _eval(wp, dev, x)
    assert np.abs(fm - fd).max() <= 1e-9 * np.abs(fd).max()  # the mean bulk adds nothing at V = V0
    assert np.abs(fg - fd).max() > 1e-3 * np.abs(fd).max()  # the per-point bulk does
    with pytest.raises(InputError, match="bulk"):
        MooneyRivlinMaterial(C10=1.0, bulk="nodal")
