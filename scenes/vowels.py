"""Vowel postures from the model (paper § 4.2, Fig. 6): the tongue (and, for /a/, the jaw) driven to
/i/, /u/, /a/ by inverse tracking, the skinned airway's areas every frame, and the voice.

The ArtiSynth tongue (:func:`warpskin.dynamics.tongue.build_tongue`) with its jaw-attached nodes on a
kinematic jaw body that rotates about the condyle axis (``jaw_open_deg`` per vowel), the airway skin
on the tongue, the jaw and the fixed maxilla (as the ``airway`` scene), and a
:class:`~warpskin.dynamics.tracking.TrackingController` whose targets are midsagittal tongue-surface
nodes. The targets of each vowel come from Fant's X-ray area functions (1960, the project's
:mod:`warpskin.acoustics.vowels`) mapped onto this airway by :func:`vowel_targets` (docs/vowels.md).

The run visits ``sequence`` (default ``i,u,a``): a ``glide`` from the previous posture, then a
``hold``; the synthesizer (:class:`~warpskin.acoustics.SkinVoice`) runs inside the simulation, one
frame of audio per recorded frame. At the end of each hold the scene measures F1–F3 of the area
function (transfer function) and of the sound (autocorrelation and closed-phase LPC over the second half of
the hold), and the tracking residual of the posture. ``wav=``, ``chart=`` (F1–F2 chart PNG), ``spectrogram=``
(PNG with closed-phase formant tracks) write the outputs.
"""

from __future__ import annotations

import math

import numpy as np

from warpskin.errors import InputError
from warpskin.scene import Param, Scene

from .airway import find_airway_data

#: tracked midsagittal tongue-surface nodes (data README § 4.9, front to back: blade to root); the tip
#: (926, 919, 912) lies at the lips/incisors, where Fant's areas are the lips' and not the tongue's
VOWEL_NODES = "873,869,908,859,927,928"
#: Heinz & Stevens (1965): area A = α d^β of the midsagittal distance d; β = 1.5
AREA_EXPONENT = 1.5
#: ArtiSynth JawModel: the TMJ marker is the condyle's top surface point lowered by 4 mm (VERTICAL_TMJ_OFFSET)
TMJ_OFFSET = 4.0e-3
VOWELS = ("i", "u", "a")


def condyle_axis(jaw_points) -> tuple[np.ndarray, np.ndarray]:
    """The jaw's hinge axis: the two condyle centres (2, 3) m (left y < 0, right y > 0) and its midpoint.

    As ArtiSynth's JawModel places its ``ltmj``/``rtmj`` markers: the top of each condyle lowered by
    4 mm to the condyle's centre. The top of a condyle is the highest point of its side of the
    mandible behind the sigmoid notch: posterior (+x) of the midpoint between the side's highest
    point (the coronoid process, for this mesh) and its posterior end."""
    P = np.asarray(jaw_points, dtype=np.float64)
    out = []
    for side in (P[:, 1] < 0, P[:, 1] > 0):
        q = P[side]
        x_top = q[np.argmax(q[:, 2]), 0]
        back = q[q[:, 0] > 0.5 * (x_top + q[:, 0].max())]
        top = back[np.argmax(back[:, 2])].copy()
        top[2] -= TMJ_OFFSET
        out.append(top)
    c = np.array(out)
    return c, c.mean(axis=0)


def _ray_first_hit(origin, direction, points, faces) -> float:
    """Distance (m) along ``direction`` from ``origin`` to the nearest triangle (inf if none)."""
    a, b, c = points[faces[:, 0]], points[faces[:, 1]], points[faces[:, 2]]
    e1, e2 = b - a, c - a
    p = np.cross(direction, e2)
    det = np.einsum("ij,ij->i", e1, p)
    ok = np.abs(det) > 1e-20
    inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
    s = origin - a
    u = np.einsum("ij,ij->i", s, p) * inv
    q = np.cross(s, e1)
    v = (q @ direction) * inv
    t = np.einsum("ij,ij->i", e2, q) * inv
    hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
    return float(t[hit].min()) if hit.any() else math.inf


