"""The tongue against ArtiSynth's own recorded runs and its own start-up code (skips without the airway data).

* ``TongueInvDemo`` (artisynth_models tongue3d/data/invtongue/tip_lateral/protrude, BSD-2, see
  shared/data/artisynth-airway/LICENSE-artisynth_models.txt): the excitations its TrackingController
  computed and the positions its tongue *reached* under them (docs/experiments/tongue_invtongue_replay.py;
  HexTongueDemo in the tongue.node geometry, gravity 0, ConstrainedBackwardEuler at 10 ms). The first 0.2 s
  are embedded below: 11 exciters every 10 ms (6 significant digits) and 5 of the 22 recorded nodes.
* ``HexTongueDemo.setVolumeDepMaxForce`` and the exciters, transliterated from the Java in float64.
* ``BadinJawHyoidTongue``'s start-up: the attachments made in the tongue.node geometry put the jaw and
  hyoid nodes back where they were attached when the run initialises (``TongueModel.artisynth_state``).
"""

import numpy as np
import pytest

from warpskin.dynamics.solver import ImplicitEulerSolver
from warpskin.dynamics.tongue import build_tongue

#: protrude/excitations.txt, t = 0.00 … 0.20 s: GGP GGM GGA STY GH MH HG VERT TRANS IL SL
PROTRUDE_EXC = np.array([
    [0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
    [0.0, 0.013024, 0.00795043, 0.0, 0.0, 0.019022, 0.000439745, 0.00485791, 0.0108976, 0.0, 0.00078824],
    [0.0, 0.0244586, 0.0162699, 0.0, 0.0, 0.0431313, 0.0011411, 0.00746162, 0.0199922, 0.0, 0.00209051],
    [0.0, 0.0345848, 0.0248659, 0.0, 0.0, 0.0691749, 0.00193429, 0.00828539, 0.0272351, 0.0, 0.0035025],
    [0.0, 0.0440044, 0.0319744, 0.0, 0.0, 0.0966399, 0.00265563, 0.00829408, 0.0331673, 0.0, 0.00478675],
    [0.0, 0.0540782, 0.0375802, 0.0, 0.0, 0.126068, 0.00328189, 0.00876812, 0.0392008, 0.0, 0.00592241],
    [0.0, 0.066232, 0.0427814, 0.0, 0.0, 0.159282, 0.00386515, 0.00983027, 0.0465611, 0.0, 0.0070756],
    [0.0, 0.0809341, 0.0477181, 0.0, 0.0, 0.197475, 0.0044778, 0.0116879, 0.0554672, 0.0, 0.00823658],
    [0.0, 0.098096, 0.0518805, 0.0, 0.0, 0.240176, 0.00515456, 0.0147517, 0.0659383, 0.0, 0.00932975],
    [0.0, 0.117202, 0.0545309, 0.0, 0.0, 0.285111, 0.00589069, 0.019934, 0.0780052, 0.0, 0.0102027],
    [0.0, 0.137593, 0.0552215, 0.0, 0.0, 0.329316, 0.00666269, 0.0284633, 0.0918805, 0.0, 0.0107149],
    [0.0, 0.158843, 0.0540234, 0.0, 0.0, 0.37046, 0.00744852, 0.0414899, 0.107974, 0.0, 0.0108089],
    [0.0, 0.181008, 0.0513392, 0.0, 0.0, 0.407374, 0.00823495, 0.0597481, 0.126773, 0.0, 0.0105085],
    [0.0, 0.204571, 0.0475968, 0.0, 0.0, 0.43974, 0.0090144, 0.0834009, 0.148657, 0.0, 0.00986522],
    [0.0, 0.230167, 0.0431048, 0.0, 0.0, 0.467657, 0.00977969, 0.11205, 0.173768, 0.0, 0.008918],
    [0.0, 0.258307, 0.0380548, 0.0, 0.0, 0.491437, 0.010522, 0.144882, 0.202019, 0.0, 0.00769137],
    [0.0, 0.289244, 0.0325515, 0.0, 0.0, 0.511507, 0.0112314, 0.180919, 0.233204, 0.0, 0.00620938],
    [0.0, 0.322991, 0.02663, 0.0, 0.0, 0.528274, 0.0118983, 0.219258, 0.267132, 0.0, 0.00450118],
    [0.0, 0.359419, 0.0202708, 0.0, 0.0, 0.542013, 0.0125133, 0.259202, 0.303689, 0.0, 0.00259485],
    [0.0, 0.398327, 0.0134189, 0.0, 0.0, 0.552828, 0.013067, 0.300269, 0.342825, 0.0, 0.000510019],
    [0.0, 0.436823, 0.0112845, 0.0, 0.0, 0.565176, 0.0135142, 0.340421, 0.388553, 0.0, 0.0],
])
EXCITERS = ("GGP", "GGM", "GGA", "STY", "GH", "MH", "HG", "VERT", "TRANS", "IL", "SL")
#: protrude/model_target_position.txt: node → (position at 0.1 s, at 0.2 s), m
PROTRUDE_REACHED = {
    919: ((0.05561186, 1.8e-08, 0.099952376), (0.05313829, 2.8e-08, 0.100016611)),
    926: ((0.055074364, 1.3e-08, 0.094613452), (0.053135539, 2.6e-08, 0.094602241)),
    166: ((0.093537068, -0.018862695, 0.108716977), (0.091922568, -0.018511505, 0.108844426)),
    301: ((0.110468344, -0.02149881, 0.10396864), (0.110090886, -0.021129289, 0.103481711)),
    141: ((0.092604403, -0.021022952, 0.101065386), (0.091186373, -0.020365277, 0.101396193)),
}


def _protrude_replay(airway_data, lag):
    import dataclasses

    from warpskin.io import artisynth as art

    t = art.load_tongue(airway_data)
    tm = build_tongue(dataclasses.replace(t, rest_points=t.node_file_points.copy()), scalar="float64",
                      gravity=(0.0, 0.0, 0.0), stiffening_lag=lag)
    m = tm.model
    m.stiffening.reset(np.zeros(len(m.exciter_names)))
    cols = [m.exciter(n) for n in EXCITERS]
    solver = ImplicitEulerSolver(m, integrator="backward-euler")
    s, c = m.state(), m.control()
    nodes = list(PROTRUDE_REACHED)
    at = []
    for k in range(1, 21):  # the excitation recorded at t_k drove the step ending at t_k
        c.exciter_activation[cols] = PROTRUDE_EXC[k]
        solver.step(s, s, c, 0.01)
        if k in (10, 20):
            at.append(s.node_q[nodes].copy())
    ref = np.array([[PROTRUDE_REACHED[n][i] for n in nodes] for i in range(2)])
    return np.linalg.norm(np.array(at) - ref, axis=2), np.linalg.norm(ref[1] - t.node_file_points[nodes], axis=1)


def test_standalone_tongue_follows_artisynths_own_inverse_run(wp, airway_data):
    """ArtiSynth's TongueInvDemo 'protrude' run, replayed forward: its tongue moved the tip 4.4 mm forward
    in 0.2 s (GGM, MH, VERT, TRANS rising to 0.44, 0.57, 0.34, 0.39); warpskin's, under the same
    excitations, is where ArtiSynth's was to ≤ 0.03 mm at 5 nodes (measured 0.013 mm at worst over all 22
    nodes, and ≤ 0.05 mm over the whole second of all three unbraced runs). The same run stiffened with the
    step's own excitations instead of the previous step's (ArtiSynth's order) is off by > 0.1 mm."""
    err, travel = _protrude_replay(airway_data, lag=True)
    assert travel.max() > 4e-3 and travel.min() > 1e-3
    assert err.max() < 3e-5, err
    err_nolag, _ = _protrude_replay(airway_data, lag=False)
    assert err_nolag.max() > 1e-4


def test_artisynth_initial_state_puts_attached_nodes_back_where_they_were_attached(wp, airway_data):
    """ArtiSynth attaches the jaw and hyoid nodes in the tongue.node geometry (+2 mm in x), with the jaw
    frame at its mesh's centre of mass c, then moves the jaw to jawRestPose_symmetric (p, 1.6314° about y)
    and sets the rest posture; at initialise the attachments put those nodes back at R (x − c) + p (jaw)
    and x (hyoid). Reference: c computed here in float64 from the jaw OBJ (volume centroid), p and the angle
    as in BadinJawHyoid. The other nodes stay at the rest file; a step keeps the fixed ones where they are."""
    from warpskin.io.artisynth_airway import RIGID_MESH_FILES, _path, read_obj

    tm = build_tongue(airway_data, scalar="float64")
    t = tm.tongue
    jaw = read_obj(_path(airway_data, RIGID_MESH_FILES["jaw"]))
    a, b, cc = (jaw.points[jaw.faces[:, i]].astype(np.float64) for i in range(3))
    v = np.einsum("ij,ij->i", a, np.cross(b, cc)) / 6.0
    c = ((a + b + cc) / 4.0 * v[:, None]).sum(0) / v.sum()
    th = np.radians(1.6314)
    R = np.array([[np.cos(th), 0.0, np.sin(th)], [0.0, 1.0, 0.0], [-np.sin(th), 0.0, np.cos(th)]])
    p = np.array([98.6508, 0.0, 87.5041]) * 1e-3
    x = t.node_file_points + np.array([2e-3, 0.0, 0.0])
    s = tm.artisynth_state("code")
    q = s.node_q[: len(t.rest_points)]
    # to 1e-7 m: the 0.1 µm precision of the jaw-pose translation constants in warpskin.io.artisynth_airway
    assert np.abs(q[t.jaw_nodes] - ((x[t.jaw_nodes] - c) @ R.T + p)).max() < 1e-7
    assert np.abs(q[t.hyoid_nodes] - x[t.hyoid_nodes]).max() == 0.0
    others = np.setdiff1d(np.arange(len(q)), np.r_[t.jaw_nodes, t.hyoid_nodes])
    assert np.array_equal(q[others], t.rest_points[others])
    off = np.linalg.norm(q[t.jaw_nodes] - t.rest_points[t.jaw_nodes], axis=1)
    assert 0.7e-3 < off.min() and off.max() < 0.78e-3  # the uniform 0.74 mm of data README 6.1
    hy = np.linalg.norm(q[t.hyoid_nodes] - t.rest_points[t.hyoid_nodes], axis=1)
    assert 0.05e-3 < hy.mean() < 0.15e-3 and hy.max() < 0.3e-3
    # the centre the rest file fits reproduces its jaw nodes
    q2 = tm.artisynth_state("tongue").node_q
    assert np.abs(q2[t.jaw_nodes] - t.rest_points[t.jaw_nodes]).max() < 1e-7
    m = tm.model
    solver = ImplicitEulerSolver(m, integrator="trapezoidal")
    solver.step(s, s, m.control(), 0.005)
    r = m.state()
    solver.step(r, r, m.control(), 0.005)
    assert np.abs(s.node_q[t.hyoid_nodes] - x[t.hyoid_nodes]).max() == 0.0
    assert np.abs(s.node_q[t.jaw_nodes] - q[t.jaw_nodes]).max() == 0.0
    # the strained start pushes the free nodes beyond where gravity alone takes them from the rest state
    assert np.linalg.norm(s.node_q[others] - r.node_q[others], axis=1).max() > 1e-5


def test_artisynth_state_refuses_a_jaw_on_a_body():
    from warpskin.dynamics.tongue import TongueModel
    from warpskin.errors import InputError

    tm = TongueModel(None, None, np.zeros(0, np.int64), np.zeros(1, np.int64), jaw_on_body=True)
    with pytest.raises(InputError, match="attached to a body"):
        tm.artisynth_state()


def _hex_volumes_gauss(points, hexes):
    """Trilinear hex volumes by 2×2×2 Gauss quadrature (ArtiSynth's FemElement3d.computeVolumes), float64,
    VTK corner order."""
    s = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]],
                 dtype=np.float64)
    g = 1.0 / np.sqrt(3.0)
    X = points[hexes]  # (e, 8, 3)
    vol = np.zeros(len(hexes))
    for xi in (-g, g):
        for eta in (-g, g):
            for zeta in (-g, g):
                q = np.array([xi, eta, zeta])
                dN = np.empty((8, 3))
                for a in range(8):
                    f = 1.0 + s[a] * q
                    dN[a] = s[a] * np.array([f[1] * f[2], f[0] * f[2], f[0] * f[1]]) / 8.0
                J = np.einsum("eai,aj->eij", X, dN)
                vol += np.linalg.det(J)
    return vol


