"""``warpskin speech postures`` with independent runs: each vowel held alone from the rest posture.

One ``vowels`` scene run per vowel (``sequence=<v>``, one glide from rest and one hold), so that a vowel
the model cannot hold (a tongue element inverts, the step's solve fails) costs only its own row: the
others are measured, charted and tabled as they would be alone, and the failure is reported on one line
(vowel, time, element, message). The exit status is 1 if any vowel failed, 0 otherwise.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

#: the keys of one vowel's scene summary that the formant table reads
_TF, _CP, _LPC = ("F1-F3 transfer function (Hz)", "F1-F3 closed-phase LPC of the sound (Hz)",
                  "F1-F3 autocorrelation LPC of the sound (Hz)")


def _with_vowel(path: str, v: str) -> str:
    """``iua.wav`` → ``iua_u.wav``: one file per independent run ('' stays '')."""
    if not path:
        return ""
    p = Path(path)
    return str(p.with_name(f"{p.stem}_{v}{p.suffix}"))


def failure_line(v: str, exc) -> dict:
    """{vowel, time (s, the failing step's end, or None), element (or None), message} of a failed run."""
    msg = str(exc)
    t = re.search(r"-> ([0-9.eE+-]+) s\)", msg) or re.search(r"t = ([0-9.eE+-]+) s", msg)
    el = re.search(r"(\w+ element \d+)", msg)
    return dict(vowel=v, time=float(t.group(1)) if t else None, element=el.group(1) if el else None, message=msg)


def _fmt(f) -> str:
    return " / ".join("-" if x is None else f"{x:.0f}" for x in f)


def run_independent(args, params: dict, chart: str) -> int:
    """Run each vowel of ``params['sequence']`` alone from rest (``params``: the scene's, as the CLI built them;
    ``chart``: the F1–F2 chart PNG of the vowels that held, '' for none). Prints each vowel's summary, one line
    per failed vowel, the formant table (or ``--json``: ``{"vowels": {v: summary}, "failed": [...],
    "formants": {...}, "chart": path}``). Returns 1 if any vowel failed, else 0."""
    from ..errors import SimulationError
    from ..io.atomic import check_writable
    from ..runner import run_scene

    from warpskin.scenes.vowels import _parse_sequence

    seq = list(dict.fromkeys(_parse_sequence(params["sequence"])))  # bad vowels refused before anything runs
    if chart:
        check_writable(chart)
    held, failed = {}, []
    for v in seq:
        pv = dict(params, sequence=v, chart="", wav=_with_vowel(params.get("wav", ""), v),
                  spectrogram=_with_vowel(params.get("spectrogram", ""), v))
        out = _with_vowel(args.out, v) if args.out else None
        try:
            held[v] = run_scene("vowels", out=out, duration=args.hold + args.glide, params=pv)["scene_summary"]
        except SimulationError as exc:
            failed.append(failure_line(v, exc))
    formants = {v: dict(tf=s[f"/{v}/ {_TF}"], cp=s[f"/{v}/ {_CP}"], lpc=s[f"/{v}/ {_LPC}"]) for v, s in held.items()}
    if chart and held:
        from warpskin.acoustics.plots import plot_f1_f2

        first = next(iter(held.values()))
        pts = {"rest tract (TF)": first["rest tract F1-F3 transfer function (Hz)"][:2]}
        pts.update({f"/{v}/ model (TF)": f["tf"][:2] for v, f in formants.items()})
        pts.update({f"/{v}/ model (closed-phase LPC)": f["cp"][:2] for v, f in formants.items() if None not in f["cp"][:2]})
        plot_f1_f2(chart, pts, title="Simulated vowels, each from rest (warpskin)")
    if args.json:
        print(json.dumps(dict(vowels=held, failed=failed, formants=formants, chart=chart if held else None), indent=1))
    else:
        for v, s in held.items():
            for k, val in s.items():
                print(f"{k}: {val}")
        print("formants (Hz; each vowel held alone from rest): vowel | TF F1/F2/F3 | closed-phase LPC | "
              "autocorrelation LPC")
        for v, f in formants.items():
            print(f"  /{v}/ | {_fmt(f['tf'])} | {_fmt(f['cp'])} | {_fmt(f['lpc'])}")
        if chart and held:
            print(f"chart: {chart} ({', '.join(f'/{v}/' for v in held)})")
    import sys

    for f in failed:
        t = "?" if f["time"] is None else f"{f['time']:.3f}"
        print(f"warpskin: /{f['vowel']}/ failed at t = {t} s ({f['element'] or 'no element named'}): {f['message']}",
              file=sys.stderr)
    return 1 if failed else 0
