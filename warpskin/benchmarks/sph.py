"""SPH: hash-grid neighbour search, a full WCSPH sub-step, and the 5213-particle bolus.

Cases (each beside a SciPy/NumPy reference in the same process):

- ``neighbours``: build the cell-sorted grid (``NeighborGrid``) over n jittered lattice points
  (spacing dx) and count, for every point, the points within H = 2dx (distance-checked);
  scipy.spatial.cKDTree builds its tree and answers the same query (query_ball_point,
  return_length). The counts are compared, and the grid's pair set (``lists``) with cKDTree's
  ``query_pairs``; the previous search (wp.HashGrid build + walk) is timed beside them.
- ``step``: one WCSPH sub-step (grid build, density, Tait pressure, pressure and viscous
  accelerations, integration, mesh guard) of n particles in a closed box with Akinci walls; on CUDA
  ``--substeps`` sub-steps replay as the solver's CUDA graphs (chunks of 1, 2, 4 … 64). Reference: a vectorised NumPy step of the
  fluid–fluid terms (cKDTree pairs, np.add.at scatters).
- ``bolus``: the 5 mL, 5213-particle water bolus of the paper in a closed sphere (Δx ≈ 0.99 mm,
  c0 = 10 m/s): wall time per simulated second (the goal on an H100: < 10 s); ``bolus_dfsph`` the
  same with the DFSPH solver (graphs too: its projections loop on the device).
"""

from __future__ import annotations

import math
import sys
import time

import numpy as np

from ._common import add_common_arguments, best_time, machine_info, peak_bandwidth, print_results


def add_arguments(parser):
    add_common_arguments(parser)
    parser.add_argument("--sizes", default=None,
                        help="comma-separated particle counts (default 10000 on CPU, 10000,100000,1000000 on CUDA)")
    parser.add_argument("--cases", default="neighbours,step,bolus",
                        help="comma-separated: neighbours,step,bolus,bolus_dfsph")
    parser.add_argument("--substeps", type=int, default=0, help="sub-steps per timed call (0: 1 on CPU, 20 on CUDA)")
    parser.add_argument("--bolus-time", type=float, default=0.0,
                        help="simulated seconds to time in the bolus case (0: 0.005 on CPU, 0.05 on CUDA)")


def _lattice(n, dx, rng):
    k = int(round(n ** (1.0 / 3.0)))
    g = np.arange(k) * dx
    X, Y, Z = np.meshgrid(g, g, g, indexing="ij")
    x = np.stack([X.ravel(), Y.ravel(), Z.ravel()], 1)
    x = x - x.mean(0)  # negative coordinates too
    return x + rng.uniform(-0.1 * dx, 0.1 * dx, x.shape)


def pair_codes_from_lists(offsets, ids, n):
    """The unordered pairs (i < j) of CSR neighbour lists as sorted int64 codes i·n + j."""
    row = np.repeat(np.arange(n, dtype=np.int64), np.diff(offsets))
    j = ids.astype(np.int64)
    keep = row < j
    return np.sort(row[keep] * n + j[keep])


