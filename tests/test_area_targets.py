"""Area targets: the analytic derivative of the cut polygons' areas against central finite differences and
against the regular polygon's area, and an area target tracked by the inverse controller (a tube whose
upper half rides a muscle-driven rigid body: its section grows exactly linearly with the body's lift)."""

import numpy as np
import pytest

from warpskin.errors import InputError


def _tube(radius, n_theta=12, n_z=5, length=0.04, centre=(0.0, 0.0), phase=0.5, flip=False):
    """A closed-side cylinder along z (open ends), outward-wound (inward with ``flip``)."""
    th = 2 * np.pi * (np.arange(n_theta) + phase) / n_theta
    z = np.linspace(0.0, length, n_z)
    P = np.array([[centre[0] + radius * np.cos(a), centre[1] + radius * np.sin(a), zz] for zz in z for a in th])
    F = []
    for k in range(n_z - 1):
        for j in range(n_theta):
            a, b = k * n_theta + j, k * n_theta + (j + 1) % n_theta
            c, d = a + n_theta, b + n_theta
            F += [[a, b, d], [a, d, c]]
    F = np.array(F)
    return P, (F[:, ::-1] if flip else F)


def _two_tubes():
    """An outer tube (radius 10 mm) with an island tube (radius 2 mm, off the centreline) inside it."""
    P1, F1 = _tube(0.010)
    P2, F2 = _tube(0.002, n_theta=8, centre=(0.005, 0.0), flip=True)
    return np.vstack([P1, P2]), np.vstack([F1, F2 + len(P1)])


def _tracker(P, F, **kw):
    from warpskin.acoustics.areas import AreaFunctionTracker

    centreline = np.array([[0.0, 0.0, 0.004], [0.0, 0.0, 0.036]])
    return AreaFunctionTracker(F, len(P), centreline, n_planes=4, **kw)



def _fd_area_columns(P, tr, cols, eps):
    """Central differences of the sections' areas (planes, len(cols)) w.r.t. the flat coordinates ``cols`` of P."""
    from warpskin.acoustics.area_jacobian import section_area_gradients

    fd = None
    for j, c in enumerate(cols):
        for s in (1, -1):
            Q = P.copy().ravel()
            Q[c] += s * eps
            Q = Q.reshape(-1, 3)
            a = section_area_gradients(Q, tr, tr.update(Q))[0]
            fd = np.zeros((len(a), len(cols))) if fd is None else fd
            fd[:, j] += s * a / (2 * eps)
    return fd

def test_section_areas_are_the_regular_polygons_minus_the_island(wp):
    from warpskin.acoustics.area_jacobian import section_area_gradients

    P, F = _two_tubes()
    tr = _tracker(P, F)
    af = tr.update(P)
    areas, D = section_area_gradients(P, tr, af)
    # the sides are vertical between rings and the plane cuts them: a regular 12-gon minus a regular 8-gon
    want = 0.5 * 12 * 0.010**2 * np.sin(2 * np.pi / 12) - 0.5 * 8 * 0.002**2 * np.sin(2 * np.pi / 8)
    np.testing.assert_allclose(areas, want, rtol=1e-12)
    np.testing.assert_allclose(af.areas, want, rtol=1e-5)  # the float32 section kernel
    assert all(len(r.members) == 2 and r.members[1][1] == -1 for r in af.regions)
    assert D.shape == (4, 3 * len(P))


