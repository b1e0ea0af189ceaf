"""The ArtiSynth tongue model from the shared airway data (skips without it): counts against the data
README, settling under gravity with the attached nodes held, GGP moving the tongue forward (−x), and,
built as ArtiSynth builds it (hard incompressibility, trapezoidal at 5 ms), a short replay of ArtiSynth's
own swallow staying symmetric and on its targets, and strong exciters held without inversion."""

import numpy as np

from warpskin.dynamics.solver import ImplicitEulerSolver
from warpskin.dynamics.tongue import build_tongue


def test_tongue_builds_settles_and_ggp_moves_it_forward(wp, airway_data):
    # the compressible variant with the per-Gauss-point bulk (fidelity="previous"): fast frozen-matrix steps.
    # GGP at 0.5: this penalty-only tongue inverts at full excitation (issue 12; at 1.0 here it inverts after
    # 13-23 steps depending on g = 9.8 or 9.81, and with the element-mean bulk at step 41)
    tm = build_tongue(airway_data, incompressibility="off", fidelity="previous")
    m = tm.model
    assert m.node_count == 948 and m.element_sets[0].count == 740  # 946 mesh + 2 styloid nodes
    assert len(tm.tongue.bundles) == 21 and len(tm.fixed_nodes) == 117
    assert abs(m.node_mass.sum() - 0.106) < 0.002  # README: 102 298 mm³ at 1040 kg/m³
    free = np.setdiff1d(np.arange(m.node_count), tm.fixed_nodes)
    s, c = m.state(), m.control()
    solver = ImplicitEulerSolver(m, refactor_every=10)
    speeds = []
    for _ in range(40):
        solver.step(s, s, c, 0.01)
        speeds.append(np.abs(s.node_qd).max())
    sag = (s.node_q[free] - m.node_rest[free]).mean(axis=0)
    assert sag[2] < -1e-4  # sagged under gravity
    assert speeds[-1] < 0.05 * max(speeds)  # and is settling
    assert np.abs(s.node_q[tm.fixed_nodes] - m.node_rest[tm.fixed_nodes]).max() == 0.0  # held exactly
    # continue with and without the posterior genioglossus
    s_act, c_act = s.copy(), m.control()
    c_act.exciter_activation[m.exciter("GGP")] = 0.5
    solver_act = ImplicitEulerSolver(m, refactor_every=10)
    for _ in range(30):
        solver.step(s, s, c, 0.01)
        solver_act.step(s_act, s_act, c_act, 0.01)
    dx = (s_act.node_q[free] - s.node_q[free]).mean(axis=0)
    assert dx[0] < -1e-3  # forward (anterior is −x) by more than a millimetre on average
    assert np.abs(s_act.node_q[tm.fixed_nodes] - m.node_rest[tm.fixed_nodes]).max() == 0.0


def test_tongue_contact_surface_is_closed(wp, airway_data):
    """Two boundary quads of the tongue share three nodes (287, 288, 293): split along a–c they give
    the same triangle twice, wound opposite (a fin whose edge 288–293 has four triangles). The contact
    surface splits those two quads along b–d instead and is a closed mesh enclosing the same volume."""
    from warpskin.io.trimesh import TriMesh, nonmanifold_edges
    from warpskin.skinning.distance_weights import fem_boundary_faces, fem_closed_surface, fem_surface

    tm = build_tongue(airway_data)
    H, X = tm.tongue.hexes, tm.model.node_rest.astype(np.float64)
    bf = fem_boundary_faces(H)
    plain = np.concatenate([bf[:, [0, 1, 2]], bf[:, [0, 2, 3]]])  # every quad split along a–c
    closed = fem_surface(H)
    assert fem_closed_surface is fem_surface  # one function (issue 17)
    assert len(nonmanifold_edges(closed)) == 0
    assert len(fem_boundary_faces(H)) == 368 and len(plain) == len(closed) == 736  # README 4.2: 368 quads
    assert nonmanifold_edges(plain).tolist() == [[288, 293]]
    assert TriMesh(X, closed).is_closed()
    changed = np.flatnonzero((plain != closed).any(1))
    assert len(changed) == 4 and set(np.unique(plain[changed])) == {287, 288, 293, 297, 412}
    v0, v1 = TriMesh(X, plain).volume(), TriMesh(X, closed).volume()
    assert v1 > 0 and abs(v1 - v0) < 1e-4 * v0  # README: 102 298 mm³ (6-tet decomposition)


