"""The swallow driven by inverse tracking (``excitations=inverse``, the default) over DURATION, with its
tracking error per target, the controller's and the tongue step's time and the whole step's time.

    python docs/experiments/swallow_inverse.py DATA OUT.json [DURATION] [KEY=VALUE ...]

``DATA``: the ArtiSynth airway folder; ``DURATION`` (s, default 1.0); scene parameters as ``--set``
takes them (e.g. ``dx=0.003``, the coarse CPU resolution). Writes OUT.json every 20 steps (a run cut
short, or one that fails, still leaves its numbers and the error), and the scene's summary at the end.
A stand-alone tool for development, not part of the package or the tests.
"""
import json
import sys
import time
import traceback

import numpy as np

from warpskin.recorder import Recorder
from warpskin.runner import load_scene


def result(sc, walls, steps, error=None):
    ctl = sc.tracker
    E = 1e3 * np.asarray(ctl.errors).reshape(-1, len(ctl.targets))
    tc, ts = np.asarray(ctl.timings["controller"][1:]), np.asarray(ctl.timings["step"][1:])
    w = np.asarray(walls[1:])
    out = {
        "simulated (s)": round(ctl.times[-1], 4) if ctl.times else 0.0, "steps": steps,
        "params": {k: v for k, v in sc.p.items() if k != "data"},
        "error RMS, max (mm)": {t.name: [round(float(np.sqrt(np.mean(E[:, i] ** 2))), 4), round(float(E[:, i].max()), 4)]
                                for i, t in enumerate(ctl.targets)} if len(E) else None,
        "steps with a target out of reach (> 0.1 mm)": int((np.asarray(ctl.misses).max(1) > 1e-4).sum()) if ctl.misses else 0,
        "time per step (s, median): whole step, controller, tongue step": [
            round(float(np.median(w)), 3), round(float(np.median(tc)), 3), round(float(np.median(ts)), 3)] if len(w) else None,
        "wall (s)": round(float(np.sum(walls)), 1),
    }
    if error is not None:
        out["stopped"] = error
    return out


def main():
    data, out = sys.argv[1], sys.argv[2]
    duration = float(sys.argv[3]) if len(sys.argv) > 3 else 1.0
    _, cls = load_scene("swallow")
    params = {"data": data}
    for kv in sys.argv[4:]:
        k, v = kv.split("=", 1)
        params[k] = cls.convert_param(k, v)
    sc = cls(**params)
    sc.setup(Recorder())
    n = int(round(duration / sc.dt))
    walls = []
    for k in range(n):
        t = time.perf_counter()
        try:
            sc.step(sc.dt)
        except Exception as e:  # record where and why it stopped
            res = result(sc, walls, k, error=f"step {k}: {type(e).__name__}: {e}")
            res["traceback"] = traceback.format_exc()[-2000:]
            json.dump(res, open(out, "w"), indent=1)
            print(json.dumps(res, indent=1))
            return
        walls.append(time.perf_counter() - t)
        if (k + 1) % 20 == 0 or k + 1 == n:
            json.dump(result(sc, walls, k + 1), open(out, "w"), indent=1)
            print(f"t = {sc.time:.3f} s, {sum(walls):.0f} s wall", flush=True)
    res = result(sc, walls, n)
    res["summary"] = sc.summary()
    json.dump(res, open(out, "w"), indent=1, default=str)
    print(json.dumps(res, indent=1, default=str))


if __name__ == "__main__":
    main()
