"""Why /u/ inverts the tongue tip (issue 15, item 2): /u/ alone from rest, logged per step.

    .venv/bin/python docs/experiments/vowels_u_collapse.py [--targets nodes|area] [--contact] [--vowel u]
        [--hold 0.25] [--glide 0.1] [--json out.json]
        diagnostics: [--theta 1] [--newton 3] [--beta-scale 0.5]
                     [--replay out.json [--zero STY] [--smooth 4] [--freeze 0.08 --steps 60]]

The ``vowels`` scene at the ``speech postures`` defaults (``sequence=<vowel>``), stepped by hand. Each step
logs: the excitations (> 0.005), the exciters at their upper bound (1 or the jump limit), the target
residuals (node targets: mm per node; area targets: |ln(A/A*)| per tracked plane), the five elements of
smallest min det F (the solver's own, over the element's Gauss points, at the step's end configuration),
and the contact count and force when contact is on. When the step fails (an inverted element), the
failing element is described at the last good step: its min det F history, whether it is in any bundle's
element list and its stiffening factor (1 + 9 a), the fascicle ends (constant-force fibre ends) at its
nodes per bundle, the fibre (line-muscle) forces on its nodes per exciter (``exciter_force_columns`` ×
excitation), its nodes' weight, their speeds, and (with contact) the contact count and total force.
Each step also logs the fastest node (speed and |Δx|/h) and the median speed. With no failure it prints
the posture's transfer-function F1–F3 (the areas are updated every step, as the area tracker's ``follow``
needs). Results of session 7 are in docs/vowels.md ("What differs from the paper").
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--targets", default="nodes")
    ap.add_argument("--contact", action="store_true")
    ap.add_argument("--vowel", default="u")
    ap.add_argument("--hold", type=float, default=0.25)
    ap.add_argument("--glide", type=float, default=0.1)
    ap.add_argument("--json", default="")
    ap.add_argument("--newton", type=int, default=1, help="solves per step (diagnostic; the scene's is 1)")
    ap.add_argument("--replay", default="", help="open loop: the excitation history of this script's --json output")
    ap.add_argument("--zero", default="", help="with --replay: these exciters (comma list) held at 0")
    ap.add_argument("--smooth", type=int, default=1, help="with --replay: moving average over this many steps")
    ap.add_argument("--freeze", type=float, default=0.0, help="with --replay: excitations held at their value at this "
                                                             "time (s) from then on, for --steps steps in all")
    ap.add_argument("--steps", type=int, default=0, help="with --replay --freeze: steps in all")
    ap.add_argument("--theta", type=float, default=0.0, help="diagnostic: the integrator's θ (0.5 trapezoidal, the "
                                                            "scene's; 1 backward Euler); 0 keeps the scene's")
    ap.add_argument("--beta-scale", type=float, default=1.0, help="diagnostic: the FEM Rayleigh β × this")
    a = ap.parse_args()

    from warpskin import SimulationError
    from warpskin.scenes.vowels import Vowels

    sc = Vowels(sequence=a.vowel, hold=a.hold, glide=a.glide, targets=a.targets, contact=a.contact)
    m, tr, st = sc.model, sc.tracker, sc.state
    es = m.element_sets[0]
    sc.solver.newton_iterations = a.newton
    if a.theta:
        sc.solver.theta = a.theta
    if a.beta_scale != 1.0:
        for key in list(sc.solver._beta_trip):
            sc.solver._beta_trip[key] = sc.solver._beta_trip[key] * a.beta_scale
    replay = None
    if a.replay:
        with open(a.replay) as f:
            replay = np.array(json.load(f)["history"], dtype=np.float64)
        for n in filter(None, a.zero.split(",")):
            replay[:, tr.exciter_names.index(n)] = 0.0
        if a.smooth > 1:
            ker = np.ones(a.smooth) / a.smooth
            pad = np.vstack([np.repeat(replay[:1], a.smooth - 1, axis=0), replay])
            replay = np.array([np.convolve(pad[:, j], ker, mode="valid") for j in range(replay.shape[1])]).T
        if a.freeze > 0:
            k0 = int(round(a.freeze / sc.dt))
            replay = np.vstack([replay[:k0], np.repeat(replay[k0 - 1:k0], max(a.steps - k0, 0), axis=0)])
    hexes = np.asarray(sc.tongue.hexes)
    names = tr.exciter_names
    bundles = sc.tongue.bundles
    dt, n_steps = sc.dt, int(round((a.hold + a.glide) / sc.dt))
    log, jhist = [], []
    failed = None
    t0 = time.perf_counter()
    q_prev, v_prev = st.node_q.copy(), st.node_qd.copy()
    for k in range(n_steps if replay is None else min(n_steps, len(replay))):
        try:
            if replay is None:
                sc.step(dt)
            else:
                tr.step(st, st, sc.control, dt, excitations=replay[k])
        except SimulationError as exc:
            failed = dict(step=k + 1, t_end=(k + 1) * dt, message=str(exc))
            break
        jm = np.asarray(es.jmin.numpy(), dtype=np.float64)
        jhist.append(jm.copy())
        u = np.asarray(tr.excitations, dtype=np.float64)
        err = np.asarray(tr.errors[-1])
        worst = np.argsort(jm)[:5]
        spd = np.linalg.norm(st.node_qd, axis=1)
        fast = int(np.argmax(spd))  # does the fastest node's velocity reverse from the step before (ringing)?
        cos_prev = float(st.node_qd[fast] @ v_prev[fast] / (spd[fast] * np.linalg.norm(v_prev[fast]) + 1e-30))
        v_prev = st.node_qd.copy()
        dxs = np.linalg.norm(st.node_q - q_prev, axis=1) / dt
        q_prev, v_prev = st.node_q.copy(), st.node_qd.copy()
        row = dict(t=round((k + 1) * dt, 4),
                   excitations={n: round(float(x), 3) for n, x in zip(names, u) if x > 0.005},
                   at_upper=list(tr.last.get("at_upper", [])),
                   residual=[round(1e3 * float(e), 2) for e in err] if a.targets == "nodes" else None,
                   min_detF={int(e): round(float(jm[e]), 3) for e in worst},
                   speed_mm_s=[int(np.argmax(spd)), round(1e3 * float(spd.max()), 1), round(1e3 * float(np.median(spd)), 2)],
                   dx_dt_mm_s=[int(np.argmax(dxs)), round(1e3 * float(dxs.max()), 1)],
                   fastest_cos_prev=round(cos_prev, 2))
        areas = np.asarray(sc.voice.areas(st.skin_points["airway"]), dtype=np.float64)  # every step: follow's continuity
        if a.targets == "area":
            ratio = areas / sc.area_goal[a.vowel]
            row["ln_ratio"] = [round(float(np.log(ratio[i])), 2) for i in sc.area_planes]
        if a.contact:
            c = sc.solver.last_contacts
            f = np.asarray(c.get("force", np.zeros((0, 3))))
            row["contacts"] = [int(len(f)), round(float(np.linalg.norm(f, axis=1).sum()) if len(f) else 0.0, 4)]
        log.append(row)
        print(json.dumps(row), flush=True)
    wall = time.perf_counter() - t0
    out = dict(vowel=a.vowel, targets=a.targets, contact=a.contact, hold=a.hold, glide=a.glide, wall_s=round(wall, 1),
               newton=a.newton, theta=a.theta or sc.solver.theta, beta_scale=a.beta_scale, replay=a.replay, zero=a.zero, failed=failed, steps=log,
               history=[[float(x) for x in h] for h in tr.history] + ([[float(x) for x in tr._ctx["a"]]] if failed
                                                                          and "a" in tr._ctx else []))
    if not failed:  # the posture held: its transfer-function formants (lips-first areas reversed)
        from warpskin.acoustics import tract_formants

        A = areas
        out["tf_Hz"] = [round(f.frequency, 1) for f in tract_formants(np.maximum(A[::-1], sc.voice.min_area),
                                                                      sc.voice.tracker.planes.length)][:3]
        print("TF", out["tf_Hz"])
    if failed:
        import re

        e = int(re.search(r"element (\d+)", failed["message"]).group(1))
        nodes = hexes[e]
        u = np.asarray(tr._ctx.get("a", tr.excitations), dtype=np.float64)  # the failed step's (set before the solve)
        failed["excitations"] = {n: round(float(x), 3) for n, x in zip(names, u) if x > 0.005}
        in_lists = [b.name for b in bundles if e in set(b.elements.tolist())]
        stiff = m.stiffening.last[e] if m.stiffening is not None and m.stiffening.last is not None else None
        ends = {}
        for b in bundles:
            ne = sum(int(f[0] in nodes) + int(f[-1] in nodes) for f in b.fascicles)
            if ne:
                ends[b.name] = ne
        # fibre forces on the element's nodes, at the last good configuration, per exciter (N)
        cols = sc.solver.exciter_force_columns(x=st.node_q, bp=st.body_q[:, :3], bq=st.body_q[:, 3:])
        rows = (3 * nodes[:, None] + np.arange(3)).ravel()
        per_ex = {}
        for j, n in enumerate(names):
            fj = cols[rows, j].reshape(-1, 3) * u[j]
            if np.abs(fj).sum() > 0:
                per_ex[n] = dict(level=round(float(u[j]), 3), sum_N=[round(float(x), 5) for x in fj.sum(axis=0)],
                                 largest_node_N=round(float(np.linalg.norm(fj, axis=1).max()), 5))
        total = (cols[rows] @ u).reshape(-1, 3)
        mass = np.asarray(m.node_mass, dtype=np.float64)[nodes] if hasattr(m, "node_mass") else None
        J = np.array(jhist)
        c = st.node_q[nodes].mean(axis=0)
        speed = np.linalg.norm(st.node_qd, axis=1)
        tracked = {str(n): round(1e3 * float(np.linalg.norm(m.node_rest[n] - m.node_rest[nodes].mean(axis=0))), 1)
                   for n in sc.nodes}
        out["element"] = dict(
            element=e, nodes=nodes.tolist(), in_bundle_lists=in_lists, stiffening_activation=None if stiff is None else
            round(float(stiff), 3), fascicle_ends_at_its_nodes=ends,
            fibre_force_per_exciter=per_ex,
            fibre_force_on_nodes_N=[[round(float(x), 5) for x in r] for r in total],
            weight_N=None if mass is None else round(float(9.81 * mass.sum()), 5),
            centroid_mm=[round(1e3 * float(x), 1) for x in c], rest_distance_to_tracked_nodes_mm=tracked,
            node_speed_mm_s=[round(1e3 * float(speed[n]), 1) for n in nodes],
            tongue_max_speed_mm_s=round(1e3 * float(speed.max()), 1),
            min_detF_history=[round(float(x), 3) for x in J[:, e]] if len(J) else [],
            elements_below_0_5_at_last_good_step=[int(i) for i in np.flatnonzero(J[-1] < 0.5)] if len(J) else [])
        if a.contact:
            c = sc.solver.last_contacts
            out["element"]["contact_keys"] = sorted(c.keys())
        print(json.dumps(out["element"], indent=1))
        print(json.dumps(failed))
    if a.json:
        with open(a.json, "w") as f:
            json.dump(out, f, indent=1)
    print(f"wall {wall:.1f} s", flush=True)


if __name__ == "__main__":
    main()
