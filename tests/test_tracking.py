"""Inverse tracking (TrackingController): a muscle pulling a block against the analytic activation,
H against finite differences of the controlled step (float64), bounds and unreachable targets,
weights, probe files, bad input, and the ArtiSynth tongue tracking its recorded targets (CI size)."""

import numpy as np
import pytest

from warpskin.dynamics.materials import MooneyRivlinMaterial
from warpskin.dynamics.meshing import box_hex_mesh
from warpskin.dynamics.model import ModelBuilder
from warpskin.dynamics.solver import ImplicitEulerSolver
from warpskin.dynamics.targets import (BodyPointTarget, NodeTarget, SkinVertexTarget, Trajectory, marker_target,
                                       read_target_probe)
from warpskin.dynamics.tracking import TrackingController
from warpskin.errors import InputError

M, FMAX, H = 2.0, 10.0, 0.01


def _block(fmax=FMAX):
    """A free 2 kg rigid block at the origin pulled along +x by a constant-force muscle (T = F_max a)
    anchored far away on the x axis; no gravity."""
    b = ModelBuilder(gravity=(0, 0, 0))
    body = b.add_body(mass=M, inertia=np.eye(3) * 0.1, position=(0, 0, 0))
    b.add_muscle(b.point("world", local=(10.0, 0, 0)), b.point("body", body, (0, 0, 0)), max_force=fmax, law="constant")
    b.add_exciter("m", muscles=[0])
    model = b.finalize("cpu", scalar="float64")
    return model, ImplicitEulerSolver(model), body


def _accel_target(c, t_end=1.0):
    ts = np.linspace(0.0, t_end, 101)
    return Trajectory(ts, np.stack([0.5 * c * ts**2, 0 * ts, 0 * ts], axis=1))


def _run(ctl, model, steps, dt=H):
    st, con = model.state(), model.control()
    out = [ctl.step(st, st, con, dt).copy() for _ in range(steps)]
    return np.array(out), st


def test_single_muscle_block_gets_the_analytic_activation(wp):
    # target x(t) = c t²/2: backward Euler's discrete acceleration (x_{n+1} − 2x_n + x_{n−1})/h² = F a / M
    # must equal c, so a = M c / F_max after the first step (a_0 = M c / (2 F_max): it starts at rest)
    c = 0.5
    model, solver, body = _block()
    ctl = TrackingController(solver, [BodyPointTarget(body, (0, 0, 0), _accel_target(c))], w_a=0.0)
    a, st = _run(ctl, model, 8)
    assert a[0, 0] == pytest.approx(M * c / (2 * FMAX), rel=1e-9)
    np.testing.assert_allclose(a[1:, 0], M * c / FMAX, rtol=1e-9)
    assert st.body_q[0, 0] == pytest.approx(0.5 * c * st.time**2, rel=1e-9)
    assert max(ctl.error_summary()["body 0 point"]) < 1e-12


def test_unreachable_target_gets_the_bounded_solution_and_its_error(wp):
    c = 50.0  # needs a = M c / F_max = 10 > 1
    model, solver, body = _block()
    ctl = TrackingController(solver, [BodyPointTarget(body, (0, 0, 0), _accel_target(c))], w_a=0.0)
    a, st = _run(ctl, model, 5)
    np.testing.assert_array_equal(a, 1.0)  # saturated at the upper bound, never beyond
    assert ctl.last["at_upper"] == ["m"]
    err = np.asarray(ctl.errors)[:, 0]
    np.testing.assert_allclose(np.asarray(ctl.misses)[:, 0], err, rtol=1e-9)  # predicted miss = actual error
    # the block moves as under full activation
    x = 0.0
    v = 0.0
    for _ in range(5):
        v += H * FMAX / M
        x += H * v
    assert st.body_q[0, 0] == pytest.approx(x, rel=1e-12)
    assert np.all(np.isfinite(err)) and err[-1] == pytest.approx(0.5 * c * st.time**2 - x, rel=1e-9)


