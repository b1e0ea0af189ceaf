"""Area functions: plane sections of tubes with known polygonal areas, and the ArtiSynth airway."""

import numpy as np
import pytest

from warpskin.acoustics.areas import area_function, centreline_planes, read_centreline
from warpskin.acoustics.contours import chain_segments, clip_to_rectangle, polygon_signed_area
from warpskin.errors import InputError


def ngon_area(n, a, b):
    """Area of the n-gon inscribed in an ellipse of semi-axes a, b (affine image of a regular n-gon)."""
    return 0.5 * n * a * b * np.sin(2 * np.pi / n)


def tube_mesh(ring_centres, ring_u, ring_v, a, b, n=24, cap=False):
    """Open tube: rings of n points c + a cosθ u + b sinθ v, consecutive rings joined by quads."""
    th = 2 * np.pi * np.arange(n) / n
    pts = []
    for c, u, v in zip(ring_centres, ring_u, ring_v):
        pts.append(c[None] + a * np.cos(th)[:, None] * u[None] + b * np.sin(th)[:, None] * v[None])
    pts = np.concatenate(pts)
    faces = []
    for r in range(len(ring_centres) - 1):
        for k in range(n):
            i0, i1 = r * n + k, r * n + (k + 1) % n
            j0, j1 = i0 + n, i1 + n
            faces += [[i0, i1, j1], [i0, j1, j0]]
    faces = np.array(faces)
    if cap:
        base = len(pts)
        pts = np.concatenate([pts, ring_centres[[0, -1]]])
        last = (len(ring_centres) - 1) * n
        for k in range(n):
            faces = np.concatenate([faces, [[base, (k + 1) % n, k], [base + 1, last + k, last + (k + 1) % n]]])
    return pts, faces


def straight_tube(length, a, b, rings=11, n=24, **kw):
    z = np.linspace(0, length, rings)
    c = np.stack([np.zeros_like(z), np.zeros_like(z), z], 1)
    ex = np.tile([1.0, 0, 0], (rings, 1))
    ey = np.tile([0, 1.0, 0], (rings, 1))
    return tube_mesh(c, ex, ey, a, b, n, **kw)


def test_cylinder_areas_exact(wp):
    r, n = 0.01, 24
    pts, faces = straight_tube(0.1, r, r, n=n)
    line = np.array([[0, 0, 0.005], [0, 0, 0.095]])
    af = area_function(pts, faces, line, n_planes=20)
    assert af.areas.shape == (20,)
    np.testing.assert_allclose(af.areas, ngon_area(n, r, r), rtol=1e-5)
    assert all(reg.status == "enclosing" for reg in af.regions)
    assert af.length == pytest.approx(0.09)


def test_elliptic_tube_and_oblique_plane(wp):
    a, b, n = 0.012, 0.005, 32
    pts, faces = straight_tube(0.1, a, b, n=n)
    line = np.array([[0, 0, 0.01], [0, 0, 0.09]])
    af = area_function(pts, faces, line, n_planes=7)
    np.testing.assert_allclose(af.areas, ngon_area(n, a, b), rtol=1e-5)
    # a plane tilted by 30° about the minor (y) axis cuts a prism in a polygon stretched by 1/cos
    tilt = np.radians(30)
    d = np.array([np.sin(tilt), 0, np.cos(tilt)])
    line2 = np.stack([np.array([0, 0, 0.05]) - 0.001 * d, np.array([0, 0, 0.05]) + 0.001 * d])
    af2 = area_function(pts, faces, line2, n_planes=3)
    np.testing.assert_allclose(af2.areas, ngon_area(n, a, b) / np.cos(tilt), rtol=1e-5)


