"""The lumen's section area in a cut plane (warpskin.airway_port): exact on prisms cut by tilted planes,
islands and parallel channels, the window; on the data against a winding-number count on a grid."""

import math

import numpy as np
import pytest

from warpskin import InputError
from warpskin.airway_port import PORT_CENTRE, PORT_NORMAL, VelarPort, section_area


def prism(n=24, r=0.01, length=0.06, centre=(0.0, 0.0), rings=7):
    """An open n-gon tube along z (radius r to its corners, z from −length/2 to +length/2), its side
    quads split into two triangles each. Returns points (V, 3), faces (M, 3)."""
    a = 2 * np.pi * np.arange(n) / n
    z = np.linspace(-length / 2, length / 2, rings)
    P = np.array([[centre[0] + r * math.cos(t), centre[1] + r * math.sin(t), zz] for zz in z for t in a])
    F = []
    for k in range(rings - 1):
        for i in range(n):
            a0, a1, b0, b1 = k * n + i, k * n + (i + 1) % n, (k + 1) * n + i, (k + 1) * n + (i + 1) % n
            F += [[a0, a1, b1], [a0, b1, b0]]
    return P, np.array(F)


def ngon_area(n, r):
    return 0.5 * n * r * r * math.sin(2 * np.pi / n)


@pytest.mark.parametrize("tilt_deg", [0.0, 25.0, 50.0])
def test_a_tilted_plane_cuts_a_prism_in_its_polygon_over_cos(wp, tilt_deg):
    # each side quad is planar, so the section is exactly the n-gon stretched by 1/cos(tilt)
    P, F = prism()
    th = math.radians(tilt_deg)
    s = section_area(P, F, (0.001, 0.0, 0.002), (math.sin(th), 0.0, math.cos(th)), window=(0.1, 0.1))
    assert s.status == "open" and len(s.contours) == 1 and s.n_open == 0
    assert s.area == pytest.approx(ngon_area(24, 0.01) / math.cos(th), rel=2e-5)


def test_islands_subtract_parallel_channels_add_and_the_window_leaves_far_parts_out(wp):
    outer, inner, side, far = prism(r=0.01), prism(n=12, r=0.004), prism(r=0.005, centre=(0.025, 0)), \
        prism(r=0.005, centre=(0.0, 0.08))
    parts = [outer, inner, side, far]
    off = np.cumsum([0] + [len(p[0]) for p in parts])
    P = np.concatenate([p[0] for p in parts])
    F = np.concatenate([p[1] + o for p, o in zip(parts, off)])
    s = section_area(P, F, (0, 0, 0), (0, 0, 1), window=(0.1, 0.06))
    # the annulus (outer minus the island) plus the channel beside it; the tube at y = 80 mm is outside the window
    want = ngon_area(24, 0.01) - ngon_area(12, 0.004) + ngon_area(24, 0.005)
    assert s.area == pytest.approx(want, rel=2e-5) and len(s.contours) == 4
    # the window cuts the side channel in half exactly at its axis (u = 25 mm): half of it counts
    s2 = section_area(P, F, (0, 0, 0), (0, 0, 1), window=(0.05, 0.06))
    assert s2.area == pytest.approx(want - 0.5 * ngon_area(24, 0.005), rel=2e-5)
    # a plane beyond the tubes' ends meets nothing
    assert section_area(P, F, (0, 0, 0.05), (0, 0, 1)).status == "miss"


def test_bad_plane_and_window_are_refused(wp):
    P, F = prism()
    with pytest.raises(InputError, match="normal"):
        section_area(P, F, (0, 0, 0), (0, 0, 0))
    with pytest.raises(InputError, match="window"):
        section_area(P, F, (0, 0, 0), (0, 0, 1), window=(0.01, -1))


def test_velar_port_on_the_data_matches_a_winding_number_count(wp, airway_data):
    """The port of the capped lumen at rest (palate up) and with the palate down, against the number
    of points of a 0.25 mm grid of the plane's window that the lumen's winding number says are inside."""
    from warpskin.airway import build_upper_airway
    from warpskin.geometry import points_inside

    ua = build_upper_airway(airway_data, lumen=True, epiglottis=False)
    faces = ua.lumen.container.faces
    port = VelarPort(faces, len(ua.lumen.container.points))
    st = ua.state()
    n = PORT_NORMAL
    v = np.array([0.0, 1.0, 0.0])
    u = np.cross(v, n)
    h = 2.5e-4
    g = np.arange(-0.015 + h / 2, 0.015, h)
    gv = np.arange(-0.02 + h / 2, 0.02, h)
    Q = PORT_CENTRE + g[:, None, None] * u + gv[None, :, None] * v
    got = []
    for pts in (ua.lumen.container.points, st.skin_points["lumen"]):
        s = port.area(pts)
        grid = points_inside(pts, faces, Q.reshape(-1, 3)).sum() * h * h
        assert s.area == pytest.approx(grid, rel=0.03)
        got.append(s.area)
    # the velum down narrows the passage under it to about a third
    assert 180e-6 < got[0] < 230e-6 and 50e-6 < got[1] < 90e-6