def test_regularisation_and_weights(wp):
    model, solver, body = _block()
    tgt = lambda c, w=1.0: BodyPointTarget(body, (0, 0, 0), _accel_target(c), weight=w)  # noqa: E731
    for w_a in (1e12, np.inf):  # w_a → ∞ gives a = 0
        a, _ = _run(TrackingController(solver, [tgt(0.5)], w_a=w_a), model, 3)
        np.testing.assert_allclose(a, 0.0, atol=1e-9)
    # two targets on the same point: the least-squares compromise weights them by w²
    a1, a2, w1, w2 = 0.2, 0.6, 1.0, 2.0
    c1, c2 = a1 * FMAX / M, a2 * FMAX / M
    a, _ = _run(TrackingController(solver, [tgt(c1, w1), tgt(c2, w2)], w_a=0.0), model, 1)
    assert a[0, 0] == pytest.approx(0.5 * (w1**2 * a1 + w2**2 * a2) / (w1**2 + w2**2), rel=1e-9)
    # the damping term pulls towards the previous excitation: w_d → ∞ keeps the initial value
    a, _ = _run(TrackingController(solver, [tgt(0.5)], w_a=0.0, w_d=np.inf, initial=[0.3]), model, 3)
    np.testing.assert_allclose(a, 0.3)
    # max_jump bounds the change per step
    a, _ = _run(TrackingController(solver, [tgt(5.0)], w_a=0.0, max_jump=0.1), model, 4)
    np.testing.assert_allclose(a[:, 0], [0.1, 0.2, 0.3, 0.4])


def _fd_model():
    """A hex beam (3 × 1 × 1, fixed at x = 0) with two node-to-node muscles, a fibre bundle, a
    stiffener, and a rigid block hanging from its tip by a third muscle; gravity on."""
    X, el = box_hex_mesh((3, 1, 1), (0.03, 0.01, 0.01))
    b = ModelBuilder()
    fem = b.add_fem(X, el, MooneyRivlinMaterial(C10=2000.0, C20=500.0, kappa=2e4), density=1000.0,
                    rayleigh=(5.0, 0.01))
    fixed = np.flatnonzero(X[:, 0] < 1e-9)
    b.fix_nodes(fem.nodes(fixed))
    tip = np.flatnonzero(X[:, 0] > 0.03 - 1e-9)
    top = np.flatnonzero((X[:, 2] > 0.01 - 1e-9) & (X[:, 0] > 0.005))
    m0 = b.add_muscle(b.point("node", int(fixed[-1])), b.point("node", int(top[-1])), max_force=0.4, law="constant")
    m1 = b.add_muscle(b.point("node", int(fixed[0])), b.point("node", int(tip[0])), max_force=0.3, law="hill")
    bd = b.add_bundle(fem, [1, 2], (1, 0, 0), max_stress=3e3)
    body = b.add_body(mass=0.01, inertia=np.eye(3) * 1e-6, position=(0.04, 0.005, -0.01))
    m2 = b.add_muscle(b.point("node", int(tip[-1])), b.point("body", body, (0, 0, 0.002)), max_force=0.2,
                      law="constant")
    b.add_spring(b.point("node", int(tip[0])), b.point("body", body, (0, 0, 0.002)), stiffness=50.0)
    b.add_exciter("A", [bd], muscles=[m0])
    b.add_exciter("B", muscles=[m1, m2], muscle_gains=[1.0, 0.5])
    b.add_exciter("C", muscles=[m2])
    model = b.finalize("cpu", scalar="float64")
    base = model.element_sets[0].mat_np.copy()

    def stiffen(model, control):  # C10, C20, κ × (1 + a_A), like the tongue's stiffener
        rows = base.copy()
        rows[:, [1, 3, 6]] *= 1.0 + float(control.exciter_activation[0])
        model.element_sets[0].set_material_rows(rows)
        return True

    model.stiffening = stiffen
    return X, model, fem, body, int(tip[-1])


