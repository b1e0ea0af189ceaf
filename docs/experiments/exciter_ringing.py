"""Which of the exciter sweep's inversions are the trapezoidal rule's undamped stiff modes (issue 12, item 4)?

    .venv/bin/python docs/experiments/exciter_ringing.py --pairs STY:0.5,HG:1.0 [--integrator trapezoidal]
        [--dt 0.005] [--t-end 0.5] [--log] [--newton 3]
    .venv/bin/python docs/experiments/exciter_ringing.py --matrix --pairs ...   (the table in docs/dynamics.md)

Each (exciter, level) is held from rest as ``tongue_exciters.py`` holds it (``build_tongue(scalar="float64",
incompressibility="auto", stiffening_lag=True)``, ``kkt_reuse=5``, the exciter at its level from t = 0), with
the integrator and step given. Each step logs (``--log``: one JSON line per step): the smallest min det F over
the elements (the solver's ``jmin``, from the step's own force evaluation) and its element, the largest node
speed, and ``cos``: the median over the 10 fastest nodes of the cosine between each node's velocity at this
step and at the step before (ringing at the Nyquist frequency, a velocity that reverses every step: ≈ −1).
One JSON summary line per run: status, the inverted element, its min det F over the last steps, the speed
growth and the cosines of the last 5 steps before the stop (or of the last 5 steps of a run that holds).

Background: the trapezoidal rule's amplification factor on a mode of stiffness k, damping c, mass m is
(1 − h c/2m − h² k/4m)/(1 + h c/2m + h² k/4m) (of the θ-method with θ = 1/2), which tends to −1 as h² k/m or
h c/m grows (Rayleigh β K makes a stiff mode more heavily damped, and so closer to −1, not safer); backward
Euler's tends to 0. tests/test_dynamics_integrators.py checks both on the solver's own step.
"""

import argparse
import json
import pathlib
import re
import time

import numpy as np

from warpskin.dynamics.tongue import build_tongue


