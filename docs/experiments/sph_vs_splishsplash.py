"""warpskin's CPU SPH against SPlisHSPlasH 2.19, one thread each, on the same 3-D dam break; and
warpskin's neighbour search against scipy's cKDTree. Prints one JSON object (or writes ``--out``).

    python docs/experiments/sph_vs_splishsplash.py [--cells 10,20] [--solvers wcsph,dfsph]
        [--sim-time 0.05] [--repeat 3] [--neighbours 10000,100000] [--no-peer] [--out FILE]

The dam break (Martin & Moyce's column, as ``scenes/dam_break.py`` builds it, but 3-D: the column
is a wide, 2a high and a deep, a = 0.05715 m, ``cells`` particles across each of its widths, against
the corner of a tank 5a × 3a × (a + dx), dx = a/cells; water ρ0 = 1000 kg/m³, ν = 1e-6 m²/s,
gravity 9.81 m/s²). Both codes get the same particles (warpskin's ``seed_box``; SPlisHSPlasH's
fluid block is placed so that its lattice is the same, and the script checks it), the same kernel
support H = 2 dx (SPlisHSPlasH: particle radius dx/2, support 4 r), a one-layer Akinci et al. 2012
boundary (warpskin's samples of the tank's faces, handed to SPlisHSPlasH as its boundary's
particle file, and warpskin's wall volumes ψ_b = γ ρ0 / Σ W_bk and particle mass, set in
SPlisHSPlasH after its first step, which is then undone: with Akinci's γ = 1 the seeded column
starts 15 % over-dense at the walls and SPlisHSPlasH's WCSPH blows it apart), free-slip walls, and:

- WCSPH: the same fixed time step, warpskin's CFL limit 0.25 h/(c0 + U) with h = dx, c0 = 10 U and
  U = 2√(2ga) (the scene's), Tait stiffness B = c0²ρ0/7, exponent 7, pressure clamped at 0 in both;
  XSPH off in both (their XSPH filters differ).
- DFSPH: adaptive steps by the same rule, 0.2 dx/U (SPlisHSPlasH's cflFactor 0.5 · 0.4 · 2r),
  capped at 5 ms; tolerances 0.05 % (density) and 0.1 % (divergence) in both.

What still differs (the script cannot make it equal): warpskin's step also runs its mesh guard
(one closest-point query per particle near a wall) and its skinned neighbour lists; SPlisHSPlasH
runs CompactNSearch over fluid and wall particles every step and a tabulated cubic spline (its
default "precomputed cubic") with AVX over 8 neighbours; warpskin's DFSPH
stops at ≥ 1 iteration, SPlisHSPlasH's at ≥ 2 (density) — iterations are reported; SPlisHSPlasH's
viscosity is its "Standard" (Monaghan-type) form, warpskin's Morris et al. 1997, both one pass over
the neighbours; dt limits differ in details (warpskin also caps by 0.25 √(h/g), SPlisHSPlasH
includes dt·a in the speed).

Each measurement runs in its own subprocess with OMP_NUM_THREADS=1 (the peer also needs
LD_PRELOAD=/lib/x86_64-linux-gnu/libGLdispatch.so.0 here); the worker reports its CPU time over
its wall time and its thread count, so a multi-threaded run shows. Each case simulates one 5 ms
frame untimed (kernel loading, set-up), then ``--sim-time`` seconds timed; the cost is wall time /
(fluid particles × steps), by the process's CPU time (``ratio_cpu``, the figure to quote on a
shared machine: each worker is one thread) and by wall time (``ratio_wall``). The codes' runs are
interleaved and repeated, and the best of each is reported with the ratio warpskin / SPlisHSPlasH
(< 1: warpskin faster).
The codes' medians and the ratio of the medians (``ratio_cpu_median``) are reported too, and each
run's load average (before, after). The neighbour search case is the bench's (`warpskin bench sph
--cases neighbours`): the cell-sorted grid's build + a distance-checked count within H = 2 dx for
every point of a jittered lattice, against cKDTree's tree build + query_ball_point(return_length=True);
the counts and the pair sets are compared (``check``). SPlisHSPlasH is
optional: without ``pysplishsplash`` its rows are skipped with a message.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import platform
import statistics
import subprocess
import sys
import tempfile
import time

A = 0.05715          # column width (m), Martin & Moyce's 2.25 in
G = 9.81
RHO0 = 1000.0
NU = 1.0e-6          # kinematic viscosity (m²/s), water
FRAME = 0.005        # one outer step (s), as the scene's
PRELOAD = "/lib/x86_64-linux-gnu/libGLdispatch.so.0"


# --------------------------------------------------------------------------------------------------
# the case, shared by both codes
# --------------------------------------------------------------------------------------------------
def geometry(cells: int):
    """dx (m), tank extent (3,), the fluid block [lo, hi] given to seed_box, and the warpskin params."""
    from warpskin.sph import FluidParams

    dx = A / cells
    depth = (cells + 1) * dx
    tank = (5.0 * A, 3.0 * A, depth)
    lo = (0.5 * dx, 0.5 * dx, 0.5 * dx)
    hi = (A + 0.5 * dx, 2.0 * A + 0.5 * dx, depth - 0.5 * dx)
    params = FluidParams(dx=dx, rho0=RHO0, viscosity=NU * RHO0, max_speed=2.0 * math.sqrt(2.0 * G * A),
                         gravity=(0.0, -G, 0.0), xsph=0.0, wall_viscosity=0.0)
    return dx, tank, lo, hi, params


def tank_wall(cells: int):
    """warpskin's MeshBoundary of the tank (the scene's: faces gridded at dx, samples at dx), whose
    boundary particles both codes use."""
    from warpskin.sph import MeshBoundary, box_mesh

    dx, tank, _, _, _ = geometry(cells)
    return MeshBoundary(box_mesh((0.0, 0.0, 0.0), tank, spacing=dx, name="tank"), spacing=dx, no_slip=False)


def neighbour_means(x, xb, H):
    """Mean fluid and wall neighbours within H of the fluid particles (cKDTree, float64), the same
    count for both codes' final states."""
    import numpy as np
    from scipy.spatial import cKDTree

    f = cKDTree(x).query_ball_point(x, H, return_length=True) - 1
    w = cKDTree(xb).query_ball_point(x, H, return_length=True)
    return float(np.mean(f)), float(np.mean(w))


