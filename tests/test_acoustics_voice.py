"""The voice (issue 15, item 3): subglottal tube, physiological flow and level, F0 control, formants of the sound."""

import json

import numpy as np
import pytest
from scipy.signal import find_peaks

from warpskin.acoustics.formants import closed_phase_formants, lpc_formants, tract_formants
from warpskin.acoustics.glottis import TwoMassParams
from warpskin.acoustics.pitch import analyse_flow, glottal_f0, q_for_f0
from warpskin.acoustics.subglottal import SubglottalParams, input_impedance
from warpskin.acoustics.synth import TubeSynth, synthesize
from warpskin.acoustics.vowels import fant_vowel
from warpskin.errors import InputError

FS = 44100.0


def _peaks(f, z, n=3):
    idx, _ = find_peaks(np.abs(z))
    return f[idx][:n]


def test_subglottal_impedance_time_domain_matches_chain_matrix(wp):
    # a volume impulse drawn out of the top of the trachea: the pressure below the glottis is the
    # impulse response of the subglottal input impedance; its peaks against the chain-matrix model of
    # the same tube + load, and that model against Weibel's whole tree (24 generations, alveoli)
    sub = SubglottalParams()
    syn = TubeSynth(None, 0.175, glottis=None, subglottal=sub, areas=np.full(20, 3e-4))
    n = 8192
    src = np.zeros(n)
    src[0] = 1e-5
    p = syn.run(n, source=src).subglottal_pressure[0]
    z = -np.fft.rfft(p, 8 * n) / 1e-5  # Pa per (m³/s): the source is 1e-5 m³/s for one sample
    f = np.fft.rfftfreq(8 * n, 1 / FS)
    band = (f > 100) & (f < 2500)
    td = _peaks(f[band], z[band])
    fd = _peaks(f[band], input_impedance(f[band], sub))
    full = _peaks(f[band], input_impedance(f[band], sub, model="full"))
    np.testing.assert_allclose(td, fd, rtol=0.02)
    np.testing.assert_allclose(fd, full, rtol=0.02)
    # magnitude at the first resonance within 2 dB
    k = np.argmin(np.abs(f[band] - fd[0]))
    zf = input_impedance(f[band][k - 5 : k + 6], sub)
    assert 20 * np.log10(np.abs(z[band][k - 5 : k + 6]).max() / np.abs(zf).max()) == pytest.approx(0, abs=2.0)
    # the DC lung pressure reaches the glottis (the R-L load passes the mean flow)
    syn2 = TubeSynth(None, 0.175, glottis=TwoMassParams(subglottal_pressure=800.0), areas=np.full(20, 3e-4))
    ps = syn2.run(int(0.2 * FS)).subglottal_pressure[0][int(0.1 * FS) :]
    assert 700 < ps.mean() < 800


def test_subglottal_params_checked():
    with pytest.raises(InputError, match="generations"):
        SubglottalParams(generations=30)
    with pytest.raises(InputError, match="max_cell"):
        SubglottalParams(max_cell=0)
    lengths, areas, per = SubglottalParams(generations=0).sections()
    assert lengths[-1] == pytest.approx(0.12) and areas[-1] == pytest.approx(2.54e-4)  # the trachea
    assert per[-1] == pytest.approx(2 * np.sqrt(np.pi * 2.54e-4))


def _vowel(vowel):
    return (np.full(35, 3e-4), 0.175) if vowel == "uniform" else fant_vowel(vowel)


@pytest.fixture(scope="module")
def voices():
    """Each tract voiced at F0 = 120 Hz (a man's speaking F0; VocalTractLab's default) and 800 Pa."""
    out = {}
    for vowel in ("uniform", "a", "i", "u"):
        areas, length = _vowel(vowel)
        out[vowel] = (areas, length, synthesize([0.0], areas[None], length, duration=0.5, f0=120.0))
    return out


