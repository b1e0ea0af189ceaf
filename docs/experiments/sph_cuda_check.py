"""The SPH neighbour search and both solvers on a Warp device against independent answers, for the
GPU machine (the CPU runs it too): prints one JSON object.

    python docs/experiments/sph_cuda_check.py [DEVICE=cuda:0]

1. ``NeighborGrid`` (both builds: stable radix sort and counting sort; full shell, and the half
   shell where selected) on a jittered lattice of 97 336 points and on a cloud that wraps the
   bucket table: counts and pair sets against scipy's cKDTree (float64; float32 ties at the
   radius are counted apart).
2. The solver's neighbour lists (the device's default build: on CUDA one 32-lane block per row,
   slot-major) against float64 brute force, fluid and wall, on a jittered block in a closed box.
3. The 3-D dam break of ``sph_vs_splishsplash.py`` (10 particles across the column) for 25 ms with
   WCSPH and DFSPH on DEVICE and on the CPU: the surge front, the DFSPH iterations and the largest
   position difference (float rounding and summation order differ between the devices, so the
   runs drift apart slowly; reported, not asserted), the wall time per sub-step on DEVICE, and
   no particle lost.
"""

from __future__ import annotations

import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))


def pair_check(grid, pts, x, H):
    from scipy.spatial import cKDTree

    from warpskin.benchmarks.sph import pair_codes_from_lists

    xd = x.astype(np.float64)
    n = len(x)
    counts = grid.counts(pts).numpy()
    ref = cKDTree(xd).query_ball_point(xd, H * (1 - 1e-7), return_length=True)
    offsets, ids = grid.lists(pts)
    mine = pair_codes_from_lists(offsets, ids, n)
    rp = cKDTree(xd).query_pairs(H * (1 - 1e-7), output_type="ndarray").astype(np.int64)
    theirs = np.sort(rp.min(1) * n + rp.max(1))
    diff = np.setxor1d(np.unique(mine), theirs, assume_unique=True)
    a, b = diff // n, diff % n
    tie = np.abs(np.linalg.norm(xd[a] - xd[b], axis=1) - H) <= 1e-6 * H
    tp = np.zeros(n, bool)
    tp[a[tie]] = tp[b[tie]] = True
    return {"n": n, "pairs": int(len(theirs)), "duplicates": int(len(mine) - len(np.unique(mine))),
            "pair_diff": int(len(diff)), "pair_diff_not_tie": int((~tie).sum()),
            "count_diff": int((counts != ref).sum()), "count_diff_not_tie": int(((counts != ref) & ~tp).sum())}


def grids(wp, dev):
    from warpskin.benchmarks.sph import _lattice
    from warpskin.sph.neighbors import NeighborGrid

    out = []
    rng = np.random.default_rng(0)
    lattice = _lattice(100000, 1e-3, rng).astype(np.float32)
    cloud = (rng.uniform(0, 1, (20000, 3)) * np.array([0.6, 0.05, 0.9]) - 0.2).astype(np.float32)
    for name, x, H in (("lattice", lattice, 2e-3), ("wrapping cloud", cloud, 4e-3)):
        pts = wp.array(x, dtype=wp.vec3, device=dev)
        for stable in (True, False):
            g = NeighborGrid(pts, H, device=dev, stable=stable)
            g.build()
            wp.synchronize_device(dev)
            t0 = time.perf_counter()
            for _ in range(10):
                g.build()
                g.counts(pts)
            wp.synchronize_device(dev)
            r = pair_check(g, pts, x, H)
            r.update(case=name, stable=stable, half_shell=g.half_shell, dims=list(g.dims),
                     build_count_ms=(time.perf_counter() - t0) / 10 * 1e3)
            out.append(r)
    return out