def wcsph_dt(params) -> float:
    """The fixed WCSPH time step (s) both codes use: FRAME split into sub-steps within warpskin's CFL
    limit at the scene's design speed."""
    n = math.ceil(FRAME / params.dt_limit(params.max_speed) * (1.0 - 1e-9))
    return FRAME / n


def _thread_info():
    try:
        with open("/proc/self/status") as f:
            for line in f:
                if line.startswith("Threads:"):
                    return int(line.split()[1])
    except OSError:
        pass
    return None


# --------------------------------------------------------------------------------------------------
# workers (one measurement each, in a subprocess)
# --------------------------------------------------------------------------------------------------
class LaunchProfile:
    """Per-kernel wall time of every ``wp.launch`` (and hash-grid build) while active; CPU launches
    run synchronously, so the time around the call is the kernel's."""

    def __init__(self, wp):
        import collections

        self.wp = wp
        self.t = collections.defaultdict(float)
        self.n = collections.Counter()

    def __enter__(self):
        wp = self.wp
        self._launch, self._build = wp.launch, wp.HashGrid.build

        def launch(kernel, *a, **k):
            t0 = time.perf_counter()
            r = self._launch(kernel, *a, **k)
            self.t[kernel.key] += time.perf_counter() - t0
            self.n[kernel.key] += 1
            return r

        def build(grid, *a, **k):
            t0 = time.perf_counter()
            r = self._build(grid, *a, **k)
            self.t["HashGrid.build"] += time.perf_counter() - t0
            self.n["HashGrid.build"] += 1
            return r

        wp.launch, wp.HashGrid.build = launch, build
        return self

    def __exit__(self, *exc):
        self.wp.launch, self.wp.HashGrid.build = self._launch, self._build

    def table(self, steps: int, n: int) -> dict:
        """µs per particle-step and calls per step, by kernel, biggest first."""
        return {k: {"us_per_particle_step": round(v / (steps * n) * 1e6, 4), "calls_per_step": round(self.n[k] / steps, 3)}
                for k, v in sorted(self.t.items(), key=lambda kv: -kv[1])}