@pytest.mark.parametrize("vowel", ["uniform", "a", "i", "u"])
def test_voice_flow_level_and_formants(wp, voices, vowel):
    areas, length, snd = voices[vowel]
    k = int(0.2 * FS)
    ug = snd.glottal_flow[k:]
    assert snd.f0 == pytest.approx(120.0, rel=0.03)
    assert 2e-4 <= ug.max() <= 4e-4, ug.max()  # peak flow 200-400 cm³/s
    assert 60.0 <= snd.spl(0.2) <= 75.0, snd.spl(0.2)  # dB SPL at 1 m
    tf = np.array([f.frequency for f in tract_formants(areas, length)[:3]])
    # the closed phases ring with the tract's own resonances (glottis closed: the TF's boundary)
    cp, _ = closed_phase_formants(snd.pressure, snd.glottal_flow, FS, delay=length / 350.0, start=0.2)
    np.testing.assert_allclose(cp[:3], tf, rtol=0.05)
    # autocorrelation LPC over whole periods (open phases, harmonics, glottal spectrum): F1-F3 within
    # 5 % where F1 is well above F0 (uniform, /a/); F1 of /i/ and /u/ (≈ 275 Hz ≈ 2.3 F0) is read
    # 17-29 % high (docs/acoustics.md §3), so only F2, F3 are checked there
    lpc = lpc_formants(snd.pressure[k:], FS)[:3]
    first = 0 if vowel in ("uniform", "a") else 1
    np.testing.assert_allclose(lpc[first:], tf[first:], rtol=0.05)


def _rosenberg(f0, n, peak=300e-6, tp=0.40, tn=0.16):
    """Rosenberg (1971) pulse C train (n,) m³/s."""
    t = (np.arange(n) / FS * f0) % 1.0
    g = np.where(t < tp, 0.5 * (1 - np.cos(np.pi * t / tp)), 0.0)
    dn = (t >= tp) & (t < tp + tn)
    g[dn] = np.cos(0.5 * np.pi * (t[dn] - tp) / tn)
    return peak * g


@pytest.mark.parametrize("vowel", ["uniform", "i", "u"])
def test_closed_phase_lpc_reads_the_tubes_own_resonances(wp, vowel):
    """Prescribed Rosenberg pulses (an ideal flow source: the transfer function's closed-glottis boundary, no
    source-tract interaction) at F0 = 120 Hz: closed-phase LPC, whole-segment and frame-wise, gives the
    transfer function of the area function as the tube holds it (averaged onto its cells) within 1 %, and
    the autocorrelation LPC's own error on F1 is measured (docs/acoustics.md §3)."""
    from warpskin.acoustics import closed_phase_tracks
    from warpskin.acoustics.synth import resample_areas

    areas, length = _vowel(vowel)
    syn = TubeSynth(None, length, glottis=None, subglottal=None, areas=areas)
    src = _rosenberg(120.0, int(0.5 * FS))
    p = syn.run(len(src), areas, source=src).pressure[0]
    tf_cells = np.array([f.frequency for f in tract_formants(resample_areas(areas[None], syn.n_cells)[0], length)[:3]])
    cp, _ = closed_phase_formants(p, src, FS, delay=length / 350.0, start=0.2)
    np.testing.assert_allclose(cp[:3], tf_cells, rtol=0.01)
    t, tr = closed_phase_tracks(p, src, FS, delay=length / 350.0, n_formants=3)
    assert tr.shape == (len(t), 3)
    np.testing.assert_allclose(np.nanmedian(tr[t > 0.2], axis=0), tf_cells, rtol=0.01)
    # the harmonic bias of autocorrelation LPC alone (no interaction): F1 of /i/ 6 % low at F0 = 120 Hz
    tf = np.array([f.frequency for f in tract_formants(areas, length)[:3]])
    f1 = lpc_formants(p, FS, start=0.2)[0]
    assert abs(f1 / tf[0] - 1) < (0.08 if vowel == "i" else 0.05)


def test_closed_phase_tracks_refuse_bad_input(wp):
    from warpskin.acoustics import closed_phase_tracks

    with pytest.raises(InputError, match="same length"):
        closed_phase_tracks(np.zeros(4000), np.zeros(3000), FS)
    with pytest.raises(InputError, match="too short"):
        closed_phase_tracks(np.zeros(100), np.zeros(100), FS)
    x = np.zeros(4000)
    x[7] = np.nan
    with pytest.raises(InputError, match="non-finite"):
        closed_phase_tracks(x, np.zeros(4000), FS)
    # a glottis that never closes: no closed-phase frame, all NaN
    _, tr = closed_phase_tracks(np.random.default_rng(0).normal(size=4000), np.ones(4000), FS)
    assert np.isnan(tr).all()


