"""Volume meshes (tet, hex, wedge, pyramid) as plain NumPy data, and their signed element volumes.

Node orders follow VTK:

* ``tetra`` (4): (0, 1, 2) wound counter-clockwise seen from node 3, i.e. positive volume when
  (p1 − p0)·((p2 − p0) × (p3 − p0)) > 0.
* ``pyramid`` (5): base quad (0, 1, 2, 3) wound counter-clockwise seen from the apex 4.
* ``wedge`` (6): triangle (0, 1, 2) with its right-hand normal pointing *away* from triangle (3, 4, 5);
  node 3 above 0, 4 above 1, 5 above 2 (VTK_WEDGE convention).
* ``hexahedron`` (8): quad (0, 1, 2, 3) wound counter-clockwise seen from the opposite quad
  (4, 5, 6, 7); node 4 above 0, 5 above 1, and so on (VTK_HEXAHEDRON).

Volumes use a fixed decomposition into tetrahedra (hex: 6 tets about the 0–6 diagonal; wedge: 3;
pyramid: 2), which is exact for planar faces and the usual approximation otherwise.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import InputError, MeshError

#: number of nodes of each supported linear cell type
CELL_NODES = {"tetra": 4, "pyramid": 5, "wedge": 6, "hexahedron": 8}

# tetrahedra (as node positions within the cell) that tile each cell with positive orientation
_TETS = {
    "tetra": np.array([[0, 1, 2, 3]]),
    "pyramid": np.array([[0, 1, 2, 4], [0, 2, 3, 4]]),
    # VTK wedge: (0, 1, 2) faces away from (3, 4, 5), so (0, 2, 1) is counter-clockwise towards them
    "wedge": np.array([[0, 2, 1, 3], [1, 3, 5, 4], [1, 2, 5, 3]]),
    "hexahedron": np.array([[0, 1, 2, 6], [0, 2, 3, 6], [0, 3, 7, 6], [0, 7, 4, 6], [0, 4, 5, 6], [0, 5, 1, 6]]),
}

# permutation that mirrors a cell (turns a negative-volume node order into a positive one)
_FLIP = {
    "tetra": np.array([0, 2, 1, 3]),
    "pyramid": np.array([0, 3, 2, 1, 4]),
    "wedge": np.array([0, 2, 1, 3, 5, 4]),
    "hexahedron": np.array([3, 2, 1, 0, 7, 6, 5, 4]),
}


def tet_volumes(points: np.ndarray, tets: np.ndarray) -> np.ndarray:
    """Signed volumes (k,) of tetrahedra ``tets`` (k, 4) over ``points`` (n, 3); units of points³."""
    p = np.asarray(points, dtype=np.float64)
    t = np.asarray(tets)
    a = p[t[:, 0]]
    return np.einsum("ij,ij->i", p[t[:, 1]] - a, np.cross(p[t[:, 2]] - a, p[t[:, 3]] - a)) / 6.0


def cell_volumes(points: np.ndarray, cells: np.ndarray, cell_type: str = "hexahedron") -> np.ndarray:
    """Signed volumes (k,) of cells (k, nv) of ``cell_type`` in VTK order (see module docstring).

    For ``hexahedron`` this is the 6-tet decomposition about the 0–6 diagonal.
    """
    if cell_type not in _TETS:
        raise InputError(f"unknown cell type {cell_type!r}; expected one of {sorted(_TETS)}")
    cells = np.asarray(cells).reshape(-1, CELL_NODES[cell_type])
    if len(cells) == 0:
        return np.zeros(0)
    vol = np.zeros(len(cells))
    for tet in _TETS[cell_type]:
        vol += tet_volumes(points, cells[:, tet])
    return vol


def hex_volumes(points: np.ndarray, hexes: np.ndarray) -> np.ndarray:
    """Signed volumes (k,) of VTK-ordered hexahedra (k, 8) by the 6-tet decomposition."""
    return cell_volumes(points, hexes, "hexahedron")


_HEX_SIGNS = np.array([[-1, -1, -1], [1, -1, -1], [1, 1, -1], [-1, 1, -1], [-1, -1, 1], [1, -1, 1], [1, 1, 1], [-1, 1, 1]], float)


def _hex_shape_gradients() -> np.ndarray:
    """(8 Gauss points, 8 nodes, 3) derivatives of the trilinear shape functions at the 2×2×2 points."""
    g = 1.0 / np.sqrt(3.0)
    pts = _HEX_SIGNS * g  # the 8 Gauss points in the same sign pattern
    f = 1.0 + pts[:, None, :] * _HEX_SIGNS[None, :, :]  # (8, 8, 3): 1 + s_k ξ
    dN = np.empty((8, 8, 3))
    dN[..., 0] = _HEX_SIGNS[None, :, 0] * f[..., 1] * f[..., 2] / 8.0
    dN[..., 1] = _HEX_SIGNS[None, :, 1] * f[..., 0] * f[..., 2] / 8.0
    dN[..., 2] = _HEX_SIGNS[None, :, 2] * f[..., 0] * f[..., 1] / 8.0
    return dN


def hex_jacobian_dets(points: np.ndarray, hexes: np.ndarray) -> np.ndarray:
    """det J (k, 8) of the trilinear map of VTK-ordered hexahedra at the 2×2×2 Gauss points
    (reference cube [−1, 1]³; each point has weight 1). Positive everywhere for a valid element."""
    X = np.asarray(points, dtype=np.float64)[np.asarray(hexes)]  # (k, 8, 3)
    J = np.einsum("eki,gkj->egij", X, _hex_shape_gradients())
    return np.linalg.det(J)


def hex_volumes_trilinear(points: np.ndarray, hexes: np.ndarray) -> np.ndarray:
    """Exact volumes (k,) of trilinear hexahedra (2×2×2 Gauss quadrature of det J, exact because
    det J has degree ≤ 2 in each reference coordinate). Unlike the 6-tet value this does not depend
    on the node numbering of a warped element."""
    return hex_jacobian_dets(points, hexes).sum(axis=1)


def flip_cells(cells: np.ndarray, cell_type: str) -> np.ndarray:
    """The mirrored node order of each cell (negates every signed volume)."""
    return np.asarray(cells)[:, _FLIP[cell_type]]


@dataclass
class VolumeMesh:
    """A volume mesh read from a file.

    ``points`` (n, 3) float64 in metres (after the reader's ``scale``); ``node_ids`` (n,) int64, the
    ids used in the file (row i of ``points`` is file node ``node_ids[i]``); ``cells`` maps a cell type
    (``"tetra"``, ``"pyramid"``, ``"wedge"``, ``"hexahedron"``) to (k, nv) int32 0-based row indices in
    VTK node order; ``cell_ids`` maps the same types to (k,) int64 file element ids;
    ``cell_attributes`` to (k, na) arrays of per-element attributes (ANSYS: MAT TYPE REAL SECNUM ESYS;
    TetGen: region attributes); ``point_attributes`` (n, na) float64 and ``point_markers`` (n,) int64
    or None (TetGen); ``flipped`` the file ids of elements whose node order the reader mirrored to
    make their volume positive.
    """

    points: np.ndarray
    node_ids: np.ndarray
    cells: dict = field(default_factory=dict)
    cell_ids: dict = field(default_factory=dict)
    cell_attributes: dict = field(default_factory=dict)
    point_attributes: np.ndarray | None = None
    point_markers: np.ndarray | None = None
    flipped: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    name: str = "mesh"

    def __post_init__(self):
        self.points = np.ascontiguousarray(self.points, dtype=np.float64).reshape(-1, 3)
        self.node_ids = np.ascontiguousarray(self.node_ids, dtype=np.int64).reshape(-1)
        if len(self.node_ids) != len(self.points):
            raise InputError(f"mesh {self.name!r}: {len(self.node_ids)} node ids for {len(self.points)} points")
        self._id_index = None

    # --- ids -----------------------------------------------------------------------------------
    @property
    def id_to_index(self) -> dict:
        """Map file node id → row of ``points``."""
        if self._id_index is None:
            self._id_index = {int(k): i for i, k in enumerate(self.node_ids)}
        return self._id_index

    def node_index(self, ids) -> np.ndarray:
        """Rows of ``points`` for file node ids; raises :class:`InputError` naming an unknown id."""
        m = self.id_to_index
        out = []
        for k in np.asarray(ids).reshape(-1):
            i = m.get(int(k))
            if i is None:
                raise InputError(f"mesh {self.name!r}: unknown node id {int(k)}")
            out.append(i)
        return np.asarray(out, dtype=np.int64).reshape(np.shape(ids))

    # --- cells ---------------------------------------------------------------------------------
    def _get(self, cell_type: str) -> np.ndarray:
        return self.cells.get(cell_type, np.zeros((0, CELL_NODES[cell_type]), np.int32))

    @property
    def tets(self) -> np.ndarray:
        """(k, 4) int32 tetrahedra (empty if none)."""
        return self._get("tetra")

    @property
    def hexes(self) -> np.ndarray:
        """(k, 8) int32 hexahedra in VTK order (empty if none)."""
        return self._get("hexahedron")

    @property
    def n_cells(self) -> int:
        return int(sum(len(c) for c in self.cells.values()))

    def volumes(self, cell_type: str, points: np.ndarray | None = None) -> np.ndarray:
        """Signed volumes (k,) in m³ of the cells of one type (at ``points`` if given)."""
        return cell_volumes(self.points if points is None else points, self._get(cell_type), cell_type)

    def total_volume(self, points: np.ndarray | None = None) -> float:
        """Sum of all signed cell volumes (m³)."""
        return float(sum(self.volumes(t, points).sum() for t in self.cells))

    def require_positive_volumes(self, points: np.ndarray | None = None, rel_tol: float = 1e-12):
        """Raise :class:`MeshError` naming the first element (file id) with non-positive volume."""
        p = self.points if points is None else points
        ext = float(np.ptp(p, axis=0).max()) if len(p) else 0.0
        tol = rel_tol * max(ext, 1e-300) ** 3
        for t, c in self.cells.items():
            v = cell_volumes(p, c, t)
            bad = np.nonzero(v <= tol)[0]
            if len(bad):
                i = int(bad[0])
                raise MeshError(
                    f"mesh {self.name!r}: {len(bad)} {t} element(s) with non-positive volume; first is element"
                    f" id {int(self.cell_ids[t][i])} (index {i}) with volume {v[i]:.6g} m^3"
                )


def orient_cells(
    points: np.ndarray, cells: np.ndarray, cell_type: str, ids: np.ndarray, where: str, rel_tol: float = 1e-12
):
    """Mirror cells with negative volume; raise :class:`MeshError` for zero-volume cells.

    Returns (cells, flipped file ids). ``where`` names the file for messages.
    """
    if len(cells) == 0:
        return cells, np.zeros(0, np.int64)
    v = cell_volumes(points, cells, cell_type)
    ext = float(np.ptp(points, axis=0).max()) if len(points) else 0.0
    tol = rel_tol * max(ext, 1e-300) ** 3
    zero = np.nonzero(np.abs(v) <= tol)[0]
    if len(zero):
        i = int(zero[0])
        raise MeshError(
            f"{where}: element id {int(ids[i])} ({cell_type}) has zero volume ({v[i]:.3g}); {len(zero)} such element(s)"
        )
    neg = v < 0
    if neg.any():
        cells = cells.copy()
        cells[neg] = flip_cells(cells[neg], cell_type)
    return cells, np.asarray(ids)[neg].astype(np.int64)
