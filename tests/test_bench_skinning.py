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
