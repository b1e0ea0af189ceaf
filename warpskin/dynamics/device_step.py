"""Device-side implicit step for FEM-only models (world-fixed nodes, lumped mass, Warp PCG): the element
kernels, the scatter of their stiffness blocks into the reduced CSR matrix, the right-hand side and the
CG solve all run on the model's device; the host only reads the convergence scalar, the per-element
minimum det F and the new positions."""

from __future__ import annotations

import numpy as np

from ..errors import InputError, SimulationError
from .cg import WarpCG


def device_step_supported(model) -> str | None:
    """None if :class:`DeviceFemStep` handles ``model``, else the reason it does not."""
    if model.body_count:
        return "rigid bodies"
    if model.springs or model.muscles:
        return "springs or point muscles"
    if model.consistent_mass is not None:
        return "consistent mass"
    if any(a[0] != "world" for a in model.attachments.values()):
        return "attachments other than fixed nodes"
    if model.stiffening is not None:
        return "material stiffening"
    if model.scalar != "float32":
        return "float64 models"
    return None


class DeviceFemStep:
    def __init__(self, model, *, rtol: float, max_iter: int):
        import warp as wp

        from ..kernels import fem as kf

        why = device_step_supported(model)
        if why:
            raise InputError(f"assembly='device' does not support {why}")
        self.wp, self.kf, self.model, self.dev = wp, kf, model, model.device
        self.rtol, self.max_iter = rtol, max_iter
        n = model.node_count
        fixed = np.zeros(n, bool)
        fixed[list(model.attachments.keys())] = True
        free_nodes = np.flatnonzero(~fixed)
        free_dofs = (3 * free_nodes[:, None] + np.arange(3)).ravel()
        red = np.full(3 * n, -1, np.int64)
        red[free_dofs] = np.arange(len(free_dofs))
        self.nred = len(free_dofs)
        # reduced pattern: diagonal (mass) + all element (and fibre) blocks
        sets = list(model.element_sets) + list(model.fibre_sets)
        trips = [es.triplet_pattern() for es in sets]
        rows = np.concatenate([red[r] for r, _ in trips] + [np.arange(self.nred)])
        cols = np.concatenate([red[c] for _, c in trips] + [np.arange(self.nred)])
        ok = (rows >= 0) & (cols >= 0)
        key = rows[ok] * self.nred + cols[ok]
        ukey, inv = np.unique(key, return_inverse=True)
        r_u = ukey // self.nred
        indptr = np.concatenate([[0], np.cumsum(np.bincount(r_u, minlength=self.nred))])
        pos = np.full(len(rows), -1, np.int64)
        pos[ok] = inv
        self.maps, off = [], 0
        for (r, _), es in zip(trips, sets):
            self.maps.append(wp.array(pos[off: off + len(r)].astype(np.int32), dtype=wp.int32, device=self.dev))
            off += len(r)
        self.diag_pos = pos[off:]
        self.cg = WarpCG(indptr, ukey % self.nred, self.nred, device=self.dev)
        self.sets = sets
        self.coef = [wp.zeros(es.count, dtype=float, device=self.dev) for es in sets]
        betas = list(model.element_beta)
        for fs in model.fibre_sets:
            allb = model.element_beta[[k for k, es in enumerate(model.element_sets) if es.kind == fs.kind][0]]
            betas.append(allb[fs.global_index])
        self.betas = betas
        self.mass_dof = np.repeat(model.node_mass, 3)
        self.alpha_dof = np.repeat(model.node_alpha, 3)
        self.free_dofs = wp.array(free_dofs.astype(np.int32), dtype=wp.int32, device=self.dev)
        self.mass = wp.array(self.mass_dof.astype(np.float32), dtype=float, device=self.dev)
        self.base = wp.zeros(len(ukey), dtype=float, device=self.dev)
        self.h = None
        self.x = wp.zeros(n, dtype=wp.vec3, device=self.dev)
        self.u_n = wp.zeros(3 * n, dtype=float, device=self.dev)
        self.u = wp.zeros(3 * n, dtype=float, device=self.dev)
        self.f = wp.zeros(n, dtype=wp.vec3, device=self.dev)
        self.iterations = 0

    def _set_h(self, h):
        if self.h == h:
            return
        base = np.zeros(self.base.shape[0])
        base[self.diag_pos] = ((1.0 + h * self.alpha_dof) * self.mass_dof)[self.free_dofs.numpy()]
        self.base.assign(base.astype(np.float32))
        for c, beta in zip(self.coef, self.betas):
            c.assign((h * h + h * beta).astype(np.float32))
        self.h = h

    def step(self, state_in, state_out, h: float):
        wp, kf, dev, m = self.wp, self.kf, self.dev, self.model
        self._set_h(h)
        self.x.assign(state_in.node_q.astype(np.float32))
        self.u_n.assign(state_in.node_qd.ravel().astype(np.float32))
        cg = self.cg
        wp.copy(cg.data, self.base)
        self.f.zero_()
        for es, tmap, coef in zip(self.sets, self.maps, self.coef):
            if getattr(es, "elastic", True) is False:
                es.f_elem.zero_()
                es.k_elem.zero_()
            es.eval_force_stiffness(self.x)
            wp.launch(kf.scatter_stiffness_csr, es.count * es.nn * es.nn,
                      inputs=[es.k_elem, tmap, coef, es.nn * es.nn], outputs=[cg.data], device=dev)
            wp.launch(kf.scatter_element_forces, (es.count, es.nn), inputs=[es.elem, es.f_elem, es.nn],
                      outputs=[self.f], device=dev)
        wp.launch(kf.reduced_rhs, self.nred, inputs=[self.free_dofs, self.mass, self.u_n, self.f,
                                                     wp.vec3(*m.gravity.astype(np.float32)), float(h)],
                  outputs=[cg.b], device=dev)
        wp.launch(kf.diag_block_inverse, self.nred // 3, inputs=[cg.indptr, cg.indices, cg.data],
                  outputs=[cg.inv_blocks], device=dev)
        for es in m.element_sets:
            jm = es.jmin.numpy()
            bad = np.flatnonzero(~(jm > 0))
            if len(bad):
                e = int(bad[0])
                raise SimulationError(f"step {state_in.step}: {es.kind} element {e} (nodes "
                                      f"{es.elements_np[e].tolist()}) is inverted or invalid (min det F = {jm[e]:.4g})")
        cg.solve_device(rtol=self.rtol, max_iter=self.max_iter)  # warm start: x holds the last solution
        self.iterations = cg.iterations
        self.u.zero_()
        wp.launch(kf.scatter_reduced, self.nred, inputs=[self.free_dofs, cg.x], outputs=[self.u], device=dev)
        u = self.u.numpy().astype(np.float64).reshape(-1, 3)
        x = state_in.node_q + h * u
        if not np.all(np.isfinite(x)):
            bad = int(np.flatnonzero(~np.isfinite(x).all(axis=1))[0])
            raise SimulationError(f"step {state_in.step}: the solution is not finite at node {bad} (unstable: reduce dt)")
        state_out.node_q, state_out.node_qd = x, u
        state_out.body_q, state_out.body_qd = np.zeros((0, 7)), np.zeros((0, 6))
        state_out.time = state_in.time + h
        state_out.step = state_in.step + 1
