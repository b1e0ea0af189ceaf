"""The swallow scene on the real ArtiSynth data: the probe excitations, the bolus seeded behind the lips
inside the capped lumen, and a short coarse run (CPU) that keeps the liquid inside a moving skin."""

import numpy as np
import pytest

from warpskin import InputError
from warpskin.io.swallow_probe import read_swallow_excitations
from warpskin.io.trimesh import TriMesh, boundary_loops, cap_holes, connected_components, read_obj
from warpskin.runner import run_scene

DX = 3.0e-3  # coarse spacing: ≈ 80 particles fit behind the lips


def winding_numbers(mesh: TriMesh, x: np.ndarray) -> np.ndarray:
    """Generalised winding number (Van Oosterom–Strackee solid angles), NumPy, independent of Warp."""
    P, F = mesh.points, mesh.faces
    out = np.zeros(len(x))
    for s in range(0, len(x), 64):
        a, b, c = (P[F[:, k]][None] - x[s:s + 64, None] for k in range(3))
        la, lb, lc = (np.linalg.norm(v, axis=-1) for v in (a, b, c))
        det = np.einsum("ijk,ijk->ij", a, np.cross(b, c))
        dot = lambda u, v: np.einsum("ijk,ijk->ij", u, v)  # noqa: E731
        den = la * lb * lc + dot(a, b) * lc + dot(b, c) * la + dot(c, a) * lb
        out[s:s + 64] = np.arctan2(det, den).sum(1) / (2 * np.pi)
    return out


@pytest.fixture(scope="module")
def airway(airway_data):
    """Main component (fan-capped by trimesh.cap_holes, normals into the lumen), epiglottis, perioral rim."""
    m = read_obj(airway_data / "airway" / "badinairwaylips_morphed_n.obj")
    lab = connected_components(m.faces, len(m.points))
    main = np.argmax(np.bincount(lab))
    f = m.faces[lab == main]
    rim = max(boundary_loops(f), key=len)
    return {"capped": cap_holes(TriMesh(m.points, f)), "epi": TriMesh(m.points, m.faces[lab != main]),
            "rim": m.points[rim], "mesh": m, "main_faces": f}


# ----- probe ----------------------------------------------------------------------------------------

def test_probe_columns_maxima_and_interpolation(airway_data):
    from warpskin.dynamics.tongue import build_tongue

    names = build_tongue(airway_data, scalar="float64").model.exciter_names
    s = read_swallow_excitations(airway_data / "probes" / "computedExcitations", names)
    assert s.raw.shape == (101, 26) and s.values.shape == (101, len(names))
    np.testing.assert_allclose(s.times, np.arange(101) * 0.01, atol=1e-9)
    # README 9: the bilateral maxima, in the model's exciter order
    np.testing.assert_allclose(s.values.max(0)[:11], [0.498, 0.285, 0.211, 0.165, 0.022, 0.421, 0, 0.176, 0.917,
                                                      0.358, 0.131], atol=6e-4)
    assert names[:11] == ["GGP", "GGM", "GGA", "STY", "GH", "MH", "HG", "VERT", "TRANS", "IL", "SL"]
    np.testing.assert_array_equal(s.values[:, names.index("SL_L")], s.raw[:, 16])
    np.testing.assert_array_equal(s.values[:, names.index("SL_R")], s.raw[:, 25])
    assert s.values[:, names.index("SL_R")].max() == pytest.approx(0.382, abs=6e-4)
    # the 13 element-descriptor exciters get nothing; every other column is accounted for
    assert sorted(s.columns.values()) == list(range(11)) + [16, 25] and s.skipped == []
    assert (s.values.max(0) > 1e-9).sum() == 12  # 10 bilateral (HG is 0 up to 2e-16 round-off) + SL_L + SL_R
    mid = s.at(0.455)
    np.testing.assert_allclose(mid, 0.5 * (s.values[45] + s.values[46]), atol=1e-12)
    np.testing.assert_allclose(s.at(0.45), s.values[45], atol=1e-12)
    # a model without the .art exciters: SL_L and SL_R are skipped, by name
    bare = build_tongue(airway_data, scalar="float64", exciter_files=False).model.exciter_names
    s2 = read_swallow_excitations(airway_data / "probes" / "computedExcitations", bare)
    assert s2.skipped == ["SL_L", "SL_R"] and s2.values.shape == (101, 11)


def _probe(path, rows, size=26, head="0.0 1.0 1.0"):
    path.write_text(f"{head}\nLinear {size} explicit\n" + "".join(" ".join(map(str, r)) + "\n" for r in rows))
    return path