def test_bent_tube_areas(wp):
    # a quarter torus: rings in planes through the bend axis; the centreline runs through the ring centres
    big, r, n, rings = 0.05, 0.008, 24, 19
    phi = np.linspace(0, np.pi / 2, rings)
    c = np.stack([big * np.cos(phi), np.zeros(rings), big * np.sin(phi)], 1)
    radial = np.stack([np.cos(phi), np.zeros(rings), np.sin(phi)], 1)
    ey = np.tile([0, 1.0, 0], (rings, 1))
    pts, faces = tube_mesh(c, radial, ey, r, r, n)
    # planes on the interior ring centres (bisector normals) cut exactly the ring polygons
    af = area_function(pts, faces, c[1:-1], n_planes=rings - 2)
    np.testing.assert_allclose(af.areas[1:-1], ngon_area(n, r, r), rtol=1e-5)
    # the end planes are normal to the end chords: a slightly oblique cut, within the discretisation
    assert np.all(np.abs(af.areas[[0, -1]] / ngon_area(n, r, r) - 1) < 2e-3)
    # planes between rings: a polygon between the rings, area within the discretisation
    mid = 0.5 * (c[1:] + c[:-1])
    af2 = area_function(pts, faces, mid[2:-2], n_planes=5)
    assert np.all(np.abs(af2.areas / (np.pi * r * r) - 1) < 0.02)


def test_island_open_contours_miss_and_rectangle(wp):
    n = 24
    po, fo = straight_tube(0.1, 0.02, 0.02, n=n)
    pi_, fi = straight_tube(0.1, 0.005, 0.005, n=n, cap=True)
    pi_[:, 0] += 0.01  # an island off the centreline, inside the outer tube
    pts = np.concatenate([po, pi_])
    faces = np.concatenate([fo, fi + len(po)])
    line = np.array([[0, 0, -0.03], [0, 0, 0.11]])  # extends past both open ends
    af = area_function(pts, faces, line, n_planes=8, floor=1e-9)
    inside = (af.planes.centres[:, 2] > 0) & (af.planes.centres[:, 2] < 0.1)
    np.testing.assert_allclose(af.areas[inside], ngon_area(n, 0.02, 0.02) - ngon_area(n, 0.005, 0.005), rtol=1e-5)
    assert np.all(af.areas[~inside] == 1e-9)  # planes that miss: the floor
    assert [r.status for r, i in zip(af.regions, inside) if not i] == ["miss"] * 3
    # the ArtiSynth rule adds the island instead
    af_sum = area_function(pts, faces, line, n_planes=8, mode="sum")
    np.testing.assert_allclose(af_sum.areas[inside], ngon_area(n, 0.02, 0.02) + ngon_area(n, 0.005, 0.005), rtol=1e-5)
    # a finite plane smaller than the section: clipped ('close') or dropped ('ignore', ArtiSynth)
    rect = (0.02, 0.01)
    af_c = area_function(po, fo, line, n_planes=8, rectangle=rect)
    np.testing.assert_allclose(af_c.areas[inside], 0.02 * 0.01, rtol=1e-6)
    af_i = area_function(po, fo, line, n_planes=8, rectangle=rect, open_contours="ignore")
    assert np.all(af_i.areas == 1e-10)


def test_open_contour_closed_by_chord(wp):
    # a half-pipe (open mesh): each section is an open arc; closing it by the chord gives the n-gon half
    n, r = 24, 0.01
    th = np.pi * np.arange(n + 1) / n
    z = np.linspace(0, 0.1, 6)
    pts = np.array([[r * np.cos(t), r * np.sin(t), zz] for zz in z for t in th])
    faces = []
    m = n + 1
    for j in range(len(z) - 1):
        for k in range(n):
            i0, i1 = j * m + k, j * m + k + 1
            faces += [[i0, i1, i1 + m], [i0, i1 + m, i0 + m]]
    line = np.array([[0, 0.004, 0.01], [0, 0.004, 0.09]])
    af = area_function(pts, np.array(faces), line, n_planes=4)
    np.testing.assert_allclose(af.areas, 0.5 * n * r * r * np.sin(np.pi / n), rtol=1e-5)
    assert all(reg.n_open == 1 for reg in af.regions)
    af_i = area_function(pts, np.array(faces), line, n_planes=4, open_contours="ignore")
    assert np.all(af_i.areas == 1e-10)


