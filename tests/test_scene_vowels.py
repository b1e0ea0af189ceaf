"""The vowels scene: postures by inverse tracking, the jaw about its condyles, areas, voice, Fig. 6."""

import math
import wave

import numpy as np
import pytest

from warpskin import InputError
from warpskin.runner import run_scene


def test_condyle_axis_is_the_symmetric_top_of_the_rami(airway_data):
    from warpskin.io.artisynth import load_rigid_meshes
    from warpskin.scenes.vowels import TMJ_OFFSET, condyle_axis

    jaw = load_rigid_meshes(airway_data, ["jaw"])["jaw"].mesh.points
    c, hinge = condyle_axis(jaw)
    assert c[0, 1] < 0 < c[1, 1]
    assert abs(c[0, 1] + c[1, 1]) < 1e-3 and abs(c[0, 2] - c[1, 2]) < 1e-3  # the mesh is left-right symmetric
    # the condyles are the posterior of the two summits of each ramus (the coronoid process is the other),
    # behind the sigmoid notch: between them the mandible's top dips by more than 5 mm
    right = jaw[jaw[:, 1] > 0]
    top_c = c[1] + [0, 0, TMJ_OFFSET]
    x_cor = right[np.argmax(right[:, 2]), 0]
    assert top_c[0] > x_cor + 0.015
    edges = np.arange(x_cor, top_c[0], 0.002)
    profile = [right[(right[:, 0] >= a) & (right[:, 0] < a + 0.002), 2].max() for a in edges]
    assert min(profile) < top_c[2] - 0.005
    assert abs(top_c[2] - right[:, 2].max()) < 0.003  # both summits reach about the same height
    assert hinge[1] == pytest.approx(0.0, abs=1e-3)


def test_vowel_targets_follow_fants_constrictions(wp, airway_data):
    from warpskin.acoustics import SkinVoice
    from warpskin.io.artisynth import airway_centreline, load_tongue
    from warpskin.io.trimesh import read_obj
    from warpskin.scenes.vowels import vowel_targets

    skin = read_obj(airway_data / "airway" / "badinairwaylips_morphed_n.obj")
    voice = SkinVoice(skin.faces, len(skin.points), airway_centreline(), lips_first=True)
    rest = voice.tracker.update(skin.points).areas
    X = load_tongue(airway_data).rest_points
    nodes = [873, 869, 927, 928]
    planes = voice.tracker.planes
    tgt = {v: vowel_targets(v, X, nodes, skin.points, skin.faces, planes, rest, max_move=0.03) for v in "ia"}
    d_i = tgt["i"][0] - X[nodes]
    d_a = tgt["a"][0] - X[nodes]
    # /i/: the blade and dorsum rise towards the hard palate, the root comes forward (−x); /a/: the root goes back
    assert d_i[0, 2] > 1e-3 and d_i[1, 2] > 1e-3
    assert d_i[2, 0] < -1e-3 and d_i[3, 0] < -1e-3
    assert d_a[2, 0] > 1e-3 and d_a[3, 0] > 1e-3
    # the gap law: g' = g (A_F / A_rest)^(1/β), the node moving by g − g' along the plane's sagittal axis
    for (t, info), v in zip(tgt.values(), "ia"):
        for j, r in enumerate(info):
            g_new = r["gap_mm"] * (r["fant_cm2"] / r["rest_cm2"]) ** (1 / 1.5)
            assert r["move_mm"] == pytest.approx(r["gap_mm"] - g_new, rel=1e-9)
            assert np.linalg.norm(t[j] - X[nodes[j]]) == pytest.approx(abs(r["move_mm"]) * 1e-3, rel=1e-9)
    # a tract already at Fant's areas needs no move
    fake = rest.copy()
    for r in tgt["i"][1]:
        fake[r["plane"]] = r["fant_cm2"] * 1e-4
    t0, _ = vowel_targets("i", X, nodes, skin.points, skin.faces, planes, fake)
    assert np.abs(t0 - X[nodes]).max() < 1e-12
    with pytest.raises(InputError, match="unknown vowel"):
        vowel_targets("e", X, nodes, skin.points, skin.faces, planes, rest)


def test_vowels_scene_opens_the_jaw_tracks_and_speaks(wp, airway_data, tmp_path):
    wav, chart, spec = tmp_path / "a.wav", tmp_path / "c.png", tmp_path / "s.png"
    s = run_scene("vowels", duration=0.1, params={"data": str(airway_data), "sequence": "a", "hold": 0.05,
                                                  "glide": 0.05, "wav": str(wav), "chart": str(chart),
                                                  "spectrogram": str(spec)})["scene_summary"]
    assert s["/a/ jaw opening (deg)"] == pytest.approx(6.0)
    # ArtiSynth's integrator for this tongue, with its hard volume constraints (all 740 hexes)
    from warpskin.dynamics.tongue import TONGUE_INTEGRATOR

    assert s["tongue"] == f"{TONGUE_INTEGRATOR} integrator, hard incompressibility on 740 elements"
    # the jaw-attached nodes ride on the rotating jaw (attachments are exact, not penalised)
    assert s["jaw-attached nodes: largest distance from the rigid jaw motion (mm)"] < 1e-6
    tf = s["/a/ F1-F3 transfer function (Hz)"]
    assert len(tf) == 3 and all(math.isfinite(f) for f in tf) and tf[0] < tf[1] < tf[2]
    res = s["/a/ tracking residual per node (mm)"]
    assert len(res) == 6 and all(math.isfinite(r) and r >= 0 for r in res.values())
    # 20 steps are too few to reach the posture: the scene says which targets are out and by how much
    if max(res.values()) > 1.0:
        assert "targets are more than 1 mm away" in s["/a/ not reached"]
    with wave.open(str(wav)) as w:
        assert w.getframerate() == 44100 and w.getnframes() == pytest.approx(0.1 * 44100, rel=0.05)
        x = np.frombuffer(w.readframes(w.getnframes()), dtype=np.int16)
    assert np.abs(x).max() > 0
    assert chart.stat().st_size > 1000 and spec.stat().st_size > 1000


