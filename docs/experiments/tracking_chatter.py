"""Is the tongue-track controller's excitation chatter (GGM, SL, … alternating every step over
0.07–0.35 s, docs/tracking.md) the trapezoidal rule's undamped stiff modes? Runs the ``tongue-track``
scene (its defaults) for 1 s with the given integrator and counts, per exciter, the steps in 0.07–0.35 s
where the excitation change reverses sign with both changes larger than 0.01.

    python docs/experiments/tracking_chatter.py DATA trapezoidal|backward-euler

A diagnostic for development (the scene's integrator is patched for the run), not part of the package.
"""
import json
import sys

import numpy as np

import warpskin.dynamics.tongue as tongue


def main(data, integrator):
    tongue.TONGUE_INTEGRATOR = integrator  # read by the scene's constructor
    from warpskin.scenes.tongue_track import SCENE

    sc = SCENE(data=data)

    class NoRec:  # the scene's recorder calls, discarded
        def __getattr__(self, name):
            return lambda *a, **k: None

    sc.setup(NoRec())
    for k in range(1, 201):
        sc.step(sc.dt)
        sc.time = k * sc.dt
    H, t = np.asarray(sc.tracker.history), np.asarray(sc.tracker.times)
    d = np.diff(H, axis=0)
    sel = ((t[1:] >= 0.07) & (t[1:] <= 0.35))[1:]
    flips = {}
    for j, name in enumerate(sc.tracker.exciter_names[:13]):
        dj = d[:, j]
        rev = (dj[1:] * dj[:-1] < 0) & (np.abs(dj[1:]) > 0.01) & (np.abs(dj[:-1]) > 0.01)
        flips[name] = int(rev[sel].sum())
    print(json.dumps({"integrator": integrator, "sign reversals of the excitation change, 0.07-0.35 s": flips,
                      "tracking error RMS, max (mm)": sc.summary()["tracking error RMS, max (mm)"]}, default=str))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