def test_H_matches_finite_differences_of_the_step(wp):
    from warpskin.coupling import CoupledSolver, ModelSkin
    from warpskin.io.trimesh import TriMesh

    X, model, fem, body, tip = _fd_model()
    skin = ModelSkin(model, TriMesh(np.array([[0.02, 0.012, 0.012], [0.03, 0.012, 0.005], [0.025, -0.002, 0.012]]),
                                    np.array([[0, 1, 2]])), fems=[fem], connection="element", name="s")
    solver = CoupledSolver(model, skins=[skin])
    still = lambda p: Trajectory(np.zeros(1), np.asarray(p)[None])  # noqa: E731
    targets = [NodeTarget(tip, still(X[tip] + [0, 0, 0.002])),
               marker_target(model, fem, [0.022, 0.004, 0.006], still([0.022, 0.004, 0.008])),
               BodyPointTarget(body, (0.001, 0, 0), still([0.04, 0.005, -0.008])),
               SkinVertexTarget("s", 1, still([0.03, 0.012, 0.008]))]
    ctl = TrackingController(solver, targets, w_a=1e-3)
    st, con = model.state(), model.control()
    solver.update_skin_points(st)
    for _ in range(3):  # get moving, with non-zero excitations
        ctl.step(st, st, con, H)
    a_prev = np.array([0.3, 0.2, 0.4])
    ctl.excitations = a_prev.copy()
    x0 = st.copy()
    x0.skin_points = st.skin_points

    def velocities(a):
        ctl.excitations = a_prev.copy()
        out = x0.copy()
        ctl.step(x0.copy(), out, con, H, excitations=a)
        u = np.concatenate([out.node_qd.ravel(), out.body_qd.ravel()])
        return u

    velocities(a_prev)
    Hc = ctl.last["H"].copy()
    # target Jacobians at the start of the step, from the targets themselves
    import scipy.sparse as sp

    J = sp.vstack([t.jacobian(x0.node_q, x0.body_q, solver.ndof) for t in targets]).tocsr()
    eps = 1e-4
    fd = np.stack([J @ (velocities(a_prev + eps * e) - velocities(a_prev - eps * e)) / (2 * eps)
                   for e in np.eye(3)], axis=1)
    assert np.abs(Hc).max() > 1e-3  # every exciter moves something
    np.testing.assert_allclose(Hc, fd, rtol=1e-6, atol=1e-9 * np.abs(fd).max())
    # and the controlled step is affine: a large change is predicted exactly too
    big = np.array([0.9, 0.0, 0.7])
    v_pred = J @ velocities(a_prev) + Hc @ (big - a_prev)
    np.testing.assert_allclose(J @ velocities(big), v_pred, rtol=1e-8, atol=1e-10)