def test_chaining_and_clipping_helpers():
    # a square cut into 4 segments given in scrambled order and mixed directions
    sq = np.array([[0, 0], [1, 0], [1, 1], [0, 1]], float)
    uv = np.array([[*sq[1], *sq[2]], [*sq[0], *sq[1]], [*sq[0], *sq[3]], [*sq[3], *sq[2]]])
    # end k of each segment lies on an edge id; shared ids: corner points 0..3
    edges = np.array([[1, 2], [0, 1], [0, 3], [3, 2]])
    (c,) = chain_segments(uv, edges)
    assert c.closed and abs(polygon_signed_area(c.points)) == pytest.approx(1.0)
    clipped = clip_to_rectangle(sq - 0.5, 0.25, 1.0)
    assert abs(polygon_signed_area(clipped)) == pytest.approx(0.5)


def test_planes_at_equal_arc_length_and_bad_input():
    line = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 1.0]])
    pl = centreline_planes(line, 5)
    np.testing.assert_allclose(pl.centres, [[0, 0, 0], [0.5, 0, 0], [1, 0, 0], [1, 0, 0.5], [1, 0, 1]], atol=1e-12)
    np.testing.assert_allclose(pl.normals[2], np.array([1, 0, 1]) / np.sqrt(2))  # bisector at the vertex
    np.testing.assert_allclose(np.cross(pl.axis_u, pl.axis_v), pl.normals, atol=1e-12)
    with pytest.raises(InputError, match="centreline"):
        centreline_planes(np.zeros((1, 3)))
    with pytest.raises(InputError, match="n_planes"):
        centreline_planes(line, 1)


# ArtiSynth AirwayXsectionDemo.PlaneInfo (x, z) mm, lips -> hypopharynx (data README 8.3)
ARTISYNTH_CENTRELINE_MM = [
    (50.6, 97.7), (59.5, 104.6), (70.7, 111.6), (84.55, 117.9), (105.1, 117.0), (120.8, 109.3),
    (129.6, 100.9), (136.9, 85.22), (138.16, 74.64), (139.01, 63.64), (136.04, 44.996),
]  # fmt: skip
# README 8.3 "wall area" (mm²), our independent re-implementation reference, planes 0..19
README_WALL_MM2 = [
    60.9, 204.1, 164.3, 146.9, 201.8, 230.1, 216.7, 220.4, 201.3, 168.5,
    161.1, 169.5, 208.4, 276.0, 278.3, 285.3, 154.5, 135.4, 272.7, 332.8,
]  # fmt: skip
README_BODY_MM2 = {16: 37.9, 17: 85.8}


def artisynth_airway(airway_data):
    from warpskin.io.trimesh import read_obj

    # the OBJ is stored in metres (data README 2); the demo scales it to mm, we keep SI
    mesh = read_obj(airway_data / "airway" / "badinairwaylips_morphed_n.obj")
    line = np.array([[x, 0.0, z] for x, z in ARTISYNTH_CENTRELINE_MM]) * 1e-3
    return mesh, line


def test_artisynth_airway_areas(wp, airway_data, tmp_path):
    mesh, line = artisynth_airway(airway_data)
    assert len(mesh.points) == 8064
    af = area_function(mesh.points, mesh.faces, line, n_planes=20, rectangle=(0.04, 0.05), open_contours="ignore", mode="sum")
    ref_sum = np.array(README_WALL_MM2) + np.array([README_BODY_MM2.get(i, 0.0) for i in range(20)])
    mm2 = af.areas * 1e6
    assert np.all(af.areas > 1e-10)  # 20 positive areas
    # ArtiSynth's rule (sum of closed contours in the 40x50 mm rectangle) against the README table
    np.testing.assert_allclose(mm2, ref_sum, rtol=0, atol=0.1)
    assert af.length == pytest.approx(0.147769, rel=1e-5)
    # the region around the centreline (islands subtracted), the default: positive, never above the sum
    af2 = area_function(mesh.points, mesh.faces, line, n_planes=20)
    assert np.all(af2.areas > 1e-6) and np.all(af2.areas <= af.areas + 1e-9)
    # the separate closed body is not around the centreline: the region is the wall column
    np.testing.assert_allclose(af2.areas * 1e6, README_WALL_MM2, rtol=0, atol=0.1)
    assert [r.status for r in af2.regions] == ["enclosing"] * 20
    # the centreline file reader gives the same line ('x z' rows in mm)
    f = tmp_path / "c.txt"
    f.write_text("# x z (mm)\n" + "\n".join(f"{x} {z}" for x, z in ARTISYNTH_CENTRELINE_MM))
    np.testing.assert_allclose(read_centreline(f, scale=1e-3), line)