def test_probe_malformed_files_name_the_file_and_line(tmp_path):
    ok = [[0.0] + [0.0] * 26, [1.0] + [0.5] * 11 + [0.0] * 15]
    p = tmp_path / "ex"
    with pytest.raises(InputError, match=r"ex:2: 25 excitation columns"):
        read_swallow_excitations(_probe(p, [r[:-1] for r in ok], size=25), ["GGP"])
    rows = [list(r) for r in ok]
    rows[1][3] = "nan"
    with pytest.raises(InputError, match=r"ex:4: non-finite value"):
        read_swallow_excitations(_probe(p, rows), ["GGP"])
    rows = [list(r) for r in ok]
    rows[1][1] = 1.5
    with pytest.raises(InputError, match=r"ex:4: excitation 1.5 of column 0 is outside \[0, 1\]"):
        read_swallow_excitations(_probe(p, rows), ["GGP"])
    rows = [list(r) for r in ok]
    rows[1][1 + 12] = 0.2  # column 12: not attributable to an exciter
    with pytest.raises(InputError, match=r"ex:4: column 12 is non-zero"):
        read_swallow_excitations(_probe(p, rows), ["GGP"])
    with pytest.raises(InputError, match=r"ex:1: expected 'startTime stopTime scale'"):
        read_swallow_excitations(_probe(p, ok, head="0 one 1"), ["GGP"])
    with pytest.raises(InputError, match="no such file"):
        read_swallow_excitations(tmp_path / "missing", ["GGP"])
    s = read_swallow_excitations(_probe(p, ok), ["GGM", "GGP"])  # the well-formed one reads
    assert s.columns == {"GGP": 0, "GGM": 1} and s.at(0.5).tolist() == [0.25, 0.25]
    assert sorted(s.skipped) == sorted(["GGA", "STY", "GH", "MH", "HG", "VERT", "TRANS", "IL", "SL", "SL_L", "SL_R"])


# ----- bolus seeding ------------------------------------------------------------------------------

def test_bolus_inside_lumen_behind_lips_with_the_requested_volume(airway, airway_data):
    from warpskin.lumen import airway_container, seed_bolus
    from warpskin.sph import signed_distances

    a = airway_container(airway["mesh"], ring_spacing=2 * DX)
    assert a.container.volume() * 1e9 == pytest.approx(9287, abs=1)  # ring caps: the fan's surface
    box = a.container
    x = seed_bolus(lambda q: signed_distances(box, q), [lambda q: signed_distances(a.epiglottis, q)],
                   box.points.min(0), box.points.max(0), DX, 1.0e-6, x_min=a.x_lip, x_max=0.1208)
    assert len(x) == int(1.0e-6 / DX**3)  # 37: floor(1 mL / dx³)
    assert len(x) * DX**3 <= 1.0e-6 < (len(x) + 1) * DX**3
    # inside the fan-capped lumen (normals into the lumen: winding −1) and outside the epiglottis
    np.testing.assert_allclose(winding_numbers(airway["capped"], x), -1.0, atol=1e-3)
    np.testing.assert_allclose(winding_numbers(airway["epi"], x), 0.0, atol=1e-3)
    # behind the lips: posterior to every perioral-rim vertex, and posterior to the lip-slit plane (README 8.3 plane 0)
    assert x[:, 0].min() > airway["rim"][:, 0].max()
    assert ((x - [50.6e-3, 0, 97.7e-3]) @ [0.7903, 0, 0.6127]).min() > 0
    # one spacing from the wall: no airway vertex is nearer than dx
    d = np.linalg.norm(airway["mesh"].points[None] - x[:, None], axis=-1).min(1)
    assert d.min() >= DX * (1 - 1e-6)


# ----- the scene ----------------------------------------------------------------------------------

