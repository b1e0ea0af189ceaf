"""warpskin's TrackingController on ArtiSynth's own TongueInvDemo tracking problems, beside ArtiSynth's answer.

The tongue of ``tongue_invtongue_replay.py`` (standalone, gravity 0, backward Euler at 10 ms, which replays
ArtiSynth's runs to ≤ 0.05 mm), with TongueInvDemo's targets (``ref_target_position.txt``: 22 nodes) and
controller settings (the 11 bilateral exciters, normalised H, L2 0.01, damping 0.01, no jump limit).
Compares, per run: the tracking error of both controllers (ArtiSynth's from ``model_target_position.txt``)
and the excitations (peaks, Pearson correlation on the 10 ms knots).

    .venv/bin/python docs/experiments/tongue_invtongue_track.py CASE_DIR [--t-end 1.0] [--chase artisynth|feedforward]
"""

import argparse
import dataclasses
import json
import pathlib
import sys
import time

import numpy as np

sys.path.insert(0, str(pathlib.Path(__file__).resolve().parent))
from tongue_invtongue_replay import EXCITERS, TRACKED, read_probe  # noqa: E402

from warpskin.dynamics.tongue import build_tongue  # noqa: E402
from warpskin.io import artisynth as art  # noqa: E402


def run(data, case, *, dt=0.01, t_end=1.0, chase="artisynth"):
    from warpskin.dynamics.solver import ImplicitEulerSolver
    from warpskin.dynamics.targets import NodeTarget, Trajectory
    from warpskin.dynamics.tracking import TrackingController

    case = pathlib.Path(case)
    te, ex = read_probe(case / "excitations.txt")
    tr, ref = read_probe(case / "ref_target_position.txt")
    tp, pos = read_probe(case / "model_target_position.txt")
    ref, pos = ref.reshape(len(tr), -1, 3), pos.reshape(len(tp), -1, 3)
    tongue = art.load_tongue(data)
    standalone = dataclasses.replace(tongue, rest_points=tongue.node_file_points.copy())
    tm = build_tongue(standalone, scalar="float64", gravity=(0.0, 0.0, 0.0))  # the controller sets a_prev first
    m = tm.model
    solver = ImplicitEulerSolver(m, integrator="backward-euler")
    targets = [NodeTarget(n, Trajectory(tr, ref[:, i]), name=str(n)) for i, n in enumerate(TRACKED)]
    ctl = TrackingController(solver, targets, exciters=list(EXCITERS), w_a=0.01, w_d=0.01, max_jump=None,
                             position_error_at="t1" if chase == "artisynth" else "t0")
    s, c = m.state(), m.control()
    A, P, times, wall = [], [], [], time.perf_counter()
    for _ in range(int(round(t_end / dt))):
        A.append(ctl.step(s, s, c, dt).copy())
        P.append(s.node_q[list(TRACKED)].copy())
        times.append(s.time)
    A, P, times = np.array(A), np.array(P), np.array(times)
    R = np.stack([np.stack([np.interp(times, tr, ref[:, i, k]) for k in range(3)], 1) for i in range(len(TRACKED))], 1)
    ew = np.linalg.norm(P - R, axis=2) * 1e3
    k = np.searchsorted(tp, times - 1e-9)
    ea = np.linalg.norm(pos[k] - ref[np.searchsorted(tr, times - 1e-9)], axis=2) * 1e3
    ex_at = np.array([np.interp(times, te, ex[:, j]) for j in range(len(EXCITERS))]).T
    corr = {}
    for j, n in enumerate(EXCITERS):
        a, b = A[:, j], ex_at[:, j]
        corr[n] = None if a.std() < 1e-9 or b.std() < 1e-9 else round(float(np.corrcoef(a, b)[0, 1]), 3)
    return dict(case=case.name, chase=chase, steps=len(times),
                rms_error_mm=dict(warpskin=round(float(np.sqrt((ew ** 2).mean())), 3),
                                  artisynth=round(float(np.sqrt((ea ** 2).mean())), 3)),
                max_error_mm=dict(warpskin=round(float(ew.max()), 3), artisynth=round(float(ea.max()), 3)),
                peaks={n: [round(float(A[:, j].max()), 3), round(float(ex_at[:, j].max()), 3)] for j, n in enumerate(EXCITERS)},
                correlation=corr, s_per_step=(time.perf_counter() - wall) / len(times))


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("case")
    ap.add_argument("--data", default=str(pathlib.Path(__file__).resolve().parents[3] / "shared/data/artisynth-airway"))
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--chase", default="artisynth", choices=("artisynth", "feedforward"))
    a = ap.parse_args()
    print(json.dumps(run(a.data, a.case, t_end=a.t_end, chase=a.chase)))