def test_vowels_scene_bad_input(tmp_path):
    with pytest.raises(InputError, match="unknown vowel 'e'"):
        run_scene("vowels", duration=0.01, params={"sequence": "i,e"})
    with pytest.raises(InputError, match="jaw_open_deg"):
        run_scene("vowels", duration=0.01, params={"jaw_open_deg": 40.0})
    with pytest.raises(InputError, match="hold must be > 0"):
        run_scene("vowels", duration=0.01, params={"hold": 0.0})
    with pytest.raises(InputError, match="airway data was not found"):
        run_scene("vowels", duration=0.01, params={"data": str(tmp_path / "nowhere")})


def test_speech_postures_cli_refuses_bad_input(capsys):
    from warpskin.cli import main

    assert main(["speech", "postures", "--sequence", "i,e"]) != 0
    assert "unknown vowel 'e'" in capsys.readouterr().err
    assert main(["speech", "transition", "--hold", "-1"]) != 0
    assert "--hold must be > 0" in capsys.readouterr().err


def test_vowels_scene_tracks_the_area_function(wp, airway_data):
    # area targets (CI size: /i/, 20 steps, with the tongue-maxilla contact): the tracked planes' areas move
    # towards Fant's /i/ (mean |ln(A/A*)| falls from the rest tract's), the summary reports each plane
    s = run_scene("vowels", duration=0.1, params={"data": str(airway_data), "sequence": "i", "hold": 0.05,
                                                  "glide": 0.05, "targets": "area", "contact": True})["scene_summary"]
    ratio = s["/i/ area reached / target per plane (lips → hypopharynx)"]
    assert len(ratio) == 20 and all(math.isfinite(r) and r > 0 for r in ratio)
    rest, end = s["/i/ mean |ln(A / A*)| over the tracked planes: rest, end of hold"]
    assert end < 0.8 * rest
    assert s["tongue-maxilla contact"] is True
    tf = s["/i/ F1-F3 transfer function (Hz)"]
    assert len(tf) == 3 and tf[0] < tf[1] < tf[2]
    assert "/i/ tracking residual per node (mm)" not in s
    with pytest.raises(InputError, match="targets must be 'nodes' or 'area'"):
        run_scene("vowels", duration=0.01, params={"data": str(airway_data), "targets": "areas"})
    with pytest.raises(InputError, match="outside the planes 0..19"):
        run_scene("vowels", duration=0.01, params={"data": str(airway_data), "targets": "area", "area_planes": "2-20"})


def _cli_run(argv, capsys):
    from warpskin.cli import main

    rc = main(argv)
    out, err = capsys.readouterr()
    return rc, out, err


def test_speech_postures_keeps_the_vowels_that_held(wp, airway_data, tmp_path, capsys, monkeypatch):
    # independent runs (the default; CI size: glide 0.05 s, hold 0.02 s): /u/'s run fails at its first step (the scene's step raising, as an
    # inverted element does); /a/ is still measured, charted and tabled, /u/ is reported on one line, exit 1
    import json

    from warpskin import SimulationError
    from warpskin.scenes.vowels import Vowels

    step = Vowels.step

    def failing(self, dt):  # fails on the first step of /u/'s glide (independent run or the continuous one)
        self._n = getattr(self, "_n", 0) + 1
        if "u" in self.sequence and self._n * dt > self.sequence.index("u") * self.period + 1e-9:
            raise SimulationError("step 0: hex element 330 (nodes [1, 2]) is inverted or invalid (min det F = -0.01)")
        step(self, dt)

    monkeypatch.setattr(Vowels, "step", failing)
    chart = tmp_path / "c.png"
    argv = ["speech", "postures", "--data", str(airway_data), "--sequence", "a,u", "--hold", "0.02", "--glide",
            "0.05", "--chart", str(chart)]
    rc, out, err = _cli_run(argv + ["--json"], capsys)
    assert rc == 1
    s = json.loads(out)
    assert list(s["vowels"]) == ["a"] and list(s["formants"]) == ["a"]
    tf = s["formants"]["a"]["tf"]
    assert len(tf) == 3 and tf[0] < tf[1] < tf[2]
    assert s["vowels"]["a"]["/a/ F1-F3 transfer function (Hz)"] == tf
    (f,) = s["failed"]
    assert f["vowel"] == "u" and f["element"] == "hex element 330" and f["time"] == pytest.approx(0.005)
    lines = [ln for ln in err.splitlines() if "/u/ failed" in ln]
    assert len(lines) == 1 and "t = 0.005 s" in lines[0] and "hex element 330" in lines[0] and "min det F" in lines[0]
    assert chart.stat().st_size > 1000 and not list(tmp_path.glob("*.tmp*"))
    # the normal path: every vowel held, exit 0, the table row printed
    chart.unlink()
    rc, out, err = _cli_run(argv[:5] + ["a"] + argv[6:], capsys)
    assert rc == 0 and "failed" not in err
    assert "  /a/ | " in out and chart.stat().st_size > 1000
    # --no-independent keeps the one continuous run: the failure stops it and is the command's error (exit 2
    # through the CLI's error path, SimulationError being a WarpskinError), with /a/'s partial summary printed
    rc, out, err = _cli_run(argv + ["--no-independent"], capsys)
    assert rc == 2 and "error: scene vowels stopped at step" in err and "hex element 330" in err
    assert "/a/ F1-F3 transfer function (Hz)" in out and "/u/ failed" not in err
