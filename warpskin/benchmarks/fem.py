"""FEM: element force + stiffness throughput (tets, hexes) and implicit steps, with NumPy/SciPy references.

Rows:
* ``elements``: Mooney–Rivlin force + tangent stiffness of m elements (Warp kernel, float32) next to a
  vectorised NumPy float64 implementation of the same formulas (ratio and max relative difference);
* ``direct``: SuperLU (COLAMD) vs symmetric-mode SuperLU (MMD(AᵀA+A)) factor + solve of one step's matrix;
* ``step``: one implicit step for 10³–10⁵ nodes: direct (CPU sizes that fit), Warp PCG with host (SciPy)
  assembly (CPU), and Warp PCG with device assembly (element kernels → CSR scatter → PCG all on the device);
* ``tongue-size``: a 990-node, 720-hex Mooney–Rivlin block (h = 10 ms; the ArtiSynth tongue is 946 nodes,
  740 hexes), full Newton step and frozen factorisation (refactor every 20 steps), against real time;
* ``tongue-step[-contact]-{reference,fast,reuse}``: the ArtiSynth tongue itself (hard incompressibility, trapezoidal,
  5 ms, its swallow's excitations), without and with the maxilla contact: the default solver and kkt_reuse next to the
  SciPy SuperLU reference in the same process, with the answer check (:mod:`._fem_tongue`; skipped without
  the airway data).
"""

from __future__ import annotations

import time

import numpy as np

from ._common import add_common_arguments, best_time, machine_info, print_results

C10, C20, KAPPA = 1037.0, 486.0, 10370.0


def add_arguments(parser):
    add_common_arguments(parser)
    parser.add_argument("--elements", type=int, nargs="*", default=None,
                        help="element counts for the element benchmark (default: by device)")
    parser.add_argument("--nodes", type=int, nargs="*", default=None,
                        help="node counts for the implicit-step benchmark (default: 1e3, 1e4 on CPU; up to 1e5 on CUDA)")
    parser.add_argument("--tongue-steps", type=int, default=10,
                        help="timed steps of the ArtiSynth tongue (each path, with and without contact; 0 skips)")
    parser.add_argument("--data", default="", help="the airway data folder (default: $WARPSKIN_AIRWAY_DATA or "
                        "../shared/data/artisynth-airway); the tongue rows skip without it")
    parser.add_argument("--skip", default="", help="comma-separated row groups to leave out: elements, direct, step, "
                        "tongue-size, tongue-step")


def _numpy_mr_force_stiffness(x, elem, grad, wdet):
    """Vectorised float64 NumPy reference: Mooney–Rivlin (C10, C20, κ) forces (m, nn, 3) and K (m, nn, nn, 3, 3)."""
    m, nq, nn, _ = grad.shape
    F = np.einsum("mai,mqaj->mqij", x[elem], grad)
    J = np.linalg.det(F)
    Fi = np.linalg.inv(F)
    FiT = np.swapaxes(Fi, -1, -2)
    I1 = np.einsum("...ij,...ij->...", F, F)
    j23 = J ** (-2.0 / 3.0)
    b1 = j23 * I1 - 3
    W1 = C10 + 2 * C20 * b1
    g1 = j23[..., None, None] * (2 * F - (2.0 / 3.0) * I1[..., None, None] * FiT)
    P = W1[..., None, None] * g1 + (KAPPA * (J - 1) * J)[..., None, None] * FiT
    f = -np.einsum("mq,mqij,mqaj->mai", wdet, P, grad)
    K = np.zeros((m, nn, nn, 3, 3))
    eye = np.eye(3)
    for b in range(nn):
        gb = grad[:, :, b, :]  # (m, q, 3)
        for k in range(3):
            dF = eye[k][None, None, :, None] * gb[:, :, None, :]  # e_k ⊗ g_b
            trJ = np.einsum("...ij,...ji->...", Fi, dF)
            dFiT = -FiT @ np.swapaxes(dF, -1, -2) @ FiT
            dI1 = 2 * np.einsum("...ij,...ij->...", F, dF)
            db1 = np.einsum("...ij,...ij->...", g1, dF)
            dg1 = (-2.0 / 3.0) * trJ[..., None, None] * g1 + j23[..., None, None] * (
                2 * dF - (2.0 / 3.0) * (dI1[..., None, None] * FiT + I1[..., None, None] * dFiT))
            dJ = J * trJ
            dP = (2 * C20 * db1)[..., None, None] * g1 + W1[..., None, None] * dg1 + KAPPA * (
                ((2 * J - 1) * dJ)[..., None, None] * FiT + ((J - 1) * J)[..., None, None] * dFiT)
            K[:, :, b, :, k] = np.einsum("mq,mqij,mqaj->mai", wdet, dP, grad)
    return f, K


