"""Replay ArtiSynth's swallow excitations (probes/computedExcitations) on build_tongue and measure the
tracked nodes 919/873/859 against probes/invTargetPos (data README 9), the tip's sideways drift, the
volume, and the wall time. Prints one JSON line.

    .venv/bin/python docs/experiments/tongue_replay.py [--incomp auto|off] [--integrator trapezoidal|backward-euler]
        [--dt 0.005] [--t-end 1.0] [--contact [maxilla|jaw|maxilla,jaw]] [--kkt-reuse 1]
        [--gravity 9.8] [--fidelity artisynth|previous] [--bulk element|gauss] [--initial rest|artisynth]
        [--jaw-pose code|tongue]

``--initial artisynth`` starts from ArtiSynth's t = 0 state (``TongueModel.artisynth_state``: the jaw and
hyoid nodes where its attachments put them, the rest posture elsewhere); ``--jaw-pose`` picks the jaw
centre for it ("code": the teeth-smoothed mesh's, as the code runs; "tongue": the one the rest file fits).
"""

import argparse
import json
import pathlib
import time

import numpy as np

from warpskin.dynamics.tongue import build_tongue
from warpskin.io.artisynth_airway import read_numeric_probe
from warpskin.io.swallow_probe import PROBE_FILE, read_swallow_excitations

NODES = (919, 873, 859)


def replay(data, *, incomp="auto", integrator="trapezoidal", dt=0.005, t_end=1.0, contact=False, kkt_reuse=1,
           gravity=9.8, fidelity="artisynth", bulk=None, initial="rest", jaw_pose="code"):
    from warpskin.dynamics.solver import ImplicitEulerSolver

    data = pathlib.Path(data)
    tm = build_tongue(data, scalar="float64", incompressibility=incomp, gravity=(0.0, 0.0, -gravity),
                      fidelity=fidelity, stiffening_lag=fidelity == "artisynth", bulk=bulk)  # the probe sets u(t1) before a step
    m = tm.model
    sched = read_swallow_excitations(data / PROBE_FILE, m.exciter_names)
    tgt = read_numeric_probe(data / "probes" / "invTargetPos", value_scale=1e-3)
    kw = dict(integrator=integrator, kkt_reuse=kkt_reuse)
    if contact:  # "maxilla", "jaw" or "maxilla,jaw": the pairs of the swallow scene (UpperAirway.contact_pairs)
        from warpskin.coupling import Collidable, CoupledSolver, fem_collidable, world_collidable
        from warpskin.io.artisynth import load_rigid_meshes

        names = [n for n in str(contact).split(",") if n]
        if any(n not in ("maxilla", "jaw") for n in names):
            raise SystemExit(f"--contact: maxilla, jaw or maxilla,jaw (got {contact!r})")
        rigid = load_rigid_meshes(data, names)
        pairs = []
        if "maxilla" in names:
            maxilla = world_collidable(rigid["maxilla"].mesh, "maxilla", spacing=2e-3)
            pairs.append((maxilla, fem_collidable(m, m.fems[0], name="tongue")))
        if "jaw" in names:  # free tongue surface nodes against the closed jaw (ArtiSynth: collideTongueJaw)
            from warpskin.skinning.distance_weights import fem_surface

            free = np.setdiff1d(np.unique(fem_surface(tm.tongue.hexes)), tm.fixed_nodes)
            pts = Collidable("tongue nodes", "fem", np.zeros((0, 3), np.int32), nodes=free)
            pairs.append((pts, world_collidable(rigid["jaw"].mesh, "jaw")))
        solver = CoupledSolver(m, contact_pairs=pairs, margin=4e-3, **kw)
    else:
        solver = ImplicitEulerSolver(m, **kw)
    s, c = (m.state() if initial == "rest" else tm.artisynth_state(jaw_pose)), m.control()
    if m.stiffening is not None and getattr(m.stiffening, "lag", False):
        m.stiffening.reset(np.zeros(len(m.exciter_names)))  # ArtiSynth: the probe is first applied at t1
    es = m.element_sets[0]
    from warpskin.dynamics.incompressibility import IncompressibilityRows
    import warp as wp

    vrows = IncompressibilityRows(es, np.ones(es.count), np.ones(m.node_count, bool), m.dof_count)
    v0 = vrows.rest_volume.sum()
    errs, ys, vols, t = [], [], [], 0.0
    status = "ok"
    wall = time.perf_counter()
    n = int(round(t_end / dt))
    for k in range(n):
        c.exciter_activation[:] = sched.at(s.time + dt)
        try:
            solver.step(s, s, c, dt)
        except Exception as e:  # report where it stops
            status = f"stopped at t = {s.time:.3f} s: {e}"
            break
        target = np.array([np.interp(s.time, tgt.times, tgt.values[:, j]) for j in range(9)]).reshape(3, 3)
        errs.append(np.linalg.norm(s.node_q[list(NODES)] - target, axis=1))
        ys.append(s.node_q[919, 1])
        vols.append(vrows.volumes(wp.array(s.node_q, dtype=wp.vec3d)).sum() / v0 - 1)
    wall = time.perf_counter() - wall
    errs = np.array(errs) * 1e3
    every = max(1, int(round(0.1 / dt)))
    return dict(incomp=incomp, integrator=integrator, dt=dt, contact=contact, gravity=gravity, fidelity=fidelity, bulk=bulk,
                initial=initial, jaw_pose=jaw_pose if initial != "rest" else None,
                status=status, steps=len(errs), err_every_0p1s_mm=np.round(errs[every - 1::every], 2).tolist(),
                rms_mm={str(nd): float(np.sqrt((errs[:, i] ** 2).mean())) for i, nd in enumerate(NODES)},
                max_mm={str(nd): float(errs[:, i].max()) for i, nd in enumerate(NODES)},
                tip_y_max_mm=float(np.abs(ys).max() * 1e3), tip_y_at_0p1_mm=float(ys[min(len(ys), int(0.1 / dt)) - 1] * 1e3),
                volume_change_max=float(np.abs(vols).max()), ms_per_step=1e3 * wall / max(len(errs), 1))


if __name__ == "__main__":
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(pathlib.Path(__file__).resolve().parents[3] / "shared/data/artisynth-airway"))
    ap.add_argument("--incomp", default="auto")
    ap.add_argument("--integrator", default="trapezoidal")
    ap.add_argument("--dt", type=float, default=0.005)
    ap.add_argument("--t-end", type=float, default=1.0)
    ap.add_argument("--contact", nargs="?", const="maxilla", default=None,
                    help="contact pairs: maxilla (the default of a bare --contact), jaw, or maxilla,jaw")
    ap.add_argument("--kkt-reuse", type=int, default=1)
    ap.add_argument("--gravity", type=float, default=9.8, help="m/s^2 (ArtiSynth: 9.8)")
    ap.add_argument("--fidelity", default="artisynth", help="build_tongue fidelity: artisynth | previous")
    ap.add_argument("--bulk", default=None, help="override the bulk term: element | gauss")
    ap.add_argument("--initial", default="rest", choices=("rest", "artisynth"))
    ap.add_argument("--jaw-pose", default="code", choices=("code", "tongue"))
    a = ap.parse_args()
    print(json.dumps(replay(a.data, incomp=a.incomp, integrator=a.integrator, dt=a.dt, t_end=a.t_end,
                            contact=a.contact, kkt_reuse=a.kkt_reuse, gravity=a.gravity, fidelity=a.fidelity,
                            bulk=a.bulk, initial=a.initial, jaw_pose=a.jaw_pose)))
