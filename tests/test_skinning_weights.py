"""Distance-based skinning weights, embedding in elements, and the candy-wrapper comparison."""

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from warpskin import InputError, MeshError
from warpskin.io.trimesh import TriMesh
from warpskin.shapes import box, cylinder, ring_area
from warpskin.skinning import (
    FemMaster,
    Skin,
    compute_skin_weights,
    distance_weights,
    embed_points,
    fem_surface,
    hex_shape,
    make_skin_weights,
)


def test_distance_weights_formulas():
    D = np.array([[1.0, 2.0, 4.0], [0.0, 1.0, 3.0], [2.0, 2.0, 2.0]])
    W = distance_weights(D, "inverse-square")
    want0 = np.array([1.0, 0.25, 1 / 16])
    assert np.allclose(W[0], want0 / want0.sum())
    assert np.allclose(W[1], [1.0, 0.0, 0.0])  # touching master takes everything
    assert np.allclose(W[2], 1 / 3)
    G = distance_weights(D, "gaussian", sigma=1.0)
    g0 = np.exp(-np.array([0.0, 1.0, 9.0]) / 2)
    assert np.allclose(G[0], g0 / g0.sum())
    capped = distance_weights(D, "inverse-square", max_influences=2)
    assert np.allclose(capped[0], [0.8, 0.2, 0.0])
    assert np.allclose(capped.sum(1), 1.0)
    with pytest.raises(InputError, match="sigma"):
        distance_weights(D, "gaussian")
    with pytest.raises(InputError, match="not one of"):
        distance_weights(D, "cubic")


def test_weights_from_mesh_distances_match_analytic(wp):
    # two unit boxes centred at x = -2 and x = +3; vertices on the x axis between them
    b0, b1 = box(center=(-2.0, 0, 0)), box(center=(3.0, 0, 0))
    xs = np.array([-1.0, 0.0, 0.5, 1.5, 2.0])
    p = np.stack([xs, np.zeros(5), np.zeros(5)], 1)
    w = compute_skin_weights(p, frame_meshes=[b0, b1], method="inverse-square")
    d0, d1 = np.abs(xs - (-1.5)), np.abs(xs - 2.5)
    dmin = np.minimum(d0, d1)
    w0, w1 = dmin**2 / d0**2, dmin**2 / d1**2
    W = w.frame_weight_matrix()
    assert np.allclose(W[:, 0], w0 / (w0 + w1), atol=1e-5)
    assert np.allclose(W[:, 1], w1 / (w0 + w1), atol=1e-5)
    assert np.allclose(W.sum(1) + w.base_weight, 1.0)
    wb = compute_skin_weights(p, frame_meshes=[b0, b1], base_weight=0.2)
    assert np.allclose(wb.frame_weight_matrix().sum(1), 0.8) and np.allclose(wb.base_weight, 0.2)


def unit_hex():
    X = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]], float)
    return X, np.arange(8)[None]


def test_embedding_in_hexes_reproduces_points_inside_and_out(wp):
    X, E = unit_hex()
    # a distorted two-hex bar
    X2 = np.vstack([X, X[4:] + [0, 0, 1.0]])
    X2[9] += [0.2, 0.1, 0.3]
    E2 = np.array([[0, 1, 2, 3, 4, 5, 6, 7], [4, 5, 6, 7, 8, 9, 10, 11]])
    rng = np.random.default_rng(0)
    p = rng.uniform(-0.3, 1.3, size=(50, 3)) * [1, 1, 2]
    e, N, d = embed_points(p, X2, E2)
    assert np.allclose(np.einsum("na,nai->ni", N, X2[E2[e]]), p, atol=1e-10)
    assert np.allclose(N.sum(1), 1.0)
    inside = (p.min(1) > 0.05) & (p[:, :2].max(1) < 0.95) & (p[:, 2] < 0.95)
    assert (d[inside] == 0).all() and (d[~inside] >= 0).all()


def test_element_and_displacement_connections_follow_the_fem(wp):
    X, E = unit_hex()
    fem = FemMaster(X, E)
    p = np.array([[0.5, 0.5, 0.5], [0.2, 0.7, 0.1], [0.5, 0.5, 1.4]])
    we = compute_skin_weights(p, fems=[fem], connection="element")
    wd = compute_skin_weights(p, fems=[fem], connection="displacement")
    A = np.diag([1.1, 0.9, 1.2])  # homogeneous deformation: element embedding is exact
    x = X @ A.T + [0.1, 0.0, -0.2]
    got = Skin(p, we, point_rest_positions=X, precision="float64").positions(points=x)
    assert np.allclose(got, p @ A.T + [0.1, 0.0, -0.2], atol=1e-10)
    # translation: both kinds follow exactly
    for w in (we, wd):
        got = Skin(p, w, point_rest_positions=X, precision="float64").positions(points=X + [0.3, -0.1, 0.2])
        assert np.allclose(got, p + [0.3, -0.1, 0.2], atol=1e-6)
    assert len(fem_surface(E)) == 12


def test_closed_fem_surface_equals_the_plain_split_on_a_regular_block(wp):
    from warpskin.dynamics.meshing import box_hex_mesh
    from warpskin.io.trimesh import TriMesh
    from warpskin.skinning.distance_weights import fem_closed_surface

    X, E = box_hex_mesh((3, 2, 2), (0.3, 0.2, 0.2))
    assert np.array_equal(fem_closed_surface(E), fem_surface(E))
    m = TriMesh(X, fem_closed_surface(E))
    assert m.is_closed() and m.volume() == pytest.approx(0.3 * 0.2 * 0.2, rel=1e-12)  # outward


