"""The skinning benchmark runs end to end and its Warp results agree with its NumPy reference."""

import json

from warpskin.cli import main


def test_bench_skinning_json_agrees_with_numpy(wp, capsys):
    assert main(["bench", "skinning", "--vertices", "2000", "--frames", "8", "--repeat", "1", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    cases = {r["case"] for r in out["results"]}
    assert cases == {"linear", "dual-quaternion", "dib", "point", "mixed", "scatter"}
    for r in out["results"]:
        assert r["rel_err"] < 1e-5, r
        assert r["Mvert/s"] > 0 and r["numpy_ms"] > 0


def test_bench_rejects_too_few_frames(wp, capsys):
    assert main(["bench", "skinning", "--vertices", "100", "--frames", "2"]) == 2
    assert "--frames" in capsys.readouterr().err


def test_direct_csr_tables_equal_the_validating_constructor():
    """The benchmark's O(V) tables for millions of vertices are make_skin_weights' tables exactly."""
    import numpy as np

    from warpskin.benchmarks.skinning import csr_weights, make_problem
    from warpskin.skinning import make_skin_weights

    for case in ("linear", "point", "mixed"):
        V, F = 500, 8
        _, master, w, _, _, X, _ = make_problem(V, F, case)
        m = master.ravel()
        vv = np.repeat(np.arange(V), 4)
        fr = m >= 0
        ref = make_skin_weights(V, num_frames=F, num_points=len(X), frames=(vv[fr], m[fr], w.ravel()[fr]),
                                points=(vv[~fr], -1 - m[~fr], w.ravel()[~fr]) if (~fr).any() else None)
        got = csr_weights(master, w, F, len(X))
        np.testing.assert_array_equal(got.start, ref.start)
        np.testing.assert_array_equal(got.master, ref.master)
        np.testing.assert_allclose(got.weight, ref.weight, rtol=0, atol=1e-15)
        np.testing.assert_allclose(got.base_weight, ref.base_weight, atol=1e-12)
