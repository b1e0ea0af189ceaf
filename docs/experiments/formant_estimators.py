"""Issue 15 item 4: why the synthesized F1 differs from the transfer function's — the estimator or the coupling.

Run: ``.venv/bin/python docs/experiments/formant_estimators.py [--f0 120]``. For the uniform 17.5 cm tube
(3 cm²) and Fant's /a/, /i/, /u/ it measures F1–F3 of the radiated pressure with the project's
autocorrelation LPC (``lpc_formants``) and with closed-phase covariance LPC (``closed_phase_formants``,
whole-segment and frame-wise ``closed_phase_tracks``), against the transfer function (TF) of the same area
function, for three sources:

1. **prescribed Rosenberg pulses** (Rosenberg 1971, pulse C: opening 0.40 T, closing 0.16 T, 300 cm³/s peak)
   as the inlet flow (``glottis=None``): an ideal flow source is the TF's closed-glottis boundary, so the
   lip output *is* TF × pulse spectrum and any error is the estimator's alone;
2. the **coupled two-mass glottis with the subglottal tube** (the default synthesizer), F0 by ``f0=``;
3. the same **without the subglottal tube** (the glottis sees the lung pressure).

Each is 0.6 s at 44.1 kHz, analysed from 0.2 s on; lung pressure 800 Pa. It also prints the TF of the area
function as the time-domain tube holds it (averaged onto its cells, one per sample: ``resample_areas``), which
is what the tube can ring at.
"""

import argparse

import numpy as np

from warpskin.acoustics.formants import closed_phase_formants, closed_phase_tracks, lpc_formants, tract_formants
from warpskin.acoustics.glottis import TwoMassParams
from warpskin.acoustics.subglottal import SubglottalParams
from warpskin.acoustics.synth import TubeSynth, auto_cells, resample_areas, synthesize
from warpskin.acoustics.tube import TubeParams
from warpskin.acoustics.vowels import fant_vowel

FS = 44100.0


def rosenberg(f0, fs, duration, peak=300e-6, tp=0.40, tn=0.16):
    """Rosenberg (1971) pulse C train (n,) m³/s: ½(1 − cos πt/Tp) rising, cos(π(t − Tp)/2Tn) falling."""
    t = (np.arange(int(duration * fs)) / fs * f0) % 1.0
    g = np.zeros_like(t)
    up = t < tp
    g[up] = 0.5 * (1 - np.cos(np.pi * t[up] / tp))
    dn = (t >= tp) & (t < tp + tn)
    g[dn] = np.cos(0.5 * np.pi * (t[dn] - tp) / tn)
    return peak * g


def prescribed(areas, length, f0, duration=0.6):
    syn = TubeSynth(None, length, fs=FS, glottis=None, subglottal=None, areas=areas)
    src = rosenberg(f0, FS, duration)
    out = syn.run(len(src), areas, source=src)
    return out.pressure[0], src


def estimates(p, g, length, ftf):
    lpc = lpc_formants(p, FS, start=0.2)[:3]
    cp, _ = closed_phase_formants(p, g, FS, delay=length / 350.0, start=0.2)
    _, tr = closed_phase_tracks(p, g, FS, delay=length / 350.0, n_formants=3)
    t = np.arange(len(tr)) * 0.01 + 0.015
    cpt = np.nanmedian(tr[t > 0.2], axis=0)
    row = {}
    for name, f in (("autocorrelation LPC", lpc), ("closed-phase LPC", cp[:3]), ("closed-phase tracks", cpt)):
        row[name] = " / ".join(f"{x:.0f} ({100 * (x / y - 1):+.1f} %)" for x, y in zip(f, ftf))
    return row


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--f0", type=float, default=120.0)
    args = ap.parse_args()
    cases = {"uniform": (np.full(35, 3e-4), 0.175), **{v: fant_vowel(v) for v in "aiu"}}
    for vname, (a, length) in cases.items():
        ftf = np.array([x.frequency for x in tract_formants(a, length)[:3]])
        n = auto_cells(length, FS, TubeParams().c, 0.95)
        fcell = [x.frequency for x in tract_formants(resample_areas(a[None], n)[0], length)[:3]]
        print(f"== {vname}: TF {' / '.join(f'{x:.0f}' for x in ftf)} Hz; TF of the tube's {n} cells "
              + " / ".join(f"{x:.0f} ({100 * (x / y - 1):+.1f} %)" for x, y in zip(fcell, ftf)), flush=True)
        p, g = prescribed(a, length, args.f0)
        for k, v in estimates(p, g, length, ftf).items():
            print(f"  prescribed Rosenberg  {k:22s} {v}", flush=True)
        for cname, sub in (("coupled + subglottal", SubglottalParams()), ("coupled, no subglottal", None)):
            snd = synthesize([0.0], a[None], length, duration=0.6, glottis=TwoMassParams(), subglottal=sub,
                             f0=args.f0)
            for k, v in estimates(snd.pressure, snd.glottal_flow, length, ftf).items():
                print(f"  {cname:21s} {k:22s} {v}   (F0 {snd.f0:.1f} Hz)", flush=True)


if __name__ == "__main__":
    main()