def test_fibre_max_forces_and_exciter_gains_are_artisynths(wp, airway_data):
    """HexTongueDemo.setMuscleProps → setVolumeDepMaxForce(scaleByFascicle = true), transliterated here in
    float64 from the Java (not from warpskin.io): F from MuscleMaxForce.txt, halved for _L/_R bundles; each
    fibre F·V, V the summed quadrature volumes (tongue.node geometry, before the rest posture) of the
    bundle's elements that hold both end nodes, else the mean over the bundle's elements holding the first
    node; then × F / Σ over fascicles of the fascicle's largest fibre. The built model's 1574 line muscles
    carry these forces to 1e-12, and the exciters drive them with ArtiSynth's gains: each bilateral exciter
    gain 1 on both bundles, SL on its one bundle, SL_L on SL fibres 0–107 and SL_R on 90–197 (the
    midline fascicles 10–11 under both)."""
    import pathlib

    tm = build_tongue(airway_data, scalar="float64")
    t, m = tm.tongue, tm.model
    vol = _hex_volumes_gauss(t.node_file_points, t.hexes)
    deps = {}
    for e, h in enumerate(t.hexes):
        for n in h:
            deps.setdefault(int(n), set()).add(e)
    table = dict(ln.split() for ln in pathlib.Path(airway_data, "tongue", "MuscleMaxForce.txt").read_text().splitlines()
                 if ln.strip())
    fmax = np.array([mu["fmax"] for mu in m.muscles])
    k = 0
    for bi, b in enumerate(t.bundles):
        F = float(table[b.name.split("_")[0]]) / (2.0 if "_" in b.name else 1.0)
        elems = [int(e) for e in b.elements]
        forces, fasc = [], []
        for j, fas in enumerate(b.fascicles):
            for n0, n1 in zip(fas[:-1], fas[1:]):
                e0, e1 = deps.get(int(n0), set()), deps.get(int(n1), set())
                both = [e for e in elems if e in e0 and e in e1]
                if both:
                    v = sum(vol[e] for e in both)
                else:
                    first = [e for e in e0 if e in elems]
                    v = sum(vol[e] for e in first) / len(first)
                forces.append(F * v)
                fasc.append(j)
        forces, fasc = np.array(forces), np.array(fasc)
        S = F / sum(forces[fasc == j].max() for j in range(len(b.fascicles)))
        ref = forces * S
        got = fmax[k:k + len(ref)]
        assert np.allclose(got, ref, rtol=1e-12, atol=0), b.name
        assert sum(got[fasc == j].max() for j in range(len(b.fascicles))) == pytest.approx(F, rel=1e-12)
        assert tm.segment_offsets[bi] == k
        k += len(ref)
    assert k == len(m.muscles) == 1574
    G = m.muscle_exciter_gains
    so = tm.segment_offsets
    names = list(m.exciter_names)
    for j, b in enumerate(t.bundles[:20:2]):
        col = G[:, names.index(b.name.split("_")[0])]
        assert np.all(col[so[2 * j]:so[2 * j + 2]] == 1.0) and col.sum() == so[2 * j + 2] - so[2 * j]
    sl = slice(so[20], so[21])
    assert np.all(G[sl, names.index("SL")] == 1.0) and G[:, names.index("SL")].sum() == 198
    for name, lo, hi in (("SL_L", 0, 108), ("SL_R", 90, 198)):
        col = G[:, names.index(name)]
        assert np.all(col[so[20] + lo:so[20] + hi] == 1.0) and col.sum() == hi - lo


