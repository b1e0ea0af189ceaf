"""Block-Jacobi preconditioned conjugate gradients written with Warp kernels (runs on CPU or CUDA).

The matrix is a CSR (float32) with a fixed pattern uploaded once; values are refreshed per solve. All
CG scalars live on the device; the host reads the residual only every ``check_every`` iterations, and
on CUDA the block of ``check_every`` iterations is captured once as a graph and replayed.
"""

from __future__ import annotations

import numpy as np


class WarpCG:
    def __init__(self, indptr, indices, n: int, *, device, check_every: int = 25):
        import warp as wp

        from ..kernels import fem as kf

        self.wp, self.kf, self.device, self.n = wp, kf, device, n
        if n % 3:
            raise ValueError("WarpCG needs a size divisible by 3 (3x3 block-Jacobi)")
        self.indptr = wp.array(np.asarray(indptr, dtype=np.int32), dtype=wp.int32, device=device)
        self.indices = wp.array(np.asarray(indices, dtype=np.int32), dtype=wp.int32, device=device)
        self.data = wp.zeros(len(indices), dtype=float, device=device)
        self.inv_blocks = wp.zeros(n // 3, dtype=wp.mat33, device=device)
        z = lambda: wp.zeros(n, dtype=float, device=device)  # noqa: E731
        self.b, self.x, self.r, self.z, self.p, self.ap = z(), z(), z(), z(), z(), z()
        self.scal = wp.zeros(4, dtype=float, device=device)
        self.check_every = max(1, int(check_every))
        self.graph = None
        self.iterations = 0
        # dot products: enough threads to fill a GPU, few atomics; one thread per 256 entries on the CPU
        self.dot_threads = max(1, min(n, 4096)) if device.is_cuda else max(1, n // 256)

    def set_matrix(self, data: np.ndarray, diag_blocks: np.ndarray):
        """Values (nnz,) of the CSR and its 3×3 diagonal blocks (n/3, 3, 3)."""
        self.data.assign(np.asarray(data, dtype=np.float32))
        self.inv_blocks.assign(np.linalg.inv(diag_blocks).astype(np.float32))

    def _iterate(self):
        wp, kf, dev, n = self.wp, self.kf, self.device, self.n
        for _ in range(self.check_every):
            wp.launch(kf.csr_mv, n, inputs=[self.indptr, self.indices, self.data, self.p], outputs=[self.ap],
                      device=dev)
            wp.launch(kf.dot_accumulate, self.dot_threads,
                      inputs=[self.p, self.ap, self.scal, 1, n, self.dot_threads], device=dev)
            wp.launch(kf.cg_update_xr, n, inputs=[self.scal, self.p, self.ap, self.x, self.r], device=dev)
            wp.launch(kf.block_jacobi_apply, n // 3, inputs=[self.inv_blocks, self.r], outputs=[self.z],
                      device=dev)
            wp.launch(kf.dot_accumulate, self.dot_threads,
                      inputs=[self.r, self.z, self.scal, 2, n, self.dot_threads], device=dev)
            wp.launch(kf.cg_update_p, n, inputs=[self.scal, self.z, self.p], device=dev)
            wp.launch(kf.cg_shift_scalars, 1, inputs=[self.scal], device=dev)

    def solve(self, b: np.ndarray, x0: np.ndarray | None = None, *, rtol: float = 1e-6, max_iter: int = 2000):
        """Solve A x = b (float32 on the device); returns x (float64 host copy). Stops when
        √(r·M⁻¹r) ≤ rtol √(b·M⁻¹b) or after max_iter iterations (rounded up to check_every)."""
        self.b.assign(np.asarray(b, dtype=np.float32))
        self.x.assign(np.zeros(self.n, np.float32) if x0 is None else np.asarray(x0, dtype=np.float32))
        self.solve_device(rtol=rtol, max_iter=max_iter)
        return self.x.numpy().astype(np.float64)

    def solve_device(self, *, rtol: float = 1e-6, max_iter: int = 2000):
        """Solve with ``self.b``, ``self.data``/``self.inv_blocks`` and the start ``self.x`` already on the device."""
        wp, kf, dev, n = self.wp, self.kf, self.device, self.n
        wp.launch(kf.csr_mv, n, inputs=[self.indptr, self.indices, self.data, self.x], outputs=[self.ap], device=dev)
        wp.launch(kf.residual, n, inputs=[self.b, self.ap], outputs=[self.r], device=dev)
        wp.launch(kf.block_jacobi_apply, n // 3, inputs=[self.inv_blocks, self.r], outputs=[self.z], device=dev)
        wp.copy(self.p, self.z)
        self.scal.zero_()
        wp.launch(kf.dot_accumulate, self.dot_threads,
                  inputs=[self.r, self.z, self.scal, 2, n, self.dot_threads], device=dev)
        wp.launch(kf.cg_shift_scalars, 1, inputs=[self.scal], device=dev)
        # reference: preconditioned norm of b
        wp.launch(kf.block_jacobi_apply, n // 3, inputs=[self.inv_blocks, self.b], outputs=[self.z], device=dev)
        bref = float(np.dot(self.b.numpy().astype(np.float64), self.z.numpy().astype(np.float64)))
        it = 0
        s = self.scal.numpy()
        while it < max_iter and s[0] > (rtol * rtol) * bref and bref > 0:
            if dev.is_cuda:
                if self.graph is None:
                    with wp.ScopedCapture(device=dev) as cap:
                        self._iterate()
                    self.graph = cap.graph
                wp.capture_launch(self.graph)
            else:
                self._iterate()
            it += self.check_every
            s = self.scal.numpy()
        self.iterations = it
        self.residual = float(np.sqrt(max(s[0], 0.0) / bref)) if bref > 0 else 0.0