def work_warpskin(solver: str, cells: int, sim_time: float, profile: bool = False) -> dict:
    import contextlib

    import numpy as np

    import warp as wp

    wp.config.log_level = getattr(wp, "LOG_WARNING", 0) if hasattr(wp, "LOG_WARNING") else 0
    wp.config.quiet = True
    from warpskin.sph import DFSPHSolver, WCSPHSolver, seed_box

    dx, tank, lo, hi, p = geometry(cells)
    x0 = seed_box(lo, hi, dx)
    wall = tank_wall(cells)
    cls = DFSPHSolver if solver == "dfsph" else WCSPHSolver
    s = cls(p, x0, boundaries=[wall], device="cpu")
    dt = wcsph_dt(p)
    k = round(FRAME / dt)

    def frame():
        if solver == "wcsph":
            s.advance(FRAME, substeps=k)
        else:
            s.advance(FRAME)

    frame()  # untimed: kernel loading
    steps0, builds0 = s.step_count, s.neighbor_list_builds
    frames = max(1, round(sim_time / FRAME))
    its = []
    prof = LaunchProfile(wp) if profile else None
    with prof or contextlib.nullcontext():
        c0, t0 = time.process_time(), time.perf_counter()
        for _ in range(frames):
            frame()
            if solver == "dfsph":
                its.append(s.last_iterations)
        wall_s = time.perf_counter() - t0
        cpu_s = time.process_time() - c0
    steps = s.step_count - steps0
    xf = s.positions()
    nf, nw = neighbour_means(xf, s.xb.numpy()[: s.nb].astype(np.float64), p.H)
    out = {"code": "warpskin", "solver": solver, "cells": cells, "n": s.n, "boundary": s.nb, "steps": steps,
           "sim_s": frames * FRAME, "wall_s": wall_s, "us_per_particle_step": wall_s / (s.n * steps) * 1e6,
           "cpu_us_per_particle_step": cpu_s / (s.n * steps) * 1e6, "cpu_over_wall": cpu_s / wall_s, "threads": _thread_info(), "dt_first": FRAME / k if solver == "wcsph" else None,
           "list_builds": s.neighbor_list_builds - builds0,
           "fluid_neighbours_mean": nf, "wall_neighbours_mean": nw,
           "front_Z": float((xf[:, 0].max() + 0.5 * dx) / A), "leaks": s.count_leaks()}
    if its:
        out["iterations_last_frame"] = list(its[-1])
    if prof:
        out["profile"] = prof.table(steps, s.n)
        out["profile_total_us"] = sum(v["us_per_particle_step"] for v in out["profile"].values())
    return out


def _obj(path, tank):
    """The tank as an outward-oriented 12-triangle OBJ (SPlisHSPlasH samples it itself)."""
    from warpskin.sph import box_mesh

    m = box_mesh((0.0, 0.0, 0.0), tank, name="tank")
    with open(path, "w") as f:
        for v in m.points:
            f.write(f"v {v[0]:.9g} {v[1]:.9g} {v[2]:.9g}\n")
        for t in m.faces:
            f.write(f"f {t[0] + 1} {t[1] + 1} {t[2] + 1}\n")


def _geo(path, points):
    """Points as a Houdini ASCII .geo file, which SPlisHSPlasH reads (through Partio) as the
    ``particleFile`` of a boundary: partio wants a PointAttrib line even without attributes."""
    with open(path, "w") as f:
        f.write(f"PGEOMETRY V5\nNPoints {len(points)} NPrims 0\nNPointGroups 0 NPrimGroups 0\n"
                "NPointAttrib 0 NVertexAttrib 0 NPrimAttrib 0 NAttrib 0\nPointAttrib\n")
        for q in points:
            f.write(f"{q[0]:.9g} {q[1]:.9g} {q[2]:.9g} 1 ( )\n")
        f.write("beginExtra\nendExtra\n")


