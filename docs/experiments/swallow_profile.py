"""Per-phase wall time of the swallow scene: tongue step (with its contacts), skin → wall update,
liquid sub-steps, recording. Prints one JSON object.

    python docs/experiments/swallow_profile.py DEVICE DATA [DURATION] [KEY=VALUE ...]

``DEVICE``: ``cpu`` or ``cuda:0``; ``DATA``: the ArtiSynth airway folder; ``DURATION`` (s, default
1.0); scene parameters as ``--set`` takes them (e.g. ``solver=dfsph``). ``$SWALLOW_WALL`` (s): stop the
loop after this much wall time and report the steps done (``"completed": false``). The phases are timed with a
device synchronisation on each side, so their sum is the loop's wall time. A stand-alone tool for
development, not part of the package or the tests.
"""
import json
import sys
import time

import numpy as np
import warp as wp

from warpskin.recorder import Recorder
from warpskin.runner import load_scene


def main():
    device = sys.argv[1] if len(sys.argv) > 1 else "cuda:0"
    data = sys.argv[2]
    duration = float(sys.argv[3]) if len(sys.argv) > 3 else 1.0
    _, cls = load_scene("swallow")
    params = {"data": data}
    for kv in sys.argv[4:]:
        k, v = kv.split("=", 1)
        params[k] = cls.convert_param(k, v)
    wp.init()
    t0 = time.perf_counter()
    scene = cls(device=device, **params)
    rec = Recorder()
    scene.time = 0.0
    scene.setup(rec)
    wp.synchronize_device(device)
    setup = time.perf_counter() - t0
    dt = scene.dt
    n = int(round(duration / dt))
    phases = {"tongue": 0.0, "walls": 0.0, "liquid": 0.0, "record": 0.0}
    per_step = []

    def tick():
        wp.synchronize_device(device)
        return time.perf_counter()

    import os

    wall_limit = float(os.environ.get("SWALLOW_WALL", "inf"))
    loop0 = tick()
    completed = True
    for k in range(n):
        if tick() - loop0 > wall_limit:
            completed = False
            break
        a = tick()
        scene.step_tongue(dt)
        b = tick()
        for name, wall in scene.walls.items():
            wall.set_target(scene.state.skin_points[name])
        c = tick()
        scene.fluid.advance(dt)
        scene.max_speed = max(scene.max_speed, scene.fluid.max_fluid_speed())
        d = tick()
        scene.time += dt
        scene.max_moved = max(scene.max_moved, scene._wall_displacement())
        if k % 2 == 1:
            scene.record(rec, scene.time)
        e = tick()
        phases["tongue"] += b - a
        phases["walls"] += c - b
        phases["liquid"] += d - c
        phases["record"] += e - d
        per_step.append([b - a, c - b, d - c, e - d])
        if k % 20 == 0:
            print(f"step {k}/{n} t={scene.time:.3f} {[round(x, 4) for x in per_step[-1]]}", file=sys.stderr, flush=True)
    loop = tick() - loop0
    ps = np.array(per_step)
    out = {
        "device": str(wp.get_device(device)), "duration": duration, "steps": n, "completed": completed,
        "steps_done": len(per_step), "simulated_s": scene.time, "setup_s": setup, "loop_s": loop,
        "phases_s": phases, "substeps": scene.fluid.step_count,
        "per_step_median_s": dict(zip(phases, np.median(ps, axis=0).tolist())),
        "per_step_max_s": dict(zip(phases, ps.max(axis=0).tolist())),
        "list_builds": getattr(scene.fluid, "neighbor_list_builds", None),
        "graph": getattr(scene.fluid, "use_graph", None), "graph_error": str(getattr(scene.fluid, "graph_error", "")),
        "summary": scene.summary(), "params": {k: v for k, v in params.items() if k != "data"},
    }
    print(json.dumps(out, default=str))


if __name__ == "__main__":
    main()
