"""ArtiSynth's own recorded run of its standalone hex tongue, replayed on warpskin.

`artisynth_models/src/artisynth/models/tongue3d/data/sty/` holds the probes of `HexTongueDemo` (its
`loadProbes`): `sty.txt` ramps the STY exciter linearly from 0 at t = 0 to 1 at t = 1 s, and
`probe_tonguetip.txt` is the recorded position of node 919 ("tip") every 10 ms, in metres, in the
tongue.node geometry (HexTongueDemo standalone: no rest-posture file, no +2 mm shift). The record stops
at t = 0.92 s after a 10 mm jump of the tip in one sample (the model failed there). HexTongueDemo steps
with ConstrainedBackwardEuler at 0.01 s, gravity −9.8 m/s² (MechModel's default), hard
incompressibility AUTO, activation stiffening on; the jaw/hyoid attachment files are the ones of the
airway data (the same blobs, data README 3).

Prints one JSON line: the warpskin tip trajectory next to ArtiSynth's at the recorded times (``table_mm``
rows t, warpskin x y z, ArtiSynth x y z with ``--record`` (a copy of probe_tonguetip.txt), else t, warpskin
x z, ArtiSynth x z from the 0.1 s rows embedded below).

    .venv/bin/python docs/experiments/tongue_sty_ramp.py [--t-end 0.9] [--dt 0.01] [--integrator backward-euler]
"""

import argparse
import dataclasses
import json
import pathlib
import time

import numpy as np

from warpskin.dynamics.tongue import build_tongue
from warpskin.io import artisynth as art

#: ArtiSynth's recorded tip (node 919) position, m, under the STY ramp: (t s, x, z) every 0.1 s, from
#: artisynth_models tongue3d/data/sty/probe_tonguetip.txt (y is 0 to 1e-9 m throughout)
ARTISYNTH_STY_TIP = np.array([
    [0.0, 0.0575741308, 0.0999159955],
    [0.1, 0.05888014920099636, 0.09491641761919413],
    [0.2, 0.06168698643131819, 0.09324235005607617],
    [0.3, 0.06406905319729427, 0.09276387605235749],
    [0.4, 0.06594621180070248, 0.0926705347943663],
    [0.5, 0.06745597153738511, 0.09271887570519868],
    [0.6, 0.06870624207817422, 0.09281948384543993],
    [0.7, 0.06976811842279668, 0.09293717877231701],
    [0.8, 0.07068892479553857, 0.09305800819386265],
    [0.9, 0.0709492006160261, 0.092633954399756],
])


def load_record(path):
    rows = [ln.split() for ln in pathlib.Path(path).read_text().splitlines()[2:] if ln.strip()]
    return np.array([[float(v) for v in r] for r in rows])


def run(data, *, dt=0.01, t_end=0.9, integrator="backward-euler", record=None, **build_kw):
    from warpskin.dynamics.solver import ImplicitEulerSolver

    tongue = art.load_tongue(data)
    standalone = dataclasses.replace(tongue, rest_points=tongue.node_file_points.copy())
    tm = build_tongue(standalone, scalar="float64", gravity=(0.0, 0.0, -9.8), stiffening_lag=True, **build_kw)
    m = tm.model
    m.stiffening.reset(np.zeros(len(m.exciter_names)))  # probe-driven: the first step sees the initial 0
    solver = ImplicitEulerSolver(m, integrator=integrator)
    s, c = m.state(), m.control()
    j = m.exciter("STY")
    out, status, wall = [[0.0, *s.node_q[919]]], "ok", time.perf_counter()
    for _ in range(int(round(t_end / dt))):
        c.exciter_activation[j] = min(1.0, s.time + dt)  # the input probe is applied at the step's end time
        try:
            solver.step(s, s, c, dt)
        except Exception as e:
            status = f"stopped at t = {s.time:.3f} s: {str(e)[:160]}"
            break
        out.append([s.time, *s.node_q[919]])
    out = np.array(out)
    res = dict(dt=dt, integrator=integrator, status=status, ms_per_step=1e3 * (time.perf_counter() - wall) / max(s.step, 1))
    if record is not None:
        rec = load_record(record)
        n = min(len(out), len(rec))
        t = out[:n, 0]
        ref = np.array([np.interp(t, rec[:, 0], rec[:, k]) for k in (1, 2, 3)]).T
        err = np.linalg.norm(out[:n, 1:] - ref, axis=1) * 1e3
        res.update(rms_mm=float(np.sqrt((err ** 2).mean())), max_mm=float(err.max()))
        res["table_mm"] = [[round(float(t[i]), 2), *[round(1e3 * float(v), 2) for v in out[i, 1:]],
                            *[round(1e3 * float(v), 2) for v in ref[i]]] for i in range(0, n, max(1, int(round(0.1 / dt))))]
    else:  # the 0.1 s rows of the record, embedded above: (t, x, z)
        every = max(1, int(round(0.1 / dt)))
        rows = out[::every][: len(ARTISYNTH_STY_TIP)]
        res["table_mm"] = [[round(float(r[0]), 2), round(1e3 * r[1], 2), round(1e3 * r[3], 2),
                            round(1e3 * a[1], 2), round(1e3 * a[2], 2)] for r, a in zip(rows, ARTISYNTH_STY_TIP)]
    return res


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(pathlib.Path(__file__).resolve().parents[3] / "shared/data/artisynth-airway"))
    ap.add_argument("--record", default="/tmp/fid/probe_tonguetip.txt")
    ap.add_argument("--t-end", type=float, default=0.9)
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--integrator", default="backward-euler")
    a = ap.parse_args()
    rec = a.record if pathlib.Path(a.record).exists() else None
    print(json.dumps(run(a.data, dt=a.dt, t_end=a.t_end, integrator=a.integrator, record=rec)))