def hold(tm, name, level, *, integrator="trapezoidal", dt=0.005, t_end=0.5, kkt_reuse=5, log=False, n_fast=10,
         newton=1):
    from warpskin.dynamics.solver import ImplicitEulerSolver

    m = tm.model
    if m.stiffening is not None:
        m.stiffening.reset()
    solver = ImplicitEulerSolver(m, integrator=integrator, kkt_reuse=kkt_reuse, newton_iterations=newton)
    s, c = m.state(), m.control()
    c.exciter_activation[m.exciter(name)] = level
    es = m.element_sets[0]
    v_prev = s.node_qd.copy()
    rows, jh, vh = [], [], []
    status, elem, wall = "ok", None, time.perf_counter()
    for k in range(int(round(t_end / dt))):
        try:
            solver.step(s, s, c, dt)
        except Exception as e:  # noqa: BLE001 (the inverted element's message)
            status = f"stopped at t = {s.time:.4f} s"  # the last good step's time, as tongue_exciters.py
            hit = re.search(r"element (\d+)", str(e))
            elem = int(hit.group(1)) if hit else None
            msg = str(e)[:200]
            break
        jm = np.asarray(es.jmin.numpy(), dtype=np.float64)
        jh.append(jm.copy())
        v = s.node_qd
        spd = np.linalg.norm(v, axis=1)
        fast = np.argsort(spd)[-n_fast:]
        cs = np.einsum("ij,ij->i", v[fast], v_prev[fast]) / (spd[fast] * np.linalg.norm(v_prev[fast], axis=1) + 1e-30)
        v_prev = v.copy()
        vh = (vh + [v.copy()])[-7:]
        row = dict(t=round(s.time, 4), min_detF=round(float(jm.min()), 4), elem=int(jm.argmin()),
                   vmax=round(float(spd.max()), 4), node=int(spd.argmax()), cos=round(float(np.median(cs)), 3))
        rows.append(row)
        if log:
            print(json.dumps(row), flush=True)
    out = dict(exciter=name, level=level, integrator=integrator, dt=dt, newton=newton, status=status, steps=len(rows),
               ms_per_step=round(1e3 * (time.perf_counter() - wall) / max(len(rows) + (status != "ok"), 1)))
    last = rows[-5:]
    out["last_cos"] = [r["cos"] for r in last]
    out["last_vmax"] = [r["vmax"] for r in last]
    out["vmax_growth"] = round(rows[-1]["vmax"] / max(rows[max(len(rows) - 6, 0)]["vmax"], 1e-30), 2) if rows else None
    out["min_detF_end"] = rows[-1]["min_detF"] if rows else None
    out["tip_mm"] = [round(float(x), 1) for x in 1e3 * (s.node_q[919] - m.node_rest[919])]
    if status != "ok":
        out["element"] = elem
        out["message"] = msg
        if elem is not None and jh:
            out["elem_detF_last"] = [round(float(j[elem]), 3) for j in jh[-6:]]
            nodes = np.asarray(tm.tongue.hexes)[elem]  # the inverted element's nodes: their speed and velocity reversal
            out["elem_vmax_last"] = [round(float(np.linalg.norm(v[nodes], axis=1).max()), 3) for v in vh[-6:]]
            out["elem_cos_last"] = [round(float(np.median(np.einsum("ij,ij->i", a[nodes], b[nodes]) / (
                np.linalg.norm(a[nodes], axis=1) * np.linalg.norm(b[nodes], axis=1) + 1e-30))), 3)
                for a, b in zip(vh[-6:][1:], vh[-6:][:-1])]
        # the longest run of alternating-sign velocity before the stop (cos < -0.5 on consecutive steps)
        n = 0
        for r in reversed(rows):
            if r["cos"] < -0.5:
                n += 1
            else:
                break
        out["ringing_steps_before_stop"] = n
    return out


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(pathlib.Path(__file__).resolve().parents[3] / "shared/data/artisynth-airway"))
    ap.add_argument("--pairs", required=True, help="EXCITER:LEVEL[:T_END] list (comma separated), run in this order")
    ap.add_argument("--integrator", default="trapezoidal")
    ap.add_argument("--dt", type=float, default=0.005)
    ap.add_argument("--t-end", type=float, default=0.5)
    ap.add_argument("--log", action="store_true")
    ap.add_argument("--newton", type=int, default=1, help="solves per step (diagnostic; the sweep's is 1)")
    ap.add_argument("--matrix", action="store_true", help="each pair: trapezoidal 5 ms, backward Euler 5 ms (to "
                    "T_END), then trapezoidal 2.5 ms to 0.5 s and 1 ms to min(2 t_stop + "
                    "0.05, 0.3) s, t_stop the trapezoidal 5 ms run's (T_END if it held)")
    a = ap.parse_args()
    tm = build_tongue(a.data, scalar="float64", incompressibility="auto", stiffening_lag=True)
    if a.matrix:
        pairs = [(p.split(":")[0], float(p.split(":")[1])) for p in a.pairs.split(",")]
        t_stop = {}
        for n, lv in pairs:
            r = hold(tm, n, lv, integrator="trapezoidal", dt=0.005, t_end=a.t_end)
            t_stop[n, lv] = r["steps"] * 0.005
            print(json.dumps(r), flush=True)
        for n, lv in pairs:
            print(json.dumps(hold(tm, n, lv, integrator="backward-euler", dt=0.005, t_end=a.t_end)), flush=True)
        for dt, extra, cap in ((0.0025, 0.5, 0.5), (0.001, 0.05, 0.3)):
            for n, lv in pairs:
                if t_stop[n, lv] < a.t_end - 1e-9:
                    t = min(2 * t_stop[n, lv] + extra, cap)
                    print(json.dumps(hold(tm, n, lv, integrator="trapezoidal", dt=dt, t_end=t)), flush=True)
        raise SystemExit
    for p in a.pairs.split(","):
        f = p.split(":")
        t_end = float(f[2]) if len(f) > 2 else a.t_end
        print(json.dumps(hold(tm, f[0], float(f[1]), integrator=a.integrator, dt=a.dt, t_end=t_end, log=a.log,
                              newton=a.newton)),
              flush=True)
