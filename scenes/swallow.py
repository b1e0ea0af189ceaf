"""The swallow (Stavness et al. 2014): an SPH water bolus inside the deforming ArtiSynth airway skin,
pushed by the FEM tongue under ArtiSynth's recorded swallow excitations.

* Tongue: :func:`warpskin.dynamics.tongue.build_tongue` (float64, CPU). ``excitations=inverse``
  (default, the paper's method, § 4.1: "muscle fibers … were activated in order to track the
  desired movement of three points on the upper surface of the tongue"): a
  :class:`~warpskin.dynamics.tracking.TrackingController` computes the 26 excitations every solid
  step so that nodes 919, 873, 859 follow ``probes/invTargetPos`` (or ``targets=FILE``, with
  ``nodes``, ``target_unit`` and the controller settings of the ``tongue-track`` scene);
  ``excitations=probe`` replays ``probes/computedExcitations`` through
  :func:`warpskin.io.swallow_probe.read_swallow_excitations` (columns 0–10 → the 11 bilateral
  exciters, 16/25 → SL_L/SL_R; exciters the model lacks are listed in the summary as skipped),
  excitation at the end of each solid step, held after the last knot.
* Container: the skin's main component with its 4 holes capped and wound outward
  (:func:`warpskin.lumen.airway_container`), skinned as AirwaySkinDemo
  (:func:`warpskin.airway.build_upper_airway`: the tongue FEM, the kinematic soft palate —
  ``palate=kinematic|off``, ``palate_curve=FILE`` for an ArtiSynth probe of the blend — and the fixed
  maxilla, jaw, pharynx wall and face; ``smoothing`` (m) diffuses the weights over the skin) and
  moved every solid step with ``set_target``: the liquid sub-steps inside the step while the wall
  moves linearly to the skin's new positions. The wall and the bolus start from the skin at t = 0
  (the demo's palate starts down, b = 1, while the weights are computed at its rest, up).
* Epiglottis (the skin's separate closed body): ``epiglottis=obstacle`` (default) skins it too and
  keeps the liquid out of it (one-way); ``drop`` leaves it out.
* Bolus: ``volume_ml`` of liquid (default 5 mL, the paper's, 5213 particles → dx ≈ 0.99 mm) on a
  cubic lattice of spacing ``dx`` behind the lips (x > the perioral rim's largest x, 70.3 mm; the
  capped perioral patch in front is excluded) and in front of ``x_back`` (default 120.8 mm,
  centreline point 5 where the tract turns down into the pharynx), one spacing from every wall,
  filled from the front; if less fits, all that fits (the summary says how much).
* ``self_contact`` (m, default 0: off): the lumen's own triangles are kept from folding through each
  other by skin self-contact (:class:`warpskin.skin_contact.SkinSelfContact`: vertex–triangle and
  edge–edge rows N G u ≥ b on the masters in the same implicit step) within this distance.
* Every recorded frame: the velar port's area (:class:`warpskin.airway_port.VelarPort`), the skin's
  self-crossings (whole, under the palate) and the particles outside the lumen (winding number), in
  the summary (maxima over frames) and the USD.
* ``two_way``: the liquid's wall forces act back on the skin's masters (through Gᵀ,
  :class:`warpskin.coupling.SkinFluid`), lagging one solid step.
* ``contact`` (default on): the articulators' contacts ``contacts`` (default ``maxilla,jaw,softpalate``:
  tongue–maxilla and tongue–jaw as ArtiSynth's model had, and tongue–soft palate both ways,
  :meth:`warpskin.airway.UpperAirway.contact_pairs`), all in the same implicit step. The maxilla
  is fixed in the world (:func:`warpskin.coupling.world_collidable`) and its mesh is open, so it
  cannot receive contacts; instead its surface points — the mesh vertices plus face samples, so that
  no sub-triangle edge exceeds ``contact_spacing`` (2 mm: the tongue's surface edges near the
  palate are 2.5–20 mm, so no tongue vertex fits between the points) — are unilateral contacts
  against the closed tongue FEM surface (:func:`warpskin.coupling.fem_collidable`), detected within
  ``contact_margin`` and solved with the implicit step. The margin must exceed how far the tongue
  approaches the palate in one step: the tip swings sideways up to 7 mm per 5 ms step, and at 1 mm
  points beyond the margin went 1.4 mm deep in one step. Contacts change the system every step, so
  with contact the tongue solver refactorises every step (``refactor_every`` = 1; an explicit value
  > 1 is refused).

+x is posterior (a swallow moves the bolus to larger x), +z superior, gravity (0, 0, −9.8) m/s² (ArtiSynth's).
SI units throughout. The liquid runs on the scene's device (``--device cuda:0``); the tongue on the CPU.
"""

