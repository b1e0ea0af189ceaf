"""The tongue's saddle-point step: direct KKT (SciPy SuperLU, float64, host) next to the Warp MINRES solve
(float32, on DEVICE), built as ArtiSynth builds it (hard incompressibility AUTO → element, trapezoidal,
5 ms), GGP held at 0.5. Both solvers step the same trajectory (the direct one's state); per step: the
MINRES iterations, its true relative residual, ms per step of each (whole step, one process, side by
side) and the relative difference of the end-of-step velocities. Prints one JSON object.

    python docs/experiments/minres_tongue.py [DEVICE=cpu] [DATA=../shared/data/artisynth-airway] [STEPS=20]
"""

import json
import os
import sys
import time

import numpy as np

from warpskin.device import init_warp

dev = sys.argv[1] if len(sys.argv) > 1 else "cpu"
data = sys.argv[2] if len(sys.argv) > 2 else "../shared/data/artisynth-airway"
steps = int(sys.argv[3]) if len(sys.argv) > 3 else 20
wp = init_warp()
from warpskin.dynamics import minres as _mr  # noqa: E402
from warpskin.dynamics.solver import ImplicitEulerSolver  # noqa: E402

_solve, _t = _mr.WarpMINRES.solve, [0.0]


def _timed_solve(self, *a, **k):  # time inside the MINRES solve (uploads, iterations, residual check)
    t = time.perf_counter()
    try:
        return _solve(self, *a, **k)
    finally:
        _t[0] += time.perf_counter() - t


_mr.WarpMINRES.solve = _timed_solve
from warpskin.dynamics.tongue import TONGUE_DT, TONGUE_INTEGRATOR, build_tongue  # noqa: E402

tm = build_tongue(data, device=dev)
m = tm.model
direct = ImplicitEulerSolver(m, integrator=TONGUE_INTEGRATOR)
mr = ImplicitEulerSolver(m, integrator=TONGUE_INTEGRATOR, linear_solver="minres")
s, c = m.state(), m.control()
c.exciter_activation[m.exciter("GGP")] = 0.5
rows = []
for k in range(steps):
    a, b = s.copy(), s.copy()
    t0 = time.perf_counter()
    direct.step(s, a, c, TONGUE_DT)
    t1 = time.perf_counter()
    _t[0] = 0.0
    mr.step(s, b, c, TONGUE_DT)
    t2 = time.perf_counter()
    du = float(np.abs(a.node_qd - b.node_qd).max() / max(np.abs(a.node_qd).max(), 1e-30))
    rows.append(dict(step=k, direct_ms=1e3 * (t1 - t0), minres_ms=1e3 * (t2 - t1), minres_solve_ms=1e3 * _t[0],
                     iterations=mr.last_cg_iterations,
                     true_residual=mr.last_minres_residual, velocity_rel_diff=du))
    s = a
warm = rows[2:] if len(rows) > 4 else rows  # first steps compile kernels / build the patterns
out = dict(device=str(wp.get_device(dev)), warp=wp.__version__, dofs=mr.nred, constraints=mr.incompressibility_count,
           dt=TONGUE_DT, integrator=TONGUE_INTEGRATOR, rtol=mr.cg_rtol, steps=steps,
           load=os.getloadavg()[0] if hasattr(os, "getloadavg") else None,
           median_direct_ms=float(np.median([r["direct_ms"] for r in warm])),
           median_minres_ms=float(np.median([r["minres_ms"] for r in warm])),
           median_minres_solve_ms=float(np.median([r["minres_solve_ms"] for r in warm])),
           ms_per_iteration=float(np.median([r["minres_solve_ms"] / max(r["iterations"], 1) for r in warm])),
           median_iterations=float(np.median([r["iterations"] for r in warm])),
           max_velocity_rel_diff=max(r["velocity_rel_diff"] for r in rows),
           max_true_residual=max(r["true_residual"] for r in rows), per_step=rows)
print(json.dumps(out, indent=1))
