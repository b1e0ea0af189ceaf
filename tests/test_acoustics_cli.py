"""`warpskin speech` commands run in-process: areas from a mesh, Fant presets, synthesis, formants, plots."""

import json

import numpy as np
import pytest

from warpskin.acoustics.areafile import AreaSequence, read_areas, write_areas
from warpskin.acoustics.formants import lpc_formants
from warpskin.acoustics.vowels import MALE_F1_F2_BANDS
from warpskin.acoustics.wav import read_wav
from warpskin.cli import main
from warpskin.errors import InputError


def write_tube_obj(path, radius=0.01, length=0.1, n=24, rings=11):
    th = 2 * np.pi * np.arange(n) / n
    lines = []
    for z in np.linspace(0, length, rings):
        for t in th:
            lines.append(f"v {radius * np.cos(t)} {radius * np.sin(t)} {z}")
    for r in range(rings - 1):
        for k in range(n):
            i0, i1 = r * n + k + 1, r * n + (k + 1) % n + 1
            lines += [f"f {i0} {i1} {i1 + n}", f"f {i0} {i1 + n} {i0 + n}"]
    path.write_text("\n".join(lines) + "\n")


def test_speech_areas_table_and_file(wp, tmp_path, capsys):
    mesh = tmp_path / "tube.obj"
    write_tube_obj(mesh)
    line = tmp_path / "line.txt"
    line.write_text("# x z in m\n0 0.01\n0 0.09\n")
    assert main(["speech", "areas", "--mesh", str(mesh), "--centreline", str(line), "--planes", "5"]) == 0
    out = capsys.readouterr().out
    expected = 0.5 * 24 * 0.01**2 * np.sin(2 * np.pi / 24)
    assert f"{expected * 1e6:9.2f}" in out and out.count("enclosing") == 5
    f = tmp_path / "a.json"
    assert main(["speech", "areas", "--mesh", str(mesh), "--centreline", str(line), "--out", str(f)]) == 0
    seq = read_areas(f)
    assert seq.areas.shape == (1, 20) and seq.length == pytest.approx(0.08)
    np.testing.assert_allclose(seq.areas, expected, rtol=1e-5)
    # bad input: one line naming the file, exit status 2
    assert main(["speech", "areas", "--mesh", str(tmp_path / "nope.obj"), "--centreline", str(line)]) == 2
    assert "nope.obj" in capsys.readouterr().err


def test_speech_fant_synth_formants_transition(wp, tmp_path, capsys):
    f = tmp_path / "iua.json"
    assert main(["speech", "fant", "i,u,a", "--step", "0.25", "--out", str(f)]) == 0
    capsys.readouterr()
    seq = read_areas(f)
    assert seq.areas.shape == (3, 40) and list(seq.times) == [0.0, 0.25, 0.5]
    # transfer-function formants of the three targets fall in the adult-male bands
    assert main(["speech", "formants", str(f), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    for vowel, frame in zip("iua", res["frames"]):
        f1, f2 = (x["frequency_hz"] for x in frame["formants"][:2])
        (a1, b1), (a2, b2) = MALE_F1_F2_BANDS[vowel]
        assert a1 <= f1 <= b1 and a2 <= f2 <= b2, (vowel, f1, f2)
    # synthesize the transition; LPC of the last vowel target /a/ (held) is in its band
    wav = tmp_path / "iua.wav"
    assert main(["speech", "synth", "--areas", str(f), "--duration", "0.8", "--out", str(wav)]) == 0
    assert "wrote" in capsys.readouterr().out
    x, fs = read_wav(wav)
    assert fs == 44100 and len(x) == int(0.8 * fs)
    fa = lpc_formants(x, fs, start=0.6, stop=0.8)
    (a1, b1), (a2, b2) = MALE_F1_F2_BANDS["a"]
    assert a1 <= fa[0] <= b1 and a2 <= fa[1] <= b2, fa
    assert main(["speech", "formants", str(wav), "--json"]) == 0
    res = json.loads(capsys.readouterr().out)
    assert res["method"] == "lpc" and len(res["tracks_hz"]) == len(res["times_s"]) > 10


def test_speech_synth_f0_option(wp, tmp_path, capsys):
    from warpskin.acoustics.synth import estimate_f0
    from warpskin.acoustics.vowels import fant_vowel

    a, length = fant_vowel("a")
    f = tmp_path / "a.json"
    write_areas(f, AreaSequence([0.0], a[None], length))
    wav = tmp_path / "a.wav"
    assert main(["speech", "synth", "--areas", str(f), "--f0", "110", "--duration", "0.3", "--out", str(wav)]) == 0
    out = capsys.readouterr().out
    assert "Q = " in out
    x, fs = read_wav(wav)
    assert estimate_f0(x[len(x) // 3 :], fs) == pytest.approx(110, rel=0.03)
    # the printed formants of the voice (closed-phase LPC) are the tract's: within 5 % of its transfer function
    import re

    from warpskin.acoustics import tract_formants

    line = next(ln for ln in out.splitlines() if ln.startswith("formants of the voice (closed-phase LPC)"))
    got = [float(v) for v in re.findall(r"F\d (\d+) Hz", line)][:3]
    tf = [fm.frequency for fm in tract_formants(a, length)[:3]]
    np.testing.assert_allclose(got, tf, rtol=0.05)


def test_area_file_errors(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps({"format": "warpskin-areas", "version": 1, "length": 0.17, "frames": [{"time": 0, "areas": [1e-4, -1]}]}))
    with pytest.raises(InputError, match="frame 0 section 1"):
        read_areas(bad)
    bad.write_text("{not json")
    with pytest.raises(InputError, match="bad.json"):
        read_areas(bad)
    bad.write_text(json.dumps({"format": "warpskin-areas", "version": 1, "units": {"area": "cm^2"}, "length": 0.17, "frames": []}))
    with pytest.raises(InputError, match="units"):
        read_areas(bad)


def test_plots(wp, tmp_path, capsys):
    pytest.importorskip("matplotlib")
    f = tmp_path / "iua.json"
    main(["speech", "fant", "i,u,a", "--step", "0.1", "--out", str(f)])
    png = tmp_path / "chart.png"
    assert main(["speech", "formants", str(f), "--plot", str(png)]) == 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    from warpskin.acoustics.plots import plot_area_function

    seq = read_areas(f)
    plot_area_function(tmp_path / "areas.png", seq.areas, seq.length, times=seq.times)
    wav, spec = tmp_path / "s.wav", tmp_path / "spec.png"
    assert main(["speech", "synth", "--areas", str(f), "--duration", "0.25", "--out", str(wav), "--plot", str(spec)]) == 0
    assert spec.stat().st_size > 1000 and (tmp_path / "areas.png").stat().st_size > 1000
