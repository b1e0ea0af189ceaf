"""The ArtiSynth tongue alone, driven by inverse tracking: the excitations of its 26 exciters are
computed every step (:class:`warpskin.dynamics.tracking.TrackingController`) so that tongue nodes
919, 873 and 859 follow ``probes/invTargetPos`` (data README § 9: the probe's three points are
nearest to these nodes at rest), with the tongue–maxilla contact of the swallow.

Controller settings default to ArtiSynth's StaticJawHyoidTongue (L2 regularisation 0.01 on the
normalised H, maximum excitation jump 0.1 per step) and ArtiSynth's chase time 0.01 s, with the
target velocity ``chase=feedforward``: the target's own velocity plus the error now / chase time
(``chase=artisynth``: ArtiSynth's (target at the step's end − point) / chase time, which lags a
moving target; ``chase_time=0``: a chase time of one step, the points aim exactly at their targets
at the step's end). ``targets=FILE`` reads a user's ArtiSynth-format probe (3 values per node, in
``target_unit``); ``nodes`` lists the tracked nodes in file order. ``excitations_out=FILE`` writes
the computed excitations as an ArtiSynth probe (``.csv``: CSV). Measured errors: docs/tracking.md.

Recorded: the tongue surface, the targets (points ``targets``), and on prim ``tongue`` the
attributes ``warpskin:excitations`` (26,) and ``warpskin:target_error_m`` (3,) per frame.
"""

from __future__ import annotations

import math

import numpy as np

from warpskin.errors import InputError
from warpskin.scene import Param, Scene

from .airway import find_airway_data

TARGET_FILE = "probes/invTargetPos"
TRACKED_NODES = "919,873,859"
#: controller parameters shared with the swallow (names → TrackingController keywords)
TRACKING_PARAMS = {
    "targets": Param("", help="target probe file (default: the data's probes/invTargetPos)"),
    "nodes": Param(TRACKED_NODES, help="tracked tongue nodes, comma-separated, in the file's column order"),
    "target_unit": Param("mm", choices=("mm", "m"), help="unit of the target file's values (ArtiSynth's airway model: mm)"),
    "w_a": Param(0.01, range=(0.0, None), help="L2 regularisation of the excitations (dimensionless: H normalised)"),
    "w_d": Param(0.0, range=(0.0, None), help="damping of the excitation change per step (dimensionless)"),
    "max_jump": Param(0.1, range=(0.0, 1.0), help="largest excitation change per step (0: none)"),
    "chase_time": Param(0.01, unit="s", range=(0.0, None),
                        help="chase control time constant (ArtiSynth's default); 0: the points aim at their targets at the step's end"),
    "chase": Param("feedforward", choices=("feedforward", "artisynth"),
                   help="target velocity: the target's velocity + error now / chase_time, or ArtiSynth's "
                        "(target at the step's end - point) / chase_time"),
    "excitations_out": Param("", help="write the computed excitations here (ArtiSynth probe; .csv: CSV)"),
}


def parse_nodes(text: str, n_nodes: int) -> list[int]:
    try:
        nodes = [int(v) for v in str(text).replace(" ", "").split(",") if v != ""]
    except ValueError:
        raise InputError(f"tracking: nodes must be comma-separated node indices, got {text!r}") from None
    if not nodes:
        raise InputError("tracking: no tracked nodes")
    for n in nodes:
        if not 0 <= n < n_nodes:
            raise InputError(f"tracking: unknown tongue node {n} (the tongue has {n_nodes} nodes)")
    return nodes


def check_tracking_params(p):
    if p["chase"] not in ("feedforward", "artisynth"):
        raise InputError(f"tracking: chase must be feedforward or artisynth (got {p['chase']!r})")
    if p["target_unit"] not in ("mm", "m"):
        raise InputError(f"tracking: target_unit must be mm or m (got {p['target_unit']!r})")
    for key in ("w_a", "w_d", "max_jump", "chase_time"):
        if not (math.isfinite(p[key]) and p[key] >= 0):
            raise InputError(f"tracking: {key} must be a number >= 0 (got {p[key]})")
    if p["excitations_out"]:
        from warpskin.io.atomic import check_writable

        check_writable(p["excitations_out"])  # fail before the run, not after it


def make_tongue_tracker(solver, data, p):
    """A TrackingController on ``solver`` (the tongue's) for the targets and settings in ``p``."""
    from warpskin.dynamics.targets import NodeTarget, read_target_probe
    from warpskin.dynamics.tracking import TrackingController

    nodes = parse_nodes(p["nodes"], solver.model.node_count)
    path = p["targets"] or str(data / TARGET_FILE)
    trajs = read_target_probe(path, len(nodes), unit_scale=1e-3 if p["target_unit"] == "mm" else 1.0)
    targets = [NodeTarget(n, t, name=f"node {n}") for n, t in zip(nodes, trajs)]
    return TrackingController(solver, targets, w_a=p["w_a"], w_d=p["w_d"], max_jump=p["max_jump"] or None,
                              chase_time=p["chase_time"] or None,
                              position_error_at="t1" if p["chase"] == "artisynth" else "t0")