def test_swallow_runs_keeps_liquid_in_moving_skin_and_writes_usd(wp, airway_data, airway, tmp_path):
    from warpskin.io.usd import UsdRecorder, describe_usd
    from warpskin.scenes.swallow import SCENE

    out = tmp_path / "swallow.usdc"
    sc = SCENE(data=str(airway_data), dx=DX, max_speed=0.5)
    dt = 0.0025
    with UsdRecorder(out, fps=1 / dt) as rec:
        sc.setup(rec)
        f = sc.fluid
        n0, m0 = f.n, f.n * f.mass
        v0 = (f.mass / f.densities()).sum()
        x0 = f.positions()
        sc.record(rec, 0.0)
        for k in (1, 2):
            sc.step(dt)
            sc.time = k * dt
            sc.record(rec, sc.time)
    s = sc.summary()
    assert s["leaks"] == 0 and s["recaptured"] == 0  # kept by the walls and guard, not put back
    x = f.positions()
    assert np.isfinite(x).all() and np.isfinite(f.velocities()).all()
    # the fan-capped lumen of the deformed skin still holds every particle (winding number, not Warp's)
    moved = sc.state.skin_points["lumen"][: len(sc.lumen.main_vertices)]
    pts = airway["mesh"].points.copy()
    pts[sc.lumen.main_vertices] = moved
    deformed = cap_holes(TriMesh(pts, airway["main_faces"]))
    assert (winding_numbers(deformed, x) < -0.5).all()
    # mass conserved: same particles, same mass; SPH volume Σ m/ρ within 5 % of the seeded one
    assert f.n == n0 == s["particles"] and f.n * f.mass == m0
    assert (f.mass / f.densities()).sum() == pytest.approx(v0, rel=0.05)
    assert s["bolus volume (mL)"] == pytest.approx(n0 * DX**3 * 1e6, abs=1e-3)
    assert "only" in s["note"] and s["bolus volume (mL)"] < 5.0  # 5 mL does not fit at 3 mm: reported
    # the container moved with the tongue, and the particles with it
    assert s["max wall displacement (mm)"] > 0.1
    # at the end: the skin's own points against the container at rest; the maximum is over every step
    end = 1e3 * np.linalg.norm(sc.state.skin_points["lumen"] - sc.container_start, axis=1).max()
    assert s["wall displacement at the end (mm)"] == pytest.approx(end, abs=1e-3)
    assert s["max wall displacement (mm)"] >= s["wall displacement at the end (mm)"]
    assert np.abs(x - x0).max() > 0
    assert s["substeps"] >= 2 and s["max particle speed (m/s)"] > 0
    # the default drives the tongue by inverse tracking of probes/invTargetPos (the paper's method)
    assert s["excitations"] == "inverse" and set(s["tracking error RMS, max (mm)"]) == {"node 919", "node 873", "node 859"}
    assert s["peak excitations"] and "skipped exciters" not in s
    assert s["bolus centroid x start, end (mm)"][0] == pytest.approx(1e3 * x0[:, 0].mean(), abs=1e-3)
    info = describe_usd(out)
    prims = {p["path"].split("/")[-1]: p for p in info["prims"]}
    assert {"airway", "tongue", "bolus", "epiglottis", "softpalate", "maxilla", "jaw", "palate", "face"} <= set(prims)
    assert prims["softpalate"]["samples"] == 3
    assert s["skin self-crossings at the end"] >= 0 and s["velopharyngeal gap min (mm)"] < 0.2  # b ≈ 1: down
    assert s["skin masters"] == ["tongue", "softpalate", "maxilla", "jaw", "palate", "face"]
    assert set(s["max contacts per pair"]) <= {"maxilla → tongue", "tongue nodes → jaw", "softpalate nodes → tongue",
                                               "tongue nodes → softpalate"}
    assert prims["bolus"]["samples"] == 3 and prims["airway"]["samples"] == 3
    # issue 14's goals per frame: the passage under the (lowered) velum, folds, particles outside the lumen
    lo, hi = s["velar port area min, max (mm²)"]
    assert 50 < lo <= hi < 120
    whole, under = s["skin self-crossings max over frames (whole, under the palate)"]
    assert 0 <= under <= whole < 100 and s["particles outside the lumen max over frames"] == 0
    custom = {(c["path"].split("/")[-1], c["name"]) for c in info["custom"]}
    assert {("airway", "warpskin:velar_port_area_m2"), ("bolus", "warpskin:outside_lumen")} <= custom