def test_probe_round_trip_and_bad_input(wp, tmp_path):
    model, solver, body = _block()
    ctl = TrackingController(solver, [BodyPointTarget(body, (0, 0, 0), _accel_target(0.5))], w_a=0.0)
    _run(ctl, model, 4)
    p = ctl.write_probe(tmp_path / "ex.txt")
    from warpskin.io.artisynth_airway import read_numeric_probe

    pr = read_numeric_probe(p)
    np.testing.assert_allclose(pr.times, [0.0] + ctl.times)
    np.testing.assert_allclose(pr.values[1:], np.asarray(ctl.history))
    csv = open(ctl.write_csv(tmp_path / "ex.csv")).read().splitlines()
    assert csv[0] == "time,m" and len(csv) == 6
    # target probes: wrong column count, non-increasing times, non-numbers → file and line
    good = "0 1 1\nLinear 6 explicit\n0 1 2 3 4 5 6\n0.5 1 2 3 4 5 7\n"
    (tmp_path / "t.txt").write_text(good)
    tr = read_target_probe(tmp_path / "t.txt", 2)
    np.testing.assert_allclose(tr[1].at(0.25), [4e-3, 5e-3, 6.5e-3])
    with pytest.raises(InputError, match=r"t.txt:2: 6 values per knot; expected 3 × 3"):
        read_target_probe(tmp_path / "t.txt", 3)
    for text, where in (("0 1 1\nLinear 6 explicit\n0 1 2 3 4 5 6\n0 1 2 3 4 5 7\n", r"b.txt:4: knot times"),
                        ("0 1 1\nLinear 6 explicit\n0 1 2 3 4 5 6\n0.5 1 2 x 4 5 7\n", r"b.txt:4: non-numeric"),
                        ("0 1 1\nLinear 6 explicit\n0 1 2 3 4 5 6\n0.5 1 2 4 5 7\n", r"b.txt:4: 6 numbers"),
                        ("0 1 1\nLinear 5 explicit\n0 1 2 3 4 5\n", r"b.txt:2: 5 values per knot"),
                        ("0 1 1\nLinear 6 explicit\n0 1 2 3 4 5 6\n0.5 1 2 nan 4 5 7\n", r"b.txt:4: non-finite")):
        (tmp_path / "b.txt").write_text(text)
        with pytest.raises(InputError, match=where):
            read_target_probe(tmp_path / "b.txt")
    traj = _accel_target(0.5)
    bad = [
        (lambda: TrackingController(solver, [NodeTarget(3, traj)]), "unknown node 3"),
        (lambda: TrackingController(solver, [BodyPointTarget(2, (0, 0, 0), traj)]), "unknown body 2"),
        (lambda: TrackingController(solver, [SkinVertexTarget("airway", 0, traj)]), "no skin named 'airway'"),
        (lambda: TrackingController(solver, [BodyPointTarget(0, (0, 0, 0), traj, weight=-1)]), "weight must be"),
        (lambda: TrackingController(solver, [BodyPointTarget(0, (0, 0, 0), traj)], w_a=-0.1), "w_a must be >= 0"),
        (lambda: TrackingController(solver, [BodyPointTarget(0, (0, 0, 0), traj)], w_d=-1), "w_d must be >= 0"),
        (lambda: TrackingController(solver, [BodyPointTarget(0, (0, 0, 0), traj)], exciters=["GGP"]),
         "no exciter named 'GGP'"),
        (lambda: TrackingController(solver, [BodyPointTarget(0, (0, 0, 0), traj)], exciter_weights=[1, 2]),
         "2 exciter weights for 1 exciters"),
        (lambda: TrackingController(solver, [BodyPointTarget(0, (0, 0, 0), traj)], exciter_weights=[-1]),
         "exciter weights must be"),
        (lambda: TrackingController(ImplicitEulerSolver(model, newton_iterations=2),
                                    [BodyPointTarget(0, (0, 0, 0), traj)]), "newton_iterations=1"),
    ]
    for make, msg in bad:
        with pytest.raises(InputError, match=msg):
            make()


def _block_two_muscles():
    """The free 2 kg block between two constant-force muscles (F_max = 10 N each) pulling along +x and
    −x: any velocity change up to ±F_max h / M per step is reachable."""
    b = ModelBuilder(gravity=(0, 0, 0))
    body = b.add_body(mass=M, inertia=np.eye(3) * 0.1, position=(0, 0, 0))
    for side in (1.0, -1.0):
        b.add_muscle(b.point("world", local=(10.0 * side, 0, 0)), b.point("body", body, (0, 0, 0)), max_force=FMAX,
                     law="constant")
    b.add_exciter("right", muscles=[0])
    b.add_exciter("left", muscles=[1])
    model = b.finalize("cpu", scalar="float64")
    return model, ImplicitEulerSolver(model), body


