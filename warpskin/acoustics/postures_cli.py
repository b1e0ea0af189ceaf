"""``warpskin speech postures`` and ``warpskin speech transition``: the paper's Fig. 6 from the model.

Both run the ``vowels`` scene (:mod:`warpskin.scenes.vowels`; needs the ArtiSynth airway data):
``postures`` holds each vowel (by default each as its own run from rest, :mod:`.postures_runs`) long enough to measure it and draws the F1–F2 chart of the simulated
vowels against the adult-male ranges; ``transition`` glides through the vowels and writes the sound
and its spectrogram with closed-phase formant tracks. Either prints F1–F3 per vowel and the tracking residual.
"""

from __future__ import annotations

import json

POSTURE_DEFAULTS = {"hold": 0.25, "glide": 0.1}
TRANSITION_DEFAULTS = {"hold": 0.1, "glide": 0.15}


def add_posture_commands(sub):
    """Register ``postures`` and ``transition`` on the ``speech`` sub-parsers."""
    for name, defaults, help_ in (
        ("postures", POSTURE_DEFAULTS,
         "the model's /i/, /u/, /a/ postures by inverse tracking; F1-F3 and an F1-F2 chart"),
        ("transition", TRANSITION_DEFAULTS, "the /i-u-a/ transition simulated dynamically: WAV and spectrogram"),
    ):
        p = sub.add_parser(name, help=help_, description=help_ + " (the vowels scene; needs the airway data)")
        p.add_argument("--data", default="", help="ArtiSynth airway data folder (default $WARPSKIN_AIRWAY_DATA or "
                                                  "../shared/data/artisynth-airway)")
        p.add_argument("--sequence", default="i,u,a", help="vowels in order (default %(default)s)")
        p.add_argument("--hold", type=float, default=defaults["hold"], help="s held per vowel (default %(default)s)")
        p.add_argument("--glide", type=float, default=defaults["glide"], help="s between vowels (default %(default)s)")
        p.add_argument("--jaw-open", type=float, default=6.0, help="jaw opening for /a/ (degrees, default %(default)s)")
        p.add_argument("--f0", type=float, default=110.0, help="voice F0 (Hz, default %(default)s)")
        p.add_argument("--targets", choices=("nodes", "area"), default="nodes",
                       help="track six tongue nodes moved towards Fant's areas (nodes) or the 20 planes' areas "
                            "themselves (area; docs/vowels.md) (default %(default)s)")
        p.add_argument("--area-scale", choices=("log", "linear"), default="log",
                       help="with --targets area: track ln A (relative errors) or A in m² (default %(default)s)")
        p.add_argument("--area-planes", default="1-19",
                       help="with --targets area: the planes tracked, lips = 0 … 19 (default %(default)s)")
        p.add_argument("--contact", action="store_true", help="tongue-maxilla contact solved with the step")
        p.add_argument("--area-cap", choices=("gap", "none"), default="gap",
                       help="with --targets area: cap each plane's gap change at 5 mm through Heinz-Stevens' law "
                            "(gap) or take Fant's areas as they are (none) (default %(default)s)")
        post, trans = name == "postures", name == "transition"
        p.add_argument("--chart", help="F1-F2 chart PNG" + (" (default vowels_chart.png)" if post else ""))
        p.add_argument("--wav", help="sound WAV" + (" (default iua.wav)" if trans else ""))
        p.add_argument("--spectrogram", help="spectrogram PNG" + (" (default iua_spectrogram.png)" if trans else ""))
        p.add_argument("--out", help="also record the run to this USD file")
        p.add_argument("--json", action="store_true", help="print the summary as JSON")
        if post:
            import argparse

            p.add_argument("--independent", action=argparse.BooleanOptionalAction, default=True,
                           help="hold each vowel as its own run from rest: a vowel that fails is reported on one line "
                                "and left off the chart and table, the others still written; exit 1 if any failed "
                                "(--no-independent: one continuous run through the sequence) (default on)")
        p.set_defaults(func=cmd_postures, speech_mode=name)


def cmd_postures(args) -> int:
    import math

    from ..errors import InputError
    from ..runner import run_scene

    for key in ("hold", "glide"):
        v = getattr(args, key)
        if not (math.isfinite(v) and v > 0):
            raise InputError(f"speech {args.speech_mode}: --{key} must be > 0 s (got {v})")

    if args.speech_mode == "postures":
        chart, wav, spec = args.chart or "vowels_chart.png", args.wav or "", args.spectrogram or ""
    else:
        chart, wav, spec = args.chart or "", args.wav or "iua.wav", args.spectrogram or "iua_spectrogram.png"
    n = len([v for v in args.sequence.split(",") if v.strip()])
    params = dict(data=args.data, sequence=args.sequence, hold=args.hold, glide=args.glide, jaw_open_deg=args.jaw_open,
                  f0=args.f0, chart=chart, wav=wav, spectrogram=spec, targets=args.targets, area_scale=args.area_scale,
                  area_cap=args.area_cap, contact=args.contact,
                  area_planes=args.area_planes)
    from ..errors import SimulationError

    if getattr(args, "independent", False):
        from .postures_runs import run_independent

        return run_independent(args, params, chart)
    try:
        res = run_scene("vowels", out=args.out, duration=n * (args.hold + args.glide), params=params)
    except SimulationError as exc:  # say what was measured before the model failed, then fail
        part = (getattr(exc, "summary", None) or {}).get("scene_summary") or {}
        for k, v in part.items():
            print(f"{k}: {v}")
        raise
    summary = res["scene_summary"]
    if args.json:
        print(json.dumps(summary, indent=1))
    else:
        for k, v in summary.items():
            print(f"{k}: {v}")
    return 0