def vowel_targets(vowel: str, node_rest, nodes, skin_points, faces, planes, rest_areas, *,
                  exponent: float = AREA_EXPONENT, max_move: float = 0.005) -> tuple[np.ndarray, list[dict]]:
    """Target positions (n, 3) m of tongue ``nodes`` for Fant's ``vowel`` on this airway.

    For each node: the cut plane nearest to it (``planes``, the area function's); the midsagittal
    gap g across the airway there (from the plane's centre along ±u, the in-plane sagittal axis, to
    the skin ``skin_points``/``faces`` at rest); Fant's area A_F at the same fraction of the tract's
    length from the lips; the new gap g' = g (A_F / A_rest)^(1/β) (Heinz & Stevens: A ∝ d^β); the
    node moves by g − g' along −u (towards the opposite wall), capped at ``max_move`` m. Returns the
    targets and one dict per node (plane, gap, areas, move, capped)."""
    from warpskin.acoustics.vowels import FANT_CM2_LIPS_FIRST

    if vowel not in FANT_CM2_LIPS_FIRST:
        raise InputError(f"vowels: unknown vowel {vowel!r} (known: {', '.join(sorted(FANT_CM2_LIPS_FIRST))})")
    A = np.asarray(FANT_CM2_LIPS_FIRST[vowel], dtype=np.float64) * 1e-4
    d = np.arange(len(A)) * 0.005
    L = d[-1]
    X = np.asarray(node_rest, dtype=np.float64)
    out, info = [], []
    for n in nodes:
        dist = np.einsum("ij,ij->i", X[n] - planes.centres, planes.normals)
        i = int(np.argmin(np.abs(dist)))
        u = planes.axis_u[i]
        g_t = _ray_first_hit(planes.centres[i], u, skin_points, faces)
        g_w = _ray_first_hit(planes.centres[i], -u, skin_points, faces)
        if not (np.isfinite(g_t) and np.isfinite(g_w)):
            raise InputError(f"vowels: plane {i} (nearest to node {n}) does not cross the airway along its "
                             "sagittal axis")
        g = g_t + g_w
        a_f = float(np.interp(planes.s[i] * L, d, A))
        g_new = g * (a_f / float(rest_areas[i])) ** (1.0 / exponent)
        move = g - g_new
        capped = abs(move) > max_move
        move = float(np.clip(move, -max_move, max_move))
        out.append(X[n] - move * u)
        info.append(dict(node=int(n), plane=i, gap_mm=1e3 * g, fant_cm2=1e4 * a_f, rest_cm2=1e4 * float(rest_areas[i]),
                         move_mm=1e3 * move, capped=bool(capped)))
    return np.array(out), info


def vowel_areas(vowel: str, planes, rest_areas=None, skin_points=None, faces=None, *,
                exponent: float = AREA_EXPONENT, max_move: float | None = None) -> tuple[np.ndarray, list[dict]]:
    """Target areas (P,) m² of Fant's ``vowel`` on ``planes`` (lips first: s = 0 at the lips, 1 at the
    hypopharynx): Fant's area at s · L_Fant from the lips (the mapping :func:`vowel_targets` uses).

    With ``max_move`` (m) the change is capped as the node targets are: the plane's midsagittal gap g at
    rest (``skin_points``/``faces``, ray casts along ±u from its centre) may change by at most ``max_move``
    under Heinz & Stevens' A ∝ d^β: g' = clip(g (A_F / A_rest)^(1/β), g − max_move, g + max_move) and the
    target is A_rest (g'/g)^β (``rest_areas`` (P,) m²). Returns the areas and one dict per plane."""
    from warpskin.acoustics.vowels import FANT_CM2_LIPS_FIRST

    if vowel not in FANT_CM2_LIPS_FIRST:
        raise InputError(f"vowels: unknown vowel {vowel!r} (known: {', '.join(sorted(FANT_CM2_LIPS_FIRST))})")
    A = np.asarray(FANT_CM2_LIPS_FIRST[vowel], dtype=np.float64) * 1e-4
    d = np.arange(len(A)) * 0.005
    fant = np.interp(np.asarray(planes.s, dtype=np.float64) * d[-1], d, A)
    if max_move is None:
        return fant, [dict(plane=i, fant_cm2=1e4 * a, capped=False) for i, a in enumerate(fant)]
    out, info = fant.copy(), []
    for i in range(len(planes)):
        u = planes.axis_u[i]
        g = _ray_first_hit(planes.centres[i], u, skin_points, faces) + _ray_first_hit(planes.centres[i], -u,
                                                                                   skin_points, faces)
        if not np.isfinite(g):
            raise InputError(f"vowels: plane {i} does not cross the airway along its sagittal axis")
        g_law = g * (fant[i] / float(rest_areas[i])) ** (1.0 / exponent)
        g_new = float(np.clip(g_law, g - max_move, g + max_move))
        out[i] = float(rest_areas[i]) * (g_new / g) ** exponent
        info.append(dict(plane=i, gap_mm=1e3 * g, fant_cm2=1e4 * fant[i], rest_cm2=1e4 * float(rest_areas[i]),
                         target_cm2=1e4 * out[i], capped=bool(abs(g_law - g) > max_move)))
    return out, info