def test_swallow_bad_input(wp, airway_data, tmp_path):
    d = str(airway_data)
    with pytest.raises(InputError, match="airway data was not found"):
        run_scene("swallow", duration=0.005, params={"data": str(tmp_path / "nowhere")})
    with pytest.raises(InputError, match="unknown parameter"):
        run_scene("swallow", duration=0.005, params={"data": d, "bolus": 3})
    with pytest.raises(InputError, match="liquid must be one of"):
        run_scene("swallow", duration=0.005, params={"data": d, "liquid": "syrup"})
    with pytest.raises(InputError, match="epiglottis = 'tilt' is not one of 'obstacle', 'drop'"):  # Param choices
        run_scene("swallow", duration=0.005, params={"data": d, "epiglottis": "tilt"})
    with pytest.raises(InputError, match=r"dx = -0.001 m is outside \[0.0001, 0.05\] m"):  # Param range
        run_scene("swallow", duration=0.005, params={"data": d, "dx": -1e-3})
    with pytest.raises(InputError, match="viscosity = -1 Pa s is outside >= 0"):
        run_scene("swallow", duration=0.005, params={"data": d, "viscosity": -1.0})
    with pytest.raises(InputError, match="no particle of spacing dx = 20 mm fits"):
        run_scene("swallow", duration=0.005, params={"data": d, "dx": 0.02})
    with pytest.raises(InputError, match="contact changes the tongue's system every step, so it needs refactor_every=1"):
        run_scene("swallow", duration=0.005, params={"data": d, "refactor_every": 10})
    with pytest.raises(InputError, match=r"contact_margin = 0 m is outside >= 1e-06 m"):
        run_scene("swallow", duration=0.005, params={"data": d, "contact_margin": 0.0})
    with pytest.raises(InputError, match=r"contact_spacing = -0.001 m is outside >= 1e-06 m"):
        run_scene("swallow", duration=0.005, params={"data": d, "contact_spacing": -1e-3})
    with pytest.raises(InputError, match="excitations = 'replay' is not one of 'inverse', 'probe'"):
        run_scene("swallow", duration=0.005, params={"data": d, "excitations": "replay"})
    (tmp_path / "tg.txt").write_text("0 1 1\nLinear 6 explicit\n0 1 2 3 4 5 6\n")
    with pytest.raises(InputError, match=r"tg.txt:2: 6 values per knot; expected 3 × 3"):
        run_scene("swallow", duration=0.005, params={"data": d, "targets": str(tmp_path / "tg.txt")})


def signed_distances_to_open_mesh(points, faces, q):
    """Signed distance (n,) of the points q to an open triangle mesh, NumPy, independent of Warp: the
    distance to the closest point on any face (Ericson's Voronoi-region test), with the sign of
    (q − c)·n of that face (of faces tied for closest, the one with the largest |(q − c)·n|):
    positive on the side the face normals point to."""
    A, B, C = (points[faces[:, k]] for k in range(3))
    n = np.cross(B - A, C - A)
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    out = np.empty(len(q))
    for s in range(0, len(q), 16):
        p = q[s:s + 16, None, :]
        ab, ac = B - A, C - A
        d1, d2 = ((ab * (p - A)).sum(-1), (ac * (p - A)).sum(-1))
        d3, d4 = ((ab * (p - B)).sum(-1), (ac * (p - B)).sum(-1))
        d5, d6 = ((ab * (p - C)).sum(-1), (ac * (p - C)).sum(-1))
        va, vb, vc = d3 * d6 - d5 * d4, d5 * d2 - d1 * d6, d1 * d4 - d3 * d2
        with np.errstate(divide="ignore", invalid="ignore"):
            den = va + vb + vc
            c = A + (vb / den)[..., None] * ab + (vc / den)[..., None] * ac
            for mask, e0, e1, t in (((vc <= 0) & (d1 >= 0) & (d3 <= 0), A, B, d1 / (d1 - d3)),
                                    ((vb <= 0) & (d2 >= 0) & (d6 <= 0), A, C, d2 / (d2 - d6)),
                                    ((va <= 0) & (d4 >= d3) & (d5 >= d6), B, C, (d4 - d3) / ((d4 - d3) + (d5 - d6)))):
                c = np.where(mask[..., None], e0 + t[..., None] * (e1 - e0), c)
        for mask, v in (((d1 <= 0) & (d2 <= 0), A), ((d3 >= 0) & (d4 <= d3), B), ((d6 >= 0) & (d5 <= d6), C)):
            c = np.where(mask[..., None], v, c)
        r = p - c
        d = np.linalg.norm(r, axis=-1)
        dn = (r * n).sum(-1)
        tied = d <= d.min(1, keepdims=True) * (1 + 1e-9)
        pick = np.where(tied, np.abs(dn), -1.0).argmax(1)
        rows = np.arange(len(d))
        out[s:s + 16] = np.sign(dn[rows, pick]) * d[rows, pick]
    return out