def test_f0_control_reaches_or_refuses(wp):
    a, length = fant_vowel("a")
    # the old failures: --f0 100 gave 50 Hz (double pulsing), --f0 120 --pressure 1000 raised
    for f0, ps in ((100.0, 800.0), (120.0, 1000.0), (250.0, 1500.0), (80.0, 400.0)):
        snd = synthesize([0.0], a[None], length, duration=0.3, f0=f0,
                         glottis=TwoMassParams(subglottal_pressure=ps))  # fmt: skip
        assert snd.f0 == pytest.approx(f0, rel=0.03), (f0, ps, snd.q)
        assert np.isfinite(snd.pressure).all()
        if ps <= 1000:  # physiological flow across the F0 range (folds lengthen with tension, Birkholz's Q)
            assert 1e-4 <= snd.glottal_flow.max() <= 5e-4, (f0, ps, snd.glottal_flow.max())
    with pytest.raises(InputError, match=r"out of the two-mass glottis's reach at subglottal pressure 400 Pa.*Hz \(Q"):
        q_for_f0(250.0, a, length, glottis=TwoMassParams(subglottal_pressure=400.0))
    # double pulsing is not reported as a (halved) F0
    t = np.arange(int(0.2 * FS)) / FS
    single = np.maximum(0, np.sin(2 * np.pi * 100 * t)) ** 2
    double = single * np.where(np.sin(2 * np.pi * 50 * t) > 0, 1.0, 0.6)  # alternate pulses differ
    assert analyse_flow(1e-4 * single, FS).regular and analyse_flow(1e-4 * single, FS).f0 == pytest.approx(100, rel=0.01)
    v = analyse_flow(1e-4 * double, FS)
    assert v.f0 == pytest.approx(50, rel=0.01) and not v.regular
    # the model's double pulsing at low Q (Ishizaka-Flanagan's Q scaling)
    assert not np.isfinite(glottal_f0(a, length, q=0.25, glottis=TwoMassParams(q_scaling="ishizaka-flanagan")))


def test_bad_voice_input(wp, tmp_path):
    a, length = fant_vowel("a")
    bad = a.copy()
    bad[5] = 0.0
    with pytest.raises(InputError, match="section 5"):
        synthesize([0.0], bad[None], length, duration=0.05)
    bad[5] = -1e-4
    with pytest.raises(InputError, match="section 5"):
        synthesize([0.0], bad[None], length, duration=0.05)
    with pytest.raises(InputError, match="lung pressure"):
        synthesize([0.0], a[None], length, duration=0.05, glottis=TwoMassParams(subglottal_pressure=0.0))
    with pytest.raises(InputError, match="f0 must be"):
        synthesize([0.0], a[None], length, duration=0.05, f0=20.0)
    # an area file with a zero area: the CLI refuses it (exit 2, one line naming the file) and writes no WAV
    from warpskin.cli import main

    f = tmp_path / "bad.json"
    f.write_text(json.dumps({"format": "warpskin-areas", "version": 1,
                             "units": {"time": "s", "length": "m", "area": "m^2"}, "order": "glottis-to-lips",
                             "length": 0.17, "frames": [{"time": 0.0, "areas": [1e-4, 0.0, 2e-4]}]}))  # fmt: skip
    wav = tmp_path / "out.wav"
    assert main(["speech", "synth", "--areas", str(f), "--out", str(wav)]) == 2
    assert not wav.exists()


def test_cli_synth_f0_and_level(wp, tmp_path, capsys):
    import re

    from warpskin.acoustics.wav import read_wav
    from warpskin.cli import main

    f = tmp_path / "a.json"
    assert main(["speech", "fant", "a", "--out", str(f)]) == 0
    wav = tmp_path / "a.wav"
    assert main(["speech", "synth", "--areas", str(f), "--f0", "100", "--duration", "0.3", "--out", str(wav)]) == 0
    out = capsys.readouterr().out
    f0 = float(re.search(r"F0 ≈ ([0-9.]+) Hz", out).group(1))
    assert f0 == pytest.approx(100, rel=0.03), out  # was 50 Hz (double pulsing, unreported)
    assert "dB SPL at 1 m" in out
    x, fs = read_wav(wav)
    assert np.isfinite(x).all() and np.abs(x).max() > 0.5
    # out of the model's reach: one line, exit 2, no WAV
    wav2 = tmp_path / "b.wav"
    assert main(["speech", "synth", "--areas", str(f), "--f0", "250", "--pressure", "400", "--out", str(wav2)]) == 2
    err = capsys.readouterr().err
    assert "out of the two-mass glottis's reach" in err and not wav2.exists()