@pytest.mark.parametrize("form", ["t0", "t1"])
def test_chase_velocity_on_a_moving_target(wp, form):
    # target x = e0 + V t; the block starts at rest at x = 0. Feed-forward and feedback ("t0"):
    # v* = V + (x_target(t0) − x)/T, so after each step the error is (1 − h/T) times the one before, for a
    # target at any constant velocity. ArtiSynth's form ("t1"): v* = (x_target(t1) − x)/T, the error
    # obeys e' = (1 − h/T)(e + V h) and settles at the lag V (T − h). (The earlier scene default added
    # the feed-forward to the "t1" error: the block then led the target by V h.)
    V, e0, T = 0.01, 2e-4, 2 * H
    model, solver, body = _block_two_muscles()
    ts = np.linspace(0.0, 1.0, 11)
    traj = Trajectory(ts, np.stack([e0 + V * ts, 0 * ts, 0 * ts], axis=1))
    ctl = TrackingController(solver, [BodyPointTarget(body, (0, 0, 0), traj)], w_a=1e-14, chase_time=T,
                             position_error_at=form)
    a, st = _run(ctl, model, 12)
    err = np.asarray(ctl.errors)[:, 0]
    k = 1.0 - H / T
    if form == "t0":
        # the first step starts from rest at the error e0, the block needs v* = V + e0/T
        np.testing.assert_allclose(err, e0 * k ** np.arange(1, 13), rtol=1e-7, atol=1e-13)
    else:
        e, want = e0, []
        for _ in range(12):
            e = k * (e + V * H)
            want.append(e)
        np.testing.assert_allclose(err, want, rtol=1e-7, atol=1e-13)
        assert err[-1] == pytest.approx(V * (T - H), rel=1e-3)
    assert np.all(a <= 1.0) and np.all(a >= 0.0) and np.all(np.asarray(ctl.misses) < 1e-12)  # all reachable


def test_trapezoidal_step_lands_on_the_target(wp):
    # with the θ-method (θ = ½) the points move by h (v(t0) + v(t1))/2: the controller aims the end-of-step
    # velocity so that the position lands on the target (T_chase = h): error 0 after every step
    c = 0.5
    b = ModelBuilder(gravity=(0, 0, 0))
    body = b.add_body(mass=M, inertia=np.eye(3) * 0.1, position=(0, 0, 0))
    for side in (1.0, -1.0):
        b.add_muscle(b.point("world", local=(10.0 * side, 0, 0)), b.point("body", body, (0, 0, 0)), max_force=FMAX,
                     law="constant")
    b.add_exciter("right", muscles=[0])
    b.add_exciter("left", muscles=[1])
    model = b.finalize("cpu", scalar="float64")
    solver = ImplicitEulerSolver(model, integrator="trapezoidal")
    ctl = TrackingController(solver, [BodyPointTarget(body, (0, 0, 0), _accel_target(c))], w_a=1e-14)
    _, st = _run(ctl, model, 6)
    np.testing.assert_allclose(np.asarray(ctl.errors)[:, 0], 0.0, atol=1e-12)
    assert st.body_q[0, 0] == pytest.approx(0.5 * c * st.time**2, rel=1e-9)


def _beam_over_floor():
    """A hex beam (30 × 10 × 10 mm, fixed at x = 0) whose tip hangs 0.3 mm above a fixed floor (points
    on z = −0.3 mm under the tip, 1 mm apart), a muscle pulling the tip down and one pulling it up."""
    from warpskin.coupling import fem_collidable, world_collidable
    from warpskin.io.trimesh import TriMesh

    X, el = box_hex_mesh((3, 1, 1), (0.03, 0.01, 0.01))
    b = ModelBuilder(gravity=(0, 0, 0))
    fem = b.add_fem(X, el, MooneyRivlinMaterial(C10=2000.0, kappa=2e4), density=1000.0, rayleigh=(5.0, 0.01))
    b.fix_nodes(fem.nodes(np.flatnonzero(X[:, 0] < 1e-9)))
    tip = int(np.flatnonzero((X[:, 0] > 0.03 - 1e-9) & (X[:, 2] < 1e-9) & (X[:, 1] < 1e-9))[0])
    b.add_muscle(b.point("world", local=(0.03, 0.0, -0.1)), b.point("node", tip), max_force=0.01, law="constant")
    b.add_muscle(b.point("world", local=(0.03, 0.0, 0.1)), b.point("node", tip), max_force=0.01, law="constant")
    b.add_exciter("down", muscles=[0])
    b.add_exciter("up", muscles=[1])
    model = b.finalize("cpu", scalar="float64")
    floor = TriMesh(np.array([[0.021, -0.004, -3e-4], [0.034, -0.004, -3e-4], [0.034, 0.014, -3e-4],
                              [0.021, 0.014, -3e-4]]), np.array([[0, 1, 2], [0, 2, 3]]))
    pair = (world_collidable(floor, "floor", spacing=1e-3), fem_collidable(model, model.fems[0], name="beam"))
    return X, model, tip, pair