def peer_scene(solver: str, cells: int, folder: str) -> str:
    dx, tank, lo, hi, p = geometry(cells)
    obj = os.path.join(folder, "tank.obj")
    _obj(obj, tank)
    geo = os.path.join(folder, "tank_samples.geo")
    _geo(geo, tank_wall(cells).sample_positions())
    r = 0.5 * dx
    # SPlisHSPlasH fills [start, end] at start + 2r (1 + j), j < round((end − start)/2r) − 1: with
    # start = 0, end = hi + dx/2 that is warpskin's lattice dx, 2dx, … (checked in work_peer)
    conf = {
        "particleRadius": r, "simulationMethod": 0 if solver == "wcsph" else 4, "gravitation": [0.0, -G, 0.0],
        "boundaryHandlingMethod": 0, "enableZSort": True, "stopAt": -1.0, "numberOfStepsPerRenderUpdate": 1,
        "enablePartioExport": False, "enableVTKExport": False, "enableStateExport": False,
    }
    if solver == "wcsph":
        conf.update({"timeStepSize": wcsph_dt(p), "cflMethod": 0,
                     "WCSPH": {"stiffness": p.stiffness, "exponent": p.gamma}})
    else:
        conf.update({"timeStepSize": 1.0e-3, "cflMethod": 1, "cflFactor": 0.5, "cflMaxTimeStepSize": FRAME,
                     "DFSPH": {"minIterations": 2, "maxIterations": 100, "maxError": 0.05, "maxIterationsV": 100,
                               "maxErrorV": 0.1, "enableDivergenceSolver": True}})
    scene = {
        "Configuration": conf,
        "Materials": [{"id": "Fluid", "density0": RHO0, "viscosityMethod": 1,
                       "Standard viscosity": {"viscosity": NU, "viscosityBoundary": 0.0},
                       "XSPH": {"xsph": 0.0, "xsphBoundary": 0.0}}],
        "RigidBodies": [{"geometryFile": obj, "particleFile": os.path.basename(geo), "translation": [0.0, 0.0, 0.0], "scale": [1.0, 1.0, 1.0],
                         "isDynamic": False, "isWall": True, "mapInvert": True, "samplingMode": 1}],
        "FluidBlocks": [{"id": "Fluid", "denseMode": 0, "start": [0.0, 0.0, 0.0], "end": [h + 0.5 * dx for h in hi],
                         "translation": [0.0, 0.0, 0.0], "scale": [1.0, 1.0, 1.0]}],
    }
    path = os.path.join(folder, f"dam_{solver}_{cells}.json")
    with open(path, "w") as f:
        json.dump(scene, f, indent=1)
    return path


def work_peer(solver: str, cells: int, sim_time: float) -> dict:
    import numpy as np

    import pysplishsplash as sph

    from warpskin.sph import seed_box

    dx, tank, lo, hi, p = geometry(cells)
    with tempfile.TemporaryDirectory() as folder:
        scene = peer_scene(solver, cells, folder)
        base = sph.Exec.SimulatorBase()
        base.init(sceneFile=scene, useGui=False, initialPause=False, useCache=False, outputDir=folder, stopAt=-1.0)
        base.initSimulation()
        sim = sph.Simulation.getCurrent()
        fm = sim.getFluidModel(0)
        tm = sph.TimeManager.getCurrent()
        n = fm.numActiveParticles()
        x = np.array([fm.getPosition(i) for i in range(n)], dtype=np.float64)
        ref = seed_box(lo, hi, dx)
        same = len(x) == len(ref) and float(np.abs(np.sort(x, 0) - np.sort(ref, 0)).max()) < 1e-5 * A
        ts = sim.getTimeStep()
        # the binding cannot call deferredInit (boundary set-up) by itself: runSimulation does, then
        # steps until stopAt; a per-step callback takes the times
        frames = max(1, round(sim_time / FRAME))
        stop = (1 + frames) * FRAME
        base.setValueFloat(base.STOP_AT, stop - 1e-7)
        rec = []
        x0 = ref.astype(np.float32)
        zero = np.zeros(3, np.float32)
        reset = []

        def step_done():
            if not reset:
                # after the first step (the boundary exists from here on): warpskin's wall volumes
                # (Akinci's ψ times γ, params.wall_density_scale: without it the seeded liquid
                # starts 15 % over-dense at the walls and is blown apart) and particle mass, and
                # the seeded state back, at t = 0
                bm = sim.getBoundaryModel(0)
                for b in range(bm.numberOfParticles()):
                    bm.setVolume(b, p.wall_scale * bm.getVolume(b))
                for i in range(n):
                    fm.setMass(i, p.mass)
                    fm.setPosition(i, x0[i])
                    fm.setVelocity(i, zero)
                tm.setTime(0.0)
                reset.append(True)
                return
            t = tm.getTime()
            its = (ts.getValueInt(ts.SOLVER_ITERATIONS_V), ts.getValueInt(ts.SOLVER_ITERATIONS)) if solver == "dfsph" else None
            rec.append((time.perf_counter(), time.process_time(), t, its))

        base.setTimeStepCB(step_done)
        base.runSimulation()
        # timed: the steps after the one that reached the end of the first frame
        k0 = next(k for k, r in enumerate(rec) if r[2] >= FRAME - 1e-9)
        first, last = rec[k0], rec[-1]
        steps = len(rec) - 1 - k0
        wall_s = last[0] - first[0]
        cpu_s = last[1] - first[1]
        t_start = first[2]
        its = [r[3] for r in rec[k0 + 1:]] if solver == "dfsph" else []
        xs = np.array([fm.getPosition(i) for i in range(n)], dtype=np.float64)
        # the boundary is loaded by runSimulation (its deferred initialisation)
        bm = sim.getBoundaryModel(0)
        nb = bm.numberOfParticles()
        xb = np.array([bm.getPosition(i) for i in range(nb)], dtype=np.float64)
        xb_ref = tank_wall(cells).sample_positions()
        same_wall = nb == len(xb_ref) and float(np.abs(np.sort(xb, 0) - np.sort(xb_ref, 0)).max()) < 1e-5 * A
        nf, nw = neighbour_means(xs, xb, p.H)
        out = {"code": "splishsplash", "solver": solver, "cells": cells, "n": n, "boundary": nb, "steps": steps,
               "sim_s": last[2] - t_start, "wall_s": wall_s, "us_per_particle_step": wall_s / (n * steps) * 1e6,
               "cpu_us_per_particle_step": cpu_s / (n * steps) * 1e6, "cpu_over_wall": cpu_s / wall_s, "threads": _thread_info(),
               "dt_first": tm.getTimeStepSize() if solver == "wcsph" else None,
               "fluid_neighbours_mean": nf, "wall_neighbours_mean": nw,
               "front_Z": float((xs[:, 0].max() + 0.5 * dx) / A), "same_particles_as_warpskin": bool(same),
               "same_wall_as_warpskin": bool(same_wall)}
        if its:
            out["iterations_last_step"] = list(its[-1])
        base.cleanup()
    return out


