"""Hard incompressibility of FEMs as bilateral constraints (ArtiSynth's ``IncompMethod``).

Methods (``ModelBuilder.add_fem(..., incompressibility=...)``):

* ``"element"``: one pressure per element, the constraint φ_e = V_e(x) − V_e(X) = ∫(J − 1) dV = 0 over
  the element's quadrature points. Its row is the exact gradient ∂V_e/∂x_a = Σ_q w_q J_q F_q⁻ᵀ ∇_X N_a
  (kernel ``element_volume_gradient`` in :mod:`warpskin.kernels.fem`), which is ArtiSynth's
  ``computeAvgGNx`` (∫ H ∇_x N_a dv with H = 1) for hexes. Refused on linear tets: one volume per tet is
  about as many constraints as free dofs, and the mesh locks.
* ``"nodal"`` (tets only): one pressure per free node n, the nodal volume φ_n = Σ_{t∋n} (V_t − V_t⁰)/4
  (ArtiSynth's ``updateHardNodalIncompInfo`` and ``getBilateralInfo``: rows −1/12 × area-weighted
  normals = ¼ ∂V_t/∂x). Refused on hexes (ArtiSynth allows it only for elements whose integration points
  map to nodes).
* ``"auto"``: hexes → element (ArtiSynth's choice for a mesh that is not all tets), tets → nodal
  (ArtiSynth picks element when there are no more tets than free nodes; warpskin never constrains tet
  volumes elementwise, see above).
* ``"off"``: no constraint (the material's bulk term alone).

Elements with no free node and nodes that are attached get no constraint (ArtiSynth:
``hasControllableNodes`` / ``volumeIsControllable``).

In the step (:class:`~warpskin.dynamics.solver.ImplicitEulerSolver`), the rows G (nc × ndof) join the
joints' rows in the same KKT solve, reduced by the attachment map P like them (G P); the multipliers
are the pressures p = −λ/h (Pa, positive in compression). Drift of φ is removed as ArtiSynth does
(``stabilization="projection"``, its default GlobalMass stabilisation): the velocity rows ask G u⁺ = 0
and, after the step, a mass-weighted projection [M̃ G̃ᵀ; G̃ 0] [Δũ; μ] = [0; −φ(x⁺)] moves the positions
back onto the constraint. ``stabilization="velocity"`` instead folds −φ/(θh) into the velocity rows (one
solve, no projection).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from ..errors import InputError

METHODS = ("off", "element", "nodal", "auto")
OFF, ELEMENT, NODAL = 0, 1, 2


def resolve_method(method: str, kind: str, what: str) -> int:
    """Code (OFF, ELEMENT, NODAL) of an ``incompressibility`` option for elements of ``kind`` ("tet"|"hex")."""
    if method is None:
        method = "off"
    if not isinstance(method, str) or method.lower() not in METHODS:
        raise InputError(f"{what}: incompressibility must be one of {', '.join(map(repr, METHODS))}, got {method!r}")
    method = method.lower()
    if method == "off":
        return OFF
    if method == "auto":
        return ELEMENT if kind == "hex" else NODAL
    if method == "element" and kind == "tet":
        raise InputError(f"{what}: incompressibility='element' on linear tets locks the mesh (one volume constraint "
                         "per tet is about as many constraints as free dofs); use incompressibility='nodal' (or 'auto')")
    if method == "nodal" and kind == "hex":
        raise InputError(f"{what}: incompressibility='nodal' needs tets (nodal volumes of trilinear hexes are not "
                         "defined, as in ArtiSynth); use incompressibility='element' (or 'auto')")
    return ELEMENT if method == "element" else NODAL


class IncompressibilityRows:
    """Constraint rows of one element set: ``rows(x_dev)`` → (G csr (nc, ndof) m², φ (nc,) m³).

    ``codes`` (m,) per-element method; ``free_node`` (n,) bool, nodes that are not attached. Rows are
    ordered: constrained elements (in element order), then constrained nodes (in node order).
    """

    def __init__(self, es, codes, free_node, ndof, what="FEM"):
        import warp as wp

        from ..kernels import fem as kf

        self.wp, self.es, self.ndof = wp, es, ndof
        self.kernel = kf.VOLUME_KERNELS[(es.scalar, es.kind)]
        el = es.elements_np
        m, nn = el.shape
        codes = np.asarray(codes, dtype=np.int8)
        has_free = free_node[el].any(axis=1)
        self.elements = np.flatnonzero((codes == ELEMENT) & has_free)  # constrained elements
        nodal_el = np.flatnonzero(codes == NODAL)
        cand = np.unique(el[nodal_el]) if len(nodal_el) else np.zeros(0, np.int64)
        self.nodes = cand[free_node[cand]]  # constrained nodes
        self.nodal_elements = nodal_el
        dt = wp.dtype_from_numpy(es.np_dtype)
        self.vol = wp.zeros(m, dtype=dt, device=es.device)
        self.dvol = wp.zeros(m * nn, dtype=es.vec3, device=es.device)
        self.rest_volume = es.wdet.numpy().astype(np.float64).reshape(m, es.nq).sum(axis=1)
        # nodal incidence: node row k gets ¼ of each tet's volume (and gradient) that contains it
        if len(self.nodes):
            row_of = np.full(len(free_node), -1, np.int64)
            row_of[self.nodes] = np.arange(len(self.nodes))
            e_rep = np.repeat(nodal_el, nn)
            n_rep = el[nodal_el].ravel()
            ok = row_of[n_rep] >= 0
            self.node_map = sp.csr_matrix((np.full(ok.sum(), 1.0 / nn), (row_of[n_rep[ok]], e_rep[ok])),
                                          shape=(len(self.nodes), m))
        else:
            self.node_map = None
        self.count = len(self.elements) + len(self.nodes)
        # sparse pattern of G: element rows (nn·3 entries each), nodal rows via node_map
        dofs = (3 * el[:, :, None] + np.arange(3)).reshape(m, nn * 3)
        self._elem_dofs = dofs

    def volumes(self, x_dev) -> np.ndarray:
        """(m,) deformed element volumes (m³) at device positions ``x_dev``."""
        es = self.es
        self.wp.launch(self.kernel, es.count, inputs=[x_dev, es.elem, es.grad, es.wdet],
                       outputs=[self.vol, self.dvol], device=es.device)
        return self.vol.numpy().astype(np.float64)

    def rows(self, x_dev):
        """(G (nc, ndof) csr, φ (nc,)) at device positions ``x_dev`` (the FEM's current node positions)."""
        es = self.es
        vol = self.volumes(x_dev)
        dv = self.dvol.numpy().astype(np.float64).reshape(es.count, es.nn * 3)
        phi_e = vol - self.rest_volume
        blocks, phis = [], []
        if len(self.elements):
            e = self.elements
            k = len(e)
            G = sp.csr_matrix((dv[e].ravel(), self._elem_dofs[e].ravel(), np.arange(k + 1) * es.nn * 3),
                              shape=(k, self.ndof))
            blocks.append(G)
            phis.append(phi_e[e])
        if self.node_map is not None:
            Ge = sp.csr_matrix((dv.ravel(), self._elem_dofs.ravel(), np.arange(es.count + 1) * es.nn * 3),
                               shape=(es.count, self.ndof))
            blocks.append((self.node_map @ Ge).tocsr())
            phis.append(self.node_map @ phi_e)
        if not blocks:
            return None, None
        if len(blocks) == 1:
            return blocks[0], phis[0]
        return sp.vstack(blocks).tocsr(), np.concatenate(phis)

    def labels(self):
        """Names of the rows, for messages: "element e" / "node n"."""
        return [f"element {int(e)}" for e in self.elements] + [f"node {int(n)}" for n in self.nodes]