def _artisynth_tongue(airway_data):
    from warpskin.dynamics.tongue import TONGUE_DT, TONGUE_INTEGRATOR

    tm = build_tongue(airway_data, scalar="float64")  # incompressibility "auto" → element constraints
    return tm, dict(integrator=TONGUE_INTEGRATOR, kkt_reuse=5), TONGUE_DT


def _volume_change(wp, model, s):
    from warpskin.dynamics.incompressibility import IncompressibilityRows

    es = model.element_sets[0]
    r = IncompressibilityRows(es, np.ones(es.count), np.ones(model.node_count, bool), model.dof_count)
    return r.volumes(wp.array(s.node_q, dtype=wp.vec3d)).sum() / r.rest_volume.sum() - 1


def test_tongue_replay_of_artisynths_swallow_stays_symmetric(wp, airway_data):
    """The first 0.1 s of probes/computedExcitations (data README 9). With the penalty-only tongue and
    backward Euler the tip (919) is 15.9 mm off the midsagittal plane at t = 0.1 s and 7 % of the volume
    is lost; built as ArtiSynth builds it, the tip stays within 1 mm of y = 0 (measured 0.06 mm), the
    volume is kept, and node 919 follows its probes/invTargetPos target within 2 mm."""
    from warpskin.io.artisynth_airway import read_numeric_probe
    from warpskin.io.swallow_probe import PROBE_FILE, read_swallow_excitations

    tm, kw, dt = _artisynth_tongue(airway_data)
    m = tm.model
    sched = read_swallow_excitations(airway_data / PROBE_FILE, m.exciter_names)
    tgt = read_numeric_probe(airway_data / "probes" / "invTargetPos", value_scale=1e-3)
    solver = ImplicitEulerSolver(m, **kw)
    assert solver.incompressibility_count == 740
    s, c = m.state(), m.control()
    err = []
    for _ in range(20):
        c.exciter_activation[:] = sched.at(s.time + dt)
        solver.step(s, s, c, dt)
        assert abs(s.node_q[919, 1]) < 1e-3
        target = np.array([np.interp(s.time, tgt.times, tgt.values[:, j]) for j in range(3)])
        err.append(np.linalg.norm(s.node_q[919] - target))
    assert abs(_volume_change(wp, m, s)) < 1e-6
    assert np.sqrt(np.mean(np.square(err))) < 2e-3
    assert np.abs(s.node_q[919] - m.node_rest[919]).max() > 1e-3  # the tongue really moved (mm)


def test_tongue_ggp_at_full_excitation_holds_without_inversion(wp, airway_data):
    """GGP at full excitation (the penalty-only tongue inverts at 0.8, issue 12): 50 ms held from rest, no
    inverted element, the volume kept, the tip moving forward (−x; 10.9 mm at 0.5 s, docs/dynamics.md)."""
    tm, kw, dt = _artisynth_tongue(airway_data)
    m = tm.model
    solver = ImplicitEulerSolver(m, **kw)
    s, c = m.state(), m.control()
    c.exciter_activation[m.exciter("GGP")] = 1.0
    for _ in range(10):
        solver.step(s, s, c, dt)  # raises SimulationError on an inverted element
    assert abs(_volume_change(wp, m, s)) < 1e-6
    assert s.node_q[919, 0] - m.node_rest[919, 0] < -5e-4
    assert abs(s.node_q[919, 1]) < 1e-4


