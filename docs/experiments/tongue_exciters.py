"""Each tongue exciter alone (the 11 bilateral ones and SL_L/SL_R), held at fixed excitations for a while
from rest: does the tongue invert, how far does the tip (919) move, how much does the volume change.
Prints one JSON line per (exciter, level).

    .venv/bin/python docs/experiments/tongue_exciters.py [--levels 0.25,0.5,0.75,1.0] [--t-end 0.5]
        [--incomp auto] [--integrator trapezoidal] [--dt 0.005] [--exciters GGP,GGA] [--pairs STY:1.0,HG:0.5]
"""

import argparse
import json
import pathlib
import time

import numpy as np

from warpskin.dynamics.tongue import build_tongue

EXCITERS = ["GGP", "GGM", "GGA", "STY", "GH", "MH", "HG", "VERT", "TRANS", "IL", "SL", "SL_L", "SL_R"]


def hold(tm, name, level, *, integrator="trapezoidal", dt=0.005, t_end=0.5, kkt_reuse=5):
    import warp as wp

    from warpskin.dynamics.incompressibility import IncompressibilityRows
    from warpskin.dynamics.solver import ImplicitEulerSolver

    m = tm.model
    if m.stiffening is not None:
        m.stiffening.reset()  # a new run from rest: no excitations from the previous run
    solver = ImplicitEulerSolver(m, integrator=integrator, kkt_reuse=kkt_reuse)
    s, c = m.state(), m.control()
    c.exciter_activation[m.exciter(name)] = level
    es = m.element_sets[0]
    vrows = IncompressibilityRows(es, np.ones(es.count), np.ones(m.node_count, bool), m.dof_count)
    v0 = vrows.rest_volume.sum()
    status, worst_dv, wall = "ok", 0.0, time.perf_counter()
    for _ in range(int(round(t_end / dt))):
        try:
            solver.step(s, s, c, dt)
        except Exception as e:
            status = f"stopped at t = {s.time:.3f} s: {str(e)[:160]}"
            break
        worst_dv = max(worst_dv, abs(vrows.volumes(wp.array(s.node_q, dtype=wp.vec3d)).sum() / v0 - 1))
    tip = (s.node_q[919] - m.node_rest[919]) * 1e3
    return dict(exciter=name, level=level, status=status, t=round(s.time, 4), tip_mm=[round(float(v), 2) for v in tip],
                volume_change_max=worst_dv, ms_per_step=1e3 * (time.perf_counter() - wall) / max(s.step, 1))


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(pathlib.Path(__file__).resolve().parents[3] / "shared/data/artisynth-airway"))
    ap.add_argument("--levels", default="0.25,0.5,0.75,1.0")
    ap.add_argument("--exciters", default=",".join(EXCITERS))
    ap.add_argument("--t-end", type=float, default=0.5)
    ap.add_argument("--dt", type=float, default=0.005)
    ap.add_argument("--incomp", default="auto")
    ap.add_argument("--integrator", default="trapezoidal")
    ap.add_argument("--pairs", default="", help="explicit EXCITER:LEVEL list (comma separated), run in this order")
    a = ap.parse_args()
    tm = build_tongue(a.data, scalar="float64", incompressibility=a.incomp, stiffening_lag=True)
    pairs = ([(p.split(":")[0], float(p.split(":")[1])) for p in a.pairs.split(",")] if a.pairs else
             [(n, float(v)) for n in a.exciters.split(",") for v in a.levels.split(",")])
    for name, level in pairs:
        print(json.dumps(hold(tm, name, level, integrator=a.integrator, dt=a.dt, t_end=a.t_end)), flush=True)
