"""The acoustics benchmark runs end to end on a tiny workload (figures are not checked)."""

import argparse

import numpy as np

from warpskin.benchmarks import acoustics


def test_benchmark_smoke(wp, capsys, tmp_path):
    p = argparse.ArgumentParser()
    acoustics.add_arguments(p)
    args = p.parse_args(["--seconds", "0.02", "--repeat", "1", "--json", "--airway", str(tmp_path)])
    assert acoustics.main(args) == 0
    cap = capsys.readouterr()
    assert "realtime_factor" in cap.out and "skipped" in cap.err


def test_numpy_segments_match_kernel(wp):
    from warpskin.acoustics.areas import PlaneSectioner, centreline_planes

    # a closed octahedron cut by 3 planes: same segment end points (up to order) from both paths
    pts = np.array([[1, 0, 0], [-1, 0, 0], [0, 1, 0], [0, -1, 0], [0, 0, 1], [0, 0, -1]], float)
    faces = np.array([[0, 2, 4], [2, 1, 4], [1, 3, 4], [3, 0, 4], [2, 0, 5], [1, 2, 5], [3, 1, 5], [0, 3, 5]])
    planes = centreline_planes(np.array([[0.1, 0.05, -0.5], [0.1, 0.05, 0.5]]), 3)
    ref = acoustics.numpy_segments(pts, faces, planes)
    sec = PlaneSectioner(faces, len(pts))
    sec.set_points(pts)
    for (uv, _), r in zip(sec.segments(planes), ref):
        a = np.sort(np.round(uv.reshape(-1, 2), 5), axis=0)
        b = np.sort(np.round(r.reshape(-1, 2), 5), axis=0)
        np.testing.assert_allclose(a, b, atol=1e-5)
