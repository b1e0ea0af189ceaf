"""The inverse-tracking goals of docs/tracking.md: the ``tongue-track`` scene over DURATION, its
tracking error per target, its excitations beside ArtiSynth's ``probes/computedExcitations`` (per
exciter peak and correlation) and the controller's cost per step beside the forward step's.

    python docs/experiments/tracking_goal.py DATA OUT.json [DURATION] [KEY=VALUE ...]

``DATA``: the ArtiSynth airway folder; ``DURATION`` (s, default 1.0); scene parameters as ``--set``
takes them (e.g. ``contact=off``, ``chase_time=0.01``). Writes OUT.json (and, every 20 steps, the
partial result, so a run cut short still leaves its numbers) with OUT_excitations.csv (the computed
excitations per step) and OUT_errors.csv (the error per target per step, m). A stand-alone tool for development,
not part of the package or the tests.
"""
import json
import sys
import time

import numpy as np

from warpskin.io.artisynth_airway import read_numeric_probe
from warpskin.io.swallow_probe import BILATERAL_COLUMNS, FILE_COLUMNS, PROBE_FILE
from warpskin.recorder import Recorder
from warpskin.runner import load_scene


def compare(ctl, data):
    """Per-exciter peak (ours, ArtiSynth's) and Pearson correlation on ArtiSynth's 0.01 s knots."""
    pr = read_numeric_probe(f"{data}/{PROBE_FILE}")
    t = np.concatenate([[0.0], ctl.times])
    A = np.vstack([ctl._initial[None], np.asarray(ctl.history)])
    keep = pr.times <= t[-1] + 1e-12
    rows = {}
    for col, name in {**BILATERAL_COLUMNS, **FILE_COLUMNS}.items():
        j = ctl.exciter_names.index(name)
        ours = np.interp(pr.times[keep], t, A[:, j])
        ref = pr.values[keep, col] * pr.scale
        c = float(np.corrcoef(ours, ref)[0, 1]) if ours.std() > 0 and ref.std() > 0 else None
        rows[name] = {"peak": round(float(A[:, j].max()), 4), "artisynth peak": round(float(ref.max()), 4),
                      "correlation": None if c is None else round(c, 3)}
    others = [n for n in ctl.exciter_names if n not in rows]
    rows["other 13 (peak)"] = round(float(A[:, [ctl.exciter_names.index(n) for n in others]].max()), 4)
    return rows


def result(sc, wall, steps, data):
    ctl = sc.tracker
    E = 1e3 * np.asarray(ctl.errors)
    tc, ts = np.asarray(ctl.timings["controller"][1:]), np.asarray(ctl.timings["step"][1:])
    return {
        "simulated (s)": round(ctl.times[-1], 4), "steps": steps, "wall (s)": round(wall, 1),
        "params": {k: v for k, v in sc.p.items() if k != "data"},
        "error RMS, max (mm)": {t.name: [round(float(np.sqrt(np.mean(E[:, i] ** 2))), 4), round(float(E[:, i].max()), 4)]
                                for i, t in enumerate(ctl.targets)},
        "error RMS per 0.1 s window (mm)": {t.name: [round(float(np.sqrt(np.mean(E[k:k + 20, i] ** 2))), 3)
                                                     for k in range(0, len(E), 20)] for i, t in enumerate(ctl.targets)},
        "steps with a target out of reach (> 0.1 mm)": int((np.asarray(ctl.misses).max(1) > 1e-4).sum()),
        "controller / forward step (ms, median, best)": [round(1e3 * float(np.median(tc)), 1),
                                                         round(1e3 * float(np.median(ts)), 1),
                                                         round(1e3 * float(tc.min()), 1), round(1e3 * float(ts.min()), 1)]
        if len(tc) else None,
        "controller / forward step ratio (median of per-step ratios)": round(float(np.median(tc / ts)), 3) if len(tc) else None,
        "H method": getattr(ctl, "last_method", None),
        "excitations vs ArtiSynth": compare(ctl, data),
    }


def main():
    data, out = sys.argv[1], sys.argv[2]
    duration = float(sys.argv[3]) if len(sys.argv) > 3 else 1.0
    _, cls = load_scene("tongue-track")
    params = {"data": data}
    for kv in sys.argv[4:]:
        k, v = kv.split("=", 1)
        params[k] = cls.convert_param(k, v)
    sc = cls(**params)
    sc.setup(Recorder())
    n = int(round(duration / sc.dt))
    t0 = time.perf_counter()
    for k in range(n):
        sc.step(sc.dt)
        sc.time = (k + 1) * sc.dt
        if (k + 1) % 20 == 0 or k + 1 == n:
            with open(out, "w") as f:
                json.dump(result(sc, time.perf_counter() - t0, k + 1, data), f, indent=1)
            sc.tracker.write_csv(out.rsplit(".", 1)[0] + "_excitations.csv")
            np.savetxt(out.rsplit(".", 1)[0] + "_errors.csv", np.column_stack([sc.tracker.times, sc.tracker.errors]),
                       delimiter=",", header="time," + ",".join(t.name for t in sc.tracker.targets), comments="")
            print(f"t = {sc.time:.3f} s, {time.perf_counter() - t0:.0f} s wall", flush=True)
    print(json.dumps(result(sc, time.perf_counter() - t0, n, data), indent=1))


if __name__ == "__main__":
    main()