def work_neighbours(n: int, repeat: int) -> dict:
    """The bench's neighbours case (``warpskin bench sph --cases neighbours``, its answer checks
    included: counts and the pair set against cKDTree), best of ``repeat``, wall and CPU time."""
    import warp as wp

    wp.config.quiet = True
    from warpskin.benchmarks.sph import _neighbours
    from warpskin.device import init_warp

    init_warp()
    row = _neighbours(wp, "cpu", n, repeat, None)
    row["ckdtree_ms"] = row.pop("scipy_ms")
    row["threads"] = _thread_info()
    return row


# --------------------------------------------------------------------------------------------------
# driver
# --------------------------------------------------------------------------------------------------
def peer_available() -> str | None:
    """None if pysplishsplash imports here (with the preload), else why not."""
    env = dict(os.environ, OMP_NUM_THREADS="1", LD_PRELOAD=PRELOAD if os.path.exists(PRELOAD) else "")
    r = subprocess.run([sys.executable, "-c", "import pysplishsplash"], env=env, capture_output=True, text=True)
    if r.returncode == 0:
        return None
    last = (r.stderr.strip().splitlines() or ["unknown error"])[-1]
    return f"pysplishsplash does not import ({last}); pip install pysplishsplash to compare"


def run_worker(code: str, solver: str, cells: int, sim_time: float) -> dict:
    env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1", MKL_NUM_THREADS="1")
    if code == "splishsplash" and os.path.exists(PRELOAD):
        env["LD_PRELOAD"] = PRELOAD
    cmd = [sys.executable, os.path.abspath(__file__), "--worker", code, "--solver", solver, "--cells", str(cells),
           "--sim-time", str(sim_time)]
    load = os.getloadavg()[0]
    r = subprocess.run(cmd, env=env, capture_output=True, text=True)
    lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
    if r.returncode != 0 or not lines:
        tail = (r.stderr.strip().splitlines() or ["no output"])[-3:]
        return {"code": code, "solver": solver, "cells": cells, "error": " | ".join(tail)}
    out = json.loads(lines[-1])
    out["load_1min"] = [load, os.getloadavg()[0]]  # the machine's load average before and after the run
    return out