def test_palate_contact_keeps_the_tongue_below_the_maxilla(wp, airway_data):
    """19 solid steps (0.095 s) of the swallow with the compressible (penalty-only) tongue: without
    contact the rising tongue passes 3.9 mm through the maxilla (teeth and anterior palate) by then;
    with contact its surface vertices stay on the right side of the maxilla within 0.3 mm, by an
    independent NumPy distance to the open maxilla mesh (normals out of the bone). (ArtiSynth's
    incompressible tongue, the default, does not reach the maxilla by then.)"""
    from warpskin.io.artisynth import load_rigid_meshes
    from warpskin.recorder import Recorder
    from warpskin.scenes.swallow import SCENE
    from warpskin.skinning.distance_weights import fem_surface

    maxilla = load_rigid_meshes(airway_data, ["maxilla"])["maxilla"].mesh
    depth, scenes = {}, {}
    for contact in (False, True):
        sc = SCENE(data=str(airway_data), dx=DX, epiglottis="drop", contact=contact, contacts="maxilla",
                   excitations="probe", incompressibility="off")
        sc.setup(Recorder())
        for k in range(19):
            sc.step_tongue(sc.dt)
            sc.time = (k + 1) * sc.dt
        surface = np.unique(fem_surface(sc.tongue.hexes))
        sd = signed_distances_to_open_mesh(maxilla.points, maxilla.faces, sc.state.node_q[surface])
        depth[contact], scenes[contact] = max(0.0, -sd.min()), sc
    print(f"tongue behind the maxilla at t = 0.095 s: {1e3 * depth[False]:.3f} mm without contact, "
          f"{1e3 * depth[True]:.3f} mm with")
    assert depth[False] > 2.0e-3  # the bound below is not met without contact
    assert depth[True] < 0.3e-3
    on = scenes[True]
    s = on.summary()
    assert on.solver.refactor_every == 1 and s["contact"] and s["tongue refactor_every"] == 1
    assert s["tongue integrator"] == "backward-euler"  # the penalty-only tongue of this test (trapezoidal with hard incompressibility)
    assert s["max tongue contacts"] > 0 and len(on.solver.last_contacts["gap"]) > 0  # active now
    assert s["smallest contact gap (mm)"] > -0.3
    assert scenes[False].solver.refactor_every == 10 and not scenes[False].solver.contact_pairs


def test_swallow_two_way_puts_liquid_forces_on_the_skin(wp, airway_data):
    from warpskin.scenes.swallow import SCENE
    from warpskin.recorder import Recorder

    sc = SCENE(data=str(airway_data), dx=DX, max_speed=0.5, two_way=True, epiglottis="drop")
    sc.setup(Recorder())
    assert "epiglottis" not in sc.walls and sc.coupling is not None
    sc.step(0.0025)
    f = sc.control.skin_forces["lumen"]
    assert f.shape == sc.lumen.container.points.shape and np.isfinite(f).all()
    # the liquid touches the wall only near the bolus: forces there, none at the pharynx floor cut
    touched = np.linalg.norm(f, axis=1) > 0
    assert touched.any() and sc.lumen.container.points[touched, 0].min() > sc.lumen.x_lip - 3 * DX
    assert sc.summary()["leaks"] == 0


def test_swallow_with_skin_self_contact_wires_its_rows_into_the_tongue_step(wp, airway_data):
    """Two solid steps with ``self_contact``: the solver is a SelfContactSolver on the lumen's own
    triangles, its rows enter the step (the lumen's walls near each other under the velum and in the
    pharynx at t = 0) and the summary reports them; the lumen stays free of folds under the palate.
    (The 1 s effect is measured in docs/airway.md: docs/experiments/swallow_goals.py.)"""
    from warpskin.recorder import Recorder
    from warpskin.scenes.swallow import SCENE
    from warpskin.skin_contact import SelfContactSolver

    sc = SCENE(data=str(airway_data), dx=DX, epiglottis="drop", self_contact=2e-3, smoothing=4e-3,
               contacts="maxilla,jaw")
    sc.setup(Recorder())
    assert isinstance(sc.solver, SelfContactSolver)
    assert len(sc.self_contact.faces) == int((sc.lumen.container.faces < len(sc.lumen.main_vertices)).all(1).sum())
    for k in (1, 2):
        sc.step(sc.dt)
        sc.time = k * sc.dt
    sc.record(Recorder(), sc.time)
    s = sc.summary()
    rows, edge_rows, gap = s["skin self-contacts max rows (vertex–triangle, edge–edge), min gap (mm)"]
    assert rows > 0 and edge_rows > 0 and gap > -1.0
    assert s["skin self-crossings max over frames (whole, under the palate)"][1] == 0