def solver_lists(wp, dev):
    from warpskin.sph import FluidParams, MeshBoundary, WCSPHSolver, box_mesh, seed_box
    from warpskin.sph import terms as T

    rng = np.random.default_rng(4)
    dx = 0.01
    x = seed_box((dx / 2,) * 3, (0.06 - dx / 2, 0.05, 0.04 - dx / 2), dx)
    x = x + rng.normal(0, 0.1 * dx, x.shape)
    box = box_mesh((-0.002, -0.002, -0.002), (0.062, 0.08, 0.042), spacing=dx)
    s = WCSPHSolver(FluidParams(dx=dx), x, boundaries=[MeshBoundary(box, spacing=dx)], device=dev)
    T.neighbor_lists(wp, s)
    R = s.nlists.radius
    xf = s.positions()
    xb = s.xb.numpy()[: s.nb].astype(np.float64)
    bad = 0
    pairs = 0
    for which, other in (("fluid", xf), ("wall", xb)):
        offsets, ids = s.nlists.csr(which)
        r = np.linalg.norm(xf[:, None, :] - other[None, :, :], axis=2)
        for i in range(s.n):
            got = ids[offsets[i]:offsets[i + 1]].tolist()
            want = set(np.nonzero(r[i] < R)[0].tolist()) - ({i} if which == "fluid" else set())
            amb = set(np.nonzero(np.abs(r[i] - R) < 1e-6)[0].tolist())
            bad += int(len(got) != len(set(got)) or set(got) - amb != want - amb)
            pairs += len(want)
    return {"n": s.n, "walls": s.nb, "tiled": s.nlists.tiled, "slot_major": s.nlists.slot_major,
            "half_shell": s.nlists.half_shell, "pairs": pairs, "rows_wrong": bad}


def dam_break(wp, dev, solver):
    import sph_vs_splishsplash as m

    from warpskin.sph import DFSPHSolver, WCSPHSolver, seed_box

    res = {}
    for d in (dev, "cpu"):
        dx, tank, lo, hi, p = m.geometry(10)
        cls = DFSPHSolver if solver == "dfsph" else WCSPHSolver
        s = cls(p, seed_box(lo, hi, dx), boundaries=[m.tank_wall(10)], device=d)
        kw = {"substeps": round(m.FRAME / m.wcsph_dt(p))} if solver == "wcsph" else {}
        s.advance(m.FRAME, **kw)  # kernel loading, graph capture
        wp.synchronize_device(d)
        steps0 = s.step_count
        t0 = time.perf_counter()
        its = []
        for _ in range(4):
            s.advance(m.FRAME, **kw)
            its.append(list(getattr(s, "last_iterations", ())))
        wp.synchronize_device(d)
        x = s.positions()
        res[str(d)] = {"x": x, "ms_per_substep": (time.perf_counter() - t0) / max(1, s.step_count - steps0) * 1e3,
                       "steps": s.step_count - steps0, "iterations": its, "front_Z": float(x[:, 0].max() / m.A),
                       "leaks": int(s.count_leaks())}
    a, b = res[str(dev)], res["cpu"]
    return {"solver": solver, "device": str(dev), "max_position_diff_dx": float(np.abs(a["x"] - b["x"]).max() / dx),
            **{f"{k}_{tag}": r[k] for tag, r in (("dev", a), ("cpu", b))
               for k in ("ms_per_substep", "steps", "iterations", "front_Z", "leaks")}}


def main():
    from warpskin.device import init_warp

    wp = init_warp()
    dev = wp.get_device(sys.argv[1] if len(sys.argv) > 1 else "cuda:0")
    out = {"device": str(dev), "name": getattr(dev, "name", ""), "warp": wp.config.version}
    for key, fn in (("grids", lambda: grids(wp, dev)), ("solver_lists", lambda: solver_lists(wp, dev)),
                    ("wcsph", lambda: dam_break(wp, dev, "wcsph")), ("dfsph", lambda: dam_break(wp, dev, "dfsph"))):
        try:
            out[key] = fn()
        except Exception as exc:  # report and go on: every part is a separate check
            out[key] = {"error": f"{type(exc).__name__}: {exc}"}
        print(json.dumps({key: out[key]}), file=sys.stderr, flush=True)
    print(json.dumps(out, indent=1))


if __name__ == "__main__":
    main()