def test_contact_active_set_is_the_one_the_step_lands_on(wp):
    # the tip is asked 1 mm down into a floor 0.3 mm below it, then 2 mm up. With contacts the step is
    # piecewise affine in a; the excitations must be optimal on the piece (active set) the step lands on:
    # re-solving the bounded problem on that piece, anchored at the actual velocities, gives them back.
    # Held at the active set of a_prev (1 iteration, ArtiSynth's prefactored set) they are not.
    from warpskin.coupling import CoupledSolver

    X, model, tip, pair = _beam_over_floor()
    ts = np.array([0.0, 0.02, 0.04, 0.06])
    traj = Trajectory(ts, X[tip] + np.array([[0, 0, 0], [0, 0, -1e-3], [0, 0, -1e-3], [0, 0, 2e-3]]))
    off = {}
    for its in (1, 4):
        solver = CoupledSolver(model, contact_pairs=[pair], margin=2e-3)
        ctl = TrackingController(solver, [NodeTarget(tip, traj)], w_a=1e-6, active_set_iterations=its)
        st, con = model.state(), model.control()
        off[its] = []
        for _ in range(8):
            a_prev = ctl.excitations.copy()
            a = ctl.step(st, st, con, H)
            L = ctl.last
            np.testing.assert_allclose(L["v"], st.node_qd[tip], atol=1e-12)  # the reported velocities are the step's
            again = ctl._solve_qp(L["H"], L["v_star"] - (L["v"] - L["H"] @ a), a_prev)
            if ctl.last_active_set_iterations < its or its == 1:  # converged (or held)
                off[its].append(np.abs(again - a).max())
        assert st.node_q[tip, 2] > 1.5e-3  # it followed the target up at the end
    assert len(off[4]) >= 6 and max(off[4]) < 1e-6  # to the contact solve's tolerance
    assert max(off[1]) > 0.1  # the held set gave excitations that are not optimal for the step taken


def test_tongue_tracks_the_recorded_targets_ci_size(wp, airway_data):
    """Three steps of the ArtiSynth tongue tracking nodes 919, 873, 859 (probes/invTargetPos)."""
    from warpskin.coupling import CoupledSolver
    from warpskin.dynamics.tongue import build_tongue

    tm = build_tongue(airway_data, scalar="float64")
    model = tm.model
    trajs = read_target_probe(airway_data / "probes" / "invTargetPos", 3)
    targets = [NodeTarget(n, t) for n, t in zip((919, 873, 859), trajs)]
    # the volume drift folded into the constraint rows keeps the step affine in the excitations, so the
    # step lands exactly where H predicts; ArtiSynth's default position projection after the step moves
    # the nodes by the drift's second-order size (≈ 20 µm a step here) on top of the prediction
    ctl = TrackingController(CoupledSolver(model, stabilization="velocity"), targets)
    st, con = model.state(), model.control()
    e0 = [np.linalg.norm(model.node_rest[t.node] - t.trajectory.at(0.0)) for t in targets]
    for _ in range(3):
        a = ctl.step(st, st, con, 0.005)
        assert np.all((a >= 0) & (a <= 1))
    err = np.asarray(ctl.errors)
    np.testing.assert_allclose(np.asarray(ctl.misses), err, rtol=1e-6, atol=1e-9)  # the step did what H predicted
    assert err[0, 0] < 0.5 * e0[0]  # node 919 starts 0.79 mm off its target and is pulled onto it
    assert err.max() < 1.5e-3
    assert np.asarray(ctl.history)[:, :11].max() > 0.01