def test_recentre_moves_planes_onto_the_axis(wp):
    pts, faces = straight_tube(0.1, 0.01, 0.01, n=32)
    line = np.array([[0.004, 0, 0.01], [0.004, 0, 0.09]])  # parallel to the axis, 4 mm off
    af = area_function(pts, faces, line, n_planes=5, recentre=1)
    np.testing.assert_allclose(af.planes.centres[:, :2], 0.0, atol=1e-6)
    np.testing.assert_allclose(af.areas, ngon_area(32, 0.01, 0.01), rtol=1e-5)


def test_skin_voice_follows_a_deforming_tube(wp):
    from warpskin.acoustics.voice import SkinVoice

    pts, faces = straight_tube(0.17, 0.01, 0.01, n=16, rings=18)
    line = np.array([[0, 0, 0.0005], [0, 0, 0.1695]])
    voice = SkinVoice(faces, len(pts), line, n_planes=20)
    out = []
    for k in range(6):  # the tube narrows by 30 % over six 10 ms frames
        s = 1.0 - 0.05 * k
        out.append(voice.step(pts * [s, s, 1.0], 0.01))
        np.testing.assert_allclose(voice.area_function.areas, ngon_area(16, 0.01 * s, 0.01 * s), rtol=1e-4)
    audio = np.concatenate(out)
    assert audio.shape == (6 * 441,) and np.isfinite(audio).all() and audio.std() > 0


def test_centre_outside_every_contour_uses_the_nearest(wp):
    n = 24
    pa, fa = straight_tube(0.1, 0.005, 0.005, n=n)
    pb, fb = straight_tube(0.1, 0.008, 0.008, n=n)
    pa[:, 0] -= 0.02  # two separate tubes; the centreline runs between them, nearer the small one
    pb[:, 0] += 0.03
    pts, faces = np.concatenate([pa, pb]), np.concatenate([fa, fb + len(pa)])
    line = np.array([[0, 0, 0.02], [0, 0, 0.08]])
    af = area_function(pts, faces, line, n_planes=3)
    assert [r.status for r in af.regions] == ["nearest"] * 3
    np.testing.assert_allclose(af.areas, ngon_area(n, 0.005, 0.005), rtol=1e-5)


def test_follow_keeps_the_lumen_when_another_contour_comes_around_the_centreline(wp):
    """Two tubes: the lumen (r 5 mm, 8 mm off the centreline) and a wide one (r 15 mm) that slides over the
    centreline point. Fixed query point: the region jumps to the wide tube. ``follow``: it stays on the lumen
    (the area of its known n-gon), and follow with recentre is refused."""
    from warpskin.acoustics.areas import AreaFunctionTracker

    n = 24
    pa, fa = straight_tube(0.1, 0.005, 0.005, n=n)
    pb, fb = straight_tube(0.1, 0.015, 0.015, n=n)
    pa[:, 0] += 0.008
    pts, faces = np.concatenate([pa, pb]), np.concatenate([fa, fb + len(pa)])
    line = np.array([[0, 0, 0.02], [0, 0, 0.08]])
    lumen, wide = ngon_area(n, 0.005, 0.005), ngon_area(n, 0.015, 0.015)
    shifts = [-0.05, -0.03, -0.02, -0.013]  # the wide tube's x offset per frame: it comes around the centreline
    got = {}
    for follow in (False, True):
        tr = AreaFunctionTracker(faces, len(pts), line, 3, follow=follow)
        got[follow] = []
        for dx in shifts:
            p = pts.copy()
            p[len(pa):, 0] += dx
            got[follow].append(tr.update(p).areas)
    np.testing.assert_allclose(got[False][0], lumen, rtol=1e-5)  # nearest: the lumen
    np.testing.assert_allclose(got[False][-1], wide, rtol=1e-5)  # the wide tube now encloses the point
    for a in got[True]:
        np.testing.assert_allclose(a, lumen, rtol=1e-5)
    with pytest.raises(InputError, match="follow=True needs recentre=0"):
        AreaFunctionTracker(faces, len(pts), line, 3, follow=True, recentre=1)