def tracking_summary(ctl, out_path: str = "") -> dict:
    """Tracking error (RMS, max per target, mm), peak excitations, controller and step cost."""
    out = {}
    err = ctl.error_summary()
    out["tracking error RMS, max (mm)"] = {k: [round(1e3 * r, 4), round(1e3 * m, 4)] for k, (r, m) in err.items()}
    peaks = ctl.peak_excitations()
    out["peak excitations"] = {k: round(v, 4) for k, v in peaks.items() if v > 1e-6}
    if ctl.misses:
        # steps where the best bounded excitations could not bring a target within 0.1 mm of its aim
        sat = np.asarray(ctl.misses).max(axis=1) > 1e-4
        out["steps with a target out of reach (> 0.1 mm)"] = int(sat.sum())
    tc, ts = ctl.timings["controller"][1:], ctl.timings["step"][1:]  # the first step compiles kernels
    if tc:
        out["controller / forward step time per step (ms, median)"] = [round(1e3 * float(np.median(tc)), 2),
                                                                       round(1e3 * float(np.median(ts)), 2)]
    if out_path:
        (ctl.write_csv if out_path.lower().endswith(".csv") else ctl.write_probe)(out_path)
        out["excitations written"] = out_path
    return out


class TongueTrack(Scene):
    description = "tongue-track: the ArtiSynth tongue tracking probes/invTargetPos by inverse excitations (needs the data)"
    params = {
        "data": Param("", help="airway data folder (default: $WARPSKIN_AIRWAY_DATA or ../shared/data/artisynth-airway)"),
        "gravity": Param(True, help="gravity on the tongue (-z, 9.8 m/s^2, ArtiSynth's)"),
        "start": Param("artisynth", choices=("artisynth", "rest"),
                       help="the tongue at t = 0: ArtiSynth's (jaw and hyoid nodes where its attachments put them) or all at rest"),
        "contact": Param(True, help="tongue-maxilla contact, solved with the step"),
        "contact_margin": Param(4.0e-3, unit="m", help="contact detection distance"),
        "contact_spacing": Param(2.0e-3, unit="m", help="largest spacing of the maxilla's contact points"),
        **TRACKING_PARAMS,
    }
    duration = 1.0   # the probe's length
    dt = 0.005       # ArtiSynth's BadinJawHyoid step
    fps = 100.0

    def __init__(self, device="cpu", **params):
        super().__init__(device, **params)
        p = self.p
        check_tracking_params(p)
        for key in ("contact_margin", "contact_spacing"):
            if not (math.isfinite(p[key]) and p[key] > 0):
                raise InputError(f"tongue-track: {key} must be a positive length in m (got {p[key]})")
        self.data = find_airway_data(p["data"])
        from warpskin.coupling import CoupledSolver, fem_collidable, world_collidable
        from warpskin.dynamics.tongue import TONGUE_GRAVITY, TONGUE_INTEGRATOR, build_tongue
        from warpskin.io.artisynth import load_rigid_meshes

        g = TONGUE_GRAVITY if p["gravity"] else (0.0, 0.0, 0.0)
        tm = build_tongue(self.data, scalar="float64", gravity=g)
        self.model, self.tongue = tm.model, tm.tongue
        pairs = []
        if p["contact"]:
            maxilla = load_rigid_meshes(self.data, ["maxilla"])["maxilla"].mesh
            mx = world_collidable(maxilla, "maxilla", spacing=float(p["contact_spacing"]))
            pairs = [(mx, fem_collidable(self.model, self.model.fems[0], name="tongue"))]
        # ArtiSynth steps this tongue with its Trapezoidal integrator (BadinJawHyoid)
        self.solver = CoupledSolver(self.model, contact_pairs=pairs, margin=float(p["contact_margin"]),
                                    integrator=TONGUE_INTEGRATOR)
        self.tracker = make_tongue_tracker(self.solver, self.data, p)
        self.state = tm.artisynth_state() if p["start"] == "artisynth" else self.model.state()
        self.control = self.model.control()

    def setup(self, recorder):
        from warpskin.skinning.distance_weights import fem_surface

        self.surface = fem_surface(self.tongue.hexes)
        recorder.add_mesh("tongue", self.state.node_q, self.surface, color=(0.8, 0.3, 0.3))
        recorder.add_points("targets", radius=1.0e-3, color=(0.2, 0.8, 0.9))

    def step(self, dt):
        self.tracker.step(self.state, self.state, self.control, dt)

    def record(self, recorder, time):
        recorder.set_mesh_points("tongue", self.state.node_q, time)
        recorder.set_points("targets", np.array([t.trajectory.at(time) for t in self.tracker.targets]), time)
        self.tracker.record(recorder, time, "tongue")

    def summary(self):
        out = tracking_summary(self.tracker, self.p["excitations_out"])
        out["contact"] = bool(self.p["contact"])
        out["start"] = self.p["start"]
        return out


SCENE = TongueTrack
