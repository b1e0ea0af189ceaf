"""The ArtiSynth upper airway: the muscle-driven FEM tongue and the kinematic soft palate move the
airway skin (skinned as AirwaySkinDemo to the tongue and soft-palate FEMs and the fixed maxilla, jaw,
pharynx wall and face: :func:`warpskin.airway.build_upper_airway`); the skin's cross-sections drive
the speech synthesizer. ``palate=off`` leaves the soft palate out (AirwayXsectionDemo's masters, the
hard palate mesh instead of the pharynx wall); ``palate_curve=FILE`` blends it by an ArtiSynth probe;
``smoothing`` (m) diffuses the skin weights over the skin. Every frame the summary and the USD get
the velar port's area (:class:`warpskin.airway_port.VelarPort`) and the skin's self-crossings.

Needs the ArtiSynth airway data folder (``--set data=PATH``, or ``$WARPSKIN_AIRWAY_DATA``, or
``../shared/data/artisynth-airway`` from the working folder); it is never bundled with warpskin.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np

from warpskin.errors import InputError
from warpskin.scene import Param, Scene


def find_airway_data(path: str = "") -> Path:
    """The airway data folder from ``path``, ``$WARPSKIN_AIRWAY_DATA`` or ``../shared/data/artisynth-airway``."""
    candidates = [path] if path else [os.environ.get("WARPSKIN_AIRWAY_DATA", ""), "../shared/data/artisynth-airway"]
    for c in candidates:
        if c and (Path(c) / "tongue" / "tongue.elem").is_file():
            return Path(c)
    where = path or "$WARPSKIN_AIRWAY_DATA or ../shared/data/artisynth-airway"
    raise InputError(f"airway: the ArtiSynth airway data was not found at {where} (give --set data=FOLDER)")


def record_masters(recorder, upper, state):
    """Add the skin's masters other than the tongue to ``recorder``: the fixed frames (maxilla, jaw,
    palate or pharynx wall, face) and the soft palate's surface (time-varying: set its points with
    ``set_mesh_points("softpalate", state.node_q[upper.palate_nodes], t)``)."""
    for name, r in upper.frames.items():
        recorder.add_mesh(name, r.mesh.points, r.mesh.faces, color=(0.95, 0.95, 0.85))
    if upper.palate is not None:
        faces = upper.palate_faces - int(upper.palate_nodes[0])
        recorder.add_mesh("softpalate", state.node_q[upper.palate_nodes], faces, color=(0.85, 0.45, 0.5))


class Airway(Scene):
    description = "ArtiSynth airway: muscle-driven FEM tongue, skinned airway, area function and voice (needs the data)"
    params = {
        "data": Param("", help="airway data folder (default: $WARPSKIN_AIRWAY_DATA or ../shared/data/artisynth-airway)"),
        "exciter": Param("GGP", help="tongue muscle exciter to activate (ArtiSynth name, e.g. GGP, GGA, STY)"),
        "activation": Param(0.4, range=(0.0, 1.0), help="final excitation of the exciter (fraction of maximal force)"),
        "ramp_time": Param(0.25, unit="s", range=(1e-6, None), help="time over which the excitation ramps up from 0"),
        "wav": Param("", help="write the synthesised voice to this .wav file (empty: none)"),
        "f0": Param(110.0, unit="Hz", range=(20.0, 1000.0), help="fundamental frequency of the two-mass glottis"),
        "gravity": Param(True, help="gravity on the tongue (-z, 9.8 m/s^2, ArtiSynth's)"),
        "palate": Param("kinematic", choices=("kinematic", "off"),
                        help="the soft palate as a kinematic skin master (AirwaySkinDemo), or left out"),
        "palate_curve": Param("", help="ArtiSynth probe file of the soft palate's blend b(t) (default: 1, 0, 1 at 0, 0.5, 1 s)"),
        "smoothing": Param(0.0, unit="m", range=(0.0, None), help="diffuse the skin weights over the skin by this length (0: ArtiSynth's weights)"),
        "start": Param("artisynth", choices=("artisynth", "rest"),
                       help="the tongue at t = 0: ArtiSynth's (jaw and hyoid nodes where its attachments put them) or all at rest"),
    }
    duration = 0.5
    dt = 0.01
    fps = 50.0

    def __init__(self, device="cpu", **params):
        super().__init__(device, **params)
        from warpskin.acoustics import SkinVoice, TwoMassParams
        from warpskin.acoustics.synth import q_for_f0
        from warpskin.airway import PALATE_MODES, build_upper_airway
        from warpskin.coupling import CoupledSolver
        from warpskin.dynamics.tongue import TONGUE_GRAVITY, TONGUE_INTEGRATOR
        from warpskin.io.artisynth import airway_centreline

        if not 0.0 <= self.p["activation"] <= 1.0:
            raise InputError(f"airway: activation must be in [0, 1], got {self.p['activation']}")
        if self.p["ramp_time"] <= 0:
            raise InputError(f"airway: ramp_time must be > 0 s, got {self.p['ramp_time']}")
        if self.p["palate"] not in PALATE_MODES:
            raise InputError(f"airway: palate must be one of {', '.join(PALATE_MODES)} (got {self.p['palate']!r})")
        if self.p["wav"]:
            from warpskin.io.atomic import check_writable

            check_writable(self.p["wav"])  # fail before the run, not after it
        data = find_airway_data(self.p["data"])
        g = TONGUE_GRAVITY if self.p["gravity"] else (0.0, 0.0, 0.0)
        self.upper = ua = build_upper_airway(data, palate=self.p["palate"], palate_curve=self.p["palate_curve"] or None,
                                             smoothing=float(self.p["smoothing"]), gravity=g)
        self.model, self.tongue = ua.model, ua.tongue.tongue
        self.ex = self.model.exciter(self.p["exciter"])
        self.skin = ua.skins["airway"]
        skin_mesh = ua.skin_mesh
        # ArtiSynth's Trapezoidal step for the (incompressible) tongue; refactor_every then reuses the KKT
        # factorisation exactly (or refactorises with PARDISO, cheaper), see ImplicitEulerSolver
        self.solver = CoupledSolver(self.model, skins=[self.skin], prescribed=ua.prescribed, refactor_every=10,
                                    integrator=TONGUE_INTEGRATOR)
        self.state = ua.state(start=self.p["start"])
        self.control = self.model.control()
        self.rigid = ua.frames
        self.voice = SkinVoice(skin_mesh.faces, len(skin_mesh.points), airway_centreline(), lips_first=True)
        a0 = self.voice.areas(self.state.skin_points["airway"])
        self.voice.synth.set_glottis(TwoMassParams(q=q_for_f0(self.p["f0"], a0, self.voice.tracker.planes.length)))
        self.audio = []
        self.areas = []
        self.surface = ua.tongue_faces
        self._last_t = None
        from warpskin.airway_port import VelarPort

        self.port = VelarPort(skin_mesh.faces, len(skin_mesh.points))
        self.frame_goals = []  # (t s, velar port area m², self-crossings whole, under the palate) per frame

    def setup(self, recorder):
        st = self.state
        recorder.add_mesh("airway", st.skin_points["airway"], self.skin.mesh.faces, color=(0.9, 0.6, 0.6))
        recorder.add_mesh("tongue", st.node_q, self.surface, color=(0.8, 0.3, 0.3))
        record_masters(recorder, self.upper, st)

    def step(self, dt):
        a = self.p["activation"] * min(1.0, (self.time + dt) / self.p["ramp_time"])
        self.control.exciter_activation[:] = 0.0
        self.control.exciter_activation[self.ex] = a
        self.solver.step(self.state, self.state, self.control, dt)

    def record(self, recorder, time):
        st = self.state
        pts = st.skin_points["airway"]
        recorder.set_mesh_points("airway", pts, time)
        recorder.set_mesh_points("tongue", st.node_q, time)
        if self.upper.palate is not None:
            recorder.set_mesh_points("softpalate", st.node_q[self.upper.palate_nodes], time)
        if self._last_t is None:  # frame 0: the shape only; sound starts with the motion
            self.voice.areas(pts)
        elif time > self._last_t:
            self.audio.append(self.voice.step(pts, max(time - self._last_t, 1.0 / self.voice.fs)))
        self._last_t = time
        areas = self.voice.area_function.areas
        self.areas.append(areas)
        recorder.set_value("airway", "areas_m2", np.asarray(areas, np.float64), time)
        recorder.set_value("tongue", "activation", float(self.control.exciter_activation[self.ex]), time)
        from warpskin.airway import skin_crossings

        port = self.port.area(pts).area
        whole, under = skin_crossings(pts, self.skin.mesh.faces)
        self.frame_goals.append((float(time), port, whole, under))
        recorder.set_value("airway", "velar_port_area_m2", float(port), time)
        recorder.set_value("airway", "self_crossings", whole, time)
        recorder.set_value("airway", "self_crossings_under_palate", under, time)

    def summary(self):
        out = {}
        tip = self.tongue.named_nodes.get("tip", 919)
        d = self.state.node_q[tip] - self.model.node_rest[tip]
        out["tongue tip displacement x, z (mm)"] = [round(float(1e3 * d[0]), 3), round(float(1e3 * d[2]), 3)]
        if self.areas:
            a0, a1 = np.asarray(self.areas[0]), np.asarray(self.areas[-1])
            out["areas first frame (mm², lips → hypopharynx)"] = [round(float(v), 1) for v in 1e6 * a0]
            out["areas last frame (mm²)"] = [round(float(v), 1) for v in 1e6 * a1]
        if self.frame_goals:
            g = np.array(self.frame_goals)
            out["velar port area (mm²): t, area"] = [[round(float(t), 4), round(1e6 * float(a), 2)]
                                                    for t, a in g[:: max(1, len(g) // 10), :2]]
            out["velar port area min, max (mm²)"] = [round(1e6 * float(g[:, 1].min()), 2),
                                                     round(1e6 * float(g[:, 1].max()), 2)]
            out["skin self-crossings max over frames (whole, under the palate)"] = [int(g[:, 2].max()), int(g[:, 3].max())]
        if self.p["wav"] and self.audio:
            from warpskin.acoustics import write_wav

            sig = np.concatenate(self.audio)
            write_wav(self.p["wav"], sig, 44100)
            out["wav"] = f"{self.p['wav']} ({len(sig) / 44100:.2f} s)"
        return out


SCENE = Airway