def _neighbours(wp, device, n, repeat, sync):
    from scipy.spatial import cKDTree

    from ..sph.neighbors import NeighborGrid

    rng = np.random.default_rng(0)
    dx = 1.0e-3
    H = 2.0 * dx
    x = _lattice(n, dx, rng).astype(np.float32)
    pts = wp.array(x, dtype=wp.vec3, device=device)
    grid = NeighborGrid(pts, H, device=device)
    out = {"c": wp.zeros(len(x), dtype=wp.int32, device=device), "h": wp.zeros(len(x), dtype=wp.int32, device=device)}

    def run():
        grid.build()
        grid.counts(pts, out=out["c"])

    def run_hash():  # the previous search: wp.HashGrid build + a 27-cell walk per point
        grid.grid.build(pts, H)
        grid.hash_grid_counts(pts, out=out["h"])

    t_warp = best_time(run, repeat=repeat, sync=sync)
    t_hash = best_time(run_hash, repeat=repeat, sync=sync)
    counts = out["c"].numpy()
    xd = x.astype(np.float64)

    def ref():
        tree = cKDTree(xd)
        out["r"] = tree.query_ball_point(xd, H * (1 - 1e-7), return_length=True)

    t_ref = best_time(ref, repeat=max(1, min(repeat, 3)))
    mismatch = int((counts != out["r"]).sum())
    pairs = int(counts.sum())
    # the pair sets (untimed): the grid's lists against cKDTree's pairs. A difference is allowed only
    # where float32 rounding decides it: a pair whose float64 separation is within 1e-6 H of H (seen on
    # CUDA at 10⁶ points), and a count that differs only at such a pair's points
    offsets, ids = grid.lists(pts)
    mine = pair_codes_from_lists(offsets, ids, len(x))
    ref_pairs = cKDTree(xd).query_pairs(H * (1 - 1e-7), output_type="ndarray").astype(np.int64)
    theirs = np.sort(ref_pairs.min(1) * len(x) + ref_pairs.max(1))
    duplicates = len(mine) != len(np.unique(mine))
    diff = np.setxor1d(np.unique(mine), theirs, assume_unique=True)
    a, b = diff // len(x), diff % len(x)
    tie = np.abs(np.linalg.norm(xd[a] - xd[b], axis=1) - H) <= 1e-6 * H
    tie_points = np.zeros(len(x), bool)
    tie_points[a[tie]] = tie_points[b[tie]] = True
    bad_counts = int(((counts != out["r"]) & ~tie_points).sum())
    pair_mismatch = -1 if duplicates else int(len(diff))
    row = {"case": "neighbours", "n": len(x), "neighbours_mean": pairs / len(x), "warp_ms": t_warp * 1e3,
           "scipy_ms": t_ref * 1e3, "speedup": t_ref / t_warp, "Mpoints_per_s": len(x) / t_warp / 1e6,
           "hashgrid_ms": t_hash * 1e3, "count_mismatch": mismatch, "pair_mismatch": pair_mismatch,
           "float32_ties": int(tie.sum()), "hashgrid_count_mismatch": int((out["h"].numpy() != out["r"]).sum())}
    if duplicates or int((~tie).sum()) or bad_counts:
        row["check"] = (f"FAIL: {mismatch} counts ({bad_counts} not at a float32 tie) and {pair_mismatch} pairs "
                        f"({int((~tie).sum())} not ties{', duplicates' if duplicates else ''}) differ from cKDTree")
    else:
        row["check"] = "ok"
    if not wp.get_device(device).is_cuda:  # a shared CPU: its time (one thread each) beside the wall time
        row["warp_cpu_ms"] = best_cpu_time(run, repeat) * 1e3
        row["scipy_cpu_ms"] = best_cpu_time(ref, max(1, min(repeat, 3))) * 1e3
        row["speedup_cpu"] = row["scipy_cpu_ms"] / row["warp_cpu_ms"]
    peak = peak_bandwidth(device)
    if peak:
        # bytes: positions read by the build (12 B) and by every candidate pair (12 B), counts written (4 B)
        row["bw_fraction"] = (len(x) * 16 + pairs * 12) / t_warp / peak
    return row


def best_cpu_time(fn, repeat: int) -> float:
    """Best CPU time (s) of this thread for ``fn()`` over ``repeat`` runs (the CPU device runs
    kernels on the calling thread), after one warm-up."""
    fn()
    best = float("inf")
    for _ in range(max(1, repeat)):
        t0 = time.thread_time()
        fn()
        best = min(best, time.thread_time() - t0)
    return best


