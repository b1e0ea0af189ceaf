"""FEM element geometry (NumPy, float64, at build time) and the per-launch wrappers of the element
kernels in :mod:`warpskin.kernels.fem`.

Node ordering: tets (0,1,2,3) with positive volume det[x1−x0, x2−x0, x3−x0]/6 > 0; hexes in VTK order
(0–3 one quad, counter-clockwise about the direction towards the opposite quad 4–7, node 4 above 0).
Trilinear hexes use 2×2×2 Gauss quadrature, linear tets one point.
"""

from __future__ import annotations

import numpy as np

from ..errors import InputError, MeshError

_HEX_XI = np.array(
    [[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], dtype=np.float64
)
_G = 1.0 / np.sqrt(3.0)
HEX_GAUSS = _HEX_XI * _G  # (8, 3) natural coordinates of the 2x2x2 Gauss points, weight 1 each


def hex_shape(xi: np.ndarray):
    """Trilinear shape functions N (k, 8) and natural derivatives dN/dξ (k, 8, 3) at points xi (k, 3)."""
    xi = np.atleast_2d(xi)
    s = 1.0 + xi[:, None, :] * _HEX_XI[None, :, :]  # (k, 8, 3)
    N = 0.125 * s.prod(axis=2)
    dN = np.empty(s.shape)
    dN[..., 0] = 0.125 * _HEX_XI[None, :, 0] * s[..., 1] * s[..., 2]
    dN[..., 1] = 0.125 * _HEX_XI[None, :, 1] * s[..., 0] * s[..., 2]
    dN[..., 2] = 0.125 * _HEX_XI[None, :, 2] * s[..., 0] * s[..., 1]
    return N, dN


def check_elements(nodes: np.ndarray, elements: np.ndarray, what: str = "FEM") -> tuple[np.ndarray, np.ndarray]:
    """Validate shapes and node ids; return (nodes float64 (n,3), elements int32 (m,4|8))."""
    nodes = np.asarray(nodes, dtype=np.float64)
    if nodes.ndim != 2 or nodes.shape[1] != 3:
        raise InputError(f"{what}: nodes must have shape (n, 3), got {nodes.shape}")
    if not np.all(np.isfinite(nodes)):
        bad = int(np.argwhere(~np.isfinite(nodes))[0, 0])
        raise InputError(f"{what}: node {bad} has a non-finite coordinate")
    elements = np.asarray(elements)
    if elements.ndim != 2 or elements.shape[1] not in (4, 8):
        raise InputError(f"{what}: elements must have shape (m, 4) tets or (m, 8) hexes, got {elements.shape}")
    if elements.size and (elements.min() < 0 or elements.max() >= len(nodes)):
        e = int(np.argwhere((elements < 0) | (elements >= len(nodes)))[0, 0])
        raise InputError(f"{what}: element {e} refers to unknown node ids {elements[e].tolist()} ({len(nodes)} nodes)")
    srt = np.sort(elements, axis=1)
    rep = np.flatnonzero((srt[:, 1:] == srt[:, :-1]).any(axis=1))
    if len(rep):
        e = int(rep[0])
        raise MeshError(f"{what}: element {e} repeats a node: {elements[e].tolist()}")
    return nodes, elements.astype(np.int32)


def element_quadrature(nodes: np.ndarray, elements: np.ndarray, what: str = "FEM", rel_tol: float = 1e-9):
    """Reference gradients and weights of each element's quadrature points.

    Returns ``grad`` (m, nq, nn, 3) ∂N_a/∂X (1/m), ``wdet`` (m, nq) weight × det J (m³) and ``shape``
    (nq, nn) the shape-function values at the points. Raises :class:`MeshError` naming the first
    inverted (det J < 0) or degenerate (|det J| below rel_tol × size³) element.
    """
    nodes, elements = check_elements(nodes, elements, what)
    X = nodes[elements]  # (m, nn, 3)
    m, nn = elements.shape
    if nn == 4:
        D = np.stack([X[:, 1] - X[:, 0], X[:, 2] - X[:, 0], X[:, 3] - X[:, 0]], axis=2)  # columns
        det = np.linalg.det(D) if m else np.zeros(0)
        _refuse(det[:, None], elements, what, rel_tol * _elem_scale(X), "tet")
        Dinv = np.linalg.inv(D)
        g = np.empty((m, 1, 4, 3))
        g[:, 0, 1:, :] = Dinv  # rows of D⁻¹ are ∇N_1..3
        g[:, 0, 0, :] = -Dinv.sum(axis=1)
        return g, det[:, None] / 6.0, np.full((1, 4), 0.25)
    N, dN = hex_shape(HEX_GAUSS)  # (8,8), (8,8,3)
    J = np.einsum("mai,qaj->mqij", X, dN)  # dX/dξ (m, q, 3, 3)
    det = np.linalg.det(J)
    _refuse(det, elements, what, rel_tol * _elem_scale(X), "hex")
    Jinv = np.linalg.inv(J)
    g = np.einsum("qaj,mqji->mqai", dN, Jinv)
    return g, det, N


def _elem_scale(X):
    return (np.ptp(X, axis=1).max(axis=1)) ** 3


def _refuse(det, elements, what, tol, name):
    tol = np.broadcast_to(np.asarray(tol).reshape(-1, 1), det.shape)
    bad_inv = np.argwhere(det < -tol)
    if len(bad_inv):
        e = int(bad_inv[0, 0])
        raise MeshError(
            f"{what}: {name} element {e} (nodes {elements[e].tolist()}) is inverted (det J = {det[e].min():.3g} < 0);"
            f" reorder its nodes ({'positive det[x1-x0,x2-x0,x3-x0]' if name == 'tet' else 'VTK hexahedron order'})"
        )
    bad_deg = np.argwhere(np.abs(det) <= tol)
    if len(bad_deg):
        e = int(bad_deg[0, 0])
        raise MeshError(f"{what}: {name} element {e} (nodes {elements[e].tolist()}) is degenerate (zero volume)")


def lumped_mass(elements, wdet, shape, density, n_nodes, equal=None) -> np.ndarray:
    """Nodal masses (kg): m_a = Σ_e Σ_q ρ w_q detJ N_a(ξ_q) (row-sum lumping; ρ kg/m³ per element).
    Elements flagged in ``equal`` (m,) bool instead give each of their nn nodes ρ V_e / nn (ArtiSynth's
    ``FemNode3d.computeMassFromDensity``: rest mass / number of nodes)."""
    rho = np.broadcast_to(np.asarray(density, dtype=np.float64), (len(elements),))
    contrib = rho[:, None] * np.einsum("mq,qa->ma", wdet, shape)
    if equal is not None and np.any(equal):
        eq = np.asarray(equal, dtype=bool)
        contrib[eq] = (rho[eq] * wdet[eq].sum(axis=1))[:, None] / elements.shape[1]
    return np.bincount(elements.ravel(), weights=contrib.ravel(), minlength=n_nodes)


def consistent_mass_blocks(elements, wdet, shape, density) -> np.ndarray:
    """Element consistent mass M_ab = ρ Σ_q w detJ N_a N_b (m, nn, nn), kg; tets use the exact formula."""
    rho = np.broadcast_to(np.asarray(density, dtype=np.float64), (len(elements),))
    nn = elements.shape[1]
    if nn == 4:
        vol = wdet[:, 0]
        base = (np.ones((4, 4)) + np.eye(4)) / 20.0
        return rho[:, None, None] * vol[:, None, None] * base[None]
    return rho[:, None, None] * np.einsum("mq,qa,qb->mab", wdet, shape, shape)


class ElementSet:
    """One kind of element (tets or hexes) of a model, on a Warp device, with its kernels.

    ``elements`` (m, nn) global node indices; ``grad``/``wdet`` from :func:`element_quadrature`;
    ``mat`` (m, 8) material rows; optional ``fibre`` (m, 3) unit directions (0 = none) and
    ``fibre_par`` (m, 4) = (σ_max Pa, P1, P2, λ*).
    """

    def __init__(self, elements, grad, wdet, mat, fibre=None, fibre_par=None, *, device, scalar="float32"):
        import warp as wp

        from ..kernels import fem as kf

        self.wp = wp
        self.scalar = scalar
        np_dtype = np.float32 if scalar == "float32" else np.float64
        vec3 = wp.vec3 if scalar == "float32" else wp.vec3d
        mat33 = wp.mat33 if scalar == "float32" else wp.mat33d
        self.vec3, self.mat33, self.np_dtype = vec3, mat33, np_dtype
        self.count, self.nn = elements.shape
        self.nq = grad.shape[1]
        self.kind = "tet" if self.nn == 4 else "hex"
        self.kernels = kf.ELEMENT_KERNELS[(scalar, self.kind)]
        self.device = device
        m = self.count
        self.elements_np = np.ascontiguousarray(elements, dtype=np.int32)
        self.elem = wp.array(self.elements_np, dtype=wp.int32, device=device)
        self.grad = wp.array(np.ascontiguousarray(grad.reshape(-1, 3), dtype=np_dtype), dtype=vec3, device=device)
        self.wdet = wp.array(np.ascontiguousarray(wdet.ravel(), dtype=np_dtype), dtype=wp.dtype_from_numpy(np_dtype), device=device)
        self.mat_np = np.ascontiguousarray(mat, dtype=np.float64)
        self.mat = wp.array(self.mat_np.astype(np_dtype), dtype=wp.dtype_from_numpy(np_dtype), device=device)
        has_fibre = fibre is not None and np.any(np.asarray(fibre) != 0)
        self.has_fibre = bool(has_fibre)
        fib = np.zeros((m, 3)) if fibre is None else np.asarray(fibre, dtype=np.float64)
        fpar = np.zeros((m, 4)) if fibre_par is None else np.asarray(fibre_par, dtype=np.float64)
        self.fibre = wp.array(fib.astype(np_dtype), dtype=vec3, device=device)
        self.fibre_par = wp.array(fpar.astype(np_dtype), dtype=wp.dtype_from_numpy(np_dtype), device=device)
        self.act = wp.zeros(m, dtype=wp.dtype_from_numpy(np_dtype), device=device)
        self.f_elem = wp.zeros(m * self.nn, dtype=vec3, device=device)
        self.k_elem = wp.zeros(m * self.nn * self.nn, dtype=mat33, device=device)
        self.jmin = wp.zeros(m, dtype=wp.dtype_from_numpy(np_dtype), device=device)
        self.energy = wp.zeros(m, dtype=wp.dtype_from_numpy(np_dtype), device=device)
        # element-mean bulk (Mooney–Rivlin rows with mat[:, 7] != 0): V_e and ∂V_e/∂x at the launch's x
        self.rest_volume = np.asarray(wdet, dtype=np.float64).reshape(m, -1).sum(axis=1)
        self.vol = wp.zeros(m, dtype=wp.dtype_from_numpy(np_dtype), device=device)
        self.dvol = wp.zeros(m * self.nn, dtype=vec3, device=device)
        self._update_mean_bulk()

    def _update_mean_bulk(self):
        self.has_mean_bulk = bool(np.any((self.mat_np[:, 0] == 2) & (self.mat_np[:, 7] != 0)))

    def set_material_rows(self, mat: np.ndarray):
        """Replace the material table (m, 8) (e.g. activation stiffening)."""
        self.mat_np = np.ascontiguousarray(mat, dtype=np.float64)
        self.mat.assign(self.mat_np.astype(self.np_dtype))
        self._update_mean_bulk()

    def _eval_volumes(self, x):
        from ..kernels import fem as kf

        self.wp.launch(kf.VOLUME_KERNELS[(self.scalar, self.kind)], self.count,
                       inputs=[x, self.elem, self.grad, self.wdet], outputs=[self.vol, self.dvol], device=self.device)

    def eval_force_stiffness(self, x, *, stiffness: bool = True):
        """Launch the elastic (and fibre) force/stiffness kernels at node positions ``x`` (vec3 array, m).

        Results are left in ``f_elem`` (N), ``k_elem`` (N/m) and ``jmin`` (min det F per element)."""
        wp = self.wp
        if self.count == 0:
            return
        kel, _, kfib = self.kernels
        wp.launch(kel, self.count, inputs=[x, self.elem, self.grad, self.wdet, self.mat, int(stiffness)],
                  outputs=[self.f_elem, self.k_elem, self.jmin], device=self.device)
        if self.has_mean_bulk:
            from ..kernels import fem as kf

            self._eval_volumes(x)
            wp.launch(kf.BULK_KERNELS[(self.scalar, self.kind)], self.count,
                      inputs=[x, self.elem, self.grad, self.wdet, self.mat, self.vol, self.dvol, int(stiffness)],
                      outputs=[self.f_elem, self.k_elem], device=self.device)
        if self.has_fibre:
            wp.launch(kfib, self.count, inputs=[x, self.elem, self.grad, self.wdet, self.fibre, self.fibre_par,
                                                self.act, int(stiffness)],
                      outputs=[self.f_elem, self.k_elem], device=self.device)

    def eval_energy(self, x) -> np.ndarray:
        """Elastic energy per element (J) at positions ``x``."""
        _, ken, _ = self.kernels
        self.wp.launch(ken, self.count, inputs=[x, self.elem, self.grad, self.wdet, self.mat], outputs=[self.energy],
                       device=self.device)
        out = self.energy.numpy().astype(np.float64)
        if self.has_mean_bulk:  # κ/2 V0 (V/V0 − 1)² of the flagged rows
            self._eval_volumes(x)
            flag = (self.mat_np[:, 0] == 2) & (self.mat_np[:, 7] != 0)
            v, v0 = self.vol.numpy().astype(np.float64), self.rest_volume
            out = out + np.where(flag, 0.5 * self.mat_np[:, 6] * v0 * (v / v0 - 1.0) ** 2, 0.0)
        return out

    def triplet_pattern(self):
        """Row/column dof indices (m·nn·nn·9,) of the stiffness blocks, in ``k_elem`` memory order."""
        e = self.elements_np
        a = np.repeat(e, self.nn, axis=1).reshape(-1)  # (m*nn*nn) row node
        b = np.tile(e, (1, self.nn)).reshape(-1)  # column node
        i = np.arange(3)
        rows = (3 * a[:, None, None] + i[None, :, None]).repeat(3, axis=2).reshape(-1)
        cols = (3 * b[:, None, None] + i[None, None, :]).repeat(3, axis=1).reshape(-1)
        return rows, cols