def test_tracking_controller_solves_artisynths_own_problem_as_artisynth_does(wp, airway_data):
    """TongueInvDemo 'protrude' as ArtiSynth set it up (docs/experiments/tongue_invtongue_track.py): the 14
    tip nodes' targets move 10 mm forward along maspack's cubic through 0, 1, 0 at t = 0, 0.5, 1 s
    (``protrude.txt``; its 10 ms samples are ``ref_target_position.txt`` to 1e-14 m), the 8 lateral ones
    stay; the 11 bilateral exciters, normalised H, w_a = w_d = 0.01, no jump limit. Over the first 0.2 s
    ArtiSynth's controller left the 22 targets 0.659 mm RMS behind (its recorded positions); warpskin's, on
    the tongue that replays ArtiSynth's, within 0.2 mm of that (measured 0.77 mm), with the main
    excitations' histories those of ArtiSynth (correlation ≥ 0.95; measured 0.99–1.0) at 0.45–0.78 of its peaks."""
    import dataclasses

    from warpskin.airway import BlendCurve
    from warpskin.dynamics.targets import NodeTarget, Trajectory
    from warpskin.dynamics.tracking import TrackingController
    from warpskin.io import artisynth as art

    tracked = (338, 339, 340, 341, 919, 359, 926, 361, 751, 752, 753, 754, 772, 774, 166, 301, 299, 141, 579,
               554, 712, 714)
    t = art.load_tongue(airway_data)
    tm = build_tongue(dataclasses.replace(t, rest_points=t.node_file_points.copy()), scalar="float64",
                      gravity=(0.0, 0.0, 0.0))
    m = tm.model
    b = BlendCurve([0.0, 0.5, 1.0], [0.0, 1.0, 0.0], "cubic")
    times = np.round(np.arange(0, 21) * 0.01, 10)
    shift = np.array([[-0.01 * b.at(x), 0.0, 0.0] for x in times])
    targets = [NodeTarget(n, Trajectory(times, t.node_file_points[n] + (shift if i < 14 else np.zeros_like(shift))))
               for i, n in enumerate(tracked)]
    ctl = TrackingController(ImplicitEulerSolver(m, integrator="backward-euler"), targets, exciters=list(EXCITERS),
                             w_a=0.01, w_d=0.01, max_jump=None)
    s, c = m.state(), m.control()
    A, err = [], []
    for k in range(1, 21):
        A.append(ctl.step(s, s, c, 0.01).copy())
        ref = np.array([tg.trajectory.positions[k] for tg in targets])
        err.append(np.linalg.norm(s.node_q[list(tracked)] - ref, axis=1))
    rms = np.sqrt((np.array(err) ** 2).mean())
    assert abs(rms - 0.659e-3) < 0.2e-3, rms
    A = np.array(A)
    for name in ("GGM", "MH", "VERT", "TRANS"):
        j = EXCITERS.index(name)
        assert np.corrcoef(A[:, j], PROTRUDE_EXC[1:, j])[0, 1] > 0.95, name
        assert 0.3 < A[:, j].max() / PROTRUDE_EXC[:, j].max() < 1.5, name  # measured 0.45 (MH) – 0.78 (TRANS)
