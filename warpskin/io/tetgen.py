"""TetGen ``.node`` / ``.ele`` files.

* ``.node``: header ``<#points> <dimension (3)> <#attributes> <boundary markers (0|1)>``, then
  ``<index> x y z [attributes] [marker]`` per point.
* ``.ele``: header ``<#tets> <nodes per tet (4)> <#region attributes>``, then
  ``<index> n0 n1 n2 n3 [attributes]``.

``#`` starts a comment anywhere on a line. Indices may start at 0 or 1: the ``.ele`` node numbers
refer to the ``.node`` indices as written, whatever the base. Tets with negative volume
((p1−p0)·((p2−p0)×(p3−p0)) < 0) are mirrored to positive volume unless ``orient=False`` (their
element indices are listed in ``VolumeMesh.flipped``); zero-volume tets raise :class:`MeshError`.
Second-order (10-node) tets are refused.
"""

from __future__ import annotations

import os

import numpy as np

from ..errors import InputError
from .volume import VolumeMesh, orient_cells


def _records(path):
    """(line number, tokens) of the non-empty, comment-stripped lines of a file."""
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such file")
    out = []
    with open(path, "r", encoding="latin-1") as f:
        for lineno, line in enumerate(f, 1):
            s = line.split("#", 1)[0].split()
            if s:
                out.append((lineno, s))
    if not out:
        raise InputError(f"{path}: empty file (no header)")
    return path, out


def _header(path, recs, names):
    lineno, tok = recs[0]
    try:
        vals = [int(t) for t in tok]
    except ValueError:
        raise InputError(f"{path}:{lineno}: header must be integers ({' '.join(names)})") from None
    if not (1 <= len(vals) <= len(names)):
        raise InputError(f"{path}:{lineno}: header must hold {' '.join(names)}")
    return vals + [0] * (len(names) - len(vals))


def read_tetgen_nodes(path, *, scale: float = 1.0):
    """Read a TetGen ``.node`` file.

    Returns (indices (n,) int64 as written, points (n, 3) float64 × ``scale``, attributes (n, na)
    float64, markers (n,) int64 or None).
    """
    path, recs = _records(path)
    n, dim, nattr, nbm = _header(path, recs, ["#points", "dimension", "#attributes", "boundary-marker-flag"])
    if dim != 3:
        raise InputError(f"{path}:{recs[0][0]}: dimension {dim}; only 3-D node files are supported")
    if n < 1 or nattr < 0 or nbm not in (0, 1):
        raise InputError(f"{path}:{recs[0][0]}: bad header values {recs[0][1]}")
    body = recs[1:]
    if len(body) != n:
        raise InputError(f"{path}: header announces {n} points but the file has {len(body)} point lines")
    ncol = 1 + 3 + nattr + nbm
    idx = np.empty(n, np.int64)
    pts = np.empty((n, 3))
    attrs = np.empty((n, nattr))
    marks = np.empty(n, np.int64) if nbm else None
    for r, (lineno, tok) in enumerate(body):
        if len(tok) != ncol:
            raise InputError(f"{path}:{lineno}: expected {ncol} columns (index x y z"
                             f"{' + %d attributes' % nattr if nattr else ''}{' + marker' if nbm else ''}), got {len(tok)}")
        try:
            idx[r] = int(tok[0])
            pts[r] = [float(v) for v in tok[1:4]]
            attrs[r] = [float(v) for v in tok[4:4 + nattr]]
            if nbm:
                marks[r] = int(tok[-1])
        except ValueError:
            raise InputError(f"{path}:{lineno}: non-numeric value in point line") from None
    base = int(idx[0])
    if base not in (0, 1):
        raise InputError(f"{path}:{body[0][0]}: first point index is {base}; TetGen indices start at 0 or 1")
    if not np.array_equal(idx, np.arange(base, base + n)):
        r = int(np.nonzero(idx != np.arange(base, base + n))[0][0])
        raise InputError(f"{path}:{body[r][0]}: point index {idx[r]} out of sequence (expected {base + r})")
    pts *= float(scale)
    if not np.isfinite(pts).all():
        raise InputError(f"{path}: non-finite point coordinates")
    return idx, pts, attrs, marks


def read_tetgen(path, ele_path=None, *, scale: float = 1.0, orient: bool = True, name: str | None = None) -> VolumeMesh:
    """Read a TetGen mesh into a :class:`~warpskin.io.volume.VolumeMesh` with ``"tetra"`` cells.

    ``path`` is the ``.node`` file, the ``.ele`` file or their common stem; ``scale`` multiplies the
    coordinates (metres per file unit, e.g. 1e-3 for mm). ``node_ids`` are the TetGen point indices
    as written; cells are 0-based rows of ``points``; ``cell_ids`` the tet indices;
    ``cell_attributes["tetra"]`` (k, na) float64 region attributes. Raises :class:`InputError`
    naming file and line for malformed content and unknown node indices.
    """
    path = os.fspath(path)
    stem, ext = os.path.splitext(path)
    if ext not in (".node", ".ele"):
        stem = path
    node_path = stem + ".node"
    ele_path = os.fspath(ele_path) if ele_path is not None else stem + ".ele"
    idx, pts, pattr, marks = read_tetgen_nodes(node_path, scale=scale)
    base = int(idx[0])
    ep, recs = _records(ele_path)
    nt, npt, nattr = _header(ep, recs, ["#tets", "nodes-per-tet", "#attributes"])
    if npt == 10:
        raise InputError(f"{ep}:{recs[0][0]}: second-order (10-node) tets are not supported")
    if npt != 4 or nt < 1 or nattr < 0:
        raise InputError(f"{ep}:{recs[0][0]}: bad header {recs[0][1]} (need '<#tets> 4 <#attributes>')")
    body = recs[1:]
    if len(body) != nt:
        raise InputError(f"{ep}: header announces {nt} tets but the file has {len(body)} tet lines")
    tets = np.empty((nt, 4), np.int64)
    tid = np.empty(nt, np.int64)
    tattr = np.empty((nt, nattr))
    for r, (lineno, tok) in enumerate(body):
        if len(tok) != 5 + nattr:
            raise InputError(f"{ep}:{lineno}: expected {5 + nattr} columns (index n0 n1 n2 n3"
                             f"{' + %d attributes' % nattr if nattr else ''}), got {len(tok)}")
        try:
            tid[r] = int(tok[0])
            tets[r] = [int(v) for v in tok[1:5]]
            tattr[r] = [float(v) for v in tok[5:]]
        except ValueError:
            raise InputError(f"{ep}:{lineno}: non-numeric value in tet line") from None
        if (tets[r] < base).any() or (tets[r] >= base + len(idx)).any():
            bad = int(tets[r][(tets[r] < base) | (tets[r] >= base + len(idx))][0])
            raise InputError(f"{ep}:{lineno}: tet {tid[r]} refers to unknown node {bad}"
                             f" ({node_path} has nodes {base}..{base + len(idx) - 1})")
        if len(set(tets[r].tolist())) != 4:
            raise InputError(f"{ep}:{lineno}: tet {tid[r]} repeats a node {tets[r].tolist()}")
    cells = (tets - base).astype(np.int32)
    mesh = VolumeMesh(pts, idx, point_attributes=pattr, point_markers=marks,
                      name=name or os.path.basename(stem))
    if orient:
        cells, fl = orient_cells(pts, cells, "tetra", tid, ep)
        mesh.flipped = fl
    mesh.cells["tetra"] = np.ascontiguousarray(cells, dtype=np.int32)
    mesh.cell_ids["tetra"] = tid
    mesh.cell_attributes["tetra"] = tattr
    return mesh
