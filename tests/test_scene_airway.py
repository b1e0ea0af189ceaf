"""The airway scene on the real ArtiSynth data: tongue, skin, area function and voice together."""

import wave

import numpy as np
import pytest

from warpskin import InputError
from warpskin.runner import run_scene


def test_airway_scene_moves_skin_with_tongue_and_speaks(wp, airway_data, tmp_path):
    from warpskin.io.usd import describe_usd

    wav = tmp_path / "a.wav"
    s = run_scene("airway", out=tmp_path / "a.usdc", duration=0.1,
                  params={"data": str(airway_data), "wav": str(wav), "activation": 0.5, "ramp_time": 0.05,
                          "palate": "off"})["scene_summary"]
    first = np.array(s["areas first frame (mm², lips → hypopharynx)"])
    last = np.array(s["areas last frame (mm²)"])
    # frame 0 is the rest skin (no soft palate, AirwayXsectionDemo's masters): the reference areas of
    # the data README (section 8.3, planes 0 and 13)
    assert first[0] == pytest.approx(60.9, abs=0.2) and first[13] == pytest.approx(276.0, abs=0.2)
    assert np.all(last > 0) and np.abs(last - first).max() > 1.0  # the tongue moved the skin
    assert s["tongue tip displacement x, z (mm)"][0] < 0  # GGP pulls the tongue forward (−x)
    with wave.open(str(wav)) as w:
        assert w.getframerate() == 44100 and w.getnframes() == pytest.approx(0.1 * 44100, rel=0.05)
    prims = {p["path"].split("/")[-1] for p in describe_usd(tmp_path / "a.usdc")["prims"]}
    assert {"airway", "tongue", "maxilla", "jaw", "palate", "face"} <= prims and "softpalate" not in prims


def test_airway_scene_with_the_soft_palate_records_every_master(wp, airway_data, tmp_path):
    from warpskin.io.usd import describe_usd

    r = run_scene("airway", out=tmp_path / "b.usdc", duration=0.02, params={"data": str(airway_data)})
    s = r["scene_summary"]
    prims = {p["path"].split("/")[-1]: p for p in describe_usd(tmp_path / "b.usdc")["prims"]}
    assert {"airway", "tongue", "softpalate", "maxilla", "jaw", "palate", "face"} <= set(prims)
    assert prims["softpalate"]["samples"] >= 2
    # the palate starts down (b = 1): the velopharyngeal region of the area function differs from rest
    assert np.all(np.array(s["areas first frame (mm², lips → hypopharynx)"]) > 0)
    # the passage under the lowered velum: ≈ 70 mm² (tests/test_airway_port.py checks it by winding numbers;
    # ≈ 202 mm² with the velum up), recorded every frame, as are the skin's self-crossings
    lo, hi = s["velar port area min, max (mm²)"]
    assert 50 < lo <= hi < 120
    whole, under = s["skin self-crossings max over frames (whole, under the palate)"]
    assert 0 <= under <= whole < 100
    custom = {(c["path"].split("/")[-1], c["name"]): c for c in describe_usd(tmp_path / "b.usdc")["custom"]}
    assert custom[("airway", "warpskin:velar_port_area_m2")]["samples"] == prims["airway"]["samples"]
    assert ("airway", "warpskin:self_crossings_under_palate") in custom


def test_airway_scene_without_data_says_where_to_look(wp, tmp_path):
    with pytest.raises(InputError, match="airway data was not found"):
        run_scene("airway", duration=0.01, params={"data": str(tmp_path / "nowhere")})
    with pytest.raises(InputError, match="does not exist"):
        run_scene("airway", duration=0.01, params={"wav": str(tmp_path / "no" / "a.wav")})
