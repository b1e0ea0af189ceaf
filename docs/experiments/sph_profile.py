"""Per-kernel GPU time of the 5213-particle bolus sub-step (plain launches, CUDA event timing).

    python docs/experiments/sph_profile.py [cuda:0] [sim_seconds] [wcsph|dfsph]

Builds the bolus of ``warpskin bench sph --cases bolus`` without graphs, times every kernel of
``sim_seconds`` (default 0.005 s) with ``wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)``, and prints
microseconds per sub-step by kernel, biggest first, and the graph-replay wall time for comparison.
A stand-alone tool for development, not part of the package or the tests.
"""
import collections
import sys
import time

import warp as wp

from warpskin.benchmarks.sph import bolus_solver


def main():
    device = sys.argv[1] if len(sys.argv) > 1 else "cuda:0"
    sim = float(sys.argv[2]) if len(sys.argv) > 2 else 0.005
    solver = sys.argv[3] if len(sys.argv) > 3 else "wcsph"
    wp.init()
    s = bolus_solver(device, solver, use_graph=False)
    s.advance(0.005)
    wp.synchronize_device(device)
    wp.timing_begin(cuda_filter=wp.TIMING_KERNEL)
    t0 = time.perf_counter()
    s.advance(sim)
    wp.synchronize_device(device)
    wall = time.perf_counter() - t0
    res = wp.timing_end()
    n = s.last_substeps
    tot = collections.defaultdict(float)
    cnt = collections.Counter()
    for r in res:
        tot[r.name] += r.elapsed
        cnt[r.name] += 1
    gpu = sum(tot.values())
    print(f"plain launches: {n} sub-steps in {wall*1e3:.1f} ms wall = {wall/n*1e6:.1f} us/sub-step;"
          f" kernels {gpu/n*1e3:.1f} us/sub-step")
    for name, ms in sorted(tot.items(), key=lambda kv: -kv[1]):
        print(f"  {ms/n*1e3:9.2f} us  {cnt[name]/n:5.2f}x  {name}")
    g = bolus_solver(device, solver, use_graph=True)
    g.advance(0.005)
    g.advance(0.005)
    wp.synchronize_device(device)
    t0 = time.perf_counter()
    g.advance(sim)
    wp.synchronize_device(device)
    wall = time.perf_counter() - t0
    print(f"graphs: {g.last_substeps} sub-steps in {wall*1e3:.1f} ms = {wall/g.last_substeps*1e6:.1f} us/sub-step,"
          f" {wall/sim:.2f} s per simulated second; leaks {g.count_leaks()}; list builds {g.neighbor_list_builds};"
          f" graph {g.use_graph} {g.graph_error or ''}")


if __name__ == "__main__":
    main()
