"""``warpskin speech …``: area functions from meshes, vowel synthesis and formant estimation.

    warpskin speech areas --mesh M.obj --centreline C.txt [--planes N] [--scale S] [--out areas.json]
    warpskin speech fant i,u,a [--step 0.3] --out iua.json
    warpskin speech synth --areas areas.json [--f0 HZ] [--duration S] --out vowel.wav
    warpskin speech formants FILE(.json|.wav) [--json]
    warpskin speech postures|transition [--data DIR] [--chart P.png] [--wav W.wav] [--spectrogram S.png]

Area files are JSON, SI units (see :mod:`warpskin.acoustics.areafile`).
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

from ..errors import InputError


def add_commands(subparsers):
    """Register the ``speech`` command group on the top-level ``warpskin`` sub-parsers."""
    sp = subparsers.add_parser(
        "speech",
        help="airway area functions, vowel synthesis, formants",
        description="Airway area functions from meshes, vowel synthesis and formant estimation.",
    )
    sub = sp.add_subparsers(dest="speech_command", metavar="SUBCOMMAND")
    sub.required = True

    p = sub.add_parser("areas", help="area function of a mesh along a centreline")
    p.add_argument("--mesh", required=True, help="triangle mesh (OBJ)")
    p.add_argument("--centreline", required=True, help="text file, one point per line: 'x y z' or 'x z' (y = 0)")
    p.add_argument("--planes", type=int, default=20, help="number of cut planes (default %(default)s)")
    p.add_argument("--scale", type=float, default=1.0, help="multiplies the mesh coordinates to give metres")
    p.add_argument("--centreline-scale", type=float, help="multiplies the centreline coordinates (default: --scale)")
    p.add_argument(
        "--lips-first", action="store_true", help="the centreline runs lips -> glottis (default glottis -> lips)"
    )
    p.add_argument("--rectangle", type=float, nargs=2, metavar=("W_U", "W_V"), help="finite plane size (m), e.g. 0.04 0.05")
    p.add_argument("--mode", choices=["enclosing", "sum"], default="enclosing", help="region around the line, or sum of contours")
    p.add_argument("--open-contours", choices=["close", "ignore"], default="close")
    p.add_argument("--recentre", type=int, default=0, help="iterations of re-centring the line on the sections")
    p.add_argument("--floor", type=float, default=1e-10, help="minimum area (m², default %(default)s)")
    p.add_argument("--out", help="write an area file (JSON) instead of printing a table")
    p.add_argument("--plot", help="also draw the area function to this PNG")
    p.add_argument("--device", default="cpu")
    p.set_defaults(func=cmd_areas)

    p = sub.add_parser("fant", help="write Fant's vowel area functions (a sequence such as i,u,a) as an area file")
    p.add_argument("vowels", help="comma-separated Fant vowels: a, i, u")
    p.add_argument("--step", type=float, default=0.3, help="seconds between vowel targets (default %(default)s)")
    p.add_argument("--sections", type=int, default=40, help="sections per frame (default %(default)s)")
    p.add_argument("--out", required=True)
    p.set_defaults(func=cmd_fant)

    p = sub.add_parser("synth", help="synthesize a vowel or a transition from an area file into a WAV")
    p.add_argument("--areas", required=True, help="area file (JSON)")
    p.add_argument("--f0", type=float, help="fundamental frequency (Hz); sets the glottis Q by calibration")
    p.add_argument("--q", type=float, default=1.0, help="two-mass pitch factor Q when --f0 is not given")
    p.add_argument("--pressure", type=float, default=800.0,
                   help="lung pressure (Pa, default %(default)s); below the glottis when --no-subglottal")
    p.add_argument("--no-subglottal", action="store_true",
                   help="no trachea and bronchi below the glottis (the lung pressure right under it)")  # fmt: skip
    p.add_argument("--duration", type=float, help="seconds (default: the last frame's time, or 0.5 s for one frame)")
    p.add_argument("--fs", type=float, default=44100.0, help="sample rate (Hz)")
    p.add_argument("--cells", type=int, help="tube cells (default: the finest grid with one step per sample, 20 for 17.5 cm)")
    _tube_options(p)
    p.add_argument("--out", required=True, help="WAV file to write")
    p.add_argument("--plot", help="also draw a spectrogram (with LPC formant tracks) to this PNG")
    p.add_argument("--device", default="cpu")
    p.set_defaults(func=cmd_synth)

    p = sub.add_parser("formants", help="formants of an area file (transfer function) or a WAV (LPC)")
    p.add_argument("file", help="area file (.json) or sound (.wav)")
    p.add_argument("--json", action="store_true", help="print JSON")
    p.add_argument("--fmax", type=float, default=5000.0, help="highest frequency searched (Hz)")
    _tube_options(p)
    p.add_argument("--plot", help="draw an F1-F2 chart to this PNG")
    p.set_defaults(func=cmd_formants)

    from .postures_cli import add_posture_commands

    add_posture_commands(sub)


def _tube_options(p):
    p.add_argument("--losses", choices=["none", "fixed", "flanagan"], default="fixed", help="viscous losses")
    p.add_argument("--no-walls", action="store_true", help="rigid walls")
    p.add_argument("--no-radiation", action="store_true", help="ideal open end instead of the lip load")


def _tube_params(args):
    from .tube import TubeParams

    losses = args.losses
    if losses == "flanagan" and args.__dict__.get("func") is cmd_synth:
        raise InputError("--losses flanagan is frequency-domain only; the time-domain tube uses 'fixed' or 'none'")
    return TubeParams(losses=losses, walls=not args.no_walls, radiation=not args.no_radiation)


def cmd_areas(args) -> int:
    from ..io.trimesh import read_obj
    from .areafile import AreaSequence, write_areas
    from .areas import area_function, read_centreline

    mesh = read_obj(args.mesh, scale=args.scale)
    cscale = args.scale if args.centreline_scale is None else args.centreline_scale
    line = read_centreline(args.centreline, scale=cscale)
    t0 = time.perf_counter()
    af = area_function(
        mesh.points,
        mesh.faces,
        line,
        args.planes,
        floor=args.floor,
        rectangle=args.rectangle,
        open_contours=args.open_contours,
        mode=args.mode,
        recentre=args.recentre,
        device=args.device,
    )
    elapsed = time.perf_counter() - t0
    areas = af.areas[::-1] if args.lips_first else af.areas
    if args.out:
        seq = AreaSequence([0.0], areas[None], af.length, source=f"warpskin speech areas {args.mesh} {args.centreline}")
        write_areas(args.out, seq)
        print(f"wrote {args.out}: {len(areas)} areas (glottis -> lips), tract length {af.length * 100:.2f} cm")
    else:
        print(f"# {len(af.areas)} planes along {af.length * 1e3:.2f} mm of centreline ({elapsed * 1e3:.0f} ms)")
        print("# plane  s       area_mm2   status      contours  open   (centreline order)")
        for i, (a, s, r) in enumerate(zip(af.areas, af.s, af.regions)):
            print(f"{i:6d}  {s:.4f}  {a * 1e6:9.2f}   {r.status:10s}  {r.n_contours:8d}  {r.n_open:4d}")
    if args.plot:
        from .plots import plot_area_function

        plot_area_function(args.plot, areas, af.length, title=f"Area function of {os.path.basename(args.mesh)}")
    return 0


def cmd_fant(args) -> int:
    from .areafile import AreaSequence, write_areas
    from .synth import resample_areas
    from .vowels import fant_vowel

    names = [v.strip() for v in args.vowels.split(",") if v.strip()]
    if not names:
        raise InputError("give at least one vowel, e.g. 'i,u,a'")
    if not args.step > 0:
        raise InputError(f"--step must be > 0 s, got {args.step}")
    shapes = [fant_vowel(v) for v in names]
    length = float(np.mean([s[1] for s in shapes]))
    frames = np.stack([resample_areas(a, args.sections) for a, _ in shapes])
    times = np.arange(len(names)) * args.step
    src = f"Fant (1960) vowels {'-'.join(names)}, resampled to {args.sections} sections, mean length"
    write_areas(args.out, AreaSequence(times, frames, length, source=src))
    print(f"wrote {args.out}: {len(names)} frames, {args.sections} sections, length {length * 100:.2f} cm")
    return 0


def cmd_synth(args) -> int:
    from dataclasses import replace

    from .areafile import read_areas
    from .glottis import TwoMassParams
    from .subglottal import SubglottalParams
    from .synth import synthesize
    from .wav import write_wav

    seq = read_areas(args.areas)
    duration = args.duration if args.duration is not None else (seq.times[-1] if len(seq.times) > 1 else 0.5)
    glottis = replace(TwoMassParams(), subglottal_pressure=args.pressure, q=args.q)
    params = _tube_params(args)
    subglottal = None if args.no_subglottal else SubglottalParams()
    calibration = ""
    if args.f0 is not None:  # Q from the calibrated map on the first frame (timed apart from the synthesis)
        from .pitch import q_for_f0

        t0 = time.perf_counter()
        q = q_for_f0(args.f0, seq.areas[0], seq.length, fs=args.fs, n_cells=args.cells, params=params,
                     glottis=glottis, subglottal=subglottal, device=args.device)  # fmt: skip
        glottis = replace(glottis, q=q)
        calibration = f" (Q found in {time.perf_counter() - t0:.1f} s)"
    t0 = time.perf_counter()
    snd = synthesize(
        seq.times - seq.times[0],
        seq.areas,
        seq.length,
        duration=duration,
        fs=args.fs,
        n_cells=args.cells,
        params=params,
        glottis=glottis,
        subglottal=subglottal,
        device=args.device,
    )
    elapsed = time.perf_counter() - t0
    write_wav(args.out, snd.pressure, args.fs)
    print(
        f"wrote {args.out}: {duration:.3f} s at {args.fs:.0f} Hz, Q = {snd.q:.3f}, F0 ≈ {snd.f0:.1f} Hz,"
        f" peak glottal flow {snd.glottal_flow.max() * 1e6:.0f} cm³/s, {snd.spl(min(0.1, duration / 2)):.1f} dB SPL at"
        f" {snd_distance(args):g} m, synthesis {duration / elapsed:.1f}x real time{calibration}"
    )
    cp = _voice_formants(snd, seq.length, duration)
    if cp is not None:
        print("formants of the voice (closed-phase LPC): " + ", ".join(f"F{i + 1} {v:.0f} Hz" for i, v in enumerate(cp)
                                                                       if np.isfinite(v)))
    if not np.isfinite(snd.f0):
        print("warning: not a regular voice (the glottis does not oscillate with one pulse per period at this Q and"
              " pressure); give --f0 to have Q chosen, or change --q", file=sys.stderr)  # fmt: skip
    if args.plot:
        from .formants import closed_phase_tracks, formant_tracks
        from .plots import plot_spectrogram

        try:  # the tract's formants from the closed phases; autocorrelation LPC where the glottis never closes
            tracks = closed_phase_tracks(snd.pressure, snd.glottal_flow, args.fs, delay=seq.length / 350.0)
        except InputError:
            tracks = formant_tracks(snd.pressure, args.fs)
        plot_spectrogram(args.plot, snd.pressure, args.fs, tracks=tracks)
    return 0


def _voice_formants(snd, length: float, duration: float):
    """F1–F4 (Hz) of a synthesized voice by closed-phase LPC over its second half (None if the glottis does not
    close long enough: docs/acoustics.md §3)."""
    from .formants import closed_phase_formants

    try:
        return closed_phase_formants(snd.pressure, snd.glottal_flow, snd.fs, delay=length / 350.0,
                                     start=duration / 2, stop=duration)[0]
    except InputError:
        return None


def snd_distance(args) -> float:
    return _tube_params(args).mic_distance


def cmd_formants(args) -> int:
    from .formants import formant_tracks, lpc_formants, tract_formants

    path = args.file
    result: dict = {"file": path}
    points = {}
    if path.lower().endswith(".wav"):
        from .wav import read_wav

        x, fs = read_wav(path)
        med = lpc_formants(x, fs)
        t, tr = formant_tracks(x, fs)
        result.update(method="lpc", fs=fs, formants_hz=[_num(v) for v in med], times_s=t.tolist(),
                      tracks_hz=[[_num(v) for v in row] for row in tr])  # fmt: skip
        points["LPC track"] = tr[:, :2]
        lines = [f"LPC formants (median over the sound): " + ", ".join(f"F{i + 1} {v:.0f} Hz" for i, v in enumerate(med))]
    else:
        from .areafile import read_areas

        seq = read_areas(path)
        params = _tube_params(args)
        frames = []
        lines = []
        for t, a in zip(seq.times, seq.areas):
            fm = tract_formants(a, seq.length, params, fmax=args.fmax)
            frames.append({"time": float(t), "formants": [{"frequency_hz": f.frequency, "bandwidth_hz": _num(f.bandwidth)} for f in fm]})
            lines.append(f"t = {t:.3f} s: " + ", ".join(f"F{i + 1} {f.frequency:.0f} Hz (B {f.bandwidth:.0f})" for i, f in enumerate(fm[:5])))
            if len(fm) >= 2:
                points[f"t = {t:.2f} s"] = (fm[0].frequency, fm[1].frequency)
        result.update(method="transfer-function", length_m=seq.length, frames=frames)
    if args.json:
        print(json.dumps(result, indent=1))
    else:
        print("\n".join(lines))
    if args.plot:
        from .plots import plot_f1_f2

        plot_f1_f2(args.plot, points, title=f"F1–F2 of {os.path.basename(path)}")
    return 0


def _num(v):
    v = float(v)
    return v if np.isfinite(v) else None


def main(argv=None) -> int:
    """Run ``speech`` sub-commands in-process (as ``warpskin speech …``)."""
    from ..cli import main as warpskin_main

    return warpskin_main(["speech", *(sys.argv[1:] if argv is None else argv)])


if __name__ == "__main__":
    sys.exit(main())