def machine() -> dict:
    import numpy as np
    import scipy

    import warp as wp

    info = {"python": platform.python_version(), "cpu": platform.processor() or platform.machine(),
            "cores": os.cpu_count(), "numpy": np.__version__, "scipy": scipy.__version__,
            "warp": wp.config.version, "load_average": os.getloadavg()}
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    info["cpu"] = line.split(":", 1)[1].strip()
                    break
    except OSError:
        pass
    try:
        from importlib.metadata import version

        info["pysplishsplash"] = version("pysplishsplash")
    except Exception:
        pass
    return info


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--cells", default="10,20", help="particles across the column (comma-separated)")
    ap.add_argument("--solvers", default="wcsph,dfsph")
    ap.add_argument("--sim-time", type=float, default=0.05, help="timed simulated seconds after a 5 ms warm-up")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--neighbours", default="10000,100000", help="point counts of the neighbour case ('' = skip)")
    ap.add_argument("--no-peer", action="store_true", help="skip SPlisHSPlasH")
    ap.add_argument("--out", default="", help="write the JSON here as well")
    ap.add_argument("--worker", choices=["warpskin", "splishsplash"], help=argparse.SUPPRESS)
    ap.add_argument("--solver", default="wcsph", help=argparse.SUPPRESS)
    ap.add_argument("--profile", action="store_true",
                    help="with --worker warpskin: time every kernel launch (µs per particle-step by kernel)")
    args = ap.parse_args(argv)

    if args.worker:
        if args.worker == "warpskin":
            r = work_warpskin(args.solver, int(args.cells), args.sim_time, args.profile)
        else:
            r = work_peer(args.solver, int(args.cells), args.sim_time)
        print(json.dumps(r), flush=True)
        return 0

    codes = ["warpskin"]
    skipped = None
    if not args.no_peer:
        skipped = peer_available()
        if skipped is None:
            codes.append("splishsplash")
        else:
            print(f"SPlisHSPlasH skipped: {skipped}", file=sys.stderr)
    cells = [int(c) for c in args.cells.split(",") if c.strip()]
    solvers = [s.strip() for s in args.solvers.split(",") if s.strip()]
    runs = []
    for rep in range(args.repeat):
        for c in cells:
            for s in solvers:
                for code in (codes if rep % 2 == 0 else codes[::-1]):  # alternate who goes first
                    r = run_worker(code, s, c, args.sim_time)
                    r["repetition"] = rep
                    runs.append(r)
                    print(f"  {code:12s} {s} {c:3d} cells: cpu {r.get('cpu_us_per_particle_step', r.get('error'))} us",
                          file=sys.stderr, flush=True)
    best = []
    for c in cells:
        for s in solvers:
            row = {"solver": s, "cells": c}
            for code in codes:
                ok = [r for r in runs if r["code"] == code and r["solver"] == s and r["cells"] == c and "error" not in r]
                if ok:
                    # best by process CPU time (the worker is one thread; on a shared machine wall
                    # time also counts the time the scheduler gave to others), wall best beside it
                    b = min(ok, key=lambda r: r["cpu_us_per_particle_step"])
                    row[code] = {k: v for k, v in b.items() if k not in ("code", "solver", "cells", "repetition")}
                    row[code]["best_wall_us_per_particle_step"] = min(r["us_per_particle_step"] for r in ok)
                    row[code]["all_cpu_us"] = [round(r["cpu_us_per_particle_step"], 4) for r in ok]
                    row[code]["all_wall_us"] = [round(r["us_per_particle_step"], 4) for r in ok]
                    row[code]["median_cpu_us"] = float(statistics.median(r["cpu_us_per_particle_step"] for r in ok))
                    row[code]["median_wall_us"] = float(statistics.median(r["us_per_particle_step"] for r in ok))
            if "warpskin" in row and "splishsplash" in row:
                w, q = row["warpskin"], row["splishsplash"]
                row["ratio_cpu"] = w["cpu_us_per_particle_step"] / q["cpu_us_per_particle_step"]
                row["ratio_wall"] = w["best_wall_us_per_particle_step"] / q["best_wall_us_per_particle_step"]
                row["ratio_cpu_median"] = w["median_cpu_us"] / q["median_cpu_us"]
                row["ratio_wall_median"] = w["median_wall_us"] / q["median_wall_us"]
            best.append(row)
    nbr = []
    if args.neighbours:
        for n in [int(float(v)) for v in args.neighbours.split(",") if v.strip()]:
            env = dict(os.environ, OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
            code = (f"import json, sys; sys.path.insert(0, {os.path.dirname(os.path.abspath(__file__))!r}); "
                    f"import sph_vs_splishsplash as m; print(json.dumps(m.work_neighbours({n}, {max(3, args.repeat)})))")
            r = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True, text=True)
            lines = [ln for ln in r.stdout.splitlines() if ln.startswith("{")]
            nbr.append(json.loads(lines[-1]) if lines else {"n": n, "error": r.stderr.strip()[-300:]})
    result = {"machine": machine(), "sim_time_s": args.sim_time, "repeat": args.repeat, "dam_break": best,
              "neighbours": nbr, "runs": runs}
    if skipped:
        result["splishsplash_skipped"] = skipped
    text = json.dumps(result, indent=1)
    print(text)
    if args.out:
        with open(args.out, "w") as f:
            f.write(text + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