def test_degenerate_inputs_raise(wp):
    X, E = unit_hex()
    flat = X.copy()
    flat[4:, 2] = 0.0
    with pytest.raises(MeshError, match="element 0"):
        compute_skin_weights(np.zeros((1, 3)), fems=[FemMaster(flat, E)])
    inverted = E[:, [4, 5, 6, 7, 0, 1, 2, 3]]
    with pytest.raises(MeshError, match="inverted"):
        compute_skin_weights(np.zeros((1, 3)), fems=[FemMaster(X, inverted)])
    degenerate = TriMesh(np.array([[0, 0, 0], [1, 0, 0], [2, 0, 0.0]]), np.array([[0, 1, 2]]), name="line")
    with pytest.raises(MeshError, match="degenerate"):
        compute_skin_weights(np.zeros((1, 3)), frame_meshes=[degenerate])
    with pytest.raises(InputError, match="at least one"):
        compute_skin_weights(np.zeros((1, 3)))


def candy_wrapper_areas(twist_deg=180.0):
    """Mid cross-section area ratio (deformed / rest) for linear and dual-quaternion blending."""
    L, r = 1.0, 0.1
    mesh = cylinder(radius=r, length=L, segments=32, rings=41, capped=False)
    p0 = mesh.points
    s = np.clip(p0[:, 0] / L, 0, 1)
    w1 = 3 * s**2 - 2 * s**3  # smooth ramp from frame 0 (x = 0) to frame 1 (x = L)
    V = len(p0)
    weights = make_skin_weights(
        V, num_frames=2, frames=(np.r_[np.arange(V), np.arange(V)], np.r_[np.zeros(V, int), np.ones(V, int)], np.r_[1 - w1, w1])
    )
    T0 = np.array([[0, 0, 0, 0, 0, 0, 1.0], [L, 0, 0, 0, 0, 0, 1.0]])
    T = T0.copy()
    T[1, 3:] = Rotation.from_rotvec([np.radians(twist_deg), 0, 0]).as_quat()
    mid = np.nonzero(np.isclose(p0[:, 0], L / 2))[0]
    out = {}
    for blending in ("linear", "dual-quaternion", "dib"):
        skin = Skin(p0, weights, frame_rest_poses=T0, blending=blending)
        x = skin.positions(T)
        out[blending] = ring_area(x[mid], [1, 0, 0]) / ring_area(p0[mid], [1, 0, 0])
    return out


def test_candy_wrapper_linear_collapses_dual_quaternion_keeps_area(wp):
    ratios = candy_wrapper_areas(180.0)
    print(f"candy wrapper (180° twist) mid-section area ratio: linear {ratios['linear']:.4f}, "
          f"dual quaternion {ratios['dual-quaternion']:.4f}, DIB {ratios['dib']:.4f}")
    assert ratios["linear"] < 0.02
    assert abs(ratios["dual-quaternion"] - 1.0) < 0.03 and abs(ratios["dib"] - 1.0) < 0.03


def test_negligible_influences_are_dropped():
    W = distance_weights(np.array([[1.0, 2.0, 1e4]]), "inverse-square")
    assert W[0, 2] == 0.0 and np.isclose(W.sum(), 1.0)  # (1/1e4)² = 1e-8 of the largest


@pytest.mark.parametrize("mesher", ["hex", "tet"])
@pytest.mark.parametrize("connection", ["element", "displacement"])
def test_frame_and_fem_skin_is_finite_and_at_rest_for_every_blending(wp, mesher, connection):
    """A skin on a bone and an FEM (distance weights, 4 influences): with every blending the rest
    state gives the rest skin and a moved state finite positions, Jacobian and scatter (regression:
    vanishing frame weights once gave NaN with dual quaternions)."""
    from warpskin.dynamics.meshing import box_hex_mesh, box_tet_mesh

    skin_mesh = cylinder(radius=0.03, length=0.3)
    bone = box((0.05, 0.02, 0.02), (0.05, 0.0, 0.0))
    make = box_hex_mesh if mesher == "hex" else box_tet_mesh
    nodes, els = make((4, 2, 2), (0.15, 0.05, 0.05), origin=(0.15, -0.025, -0.025))
    w = compute_skin_weights(skin_mesh.points, frame_meshes=[bone], fems=[FemMaster(nodes, els)], max_influences=4, connection=connection)
    T0 = np.array([[0.05, 0, 0, 0, 0, 0, 1.0]])
    T = T0.copy()
    T[0, 3:] = [0, 0, np.sin(0.2), np.cos(0.2)]
    for blending in ("linear", "dual-quaternion", "dib"):
        s = Skin(skin_mesh.points, w, frame_rest_poses=T0, point_rest_positions=nodes, blending=blending)
        assert np.abs(s.positions(T0, nodes) - skin_mesh.points).max() < 1e-6
        x = s.positions(T, nodes + 0.01)
        G = s.jacobian(T, nodes + 0.01)
        wr, pf = s.scatter_forces(np.ones_like(x), T, nodes + 0.01)
        assert np.isfinite(x).all() and np.isfinite(G.data).all() and np.isfinite(wr).all() and np.isfinite(pf).all()
