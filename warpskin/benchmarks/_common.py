"""Shared helpers of the benchmarks: timing, device facts, and result tables/JSON.

Each benchmark module defines ``add_arguments(parser)`` and ``main(args) -> int`` and imports Warp
lazily (inside ``main``), so that ``warpskin --help`` stays fast.
"""

from __future__ import annotations

import json
import platform
import time

# Peak DRAM bandwidth (bytes/s) of common GPUs, by a substring of the device name (vendor figures).
_PEAK_BANDWIDTH = [
    ("H200", 4.8e12),
    ("H100 PCIe", 2.0e12),
    ("H100", 3.35e12),
    ("A100-SXM4-80GB", 2.039e12),
    ("A100", 1.555e12),
    ("L40S", 0.864e12),
    ("RTX 4090", 1.008e12),
]


def add_common_arguments(parser, *, default_device="cpu"):
    parser.add_argument("--device", default=default_device, help="Warp device: cpu or cuda:0 (default %(default)s)")
    parser.add_argument("--json", action="store_true", help="print results as JSON instead of a table")
    parser.add_argument("--repeat", type=int, default=0, help="timed repetitions (0: chosen by size)")


def best_time(fn, *, repeat: int = 5, sync=None) -> float:
    """Best wall time (s) of ``fn()`` over ``repeat`` runs after one warm-up; ``sync()`` after each."""
    fn()
    if sync:
        sync()
    best = float("inf")
    for _ in range(max(1, repeat)):
        t0 = time.perf_counter()
        fn()
        if sync:
            sync()
        best = min(best, time.perf_counter() - t0)
    return best


def machine_info(device) -> dict:
    """Describe the machine and Warp device a benchmark ran on."""
    import warp as wp

    info = {
        "warp": wp.config.version,
        "python": platform.python_version(),
        "cpu": platform.processor() or platform.machine(),
        "device": str(device),
    }
    try:
        import numpy as np

        info["numpy"] = np.__version__
    except ImportError:
        pass
    if device.is_cuda:
        info["gpu"] = device.name
        peak = peak_bandwidth(device)
        if peak:
            info["peak_bandwidth_GBps"] = peak / 1e9
    return info


def peak_bandwidth(device) -> float | None:
    """Vendor peak DRAM bandwidth (bytes/s) of a CUDA device, or None if unknown or a CPU."""
    if not getattr(device, "is_cuda", False):
        return None
    for key, bw in _PEAK_BANDWIDTH:
        if key in device.name:
            return bw
    return None


def measured_copy_bandwidth(device, nbytes: int = 1 << 30) -> float:
    """Device-to-device copy bandwidth (bytes/s, read + write counted) of ``nbytes``."""
    import warp as wp

    n = nbytes // 4
    a = wp.zeros(n, dtype=wp.float32, device=device)
    b = wp.zeros(n, dtype=wp.float32, device=device)
    t = best_time(lambda: wp.copy(b, a), repeat=10, sync=lambda: wp.synchronize_device(device))
    return 2 * n * 4 / t


def print_results(title: str, rows: list[dict], info: dict, *, as_json: bool):
    """Print ``rows`` (dicts with the same keys) as an aligned table, or everything as JSON."""
    if as_json:
        print(json.dumps({"benchmark": title, "machine": info, "results": rows}, indent=2))
        return
    print(f"# {title}")
    print("# " + ", ".join(f"{k}={v}" for k, v in info.items()))
    if not rows:
        return
    keys = list(rows[0].keys())

    def fmt(v):
        if isinstance(v, float):
            return f"{v:.4g}"
        return str(v)

    table = [[fmt(r.get(k, "")) for k in keys] for r in rows]
    widths = [max(len(k), *(len(t[i]) for t in table)) for i, k in enumerate(keys)]
    print("  ".join(k.rjust(w) for k, w in zip(keys, widths)))
    for t in table:
        print("  ".join(c.rjust(w) for c, w in zip(t, widths)))