def test_skin_voice_smooth_interpolation_has_no_wall_click(wp):
    """A tube that narrows fast for three 10 ms frames and then widens back: 'linear' moves the areas at a
    constant rate within each frame, so dA/dt reverses in one sample and the moving-wall term clicks;
    'smooth' (the quadratic B-spline through the frames) ends each frame at the midpoint of the last two
    frames' areas and keeps dA/dt continuous, so the largest sample-to-sample jump of the sound is smaller."""
    from warpskin.acoustics.synth import resample_areas
    from warpskin.acoustics.voice import SkinVoice

    pts, faces = straight_tube(0.17, 0.01, 0.01, n=16, rings=18)
    line = np.array([[0, 0, 0.0005], [0, 0, 0.1695]])
    scales = [1.0] * 8 + [0.85, 0.7, 0.55, 0.7, 0.85] + [1.0] * 6
    jumps = {}
    for mode in ("linear", "smooth"):
        voice = SkinVoice(faces, len(pts), line, n_planes=20, interpolation=mode)
        out, prev = [], None
        for s in scales:
            out.append(voice.step(pts * [s, s, 1.0], 0.01))
            a = np.maximum(voice.area_function.areas, voice.min_area)
            if mode == "smooth" and prev is not None:  # the tube ends the frame at the midpoint of the last two
                np.testing.assert_allclose(voice.synth._areas, resample_areas(0.5 * (prev + a)[None], voice.synth.n_cells),
                                           rtol=1e-12)
            prev = a
        x = np.concatenate(out)
        assert np.isfinite(x).all() and x.shape == (len(scales) * 441,)
        jumps[mode] = np.abs(np.diff(x[8 * 441 :])).max() / np.abs(np.diff(x[4 * 441 : 8 * 441])).max()
    assert jumps["smooth"] < 0.7 * jumps["linear"], jumps
    with pytest.raises(InputError, match="interpolation must be"):
        SkinVoice(faces, len(pts), line, interpolation="cubic")


def test_area_hint_keeps_the_lumen_when_the_centre_falls_outside_it():
    # a C-shaped lumen (open: closed by its chord) whose chord-closed polygon does not contain the point
    # the region is looked for around, and a 1 mm² fragment next to that point. Without a hint the
    # nearest contour is the fragment; with the previous region's area as the hint, the lumen.
    from warpskin.acoustics.contours import Contour, polygon_signed_area, region_area

    th = np.linspace(0.3, 2 * np.pi - 0.3, 60)
    outer = np.c_[0.01 * np.cos(th), 0.01 * np.sin(th)]
    inner = np.c_[0.006 * np.cos(th[::-1]), 0.006 * np.sin(th[::-1])]
    c_shape = np.vstack([outer, inner])
    frag = np.array([[0.0075, -0.0005], [0.0085, -0.0005], [0.0085, 0.0005], [0.0075, 0.0005]])
    cs = [Contour(c_shape, closed=False), Contour(frag, closed=True)]
    centre = np.array([0.0072, 0.0])  # in the C's mouth: inside neither polygon
    A_lumen = abs(polygon_signed_area(c_shape))
    assert region_area(cs, centre=centre).area == pytest.approx(1e-6)
    r = region_area(cs, centre=centre, area_hint=0.9 * A_lumen)
    assert r.area == pytest.approx(A_lumen) and r.members == ((0, 1),)
    # a hint no contour is near (a real change of more than 4x) falls back to the plain rule
    assert region_area(cs, centre=centre, area_hint=100 * A_lumen).area == pytest.approx(1e-6)