def _numpy_step(x, v, mass, p, pairs_fn):
    """NumPy reference sub-step (fluid–fluid terms only): density, Tait, pressure + viscosity, Euler."""
    from ..sph.params import kernel_values

    H, rho0 = p.H, p.rho0
    i, j = pairs_fn(x)
    d = x[i] - x[j]
    r = np.linalg.norm(d, axis=1)
    w = kernel_values(r, H)
    rho = mass * kernel_values(0.0, H) + np.bincount(i, mass * w, len(x)) + np.bincount(j, mass * w, len(x))
    pr = np.maximum(p.stiffness * ((rho / rho0) ** p.gamma - 1.0), 0.0)
    q = r / H
    k = 8.0 / (math.pi * H**3)
    dw = np.where(q <= 0.5, k * (18 * q**2 - 12 * q) / H, k * (-6 * (1 - q) ** 2) / H)
    grad = d * (dw / np.maximum(r, 1e-12))[:, None]
    fp = -(mass * (pr[i] / rho[i] ** 2 + pr[j] / rho[j] ** 2))[:, None] * grad
    eta2 = 0.01 * p.h**2
    fv = (mass * 2 * p.viscosity * (d * grad).sum(1) / (rho[i] * rho[j] * (r**2 + eta2)))[:, None] * (v[i] - v[j])
    a = np.zeros_like(x)
    np.add.at(a, i, fp + fv)
    np.add.at(a, j, -(fp + fv))
    dt = p.dt_limit(0.0)
    v = v + dt * (a + np.asarray(p.gravity))
    return x + dt * v, v


def _tank(n, dx):
    k = int(round((n / 2) ** (1.0 / 3.0)))
    return np.array([2 * k, k, k], dtype=float) * dx


def _step(wp, device, n, repeat, substeps, sync):
    from scipy.spatial import cKDTree

    from ..sph import FluidParams, MeshBoundary, WCSPHSolver, box_mesh, seed_box

    dx = 1.0e-3
    ext = _tank(n, dx)
    x0 = seed_box((0.5 * dx,) * 3, ext - 0.5 * dx, dx)
    p = FluidParams(dx=dx, viscosity=1e-3, max_speed=1.0)
    wall = MeshBoundary(box_mesh((0, 0, 0), ext, spacing=dx), spacing=dx)
    s = WCSPHSolver(p, x0, boundaries=[wall], device=device)
    dt = 0.9 * p.dt_limit(0.0)
    k = substeps
    t_warp = best_time(lambda: s.advance(k * dt, substeps=k), repeat=repeat, sync=sync) / k
    xr, vr = x0.copy(), np.zeros_like(x0)

    def pairs_fn(x):
        pr = cKDTree(x).query_pairs(p.H * (1 - 1e-7), output_type="ndarray")
        return pr[:, 0], pr[:, 1]

    # the NumPy reference needs ~1 kB per particle: skipped above 3·10⁵ particles
    t_ref = best_time(lambda: _numpy_step(xr, vr, p.mass, p, pairs_fn), repeat=1) if s.n <= 300_000 else float("nan")
    return {"case": "step", "n": s.n, "boundary": s.nb, "substeps_per_call": k, "warp_ms": t_warp * 1e3,
            "numpy_ms": t_ref * 1e3, "speedup": t_ref / t_warp, "Mparticle_steps_per_s": s.n / t_warp / 1e6,
            "graph": s.use_graph}


#: the paper's bolus: 5213 particles of 5 mL of water, spacing (m)
BOLUS_COUNT = 5213
BOLUS_DX = (5.0e-6 / BOLUS_COUNT) ** (1.0 / 3.0)