def _block(kind, m_target):
    from ..dynamics.meshing import box_hex_mesh, box_tet_mesh

    cells = m_target if kind == "hex" else max(1, m_target // 6)
    n = max(1, round(cells ** (1 / 3)))
    counts = (n, n, max(1, round(cells / (n * n))))
    X, el = (box_hex_mesh if kind == "hex" else box_tet_mesh)(counts, np.array(counts) * 0.01)
    return X, el


def _element_rows(wp, device, sizes, repeat):
    from ..dynamics.fem import ElementSet, element_quadrature
    from ..dynamics.materials import MooneyRivlinMaterial

    rows = []
    rng = np.random.default_rng(0)
    mat = MooneyRivlinMaterial(C10=C10, C20=C20, kappa=KAPPA).row()
    for kind in ("tet", "hex"):
        for m_target in sizes:
            X, el = _block(kind, m_target)
            g, w, _ = element_quadrature(X, el)
            es = ElementSet(el, g, w, np.repeat(mat[None], len(el), 0), device=device, scalar="float32")
            x = X + 0.001 * rng.standard_normal(X.shape)
            xd = wp.array(x.astype(np.float32), dtype=wp.vec3, device=device)
            sync = lambda: wp.synchronize_device(device)  # noqa: E731
            if device.is_cuda:
                with wp.ScopedCapture(device=device) as cap:
                    es.eval_force_stiffness(xd)
                fn = lambda: wp.capture_launch(cap.graph)  # noqa: E731
            else:
                fn = lambda: es.eval_force_stiffness(xd)  # noqa: E731
            t = best_time(fn, repeat=repeat or 5, sync=sync)
            sub = min(len(el), 2000)  # NumPy reference on a subset (same per-element work), scaled
            t_np = best_time(lambda: _numpy_mr_force_stiffness(x, el[:sub], g[:sub], w[:sub]), repeat=2)
            f_ref, K_ref = _numpy_mr_force_stiffness(x, el[:sub], g[:sub], w[:sub])
            K_w = es.k_elem.numpy()[: sub * es.nn * es.nn].reshape(sub, es.nn, es.nn, 3, 3)
            f_w = es.f_elem.numpy()[: sub * es.nn].reshape(sub, es.nn, 3)
            rel = max(np.abs(K_w - K_ref).max() / np.abs(K_ref).max(), np.abs(f_w - f_ref).max() / np.abs(f_ref).max())
            rate = len(el) / t
            rate_np = sub / t_np
            rows.append(dict(case=f"elements-{kind}", size=len(el), warp_per_s=rate, numpy_per_s=rate_np,
                             ratio=rate / rate_np, max_rel_diff=float(rel), ms=t * 1e3))
    return rows


def _fem_model(n_nodes, device, *, tongue=False):
    from ..dynamics.materials import MooneyRivlinMaterial
    from ..dynamics.meshing import box_hex_mesh
    from ..dynamics.model import ModelBuilder

    if tongue:
        counts = (10, 8, 9)
    else:
        n = max(2, round(n_nodes ** (1 / 3)) - 1)
        counts = (n, n, max(1, round(n_nodes / (n + 1) ** 2) - 1))
    X, el = box_hex_mesh(counts, np.array(counts) * 0.007)
    b = ModelBuilder(gravity=(0, 0, -9.81))
    b.add_fem(X, el, MooneyRivlinMaterial(C10=C10, C20=C20, kappa=KAPPA), density=1040.0, rayleigh=(40.0, 0.03))
    b.fix_nodes(np.flatnonzero(X[:, 2] < 1e-9))
    return b.finalize(device)


def _time_steps(model, steps, **kw):
    from ..dynamics.solver import ImplicitEulerSolver

    s, c = model.state(), model.control()
    solver = ImplicitEulerSolver(model, **kw)
    solver.step(s, s, c, 0.01)  # warm-up (pattern set-up)
    t0 = time.perf_counter()
    for _ in range(steps):
        solver.step(s, s, c, 0.01)
    return (time.perf_counter() - t0) / steps, solver


def _direct_rows(device):
    import scipy.sparse.linalg as spla

    from ..dynamics.solver import ImplicitEulerSolver

    model = _fem_model(0, device, tongue=True)
    solver = ImplicitEulerSolver(model)
    captured = {}
    orig = solver._factor

    def grab(K):
        captured["A"] = K
        return orig(K)

    solver._factor = grab
    s = model.state()
    solver.step(s, s, model.control(), 0.01)
    A = captured["A"].tocsc()
    b = np.ones(A.shape[0])
    rows = []
    for name, kw in (("superlu-colamd", {}), ("splu-sym-mmd", dict(permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                                                                  options=dict(SymmetricMode=True)))):
        tf = best_time(lambda: spla.splu(A, **kw), repeat=3)
        lu = spla.splu(A, **kw)
        ts = best_time(lambda: lu.solve(b), repeat=5)
        rows.append(dict(case=f"direct-{name}", size=A.shape[0], factor_ms=tf * 1e3, solve_ms=ts * 1e3,
                         fill_nnz=lu.L.nnz + lu.U.nnz))
    return rows


def main(args) -> int:
    from ..device import init_warp, resolve_device

    wp = init_warp()
    device = resolve_device(args.device)
    skip = {k.strip() for k in args.skip.split(",") if k.strip()}
    sizes = args.elements or ([1000, 10000] if not device.is_cuda else [10000, 100000, 1000000])
    rows = _element_rows(wp, device, sizes, args.repeat) if "elements" not in skip else []
    if not device.is_cuda and "direct" not in skip:
        rows += _direct_rows(device)
    nodes = args.nodes or ([1000, 10000] if not device.is_cuda else [1000, 10000, 100000])
    for n in (nodes if "step" not in skip else []):
        model = _fem_model(n, device)
        ndof = 3 * model.node_count
        if not device.is_cuda and ndof <= 12000:
            t, _ = _time_steps(model, 2)
            rows.append(dict(case="step-direct", size=model.node_count, ms=t * 1e3))
        if not device.is_cuda:
            t, solver = _time_steps(model, 2, linear_solver="cg", cg_rtol=1e-5)
            rows.append(dict(case="step-cg-host-assembly", size=model.node_count, ms=t * 1e3,
                             cg_iterations=solver.last_cg_iterations))
        t, solver = _time_steps(model, 2, linear_solver="cg", cg_rtol=1e-5, assembly="device")
        rows.append(dict(case="step-cg-device-assembly", size=model.node_count, ms=t * 1e3,
                         cg_iterations=solver.last_cg_iterations))
    if not device.is_cuda and "tongue-size" not in skip:
        model = _fem_model(0, device, tongue=True)
        for every in (1, 20):
            t, _ = _time_steps(model, 40, refactor_every=every)
            rows.append(dict(case=f"tongue-size-refactor{every}", size=model.node_count, ms=t * 1e3,
                             real_time_factor=0.01 / t))
    bad = []
    if args.tongue_steps > 0 and "tongue-step" not in skip:  # the tongue's solve runs on the host (CPU)
        from ._fem_tongue import find_data, tongue_step_rows

        data = find_data(args.data)
        for contact in (False, True):
            t_rows = tongue_step_rows(data, args.tongue_steps, contact=contact)
            rows += t_rows
            bad += [r["case"] for r in t_rows if r.get("agree") is False]
    info = machine_info(device)
    try:
        import os

        info["load_average"] = os.getloadavg()[0]
    except OSError:
        pass
    if bad:
        import sys

        print(f"fem: answer check failed: {', '.join(bad)} differ from the SciPy reference (max_rel_diff > 1e-6)",
              file=sys.stderr)
    if args.json:
        print_results("fem", rows, info, as_json=True)
        return 1 if bad else 0
    groups = {}
    for r in rows:
        groups.setdefault(tuple(r.keys()), []).append(r)
    for i, g in enumerate(groups.values()):
        print_results("fem", g, info if i == 0 else {}, as_json=False)
    return 1 if bad else 0