def test_tongue_is_built_as_artisynths_code_builds_it(wp, airway_data):
    """What ArtiSynth's code does beyond the published parameters (docs/dynamics.md, "What ArtiSynth
    does"): gravity 9.8 m/s² (dynjaw JawModel, MechModel's default); nodal masses ρ V_e / 8 from every
    element (FemNode3d.computeMassFromDensity; checked against the element volumes of the loader, an
    independent computation); the bulk term on the mean dilatation (one pressure per hex, soft
    incompressibility ELEMENT); the stiffener one step behind the excitations (it runs in
    BadinJawHyoidTongue.advance before RootModel applies the step's probes)."""
    import pytest

    from warpskin.errors import InputError
    from warpskin.io import artisynth as art

    t = art.load_tongue(airway_data)
    tm = build_tongue(t, scalar="float64", stiffening_lag=True)
    m = tm.model
    assert np.allclose(m.gravity, [0.0, 0.0, -9.8])
    assert build_tongue(t).model.stiffening.lag is False  # TrackingController already passes a_prev
    vol = t.hex_volumes(method="trilinear")
    expect = np.bincount(t.hexes.ravel(), weights=np.repeat(1040.0 * vol / 8, 8), minlength=m.node_count)
    assert np.abs(m.node_mass - expect).max() <= 1e-12 * expect.max()
    prev = build_tongue(t, scalar="float64", fidelity="previous").model
    k = expect > 0
    assert (np.abs(prev.node_mass - expect)[k] / expect[k]).max() > 0.2  # row-sum lumping of warped hexes: 47 %
    es = m.element_sets[0]
    assert np.all(es.mat_np[:, 7] == 1.0) and np.all(prev.element_sets[0].mat_np[:, 7] == 0.0)
    # the stiffener: the first step with its own excitations, then each step the previous step's
    c = m.control()
    ggp = m.exciter("GGP")
    elems = t.bundles[t.bundle_index("GGP_L")].elements  # listed by GGP_L only among the active bundles
    c10 = es.mat_np[elems, 1].copy()
    for run in range(2):  # reset() starts a new run
        c.exciter_activation[ggp] = 0.5
        m.stiffening(m, c)
        assert np.allclose(es.mat_np[elems, 1], c10 * (1 + 9 * 0.5))
        c.exciter_activation[ggp] = 0.2
        m.stiffening(m, c)
        assert np.allclose(es.mat_np[elems, 1], c10 * (1 + 9 * 0.5))  # 0.5: the step before
        c.exciter_activation[ggp] = 0.0
        m.stiffening(m, c)
        assert np.allclose(es.mat_np[elems, 1], c10 * (1 + 9 * 0.2))
        m.stiffening.reset()
    m.stiffening.reset(np.zeros(len(m.exciter_names)))  # a probe-driven run: the first step unstiffened
    c.exciter_activation[ggp] = 0.5
    m.stiffening(m, c)
    assert np.allclose(es.mat_np[elems, 1], c10)
    with pytest.raises(InputError, match="fidelity"):
        build_tongue(t, fidelity="exact")


def test_artisynths_rest_posture_keeps_every_element_volume(wp, airway_data):
    """tongue_rest_il01.txt is a posture ArtiSynth computed (data README 4.3: it differs from tongue.node
    by 0.76 mm on average, 2.6 mm at most, and is not a rigid motion of it: 1 mm residual after the best
    rotation). Every hex keeps its tongue.node volume in it to ~1e-11: ArtiSynth held the volume of each
    element (its hard ELEMENT incompressibility, the constraint φ_e = V_e − V_e0 of warpskin's rows)."""
    from warpskin.dynamics.incompressibility import IncompressibilityRows
    from warpskin.io import artisynth as art

    t = art.load_tongue(airway_data)
    es = build_tongue(t, scalar="float64").model.element_sets[0]
    rows = IncompressibilityRows(es, np.ones(es.count), np.ones(len(t.rest_points), bool), 3 * len(t.rest_points))
    v_rest = rows.volumes(wp.array(t.rest_points, dtype=wp.vec3d))
    v_file = rows.volumes(wp.array(t.node_file_points, dtype=wp.vec3d))
    assert np.abs(v_rest / v_file - 1).max() < 1e-9
    d = np.linalg.norm(t.rest_points - t.node_file_points - art.TONGUE_NODE_SHIFT, axis=1)[:946]
    assert 0.7e-3 < d.mean() < 0.8e-3  # a real change of shape, not round-off
    R, N = (p[:946] - p[:946].mean(axis=0) for p in (t.rest_points, t.node_file_points))
    U, _, Vt = np.linalg.svd(N.T @ R)
    assert np.abs(N @ (U @ Vt) - R).max() > 5e-4  # not a rigid motion either