def bolus_solver(device, solver="wcsph", use_graph=None):
    """The paper's 5 mL, 5213-particle water bolus (Δx ≈ 0.99 mm, c0 = 10 m/s) at rest in a closed
    sphere one spacing larger than it: a WCSPH (or ``solver="dfsph"``) solver on ``device``."""
    from ..sph import DFSPHSolver, FluidParams, MeshBoundary, WCSPHSolver, seed_mesh, sphere_mesh

    count, dx = BOLUS_COUNT, BOLUS_DX
    R = (3 * count / (4 * math.pi)) ** (1.0 / 3.0) * dx + dx
    sphere = sphere_mesh((0.0, 0.0, 0.0), R, subdivisions=4, name="bolus-container")
    x = seed_mesh(sphere, dx)
    x = x[np.argsort(np.linalg.norm(x, axis=1))[:count]]
    p = FluidParams(dx=dx, viscosity=1e-3, max_speed=1.0)
    cls = DFSPHSolver if solver == "dfsph" else WCSPHSolver
    return cls(p, x, boundaries=[MeshBoundary(sphere, spacing=dx)], device=device, use_graph=use_graph)


def _bolus(wp, device, sim_time, sync, solver="wcsph"):
    s = bolus_solver(device, solver)
    frame = 1.0 / 200.0 if device.is_cuda else sim_time
    s.advance(frame)  # warm-up (and graph capture on CUDA)
    sync()
    builds, steps = s.neighbor_list_builds, s.step_count
    t0 = time.perf_counter()
    t = 0.0
    while t < sim_time - 1e-12:
        s.advance(frame)
        t += frame
    sync()
    wall = time.perf_counter() - t0
    leaks = s.count_leaks()
    x = s.positions()
    # the answer check: every particle still inside the sphere (the winding-number leak count) and finite
    bad = int((~np.isfinite(x).all(1)).sum())
    check = "ok" if leaks == 0 and bad == 0 else f"FAIL: {leaks} particles outside the sphere, {bad} not finite"
    return {"case": "bolus" if solver == "wcsph" else "bolus_dfsph", "n": s.n, "boundary": s.nb, "dx_mm": BOLUS_DX * 1e3, "substeps": s.last_substeps,
            "sim_s": t, "wall_s": wall, "wall_s_per_sim_s": wall / t, "leaks": leaks, "graph": s.use_graph,
            "list_builds": s.neighbor_list_builds - builds, "timed_substeps": s.step_count - steps,
            **({"graph_error": s.graph_error} if s.graph_error else {}), "check": check}


def main(args) -> int:
    from ..device import init_warp, resolve_device

    if args.json:
        import warp

        if hasattr(warp, "LOG_WARNING"):  # keep stdout pure JSON: no init banner, no module-load lines
            warp.config.log_level = warp.LOG_WARNING
    wp = init_warp()
    device = resolve_device(args.device)
    cuda = device.is_cuda
    sizes = [int(float(s)) for s in (args.sizes or ("10000,100000,1000000" if cuda else "10000")).split(",")]
    cases = [c.strip() for c in args.cases.split(",") if c.strip()]
    repeat = args.repeat or (10 if cuda else 3)
    substeps = args.substeps or (20 if cuda else 1)

    def sync():
        wp.synchronize_device(device)

    rows = []
    for n in sizes:
        if "neighbours" in cases:
            rows.append(_neighbours(wp, device, n, repeat, sync))
        if "step" in cases:
            rows.append(_step(wp, device, n, repeat, substeps, sync))
    if "bolus" in cases:
        rows.append(_bolus(wp, device, args.bolus_time or (0.05 if cuda else 0.005), sync))
    if "bolus_dfsph" in cases:
        rows.append(_bolus(wp, device, args.bolus_time or (0.05 if cuda else 0.005), sync, solver="dfsph"))
    rows = [{k: (None if isinstance(v, float) and math.isnan(v) else v) for k, v in r.items()} for r in rows]
    if not args.json:  # one table: every row gets every column
        keys = []
        for r in rows:
            keys += [k for k in r if k not in keys]
        rows = [{k: ("" if r.get(k) is None else r[k]) for k in keys} for r in rows]
    print_results("sph", rows, machine_info(device), as_json=args.json)
    failed = [r for r in rows if str(r.get("check", "ok")).startswith("FAIL")]
    for r in failed:
        print(f"sph benchmark: {r['case']} n={r['n']}: {r['check']}", file=sys.stderr)
    return 1 if failed else 0