def _parse_planes(text, n: int) -> list[int]:
    """Plane indices from '2-16' / '0,3,5-7' (each in 0..n-1, no repeats)."""
    out = []
    for part in str(text).split(","):
        part = part.strip()
        if not part:
            continue
        try:
            a, _, b = part.partition("-")
            lo, hi = int(a), int(b) if b else int(a)
        except ValueError:
            raise InputError(f"vowels: area_planes: {part!r} is not a plane number or a range a-b") from None
        if not (0 <= lo <= hi < n):
            raise InputError(f"vowels: area_planes: {part!r} is outside the planes 0..{n - 1}")
        out += list(range(lo, hi + 1))
    if not out or len(set(out)) != len(out):
        raise InputError(f"vowels: area_planes {text!r} is empty or repeats a plane")
    return out


def _parse_sequence(text):
    seq = [v.strip() for v in str(text).split(",") if v.strip()]
    if not seq:
        raise InputError("vowels: sequence is empty (e.g. sequence=i,u,a)")
    for v in seq:
        if v not in VOWELS:
            raise InputError(f"vowels: unknown vowel {v!r} in sequence (known: {', '.join(VOWELS)})")
    return seq


class Vowels(Scene):
    description = "vowels: /i/, /u/, /a/ postures by inverse tracking, areas, voice, F1-F3 and Fig. 6 (needs the data)"
    params = {
        "data": Param("", help="airway data folder (default: $WARPSKIN_AIRWAY_DATA or ../shared/data/artisynth-airway)"),
        "sequence": Param("i,u,a", help="the vowels to hold, in order (comma list of i, u, a)"),
        "hold": Param(0.25, unit="s", help="how long each posture is held"),
        "glide": Param(0.1, unit="s", help="how long the targets take to move to the next posture"),
        "targets": Param("nodes", help="what the controller tracks: 'nodes' (six tongue nodes moved by vowel_targets) "
                                       "or 'area' (the 20 planes' areas, Fant's mapped by arc length: vowel_areas)"),
        "area_scale": Param("log", help="area targets: 'log' (track ln A: relative errors) or 'linear' (A in m²)"),
        "area_planes": Param("1-19", help="area targets: the planes tracked (lips = 0 … 19; comma list or ranges a-b)"),
        "area_cap": Param("gap", help="area targets: 'gap' (each plane's midsagittal gap changes by at most max_move "
                                      "under Heinz-Stevens' law, as the node targets) or 'none' (Fant's areas as they are)"),
        "nodes": Param(VOWEL_NODES, help="tracked midsagittal tongue-surface nodes (comma list)"),
        "jaw_open_deg": Param(6.0, unit="deg", help="jaw opening about the condyle axis for the jaw vowels"),
        "jaw_vowels": Param("a", help="the vowels with the jaw opened (comma list)"),
        "exponent": Param(AREA_EXPONENT, help="area-gap law A ∝ d^exponent mapping Fant's areas onto the airway (Heinz & Stevens: 1.5)"),
        "max_move": Param(0.005, unit="m", help="largest target displacement of a node from rest"),
        "w_a": Param(0.01, help="L2 regularisation of the excitations (dimensionless: H normalised)"),
        "max_jump": Param(0.1, help="largest excitation change per step (0: none)"),
        "chase_time": Param(0.01, unit="s", help="chase control time constant (ArtiSynth's default)"),
        "gravity": Param(True, help="gravity on the tongue (-z, 9.81 m/s^2)"),
        "contact": Param(False, help="tongue-maxilla contact solved with the step (as the tongue-track scene)"),
        "contact_margin": Param(4.0e-3, unit="m", help="contact detection distance"),
        "contact_spacing": Param(2.0e-3, unit="m", help="largest spacing of the maxilla's contact points"),
        "f0": Param(110.0, unit="Hz", help="voice fundamental frequency"),
        "wav": Param("", help="write the synthesised voice to this .wav file (empty: none)"),
        "chart": Param("", help="write the F1-F2 chart of the held vowels to this PNG (empty: none)"),
        "spectrogram": Param("", help="write the spectrogram with closed-phase formant tracks to this PNG (empty: none)"),
    }
    duration = 1.05  # 3 × (glide + hold)
    dt = 0.005       # ArtiSynth's BadinJawHyoid step
    fps = 100.0

    def __init__(self, device="cpu", **params):
        super().__init__(device, **params)
        p = self.p
        self.sequence = _parse_sequence(p["sequence"])
        for key in ("hold", "glide"):
            if not (math.isfinite(p[key]) and p[key] > 0):
                raise InputError(f"vowels: {key} must be > 0 s (got {p[key]})")
        if not (math.isfinite(p["jaw_open_deg"]) and 0 <= p["jaw_open_deg"] <= 25):
            raise InputError(f"vowels: jaw_open_deg must be within [0, 25] degrees (got {p['jaw_open_deg']})")
        if not (math.isfinite(p["exponent"]) and p["exponent"] > 0):
            raise InputError(f"vowels: exponent must be > 0 (got {p['exponent']})")
        if p["targets"] not in ("nodes", "area"):
            raise InputError(f"vowels: targets must be 'nodes' or 'area' (got {p['targets']!r})")
        if p["area_scale"] not in ("log", "linear"):
            raise InputError(f"vowels: area_scale must be 'log' or 'linear' (got {p['area_scale']!r})")
        if p["area_cap"] not in ("gap", "none"):
            raise InputError(f"vowels: area_cap must be 'gap' or 'none' (got {p['area_cap']!r})")
        if not (math.isfinite(p["max_move"]) and p["max_move"] > 0):
            raise InputError(f"vowels: max_move must be a positive length in m (got {p['max_move']})")
        for key in ("wav", "chart", "spectrogram"):
            if p[key]:
                from warpskin.io.atomic import check_writable

                check_writable(p[key])
        data = find_airway_data(p["data"])
        self._build(data)

    # ------------------------------------------------------------------ set-up
    def _build(self, data):
        from warpskin.acoustics import SkinVoice, TwoMassParams
        from warpskin.acoustics.synth import q_for_f0
        from warpskin.coupling import CoupledSolver, ModelSkin
        from warpskin.dynamics.model import BODY_KINEMATIC
        from warpskin.dynamics.targets import NodeTarget, Trajectory
        from warpskin.dynamics.tongue import TONGUE_INTEGRATOR, build_tongue
        from warpskin.dynamics.tracking import TrackingController
        from warpskin.io.artisynth import airway_centreline, load_rigid_meshes
        from warpskin.io.trimesh import read_obj

        from .tongue_track import parse_nodes

        p = self.p
        rigid = load_rigid_meshes(data, ["jaw", "maxilla"])
        self.rigid = rigid
        self.condyles, self.hinge = condyle_axis(rigid["jaw"].mesh.points)
        seq, hold, glide = self.sequence, float(p["hold"]), float(p["glide"])
        self.period = glide + hold
        jaw_vowels = set(_parse_sequence(p["jaw_vowels"])) if p["jaw_vowels"] else set()
        # knots: rest at t = 0, then per vowel k the posture from k·T + glide to (k + 1)·T
        times = [0.0]
        for k in range(len(seq)):
            times += [k * self.period + glide, (k + 1) * self.period]
        self.knot_times = np.array(times)
        angles = [0.0] + sum([[math.radians(p["jaw_open_deg"]) if v in jaw_vowels else 0.0] * 2 for v in seq], [])
        self.jaw_angles = np.array(angles)
        hinge = self.hinge

        def jaw_pose(t):  # opening: the chin (anterior, −x) goes down: rotation by −θ about +y
            th = float(np.interp(t, self.knot_times, self.jaw_angles))
            return hinge, np.array([0.0, -math.sin(0.5 * th), 0.0, math.cos(0.5 * th)])

        self.jaw_pose = jaw_pose
        g = (0.0, 0.0, -9.81) if p["gravity"] else (0.0, 0.0, 0.0)
        jaw = dict(kind=BODY_KINEMATIC, path=jaw_pose, position=hinge, name="jaw")
        tm = build_tongue(data, scalar="float64", gravity=g, jaw_body=jaw)
        self.model, self.tongue = tm.model, tm.tongue
        skin_mesh = read_obj(data / "airway" / "badinairwaylips_morphed_n.obj", name="airway")
        identity = np.array([0, 0, 0, 0, 0, 0, 1.0])
        self.skin = ModelSkin(self.model, skin_mesh, bodies=[0], body_meshes=[rigid["jaw"].mesh],
                              fems=[self.model.fems[0]], static_frames=[(identity, rigid["maxilla"].mesh)],
                              max_influences=4, name="airway")
        # ArtiSynth's integrator for this tongue (trapezoidal) and a fresh KKT factorisation every step: the
        # controller's 18 response solves a step are then direct (with kkt_reuse each is a GMRES solve, and the
        # controller took 3.4 s a step against 0.47 s for the step itself)
        pairs = []
        if p["contact"]:  # the maxilla is fixed in the world; the tongue's closed FEM surface meets it
            from warpskin.coupling import fem_collidable, world_collidable

            for key in ("contact_margin", "contact_spacing"):
                if not (math.isfinite(p[key]) and p[key] > 0):
                    raise InputError(f"vowels: {key} must be a positive length in m (got {p[key]})")
            mx = world_collidable(rigid["maxilla"].mesh, "maxilla", spacing=float(p["contact_spacing"]))
            pairs = [(mx, fem_collidable(self.model, self.model.fems[0], name="tongue"))]
        self.solver = CoupledSolver(self.model, skins=[self.skin], integrator=TONGUE_INTEGRATOR, contact_pairs=pairs,
                                    margin=float(p["contact_margin"]))
        self.state = self.model.state()
        self.solver.update_skin_points(self.state)
        self.control = self.model.control()
        # follow: each plane keeps the lumen it found at rest as the skin moves (the lip plane's region
        # otherwise jumps to the face patch's chord-closed open boundary during /u/: a click); smooth: dA/dt
        # continuous across frames (linear frames reverse it in one sample where the blade moves fast: a click)
        self.voice = SkinVoice(skin_mesh.faces, len(skin_mesh.points), airway_centreline(), lips_first=True,
                               area_options=dict(follow=True), interpolation="smooth")
        rest_lips_first = self.voice.tracker.update(skin_mesh.points).areas
        self.rest_areas = rest_lips_first
        a0 = self.voice.areas(self.state.skin_points["airway"])
        self.voice.synth.set_glottis(TwoMassParams(q=q_for_f0(p["f0"], a0, self.voice.tracker.planes.length)))
        # the vowels' targets and the trajectories through them
        self.nodes = parse_nodes(p["nodes"], self.model.node_count)
        X = self.model.node_rest
        self.posture_targets, self.posture_info = {}, {}
        for v in (set(seq) if p["targets"] == "nodes" else ()):
            tgt, info = vowel_targets(v, X, self.nodes, skin_mesh.points, skin_mesh.faces, self.voice.tracker.planes,
                                      rest_lips_first, exponent=p["exponent"], max_move=p["max_move"])
            self.posture_targets[v], self.posture_info[v] = tgt, info
        self.area_mode = p["targets"] == "area"
        targets = []
        if self.area_mode:
            from warpskin.dynamics.area_targets import SkinSections, area_targets

            planes = self.voice.tracker.planes
            cap = p["max_move"] if p["area_cap"] == "gap" else None
            self.area_goal, self.area_info = {}, {}
            for v in set(seq):
                self.area_goal[v], self.area_info[v] = vowel_areas(
                    v, planes, rest_lips_first, skin_mesh.points, skin_mesh.faces, exponent=p["exponent"], max_move=cap)
            knots = np.array([rest_lips_first] + sum([[self.area_goal[v]] * 2 for v in seq], []))
            self.sections = SkinSections(self.skin, airway_centreline(), len(planes), follow=True)
            self.area_planes = _parse_planes(p["area_planes"], len(planes))
            targets = area_targets(self.sections, self.knot_times, knots[:, self.area_planes], planes=self.area_planes,
                                   log=p["area_scale"] == "log")
        else:
            for j, n in enumerate(self.nodes):
                pos = [X[n]] + sum([[self.posture_targets[v][j]] * 2 for v in seq], [])
                targets.append(NodeTarget(n, Trajectory(self.knot_times, np.array(pos)), name=f"node {n}"))
        self.tracker = TrackingController(self.solver, targets, w_a=p["w_a"], max_jump=p["max_jump"] or None,
                                          chase_time=p["chase_time"] or None)
        self.audio, self.flow, self.frame_times, self.frame_areas = [], [], [], []
        self._last_t = None
        self.results = {}

    def setup(self, recorder):
        from warpskin.skinning.distance_weights import fem_surface

        st = self.state
        recorder.add_mesh("airway", st.skin_points["airway"], self.skin.mesh.faces, color=(0.9, 0.6, 0.6))
        recorder.add_mesh("tongue", st.node_q, fem_surface(self.tongue.hexes), color=(0.8, 0.3, 0.3))
        jm = self.rigid["jaw"].mesh
        recorder.add_mesh("jaw", jm.points, jm.faces, color=(0.95, 0.95, 0.85))
        mm = self.rigid["maxilla"].mesh
        recorder.add_mesh("maxilla", mm.points, mm.faces, color=(0.95, 0.95, 0.85))
        recorder.add_points("targets", radius=1.0e-3, color=(0.2, 0.8, 0.9))

    # ------------------------------------------------------------------ stepping
    def step(self, dt):
        self.tracker.step(self.state, self.state, self.control, dt)

    def _jaw_points(self):
        from warpskin.dynamics.rigid import quat_to_matrix

        q = self.state.body_q[0]
        R = quat_to_matrix(q[3:])
        return (self.rigid["jaw"].mesh.points - self.hinge) @ R.T + q[:3]

    def record(self, recorder, time):
        st = self.state
        pts = st.skin_points["airway"]
        recorder.set_mesh_points("airway", pts, time)
        recorder.set_mesh_points("tongue", st.node_q, time)
        recorder.set_mesh_points("jaw", self._jaw_points(), time)
        if not self.area_mode:
            recorder.set_points("targets", np.array([t.trajectory.at(time) for t in self.tracker.targets]), time)
        if self._last_t is None:
            self.voice.areas(pts)
        elif time > self._last_t:
            self.audio.append(self.voice.step(pts, max(time - self._last_t, 1.0 / self.voice.fs)))
            self.flow.append(self.voice.last.glottal_flow[0])
        self._last_t = time
        areas = np.asarray(self.voice.area_function.areas, np.float64)  # lips → hypopharynx
        self.frame_times.append(time)
        self.frame_areas.append(areas)
        recorder.set_value("airway", "areas_m2", areas, time)
        self.tracker.record(recorder, time, "tongue")
        k = int(round(time / self.period)) - 1
        if 0 <= k < len(self.sequence) and abs(time - (k + 1) * self.period) < 0.5 / self.fps:
            self._measure(k)

    def _measure(self, k):
        """The posture at the end of hold k: tracking residual, areas, F1–F3 (TF, autocorrelation LPC and
        closed-phase LPC of the sound over the second half of the hold)."""
        from warpskin.acoustics import closed_phase_formants, lpc_formants, tract_formants

        v = self.sequence[k]
        err = np.asarray(self.tracker.errors[-1]) if self.tracker.errors else np.zeros(len(self.tracker.targets))
        if not np.all(np.isfinite(err)):
            raise InputError(f"vowels: /{v}/: non-finite tracking residual")
        areas = self.frame_areas[-1]
        extra = {}
        if self.area_mode:  # per plane: the area reached over the target's (lips first)
            ratio = areas / self.area_goal[v]
            tracked = self.area_planes
            extra = dict(area_ratio=[round(float(r), 3) for r in ratio],
                         log_error=[round(float(np.mean(np.abs(np.log(self.rest_areas[tracked] / self.area_goal[v][tracked])))), 3),
                                    round(float(np.mean(np.abs(np.log(ratio[tracked])))), 3)],
                         target_areas_mm2=[round(1e6 * float(a), 1) for a in self.area_goal[v]],
                         unreached_planes=[int(i) for i in np.flatnonzero(np.abs(np.log(ratio)) > math.log(1.25))],
                         nodes_moved_mm=dict(zip(map(str, self.nodes), [round(1e3 * float(d), 2) for d in np.linalg.norm(
                             self.state.node_q[self.nodes] - self.model.node_rest[self.nodes], axis=1)])))
        length = self.voice.tracker.planes.length
        tf = [f.frequency for f in tract_formants(np.maximum(areas[::-1], self.voice.min_area), length)][:3]
        fs = self.voice.fs
        sig = np.concatenate(self.audio) if self.audio else np.zeros(0)
        t1 = (k + 1) * self.period
        t0 = t1 - 0.5 * float(self.p["hold"])
        lpc, cp = [math.nan] * 3, [math.nan] * 3
        if len(sig) >= int(t1 * fs) - 1 and (t1 - t0) >= 0.03:
            lpc = [float(x) for x in lpc_formants(sig, fs, start=t0, stop=t1, n_formants=3)]
            try:
                cp = [float(x) for x in closed_phase_formants(sig, np.concatenate(self.flow), fs, delay=length / 350.0,
                                                              start=t0, stop=t1, n_formants=3)[0]]
            except InputError:  # the glottis did not close long enough: no closed-phase estimate
                pass
        self.results[f"{k}:{v}"] = dict(
            vowel=v, time=t1, residual_mm=[round(1e3 * float(e), 3) for e in err] if not self.area_mode else None,
            unreachable=[self.nodes[j] for j in np.flatnonzero(err > 1e-3)] if not self.area_mode else [], **extra,
            at_bound=list(self.tracker.last.get("at_upper", [])),
            excitations={n: round(float(a), 3) for n, a in zip(self.tracker.exciter_names, self.tracker.excitations)
                         if a > 1e-3},
            areas_mm2=[round(1e6 * float(a), 1) for a in areas], tf=[round(f, 1) for f in tf],
            lpc=[round(f, 1) if math.isfinite(f) else None for f in lpc],
            cp=[round(f, 1) if math.isfinite(f) else None for f in cp], jaw_deg=round(
                math.degrees(float(np.interp(t1, self.knot_times, self.jaw_angles))), 2))

    def jaw_node_error(self) -> float:
        """Largest distance (m) of the jaw-attached tongue nodes from where the rigid jaw carries them."""
        from warpskin.dynamics.rigid import quat_to_matrix

        q = self.state.body_q[0]
        R = quat_to_matrix(q[3:])
        n = np.asarray(self.tongue.jaw_nodes, dtype=np.int64)
        want = (self.model.node_rest[n] - self.hinge) @ R.T + q[:3]
        return float(np.linalg.norm(self.state.node_q[n] - want, axis=1).max())

    # ------------------------------------------------------------------ outputs
    def formants(self) -> dict:
        """{vowel: {"tf": [F1, F2, F3], "lpc": [...], "cp": [...], "inside": {key: bool}}} of the last visit of
        each vowel (tf: transfer function of the area function; lpc: autocorrelation LPC of the sound; cp:
        closed-phase LPC of the sound)."""
        from warpskin.acoustics.vowels import MALE_F1_F2_BANDS

        out = {}
        for r in self.results.values():
            (a1, b1), (a2, b2) = MALE_F1_F2_BANDS[r["vowel"]]
            inside = {}
            for key in ("tf", "lpc", "cp"):
                f = r[key]
                inside[key] = bool(f[0] is not None and f[1] is not None and a1 <= f[0] <= b1 and a2 <= f[1] <= b2)
            out[r["vowel"]] = dict(tf=r["tf"], lpc=r["lpc"], cp=r["cp"], inside=inside)
        return out

    def summary(self):
        out = {}
        for key, r in self.results.items():
            out[f"/{r['vowel']}/ F1-F3 transfer function (Hz)"] = r["tf"]
            out[f"/{r['vowel']}/ F1-F3 autocorrelation LPC of the sound (Hz)"] = r["lpc"]
            out[f"/{r['vowel']}/ F1-F3 closed-phase LPC of the sound (Hz)"] = r["cp"]
            if self.area_mode:
                out[f"/{r['vowel']}/ area reached / target per plane (lips → hypopharynx)"] = r["area_ratio"]
                out[f"/{r['vowel']}/ target areas (mm², Fant by arc length)"] = r["target_areas_mm2"]
                out[f"/{r['vowel']}/ mean |ln(A / A*)| over the tracked planes: rest, end of hold"] = r["log_error"]
                if r["unreached_planes"]:
                    out[f"/{r['vowel']}/ planes more than 25 % off their target area"] = r["unreached_planes"]
                out[f"/{r['vowel']}/ tracked-node displacement from rest (mm, for comparison)"] = r["nodes_moved_mm"]
            else:
                out[f"/{r['vowel']}/ tracking residual per node (mm)"] = dict(zip(map(str, self.nodes), r["residual_mm"]))
            if r["unreachable"]:
                miss = dict(zip(self.nodes, r["residual_mm"]))
                out[f"/{r['vowel']}/ not reached"] = (
                    f"{len(r['unreachable'])} of {len(self.nodes)} targets are more than 1 mm away at the end of "
                    "the hold: "
                    + ", ".join(f"node {n} {miss[n]:.2f} mm" for n in r["unreachable"]))
            out[f"/{r['vowel']}/ excitations at the end of the hold"] = r["excitations"]
            if r["at_bound"]:
                out[f"/{r['vowel']}/ exciters at their upper bound (1 or the jump limit)"] = r["at_bound"]
            out[f"/{r['vowel']}/ jaw opening (deg)"] = r["jaw_deg"]
            out[f"/{r['vowel']}/ areas (mm², lips → hypopharynx)"] = r["areas_mm2"]
        for v, info in self.posture_info.items():
            capped = [i["node"] for i in info if i["capped"]]
            if capped:
                out[f"/{v}/ target moves capped at max_move"] = capped
        for v, info in getattr(self, "area_info", {}).items():
            capped = [i["plane"] for i in info if i["capped"]]
            if capped:
                out[f"/{v}/ target areas capped (gap change at max_move)"] = capped
        from warpskin.acoustics import tract_formants

        out["rest tract F1-F3 transfer function (Hz)"] = [
            round(f.frequency, 1) for f in tract_formants(self.rest_areas[::-1], self.voice.tracker.planes.length)][:3]
        out["tongue-maxilla contact"] = bool(self.p["contact"])
        out["tongue"] = (f"{self.solver.integrator} integrator, hard incompressibility on "
                         f"{int(sum(np.count_nonzero(c) for c in (self.model.element_incomp or [])))} elements")
        key = "jaw-attached nodes: largest distance from the rigid jaw motion (mm)"
        out[key] = round(1e3 * self.jaw_node_error(), 6)
        inside = {v: f["inside"] for v, f in self.formants().items()}
        if inside:
            out["inside the adult-male F1-F2 ranges (tf, lpc, cp)"] = {v: [i["tf"], i["lpc"], i["cp"]]
                                                                      for v, i in inside.items()}
        sig = np.concatenate(self.audio) if self.audio else np.zeros(0)
        if sig.size and not np.all(np.isfinite(sig)):
            raise InputError("vowels: the synthesized sound has non-finite samples; no WAV written")
        if self.p["wav"] and sig.size:
            from warpskin.acoustics import write_wav

            write_wav(self.p["wav"], sig, int(self.voice.fs))
            out["wav"] = f"{self.p['wav']} ({len(sig) / self.voice.fs:.2f} s)"
        if self.p["chart"] and self.results:
            from warpskin.acoustics.plots import plot_f1_f2

            pts = {"rest tract (TF)": out["rest tract F1-F3 transfer function (Hz)"][:2]}
            pts.update({f"/{v}/ model (TF)": f["tf"][:2] for v, f in self.formants().items()})
            pts.update({f"/{v}/ model (closed-phase LPC)": f["cp"][:2] for v, f in self.formants().items()
                        if None not in f["cp"][:2]})
            plot_f1_f2(self.p["chart"], pts, title="Simulated vowels (warpskin) vs adult-male ranges")
            out["chart"] = self.p["chart"]
        if self.p["spectrogram"] and sig.size > int(0.03 * self.voice.fs):
            from warpskin.acoustics import closed_phase_tracks
            from warpskin.acoustics.plots import plot_spectrogram

            # closed-phase tracks: the tract's formants, free of the harmonic bias of autocorrelation LPC
            tr = closed_phase_tracks(sig, np.concatenate(self.flow), self.voice.fs, n_formants=3,
                                     delay=self.voice.tracker.planes.length / 350.0)
            plot_spectrogram(self.p["spectrogram"], sig, self.voice.fs, tracks=tr,
                             title=f"/{'–'.join(self.sequence)}/ from the dynamic simulation")
            out["spectrogram"] = self.p["spectrogram"]
        tc = self.tracker.timings["controller"][1:]
        if tc:
            ts = self.tracker.timings["step"][1:]
            out["controller / step time per step (ms, median)"] = [round(1e3 * float(np.median(tc)), 1),
                                                                   round(1e3 * float(np.median(ts)), 1)]
        return out


SCENE = Vowels