def test_standalone_tongue_sags_as_artisynths_recorded_sty_ramp(wp, airway_data):
    """ArtiSynth's own record (artisynth_models tongue3d/data/sty: HexTongueDemo in the tongue.node
    geometry, STY ramped 0 → 1 over 1 s, backward Euler at 10 ms, gravity; docs/experiments/tongue_sty_ramp.py):
    at t = 0.1 s the tip (919) has sunk 5.00 mm under gravity. warpskin's does the same to 0.3 mm (measured
    5.06 mm). The posterior motion from STY is not matched: ArtiSynth's tip moves +1.31 mm in x, warpskin's
    +4.6 mm (2× ArtiSynth's over the ramp, docs/dynamics.md); the record's ArtiSynth version is unknown."""
    import dataclasses

    from warpskin.io import artisynth as art

    t = art.load_tongue(airway_data)
    tm = build_tongue(dataclasses.replace(t, rest_points=t.node_file_points.copy()), scalar="float64",
                      stiffening_lag=True)
    m = tm.model
    m.stiffening.reset(np.zeros(len(m.exciter_names)))  # the probe-driven run: first step unstiffened
    solver = ImplicitEulerSolver(m, integrator="backward-euler")
    s, c = m.state(), m.control()
    for _ in range(10):
        c.exciter_activation[m.exciter("STY")] = s.time + 0.01  # the input probe applies at the step's end
        solver.step(s, s, c, 0.01)
    tip0, tip_rec = np.array([0.0575741308, 0.0999159955]), np.array([0.05888014920099636, 0.09491641761919413])
    dz, dz_rec = s.node_q[919, 2] - tip0[1], tip_rec[1] - tip0[1]
    assert abs(dz - dz_rec) < 3e-4 and dz_rec < -4.9e-3
    assert abs(s.node_q[919, 1]) < 1e-6
    assert 3e-3 < s.node_q[919, 0] - tip0[0] < 6e-3  # the x mismatch as measured (ArtiSynth: 1.31 mm)


def test_hg_at_full_excitation_inverts_sooner_without_the_per_point_bulk(wp, airway_data):
    """Why the faithful tongue inverts more (docs/dynamics.md, "Each exciter alone"): under the hard
    constraint ArtiSynth's element-mean bulk is zero, so nothing but the deviatoric C10, C20 resists one Gauss
    point losing volume to its neighbours. HG held at 1.0 inverts an unstiffened element (379, outside HG's
    element list, 8 HG fibre ends) after one 5 ms step; with the per-Gauss-point bulk κ/2 (J−1)² alone put
    back (bulk="gauss"), three steps run (it inverts at step 4)."""
    import pytest

    from warpskin.errors import SimulationError

    for bulk, ok in (("element", False), ("gauss", True)):
        tm = build_tongue(airway_data, scalar="float64", bulk=bulk)
        m = tm.model
        solver = ImplicitEulerSolver(m, integrator="trapezoidal", kkt_reuse=5)
        s, c = m.state(), m.control()
        c.exciter_activation[m.exciter("HG")] = 1.0
        if ok:
            for _ in range(3):
                solver.step(s, s, c, 0.005)
        else:
            with pytest.raises(SimulationError, match="hex element 379"):
                for _ in range(3):
                    solver.step(s, s, c, 0.005)