def test_tongue_track_scene_records_and_writes_excitations(wp, airway_data, tmp_path):
    from warpskin.io.artisynth_airway import read_numeric_probe
    from warpskin.io.memory import InMemoryRecorder
    from warpskin.runner import run_scene
    from warpskin.scenes.tongue_track import SCENE

    out = tmp_path / "ex.probe"
    sc = SCENE(data=str(airway_data), excitations_out=str(out))
    rec = InMemoryRecorder()
    sc.setup(rec)
    for k in (1, 2):
        sc.step(sc.dt)
        sc.time = k * sc.dt
        sc.record(rec, sc.time)
    s = sc.summary()
    assert set(s["tracking error RMS, max (mm)"]) == {"node 919", "node 873", "node 859"}
    assert s["contact"] and s["peak excitations"] and max(s["peak excitations"].values()) <= 0.2 + 1e-12  # 2 jumps
    ex = rec.values[("tongue", "excitations")]
    assert sorted(ex) == [0.005, 0.01] and ex[0.01].shape == (26,)
    np.testing.assert_allclose(ex[0.01], sc.tracker.history[-1])
    assert rec.values[("tongue", "target_error_m")][0.01].shape == (3,)
    pr = read_numeric_probe(out)
    assert pr.values.shape == (3, 26) and np.allclose(pr.values[2], sc.tracker.history[-1])
    with pytest.raises(InputError, match="unknown tongue node 5000"):
        run_scene("tongue-track", duration=0.005, params={"data": str(airway_data), "nodes": "919,873,5000"})
    with pytest.raises(InputError, match=r"invTargetPos:2: 9 values per knot; expected 3 × 2"):
        run_scene("tongue-track", duration=0.005, params={"data": str(airway_data), "nodes": "919,873"})
    with pytest.raises(InputError, match="w_a = -1 is outside >= 0"):
        run_scene("tongue-track", duration=0.005, params={"data": str(airway_data), "w_a": -1.0})


def test_docs_example_runs(wp, airway_data, tmp_path, monkeypatch):
    """The Python block of docs/tracking.md runs as written (data folder and output in tmp)."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "tracking.md").read_text(encoding="utf-8")
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    assert '"../shared/data/artisynth-airway"' in code
    code = code.replace('"../shared/data/artisynth-airway"', repr(str(airway_data)))
    monkeypatch.chdir(tmp_path)
    scope = {}
    exec(compile(code, "docs/tracking.md", "exec"), scope)
    assert len(scope["tracker"].history) == 2 and (tmp_path / "excitations.txt").is_file()


def test_tongue_track_chase_form_is_checked(wp, airway_data):
    from warpskin.runner import run_scene

    with pytest.raises(InputError, match="chase"):
        run_scene("tongue-track", duration=0.005, params={"data": str(airway_data), "chase": "pd"})


def test_tongue_track_starts_as_artisynth_does(wp, airway_data):
    """start=artisynth (the default): the jaw-attached nodes where ArtiSynth's attachments put them
    (0.74 mm off rest, the hyoid nodes ≤ 0.24 mm), every other node at rest; start=rest: all at rest."""
    from warpskin.scenes.tongue_track import SCENE

    sa, sr = SCENE(data=str(airway_data)), SCENE(data=str(airway_data), start="rest")
    rest = sr.model.node_rest
    np.testing.assert_array_equal(sr.state.node_q, rest)
    d = np.linalg.norm(sa.state.node_q - rest, axis=1)
    moved = np.flatnonzero(d > 1e-9)
    assert len(moved) == 59 + 56  # the jaw- and hyoid-attached nodes (data README § 4.4)
    assert 0.7e-3 < d.max() < 0.8e-3
    assert sa.summary()["start"] == "artisynth"
    with pytest.raises(InputError, match="start"):
        SCENE(data=str(airway_data), start="posture")
