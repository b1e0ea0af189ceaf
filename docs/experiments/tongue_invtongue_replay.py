"""ArtiSynth's own inverse runs of its standalone hex tongue (``TongueInvDemo``), replayed forward on warpskin.

`artisynth_models/src/artisynth/models/tongue3d/data/invtongue/tip_lateral/<case>/` (cases ``lateral``,
``lateral_braced``, ``protrude``, ``protrude_lateral``, ``protrude_lateral_braced``) holds, for each run,
``excitations.txt`` (the 11 bilateral exciters the TrackingController computed, every 10 ms) and
``model_target_position.txt`` (where ArtiSynth's tongue *actually* put the 22 tracked nodes under those
excitations, every 10 ms, metres). Unlike the swallow probes these record ArtiSynth's achieved motion, not
its targets, so a forward replay compares the two models directly. TongueInvDemo is HexTongueDemo with
gravity 0 (tongue and mech), ConstrainedBackwardEuler at 0.01 s, the tongue.node geometry (no rest-posture
file, no +2 mm shift), hard incompressibility AUTO, activation stiffening on (one step behind); its jaw and
hyoid attachment files are the airway data's (data README 3).

Time base: RootModel applies controllers at (ta, tb) before the step and output probes at tb after it, so
the excitation recorded at t_k drove the step that ends at t_k (u(t1) for each step here).

Copy a case folder out of the artisynth_models snapshot (the ArtiSynth data are not committed), then

    .venv/bin/python docs/experiments/tongue_invtongue_replay.py CASE_DIR [--t-end 1.0] [--dt 0.01]
        [--integrator backward-euler|trapezoidal] [--fidelity artisynth|previous] [--no-lag]

Prints one JSON line: per tracked node the RMS and max distance (mm) between warpskin's and ArtiSynth's
positions, ArtiSynth's own largest displacement of that node, and both tips at 0.1 s intervals.
"""

import argparse
import dataclasses
import json
import pathlib
import time

import numpy as np

from warpskin.dynamics.tongue import build_tongue
from warpskin.io import artisynth as art

#: the 22 nodes of ``model_target_position.txt``, in column order ("tip" is node 919)
TRACKED = (338, 339, 340, 341, 919, 359, 926, 361, 751, 752, 753, 754, 772, 774, 166, 301, 299, 141, 579,
           554, 712, 714)
EXCITERS = ("GGP", "GGM", "GGA", "STY", "GH", "MH", "HG", "VERT", "TRANS", "IL", "SL")


def read_probe(path):
    """(times (k,), values (k, n)) of an ArtiSynth numeric-probe text file."""
    rows = [ln.split() for ln in pathlib.Path(path).read_text().splitlines()[2:] if ln.strip()]
    a = np.array([[float(v) for v in r] for r in rows])
    return a[:, 0], a[:, 1:]


def run(data, case, *, dt=0.01, t_end=1.0, integrator="backward-euler", stiffening_lag=True, **build_kw):
    from warpskin.dynamics.solver import ImplicitEulerSolver

    case = pathlib.Path(case)
    te, ex = read_probe(case / "excitations.txt")
    tp, pos = read_probe(case / "model_target_position.txt")
    pos = pos.reshape(len(tp), -1, 3)
    tongue = art.load_tongue(data)
    standalone = dataclasses.replace(tongue, rest_points=tongue.node_file_points.copy())
    tm = build_tongue(standalone, scalar="float64", gravity=(0.0, 0.0, 0.0), stiffening_lag=stiffening_lag,
                      **build_kw)
    m = tm.model
    m.stiffening.reset(np.zeros(len(m.exciter_names)))
    cols = [m.exciter(n) for n in EXCITERS]
    solver = ImplicitEulerSolver(m, integrator=integrator)
    s, c = m.state(), m.control()
    start = np.abs(s.node_q[list(TRACKED)] - pos[0]).max()
    out, times, status, wall = [], [], "ok", time.perf_counter()
    for _ in range(int(round(t_end / dt))):
        t1 = s.time + dt
        c.exciter_activation[:] = 0.0
        c.exciter_activation[cols] = [np.interp(t1, te, ex[:, j]) for j in range(len(EXCITERS))]
        try:
            solver.step(s, s, c, dt)
        except Exception as e:  # report where it stops
            status = f"stopped at t = {s.time:.3f} s: {str(e)[:160]}"
            break
        out.append(s.node_q[list(TRACKED)].copy())
        times.append(s.time)
    out, times = np.array(out), np.array(times)
    ref = np.stack([np.stack([np.interp(times, tp, pos[:, i, k]) for k in range(3)], axis=1)
                    for i in range(len(TRACKED))], axis=1)
    err = np.linalg.norm(out - ref, axis=2) * 1e3  # (steps, nodes) mm
    reach = np.linalg.norm(pos - pos[0], axis=2).max(0) * 1e3
    wreach = np.linalg.norm(out - pos[0][None], axis=2).max(0) * 1e3
    every = max(1, int(round(0.1 / dt)))
    tip = TRACKED.index(919)
    return dict(case=case.name, dt=dt, integrator=integrator, status=status, steps=len(times),
                start_offset_mm=float(start * 1e3), exciter_peaks=dict(zip(EXCITERS, ex.max(0).round(3).tolist())),
                rms_mm=dict(zip(map(str, TRACKED), np.sqrt((err ** 2).mean(0)).round(3).tolist())),
                max_mm=dict(zip(map(str, TRACKED), err.max(0).round(3).tolist())),
                artisynth_max_disp_mm=dict(zip(map(str, TRACKED), reach.round(3).tolist())),
                warpskin_max_disp_mm=dict(zip(map(str, TRACKED), wreach.round(3).tolist())),
                rms_all_mm=float(np.sqrt((err ** 2).mean())),
                tip_mm=[[round(float(times[i]), 2), *np.round(1e3 * out[i, tip], 2).tolist(),
                         *np.round(1e3 * ref[i, tip], 2).tolist()] for i in range(every - 1, len(times), every)],
                ms_per_step=1e3 * (time.perf_counter() - wall) / max(len(times), 1))


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("case", help="a copy of tongue3d/data/invtongue/tip_lateral/<case>/")
    ap.add_argument("--data", default=str(pathlib.Path(__file__).resolve().parents[3] / "shared/data/artisynth-airway"))
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--dt", type=float, default=0.01)
    ap.add_argument("--integrator", default="backward-euler")
    ap.add_argument("--fidelity", default="artisynth", help="build_tongue fidelity (diagnostic: previous)")
    ap.add_argument("--no-lag", action="store_true", help="diagnostic: stiffen with the step's own excitations")
    a = ap.parse_args()
    print(json.dumps(run(a.data, a.case, dt=a.dt, t_end=a.t_end, integrator=a.integrator, fidelity=a.fidelity,
                         stiffening_lag=not a.no_lag)))