from __future__ import annotations

import math

import numpy as np

from warpskin.errors import InputError
from warpskin.scene import Param, Scene

from .airway import find_airway_data
from .tongue_track import TRACKING_PARAMS, check_tracking_params, make_tongue_tracker, tracking_summary

#: the paper's bolus: 5 mL in 5213 particles → the default spacing (m)
PAPER_VOLUME = 5.0e-6
PAPER_PARTICLES = 5213
DX_DEFAULT = (PAPER_VOLUME / PAPER_PARTICLES) ** (1.0 / 3.0)  # ≈ 0.9865 mm


class Swallow(Scene):
    description = ("swallow: SPH bolus in the ArtiSynth airway skin, pushed by the FEM tongue (inverse tracking or "
                   "probe excitations; needs the data)")
    params = {
        "data": Param("", help="airway data folder (default: $WARPSKIN_AIRWAY_DATA or ../shared/data/artisynth-airway)"),
        "dx": Param(DX_DEFAULT, unit="m", range=(1e-4, 0.05), help="SPH particle spacing"),
        "volume_ml": Param(5.0, unit="mL", range=(1e-3, 50.0), help="bolus volume"),
        "viscosity": Param(1.0e-3, unit="Pa s", range=(0.0, None),
                           help="dynamic viscosity; thin water 1e-3, nectar 0.15, honey 1.0"),
        "liquid": Param("", help="a name of warpskin.sph.LIQUIDS (overrides viscosity), or empty"),
        "two_way": Param(False, help="liquid forces act on the skin's masters (SkinFluid)"),
        "solver": Param("wcsph", choices=("wcsph", "dfsph"), help="weakly compressible or divergence-free SPH"),
        "max_speed": Param(1.0, unit="m/s", range=(1e-3, None),
                           help="expected largest flow speed: the speed of sound is 10x this"),
        "x_back": Param(0.1208, unit="m", range=(1e-6, None), help="posterior limit of the seeding region"),
        "epiglottis": Param("obstacle", choices=("obstacle", "drop"), help="the epiglottis as a skinned obstacle, or left out"),
        "gravity": Param(True, help="gravity (-z, 9.8 m/s^2, ArtiSynth's) on the tongue and the liquid"),
        "refactor_every": Param(0, range=(0, None), help="refactor the tongue's implicit system every k steps; "
                                "0: automatic (1 with contact, which needs it, 10 without)"),
        "contact": Param(True, help="the tongue's contacts (which: contacts); the tongue solver then refactors every step"),
        "contact_margin": Param(4.0e-3, unit="m", range=(1e-6, None),
                                help="contact detection distance (the tongue tip moves up to 7 mm per step)"),
        "contact_spacing": Param(2.0e-3, unit="m", range=(1e-6, None), help="largest spacing of the maxilla's contact points"),
        "recapture": Param(True, help="put particles that escaped the lumen (winding number) back inside, counted"),
        "excitations": Param("inverse", choices=("inverse", "probe"),
                             help="inverse: track the target probe (the paper's method); probe: replay computedExcitations"),
        **TRACKING_PARAMS,
        "start": Param("artisynth", choices=("artisynth", "rest"),
                       help="the tongue at t = 0: ArtiSynth's (jaw and hyoid nodes where its attachments put them) or all at rest"),
        "palate": Param("kinematic", choices=("kinematic", "off"),
                        help="the soft palate as a kinematic skin master (AirwaySkinDemo), or left out"),
        "palate_curve": Param("", help="ArtiSynth probe file of the soft palate's blend b(t) (default: the demo's 1, 0, 1)"),
        "smoothing": Param(0.0, unit="m", range=(0.0, None),
                           help="diffuse the skin weights over the skin by this length (0: ArtiSynth's weights)"),
        "incompressibility": Param("auto", choices=("auto", "off"),
                                   help="the tongue's hard volume constraints (ArtiSynth's AUTO) or off (penalty bulk term only)"),
        "contacts": Param("maxilla,jaw,softpalate", help="the tongue's contacts with contact=on: a comma list of maxilla, jaw, softpalate"),
        "self_contact": Param(0.0, unit="m", range=(0.0, None),
                              help="skin self-contact detection distance (warpskin.skin_contact; 0: off)"),
    }
    duration = 1.0   # the probe's length
    dt = 0.005       # solid step (s); the liquid sub-steps inside it
    fps = 100.0

    def __init__(self, device="cpu", **params):
        super().__init__(device, **params)
        from warpskin.sph import LIQUIDS

        p = self.p
        if p["liquid"]:
            if p["liquid"] not in LIQUIDS:
                raise InputError(f"swallow: liquid must be one of {', '.join(sorted(LIQUIDS))} (got {p['liquid']!r})")
            self.viscosity = LIQUIDS[p["liquid"]]
        else:
            self.viscosity = float(p["viscosity"])
        if not (math.isfinite(self.viscosity) and self.viscosity >= 0):
            raise InputError(f"swallow: viscosity must be ≥ 0 Pa·s (got {self.viscosity})")
        for key in ("dx", "volume_ml", "max_speed", "x_back"):
            if not (math.isfinite(p[key]) and p[key] > 0):
                raise InputError(f"swallow: {key} must be a positive number (got {p[key]})")
        if p["solver"] not in ("wcsph", "dfsph"):
            raise InputError(f"swallow: solver must be wcsph or dfsph (got {p['solver']!r})")
        if p["excitations"] not in ("inverse", "probe"):
            raise InputError(f"swallow: excitations must be inverse or probe (got {p['excitations']!r})")
        check_tracking_params(p)
        if p["epiglottis"] not in ("obstacle", "drop"):
            raise InputError(f"swallow: epiglottis must be obstacle or drop (got {p['epiglottis']!r})")
        if p["refactor_every"] < 0:
            raise InputError(f"swallow: refactor_every must be ≥ 0 (0: automatic; got {p['refactor_every']})")
        if p["contact"] and p["refactor_every"] not in (0, 1):
            raise InputError(f"swallow: contact changes the tongue's system every step, so it needs refactor_every=1 "
                             f"(got {p['refactor_every']}; set contact=off to reuse the factorisation)")
        for key in ("contact_margin", "contact_spacing"):
            if not (math.isfinite(p[key]) and p[key] > 0):
                raise InputError(f"swallow: {key} must be a positive length in m (got {p[key]})")
        from warpskin.airway import PALATE_MODES

        if p["palate"] not in PALATE_MODES:
            raise InputError(f"swallow: palate must be one of {', '.join(PALATE_MODES)} (got {p['palate']!r})")
        self.contacts = [c.strip() for c in str(p["contacts"]).split(",") if c.strip()] if p["contact"] else []
        bad = [c for c in self.contacts if c not in ("maxilla", "jaw", "softpalate")]
        if bad:
            raise InputError(f"swallow: contacts must be a comma list of maxilla, jaw, softpalate (got {bad[0]!r})")
        #: the tongue solver's refactorisation interval (1 with contact)
        self.refactor_every = 1 if p["contact"] else (int(p["refactor_every"]) or 10)
        self.data = find_airway_data(p["data"])
        if p["excitations"] == "inverse":  # a bad target file fails here, before anything is built
            from warpskin.dynamics.targets import read_target_probe

            from .tongue_track import TARGET_FILE, parse_nodes

            read_target_probe(p["targets"] or str(self.data / TARGET_FILE), len(parse_nodes(p["nodes"], 948)),
                              unit_scale=1e-3 if p["target_unit"] == "mm" else 1.0)

    def setup(self, recorder):
        from warpskin.airway import build_upper_airway
        from warpskin.coupling import CoupledSolver, SkinFluid
        from warpskin.dynamics.tongue import TONGUE_GRAVITY, TONGUE_INTEGRATOR
        from warpskin.io.swallow_probe import PROBE_FILE, read_swallow_excitations
        from warpskin.io.trimesh import TriMesh
        from warpskin.lumen import seed_bolus
        from warpskin.sph import DFSPHSolver, FluidParams, MeshBoundary, WCSPHSolver, signed_distances

        from .airway import record_masters

        p, data, dx = self.p, self.data, float(self.p["dx"])
        g = TONGUE_GRAVITY if p["gravity"] else (0.0, 0.0, 0.0)
        self.upper = ua = build_upper_airway(
            data, palate=p["palate"], palate_curve=p["palate_curve"] or None, lumen=True,
            epiglottis=p["epiglottis"] == "obstacle", ring_spacing=max(2.0 * dx, 1.0e-3),
            smoothing=float(p["smoothing"]), gravity=g, incompressibility=p["incompressibility"])
        self.lumen = lumen = ua.lumen
        self.model, self.tongue = ua.model, ua.tongue.tongue
        self.schedule = None
        if p["excitations"] == "probe":
            self.schedule = read_swallow_excitations(data / PROBE_FILE, self.model.exciter_names)
        skins = list(ua.skins.values())
        self.skins = ua.skins
        keep_out = "epiglottis" in self.skins
        self.state = ua.state(start=p["start"])
        # the wall and the bolus start from the skin at t = 0 (the palate starts down)
        box = TriMesh(self.state.skin_points["lumen"], lumen.container.faces, name="airway lumen")
        epi = TriMesh(self.state.skin_points["epiglottis"], lumen.epiglottis.faces, name="epiglottis") if keep_out else None
        outside = [lambda x: signed_distances(epi, x, device=self.device)] if keep_out else []
        x0 = seed_bolus(lambda x: signed_distances(box, x, device=self.device), outside, box.points.min(0),
                        box.points.max(0), dx, 1e-6 * float(p["volume_ml"]), x_min=lumen.x_lip, x_max=float(p["x_back"]))
        pairs = ua.contact_pairs(self.contacts, spacing=float(p["contact_spacing"])) if self.contacts else []
        self.self_contact = None
        # ArtiSynth steps the tongue with its Trapezoidal integrator (BadinJawHyoid); the penalty-only
        # tongue (incompressibility=off, the former model) keeps backward Euler and its frozen matrix
        integrator = TONGUE_INTEGRATOR if p["incompressibility"] != "off" else "backward-euler"
        kw = dict(skins=skins, contact_pairs=pairs, margin=float(p["contact_margin"]), prescribed=ua.prescribed,
                  integrator=integrator)
        if p["self_contact"] > 0:  # the lumen's own triangles (caps left out) kept from folding through each other
            from warpskin.skin_contact import SelfContactSolver, SkinSelfContact

            lf = lumen.container.faces
            self.self_contact = SkinSelfContact(ua.skins["lumen"], lf[(lf < len(lumen.main_vertices)).all(1)],
                                                lumen_side=-1, margin=float(p["self_contact"]))
            self.solver = SelfContactSolver(self.model, self_contacts=[self.self_contact], refactor_every=1, **kw)
        else:
            self.solver = CoupledSolver(self.model, refactor_every=self.refactor_every, **kw)
        self.tracker = make_tongue_tracker(self.solver, data, p) if p["excitations"] == "inverse" else None
        self.contact_stats = {"max contacts": 0, "min gap (mm)": math.inf}
        self.control = self.model.control()

        walls = [MeshBoundary(box, spacing=dx, two_way=bool(p["two_way"]), recapture=bool(p["recapture"]),
                              name="lumen")]
        if keep_out:
            walls.append(MeshBoundary(epi, spacing=dx, container=False, name="epiglottis"))
        params = FluidParams(dx=dx, viscosity=self.viscosity, max_speed=float(p["max_speed"]), gravity=g)
        cls = DFSPHSolver if p["solver"] == "dfsph" else WCSPHSolver
        self.fluid = cls(params, x0, boundaries=walls, device=self.device)
        self.walls = {w.name: w for w in walls}
        self.coupling = SkinFluid(self.fluid, walls[0], skins[0]) if p["two_way"] else None
        self.x_start = x0.copy()
        self.container_start = box.points.copy()
        self.max_speed = 0.0
        self.max_moved = 0.0  # largest wall-vertex displacement (m) at the end of any step so far
        self.surface = ua.tongue_faces
        self.dx = dx
        self.port_gaps = []  # (t s, velopharyngeal gap m) at every recorded frame
        from warpskin.airway_port import VelarPort

        self.port = VelarPort(box.faces, len(box.points))
        own = box.faces[(box.faces < len(lumen.main_vertices)).all(1)]  # the skin's own triangles, caps left out
        self.skin_faces = own
        self.frame_goals = []  # (t s, port area m², crossings whole, under the palate, particles outside) per frame

        st = self.state
        recorder.add_mesh("airway", st.skin_points["lumen"], box.faces, color=(0.9, 0.6, 0.6))
        if "epiglottis" in self.skins:
            recorder.add_mesh("epiglottis", st.skin_points["epiglottis"], lumen.epiglottis.faces, color=(0.9, 0.7, 0.6))
        recorder.add_mesh("tongue", st.node_q, self.surface, color=(0.8, 0.3, 0.3))
        record_masters(recorder, ua, st)
        recorder.add_points("bolus", radius=0.5 * dx, color=(0.3, 0.5, 0.9))

    def step_tongue(self, dt: float):
        """The solid part of a step: the excitations at the step's end, the tongue (with its palate
        contacts) and the skins; ``self.time`` is left to the caller."""
        if self.tracker is not None:
            self.tracker.step(self.state, self.state, self.control, dt)
        else:
            self.control.exciter_activation[:] = self.schedule.at(self.time + dt)
            self.solver.step(self.state, self.state, self.control, dt)
        lc = self.solver.last_contacts
        gaps = lc["gap"][lc["pair"] < len(self.solver.contact_pairs)]  # the articulators' (self-contacts apart)
        if len(gaps):
            cs = self.contact_stats
            cs["max contacts"] = max(cs["max contacts"], len(gaps))
            cs["min gap (mm)"] = min(cs["min gap (mm)"], 1e3 * float(gaps.min()))
            pair = self.solver.last_contacts["pair"]
            for ip, (a, b) in enumerate(self.solver.contact_pairs):
                key = f"{a.name} → {b.name}"
                cs.setdefault("per pair", {})[key] = max(cs.get("per pair", {}).get(key, 0), int((pair == ip).sum()))

    def step(self, dt: float):
        self.step_tongue(dt)
        if self.coupling is not None:
            # the wall moves to the new skin and its forces are the skin forces of the next solid step
            self.coupling.exchange(self.state, self.control, dt)
        else:
            for name, wall in self.walls.items():
                wall.set_target(self.state.skin_points[name])
            self.fluid.advance(dt)
        self.max_speed = max(self.max_speed, self.fluid.max_fluid_speed())
        self.max_moved = max(self.max_moved, self._wall_displacement())
        self.time += dt

    def _wall_displacement(self) -> float:
        """Largest distance (m) of a lumen wall vertex from its rest position, now."""
        return float(np.linalg.norm(self.walls["lumen"].points - self.container_start, axis=1).max())

    def record(self, recorder, time: float):
        st, f = self.state, self.fluid
        recorder.set_mesh_points("airway", st.skin_points["lumen"], time)
        if "epiglottis" in self.skins:
            recorder.set_mesh_points("epiglottis", st.skin_points["epiglottis"], time)
        recorder.set_mesh_points("tongue", st.node_q, time)
        if self.upper.palate is not None:
            recorder.set_mesh_points("softpalate", st.node_q[self.upper.palate_nodes], time)
        recorder.set_points("bolus", f.positions(), time, velocity=f.velocities(), pressure=f.pressures())
        if self.tracker is not None:
            self.tracker.record(recorder, time, "tongue")
        self._record_goals(recorder, time)
        if self.upper.palate is not None:
            from warpskin.airway import velopharyngeal_gap

            gap = velopharyngeal_gap(self.upper, st.node_q)
            self.port_gaps.append((float(time), gap))
            recorder.set_value("softpalate", "velopharyngeal_gap_m", gap, time)

    def _record_goals(self, recorder, time: float):
        """Issue 14's goals at a frame: the velar port's area, the skin's self-crossings (whole, under
        the palate) and the particles outside the lumen (winding number, or inside the epiglottis)."""
        from warpskin.airway import skin_crossings
        from warpskin.geometry import points_inside

        pts = self.state.skin_points["lumen"]
        area = self.port.area(pts).area
        dev = self.device  # the scene's device: on a GPU these meshes' BVHs and queries run there too
        whole, under = skin_crossings(pts, self.skin_faces, device=dev)
        x = self.fluid.positions()
        ins = points_inside(pts, self.lumen.container.faces, x, device=dev)
        if "epiglottis" in self.skins:
            ins &= ~points_inside(self.state.skin_points["epiglottis"], self.lumen.epiglottis.faces, x, device=dev)
        out = int((~ins).sum())
        self.frame_goals.append((float(time), area, whole, under, out))
        recorder.set_value("airway", "velar_port_area_m2", float(area), time)
        recorder.set_value("airway", "self_crossings", whole, time)
        recorder.set_value("airway", "self_crossings_under_palate", under, time)
        recorder.set_value("bolus", "outside_lumen", out, time)

    def bolus_volume(self) -> float:
        """Bolus volume (m³) as seeded: particles × dx³."""
        return self.fluid.n * self.dx**3

    def summary(self) -> dict:
        f = self.fluid
        x = f.positions()
        vol = self.bolus_volume()
        out = {
            "particles": f.n,
            "bolus volume (mL)": round(vol * 1e6, 4),
            "requested volume (mL)": float(self.p["volume_ml"]),
            "leaks": f.count_leaks(),
            # put back into the lumen over the run: recaptures, and how many particles they were
            "recaptured": self.walls["lumen"].recaptured,
            "recaptured particles": int(np.sum(self.walls["lumen"].recaptured_particles))
            if self.walls["lumen"].recaptured_particles is not None else 0,
            "bolus centroid x start, end (mm)": [round(float(1e3 * self.x_start[:, 0].mean()), 3),
                                                 round(float(1e3 * x[:, 0].mean()), 3)],
            "max particle speed (m/s)": round(self.max_speed, 5),
            "substeps": f.step_count,
            "max wall displacement (mm)": round(1e3 * self.max_moved, 4),  # over the run, at step ends
            "wall displacement at the end (mm)": round(1e3 * self._wall_displacement(), 4),
            "excitations": self.p["excitations"],
            "epiglottis": self.p["epiglottis"],
            "viscosity (Pa·s)": self.viscosity,
            "contact": bool(self.p["contact"]),
            "contacts": list(self.contacts),
            "skin masters": list(self.upper.masters),
            "palate": self.p["palate"],
            "weight smoothing (mm)": 1e3 * self.upper.smoothing,
            "tongue refactor_every": self.refactor_every,
            "tongue integrator": self.solver.integrator,
            "tongue start": self.p["start"],
        }
        if self.tracker is not None:
            out.update(tracking_summary(self.tracker, self.p["excitations_out"]))
        else:
            out["skipped exciters"] = list(self.schedule.skipped)
        from warpskin.airway import self_crossings

        lum = self.lumen
        own = lum.container.faces[(lum.container.faces < len(lum.main_vertices)).all(1)]  # caps left out
        out["skin self-crossings at the end"] = self_crossings(self.state.skin_points["lumen"], own)
        if self.frame_goals:
            g = np.array(self.frame_goals)
            # the passage under the velum (warpskin.airway_port.VelarPort), per recorded frame
            out["velar port area (mm²): t, area"] = [[round(float(t), 4), round(1e6 * float(a), 2)]
                                                    for t, a in g[:: max(1, len(g) // 10), :2]]
            out["velar port area min, max (mm²)"] = [round(1e6 * float(g[:, 1].min()), 2),
                                                     round(1e6 * float(g[:, 1].max()), 2)]
            out["skin self-crossings max over frames (whole, under the palate)"] = [int(g[:, 2].max()), int(g[:, 3].max())]
            out["particles outside the lumen max over frames"] = int(g[:, 4].max())
        if self.port_gaps:
            g = np.array(self.port_gaps)
            # the soft palate's smallest distance to the posterior pharyngeal wall, per recorded frame
            out["velopharyngeal gap (mm): t, gap"] = [[round(float(t), 4), round(1e3 * float(d), 3)]
                                                      for t, d in g[:: max(1, len(g) // 10)]]
            out["velopharyngeal gap min (mm)"] = round(1e3 * float(g[:, 1].min()), 3)
        if self.self_contact is not None:
            st = self.solver.self_contact_stats
            out["skin self-contacts max rows (vertex–triangle, edge–edge), min gap (mm)"] = [
                st["max rows"], st.get("max edge rows", 0), round(float(st["min gap (mm)"]), 4)]
        if self.p["contact"]:
            cs = self.contact_stats
            out["max tongue contacts"] = cs["max contacts"]
            out["max contacts per pair"] = dict(cs.get("per pair", {}))
            # the smallest gap of a maxilla point to the tongue at the start of a step (< 0: inside it)
            out["smallest contact gap (mm)"] = round(cs["min gap (mm)"], 4) if cs["max contacts"] else None
        if vol < 1e-6 * float(self.p["volume_ml"]) * (1.0 - 1e-6) - self.dx**3:
            out["note"] = (f"only {vol * 1e6:.3g} mL fits behind the lips at dx = {self.dx * 1e3:.3g} mm "
                           f"(requested {self.p['volume_ml']} mL)")
        return out


SCENE = Swallow