def test_area_jacobian_matches_central_differences(wp):
    from warpskin.acoustics.area_jacobian import section_area_gradients

    P, F = _two_tubes()
    rng = np.random.default_rng(3)
    P = P + rng.normal(scale=4e-4, size=P.shape)  # an irregular tube: skewed edges, tilted facets
    tr = _tracker(P, F)
    areas, D = section_area_gradients(P, tr, tr.update(P))
    D = D.toarray()
    cols = np.flatnonzero(np.abs(D).sum(axis=0) > 0)
    assert len(cols) > 100  # both tubes' cut edges, x, y and z of their ends
    fd = _fd_area_columns(P, tr, cols, 1e-7)
    np.testing.assert_allclose(D[:, cols], fd, atol=1e-9 * np.abs(fd).max(), rtol=1e-6)
    # the z components (the cut points slide along their edges) are not zero for skewed edges
    zc = cols[cols % 3 == 2]
    assert np.abs(D[:, zc]).max() > 1e-3 * np.abs(D).max()
    # exactly the vertices of the two rings each plane falls between have a derivative (rings at z = 0, 10,
    # ... 40 mm; planes at 4, 14.7, 25.3, 36 mm), of both tubes
    ring = np.concatenate([np.repeat(np.arange(5), 12), np.repeat(np.arange(5), 8)])
    for i, z in enumerate(np.linspace(0.004, 0.036, 4)):
        k = int(z // 0.010)
        want = np.flatnonzero((ring == k) | (ring == k + 1))
        np.testing.assert_array_equal(np.unique(np.flatnonzero(D[i]) // 3), want)


def test_area_jacobian_refuses_clipped_regions(wp):
    from warpskin.acoustics.area_jacobian import section_area_gradients

    P, F = _tube(0.010)
    tr = _tracker(P, F, rectangle=(0.012, 0.012))
    with pytest.raises(InputError, match="clipped by the rectangle"):
        section_area_gradients(P, tr, tr.update(P))


M, FMAX, H = 0.5, 2.0, 0.005


def _lifted_tube():
    """A tube skin whose upper half (y > 0) rides a free rigid body and whose lower half is fixed; a
    constant-force muscle lifts the body along +y through its centre of mass (no gravity)."""
    from warpskin.coupling import CoupledSolver, ModelSkin
    from warpskin.dynamics.model import ModelBuilder
    from warpskin.io.trimesh import TriMesh

    P, F = _tube(0.010)
    b = ModelBuilder(gravity=(0, 0, 0))
    body = b.add_body(mass=M, inertia=np.eye(3) * 1e-3, position=(0, 0, 0))
    b.add_muscle(b.point("world", local=(0.0, 10.0, 0.0)), b.point("body", body, (0, 0, 0)), max_force=FMAX,
                 law="constant")
    b.add_exciter("lift", muscles=[0])
    model = b.finalize("cpu", scalar="float64")
    tri = lambda y: TriMesh(np.array([[-0.05, y, -0.05], [0.05, y, -0.05], [0.0, y, 0.1]]), np.array([[0, 1, 2]]))  # noqa: E731
    skin = ModelSkin(model, TriMesh(P, F), bodies=[body], body_meshes=[tri(0.05)],
                     static_frames=[(np.array([0, 0, 0, 0, 0, 0, 1.0]), tri(-0.05))], max_influences=1, name="tube")
    return model, CoupledSolver(model, skins=[skin]), skin, body


def test_area_target_is_tracked_through_the_skin(wp):
    # the section is A0 + W y exactly (the upper half translates rigidly: the shoelace area is affine in
    # a translation of some of its points along one direction), so the target A0 + ½ W c t² asks for the
    # body acceleration c, i.e. the excitation a = M c / F_max (a_0 = half of it: it starts at rest)
    from warpskin.acoustics.areas import area_function
    from warpskin.dynamics.area_targets import SkinSections, area_targets
    from warpskin.dynamics.tracking import TrackingController

    model, solver, skin, body = _lifted_tube()
    cl = np.array([[0.0, 0.0, 0.004], [0.0, 0.0, 0.036]])
    P = skin.mesh.points
    assert np.allclose(skin.skin.weights.frame_weight_matrix()[:, 0], P[:, 1] > 0)
    A0 = area_function(P, skin.mesh.faces, cl, n_planes=3).areas
    lift = P.copy()
    lift[P[:, 1] > 0, 1] += 1e-3
    W = (area_function(lift, skin.mesh.faces, cl, n_planes=3).areas - A0) / 1e-3  # float32 kernel, independent
    sections = SkinSections(skin, cl, n_planes=3, follow=True)
    c = 0.8  # m/s²: a = 0.2
    ts = np.linspace(0.0, 0.2, 41)
    Wd = W.mean()
    targets = area_targets(sections, ts, A0[None] + 0.5 * Wd * c * ts[:, None] ** 2)
    ctl = TrackingController(solver, targets, w_a=0.0)
    st, con = model.state(), model.control()
    a = np.array([ctl.step(st, st, con, H).copy() for _ in range(10)])
    assert a[0, 0] == pytest.approx(M * c / (2 * FMAX), rel=1e-4)
    np.testing.assert_allclose(a[1:, 0], M * c / FMAX, rtol=1e-4)
    np.testing.assert_allclose(st.body_q[body, 1], 0.5 * c * st.time**2, rtol=1e-4)
    A = area_function(skin.positions(st.node_q, st.body_q), skin.mesh.faces, cl, n_planes=3).areas
    np.testing.assert_allclose(A, A0 + 0.5 * Wd * c * st.time**2, rtol=1e-5)
    assert max(np.asarray(ctl.errors)[-1]) < 1e-6 * A0.min()
    # an unreachable target (needs a > 1): the excitation saturates, the miss is reported, never NaN
    model, solver, skin, body = _lifted_tube()
    sections = SkinSections(skin, cl, n_planes=3)
    ctl = TrackingController(solver, area_targets(sections, ts, A0[None] + 50 * Wd * ts[:, None] ** 2), w_a=0.0)
    st, con = model.state(), model.control()
    for _ in range(3):
        ctl.step(st, st, con, H)
    assert ctl.excitations[0] == 1.0 and np.all(np.isfinite(ctl.last["miss"])) and ctl.last["miss"].min() > 0


def test_area_target_bad_input(wp):
    from warpskin.dynamics.area_targets import AreaTarget, SkinSections
    from warpskin.dynamics.targets import NodeTarget, Trajectory

    model, solver, skin, body = _lifted_tube()
    cl = np.array([[0.0, 0.0, 0.004], [0.0, 0.0, 0.036]])
    sec = SkinSections(skin, cl, n_planes=3)
    with pytest.raises(InputError, match="unknown plane 3"):
        AreaTarget(sec, 3, 1e-4)
    with pytest.raises(InputError, match="must be > 0"):
        AreaTarget(sec, 0, (np.array([0.0, 1.0]), np.array([1e-4, -1e-6])))
    with pytest.raises(InputError, match="rectangle is not supported"):
        SkinSections(skin, cl, rectangle=(0.04, 0.05))
    with pytest.raises(InputError, match="needs 3"):
        NodeTarget(0, Trajectory(np.zeros(1), np.ones((1, 1))))


def test_log_area_target_tracks_relative_errors(wp):
    # ln A tracked: the row is (1/A) dA/dt, so H of the log target is H of the area target over A, and the
    # section follows the same target; linearised in ln A, a step that changes A by δ = 0.25 % lands within
    # δ²/2 ≈ 3e-6 of it (the linear target lands exactly: A is affine in the body's lift)
    from warpskin.dynamics.area_targets import SkinSections, area_targets
    from warpskin.dynamics.tracking import TrackingController

    cl = np.array([[0.0, 0.0, 0.004], [0.0, 0.0, 0.036]])
    Hs, As = {}, {}
    for log in (False, True):
        model, solver, skin, body = _lifted_tube()
        sec = SkinSections(skin, cl, n_planes=3)
        A0 = sec.areas(model.node_rest, model.state().body_q)
        ts = np.array([0.0, 0.1])
        tg = area_targets(sec, ts, np.vstack([A0, 1.05 * A0]), log=log)
        assert tg[0].target_area(0.05) == pytest.approx(A0[0] * (np.sqrt(1.05) if log else 1.025), rel=1e-12)
        ctl = TrackingController(solver, tg[:1], w_a=0.0)
        st, con = model.state(), model.control()
        for _ in range(6):
            ctl.step(st, st, con, H)
        Hs[log] = ctl.last["H"][0, 0]
        As[log] = sec.areas(st.node_q, st.body_q)[0]
        assert As[log] == pytest.approx(tg[0].target_area(st.time), rel=1e-5 if log else 1e-9)
    assert Hs[True] == pytest.approx(Hs[False] / As[True], rel=0.02)


def test_area_jacobian_on_the_airway_skin_matches_central_differences(wp, airway_data):
    # the ArtiSynth airway skin at rest: planes with open contours (closed by their chord) and islands;
    # 60 random coordinates of cut-edge vertices, central differences of the float64 areas
    from warpskin.acoustics.area_jacobian import section_area_gradients
    from warpskin.acoustics.areas import AreaFunctionTracker
    from warpskin.io.artisynth import airway_centreline
    from warpskin.io.trimesh import read_obj

    skin = read_obj(airway_data / "airway" / "badinairwaylips_morphed_n.obj")
    P = np.asarray(skin.points, dtype=np.float64)
    tr = AreaFunctionTracker(skin.faces, len(P), airway_centreline())
    af = tr.update(P)
    assert sum(r.n_open for r in af.regions) > 0  # open contours are part of the test
    areas, D = section_area_gradients(P, tr, af)
    np.testing.assert_allclose(areas, af.areas, rtol=1e-4)  # float64 vs the float32 kernel
    cols = np.random.default_rng(0).choice(np.unique(D.indices), 60, replace=False)
    fd = _fd_area_columns(P, tr, cols, 1e-8)
    np.testing.assert_allclose(D[:, cols].toarray(), fd, atol=1e-7 * np.abs(fd).max(), rtol=1e-5)
