"""Triangle-mesh files: STL (ASCII and binary) and PLY (ASCII, binary little/big endian), plus a
``read_trimesh`` dispatcher by extension (``.obj``, ``.stl``, ``.ply``) and ``read_volume_mesh``.

All readers return a :class:`~warpskin.io.trimesh.TriMesh` with ``points`` × ``scale`` (give the
file's length unit in metres) and 0-based int32 faces; polygons are fan-triangulated. STL stores
each facet's corners separately: identical corner coordinates are merged into one vertex (exact
match, after the file's own precision). Malformed content raises :class:`InputError` naming the
file and the line (text) or facet/element (binary).
"""

from __future__ import annotations

import os
import struct

import numpy as np

from ..errors import InputError, MeshError
from .trimesh import TriMesh, read_obj

__all__ = ["read_stl", "read_ply", "read_trimesh", "read_volume_mesh"]


def _check_path(path) -> str:
    path = os.fspath(path)
    if not os.path.isfile(path):
        raise InputError(f"{path}: no such file")
    return path


def _finish(path, corners, scale, name, drop_degenerate):
    """Merge identical corners (k*3, 3) into vertices and build the TriMesh."""
    corners = np.asarray(corners, dtype=np.float64).reshape(-1, 3)
    if len(corners) == 0:
        raise InputError(f"{path}: no facets")
    if not np.isfinite(corners).all():
        raise InputError(f"{path}: facet {int(np.nonzero(~np.isfinite(corners).all(1))[0][0] // 3)} has non-finite coordinates")
    pts, inv = np.unique(corners, axis=0, return_inverse=True)
    faces = inv.reshape(-1, 3)
    rep = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 0] == faces[:, 2])
    if rep.any():
        if not drop_degenerate:
            raise MeshError(f"{path}: facet {int(np.nonzero(rep)[0][0])} has two identical corners"
                            f" ({int(rep.sum())} such facets; pass drop_degenerate=True to skip them)")
        faces = faces[~rep]
        used = np.unique(faces)
        remap = np.full(len(pts), -1, np.int64)
        remap[used] = np.arange(len(used))
        pts, faces = pts[used], remap[faces]
    return TriMesh(pts * float(scale), faces, name=name or os.path.basename(path))


# --- STL -------------------------------------------------------------------------------------------

def _is_binary_stl(data: bytes) -> bool:
    if len(data) < 84:
        return False
    n = struct.unpack_from("<I", data, 80)[0]
    return len(data) == 84 + 50 * n


def read_stl(path, *, scale: float = 1.0, name: str | None = None, drop_degenerate: bool = False) -> TriMesh:
    """Read an ASCII or binary STL file (binary when the size equals 84 + 50 × facet count).

    Facet normals are ignored (the corner order defines the orientation). Facets whose corners
    coincide raise :class:`MeshError` unless ``drop_degenerate``.
    """
    path = _check_path(path)
    with open(path, "rb") as f:
        data = f.read()
    if _is_binary_stl(data):
        n = struct.unpack_from("<I", data, 80)[0]
        rec = np.frombuffer(data, dtype=np.dtype([("n", "<f4", 3), ("v", "<f4", (3, 3)), ("a", "<u2")]), count=n, offset=84)
        return _finish(path, rec["v"].reshape(-1, 3), scale, name, drop_degenerate)
    if b"\0" in data[:4096] or not data.lstrip()[:5].lower().startswith(b"solid"):
        n = struct.unpack_from("<I", data, 80)[0] if len(data) >= 84 else None
        raise InputError(f"{path}: neither an ASCII STL (no 'solid' line / binary content) nor a binary STL"
                         f" ({len(data)} bytes; a binary STL with {n} facets has {84 + 50 * (n or 0)})")
    text = data.decode("latin-1")
    lines = text.splitlines()
    corners = []
    state = "solid"  # expected structure: facet, outer loop, 3 vertex, endloop, endfacet
    nv = 0
    for lineno, line in enumerate(lines, 1):
        tok = line.split()
        if not tok:
            continue
        key = tok[0].lower()
        if key == "solid" and state == "solid":
            state = "facets"
        elif key == "facet" and state == "facets":
            if len(tok) != 5 or tok[1].lower() != "normal":
                raise InputError(f"{path}:{lineno}: expected 'facet normal nx ny nz'")
            state = "facet"
        elif key == "outer" and state == "facet":
            state, nv = "loop", 0
        elif key == "vertex" and state == "loop":
            if len(tok) != 4 or nv >= 3:
                raise InputError(f"{path}:{lineno}: expected 'vertex x y z' (3 per facet)")
            try:
                corners.append([float(v) for v in tok[1:]])
            except ValueError:
                raise InputError(f"{path}:{lineno}: non-numeric vertex coordinate") from None
            nv += 1
        elif key == "endloop" and state == "loop":
            if nv != 3:
                raise InputError(f"{path}:{lineno}: facet loop has {nv} vertices; STL facets need 3")
            state = "endloop"
        elif key == "endfacet" and state == "endloop":
            state = "facets"
        elif key == "endsolid" and state == "facets":
            state = "solid"
        else:
            raise InputError(f"{path}:{lineno}: unexpected {tok[0][:40]!r} (while reading {state})")
    if state != "solid":
        raise InputError(f"{path}: file ends inside a {state} (missing 'end...' lines)")
    return _finish(path, corners, scale, name, drop_degenerate)


# --- PLY -------------------------------------------------------------------------------------------

_PLY_TYPES = {
    "char": "i1", "int8": "i1", "uchar": "u1", "uint8": "u1", "short": "i2", "int16": "i2",
    "ushort": "u2", "uint16": "u2", "int": "i4", "int32": "i4", "uint": "u4", "uint32": "u4",
    "float": "f4", "float32": "f4", "double": "f8", "float64": "f8",
}


def _ply_header(path, data: bytes):
    end = data.find(b"end_header")
    if not data.startswith(b"ply") or end < 0:
        raise InputError(f"{path}:1: not a PLY file (needs 'ply' ... 'end_header')")
    nl = data.find(b"\n", end)
    body_start = len(data) if nl < 0 else nl + 1
    lines = data[:end].decode("latin-1").splitlines()
    fmt = None
    elements = []  # [name, count, [(prop name, dtype or (count dtype, item dtype)), ...], line]
    for lineno, line in enumerate(lines, 1):
        tok = line.split()
        if not tok or tok[0] in ("ply", "comment", "obj_info"):
            continue
        if tok[0] == "format":
            if len(tok) != 3 or tok[1] not in ("ascii", "binary_little_endian", "binary_big_endian"):
                raise InputError(f"{path}:{lineno}: unsupported PLY format {' '.join(tok[1:])!r}")
            fmt = tok[1]
        elif tok[0] == "element":
            try:
                elements.append([tok[1], int(tok[2]), [], lineno])
            except (IndexError, ValueError):
                raise InputError(f"{path}:{lineno}: expected 'element <name> <count>'") from None
            if elements[-1][1] < 0:
                raise InputError(f"{path}:{lineno}: negative element count")
        elif tok[0] == "property":
            if not elements:
                raise InputError(f"{path}:{lineno}: property before any element")
            if len(tok) == 5 and tok[1] == "list" and tok[2] in _PLY_TYPES and tok[3] in _PLY_TYPES:
                elements[-1][2].append((tok[4], (_PLY_TYPES[tok[2]], _PLY_TYPES[tok[3]])))
            elif len(tok) == 3 and tok[1] in _PLY_TYPES:
                elements[-1][2].append((tok[2], _PLY_TYPES[tok[1]]))
            else:
                raise InputError(f"{path}:{lineno}: unsupported property line {line.strip()!r}")
        else:
            raise InputError(f"{path}:{lineno}: unexpected header line {line.strip()!r}")
    if fmt is None:
        raise InputError(f"{path}: PLY header has no 'format' line")
    return fmt, elements, body_start, len(lines) + 1


def read_ply(path, *, scale: float = 1.0, name: str | None = None) -> TriMesh:
    """Read the ``vertex`` (x, y, z) and ``face`` (``vertex_indices``/``vertex_index`` list) elements
    of an ASCII or binary PLY file; other elements and properties are skipped."""
    path = _check_path(path)
    with open(path, "rb") as f:
        data = f.read()
    fmt, elements, start, header_lines = _ply_header(path, data)
    names = [e[0] for e in elements]
    if "vertex" not in names or "face" not in names:
        raise InputError(f"{path}: PLY needs 'vertex' and 'face' elements (has {names})")
    verts = faces = None
    if fmt == "ascii":
        lines = data[start:].decode("latin-1").splitlines()
        row = 0
        for ename, count, props, _ in elements:
            vals = []
            for _ in range(count):
                while row < len(lines) and not lines[row].strip():
                    row += 1
                if row >= len(lines):
                    raise InputError(f"{path}: file ends inside element {ename!r} (expected {count} rows)")
                lineno = header_lines + 1 + row
                tok = lines[row].split()
                row += 1
                rec, k = {}, 0
                try:
                    for pname, ptype in props:
                        if isinstance(ptype, tuple):
                            n = int(tok[k])
                            rec[pname] = [int(v) for v in tok[k + 1:k + 1 + n]]
                            if len(rec[pname]) != n:
                                raise IndexError
                            k += 1 + n
                        else:
                            rec[pname] = float(tok[k])
                            k += 1
                except (IndexError, ValueError):
                    raise InputError(f"{path}:{lineno}: malformed {ename!r} row {lines[row - 1].strip()!r}") from None
                if k != len(tok):
                    raise InputError(f"{path}:{lineno}: {len(tok)} values in {ename!r} row; expected {k}")
                vals.append(rec)
            if ename == "vertex":
                verts = _ply_xyz(path, props, {p: np.array([r[p] for r in vals]) for p, _ in props if not isinstance(_, tuple)})
            elif ename == "face":
                faces = _ply_faces(path, props, vals)
    else:
        order = "<" if fmt == "binary_little_endian" else ">"
        off = start
        for ename, count, props, lineno in elements:
            if all(not isinstance(t, tuple) for _, t in props):
                dt = np.dtype([(p, order + t) for p, t in props])
                if off + dt.itemsize * count > len(data):
                    raise InputError(f"{path}: file ends inside element {ename!r}")
                arr = np.frombuffer(data, dtype=dt, count=count, offset=off)
                off += dt.itemsize * count
                if ename == "vertex":
                    verts = _ply_xyz(path, props, {p: arr[p].astype(np.float64) for p, _ in props})
                continue
            if ename == "face" and len(props) == 1 and count > 0:
                # fast path: one list property with the same length on every face
                ct, it = np.dtype(order + props[0][1][0]), np.dtype(order + props[0][1][1])
                n0 = int(np.frombuffer(data, ct, 1, off)[0]) if off + ct.itemsize <= len(data) else 0
                dt = np.dtype([("n", ct), ("v", it, (max(n0, 1),))])
                if n0 >= 3 and off + dt.itemsize * count <= len(data):
                    arr = np.frombuffer(data, dtype=dt, count=count, offset=off)
                    if (arr["n"] == n0).all():
                        off += dt.itemsize * count
                        faces = _ply_faces(path, props, [{props[0][0]: r} for r in arr["v"].astype(np.int64)])
                        continue
            vals = []
            for i in range(count):
                rec = {}
                for pname, ptype in props:
                    if isinstance(ptype, tuple):
                        ct, it = np.dtype(order + ptype[0]), np.dtype(order + ptype[1])
                        if off + ct.itemsize > len(data):
                            raise InputError(f"{path}: file ends inside {ename!r} {i}")
                        n = int(np.frombuffer(data, ct, 1, off)[0])
                        off += ct.itemsize
                        if off + n * it.itemsize > len(data):
                            raise InputError(f"{path}: file ends inside {ename!r} {i}")
                        rec[pname] = np.frombuffer(data, it, n, off).astype(np.int64).tolist()
                        off += n * it.itemsize
                    else:
                        t = np.dtype(order + ptype)
                        if off + t.itemsize > len(data):
                            raise InputError(f"{path}: file ends inside {ename!r} {i}")
                        rec[pname] = float(np.frombuffer(data, t, 1, off)[0])
                        off += t.itemsize
                vals.append(rec)
            if ename == "vertex":
                verts = _ply_xyz(path, props, {p: np.array([r[p] for r in vals]) for p, _ in props})
            elif ename == "face":
                faces = _ply_faces(path, props, vals)
    if faces is None or len(faces) == 0:
        raise InputError(f"{path}: no faces")
    n = len(verts)
    bad = np.nonzero((faces < 0).any(1) | (faces >= n).any(1))[0]
    if len(bad):
        raise InputError(f"{path}: a face refers to vertex {int(faces[bad[0]].max())}, outside 0..{n - 1}")
    if not np.isfinite(verts).all():
        raise InputError(f"{path}: non-finite vertex coordinates")
    return TriMesh(verts * float(scale), faces, name=name or os.path.basename(path))


def _ply_xyz(path, props, cols):
    names = [p for p, _ in props]
    for c in "xyz":
        if c not in names:
            raise InputError(f"{path}: PLY vertex element has no {c!r} property")
    return np.stack([np.asarray(cols[c], dtype=np.float64).reshape(-1) for c in "xyz"], axis=1)


def _ply_faces(path, props, vals):
    key = next((p for p, t in props if isinstance(t, tuple) and p in ("vertex_indices", "vertex_index")), None)
    if key is None:
        raise InputError(f"{path}: PLY face element has no vertex_indices list")
    lens = {len(r[key]) for r in vals}
    if len(lens) == 1 and min(lens) >= 3:
        # same polygon size everywhere: fan-triangulate vectorised, keeping face order
        poly = np.asarray([r[key] for r in vals], dtype=np.int64)
        L = poly.shape[1]
        j = np.arange(1, L - 1)
        return np.stack([np.repeat(poly[:, :1], L - 2, 1), poly[:, j], poly[:, j + 1]], axis=2).reshape(-1, 3)
    tri = []
    for i, r in enumerate(vals):
        idx = r[key]
        if len(idx) < 3:
            raise InputError(f"{path}: face {i} has {len(idx)} vertices; need at least 3")
        for j in range(1, len(idx) - 1):
            tri.append([idx[0], idx[j], idx[j + 1]])
    return np.asarray(tri, dtype=np.int64).reshape(-1, 3)


# --- dispatch --------------------------------------------------------------------------------------

def read_trimesh(path, *, scale: float = 1.0, name: str | None = None) -> TriMesh:
    """Read a triangle mesh by extension: ``.obj``, ``.stl`` or ``.ply`` (case-insensitive)."""
    p = os.fspath(path)
    ext = os.path.splitext(p)[1].lower()
    readers = {".obj": read_obj, ".stl": read_stl, ".ply": read_ply}
    if ext not in readers:
        raise InputError(f"{p}: unknown triangle-mesh extension {ext!r}; supported: .obj, .stl, .ply")
    return readers[ext](p, scale=scale, name=name)


def read_volume_mesh(path, *, scale: float = 1.0, orient: bool = True):
    """Read a volume mesh: TetGen (``.node``/``.ele``), ANSYS (``.elem`` with its ``.node``) natively,
    anything else through meshio (optional, imported only here; ``pip install meshio``).

    Returns a :class:`~warpskin.io.volume.VolumeMesh` (positions × ``scale``; tetra, pyramid, wedge
    and hexahedron cells in VTK order). With meshio, other cell types are refused by name.
    """
    from .volume import CELL_NODES, VolumeMesh, orient_cells

    p = os.fspath(path)
    ext = os.path.splitext(p)[1].lower()
    if ext == ".ele":
        from .tetgen import read_tetgen
        return read_tetgen(p, scale=scale, orient=orient)
    if ext == ".elem":
        from .ansys import read_ansys
        return read_ansys(os.path.splitext(p)[0] + ".node", p, scale=scale, orient=orient)
    if ext == ".node":
        stem = os.path.splitext(p)[0]
        if os.path.isfile(stem + ".ele"):
            from .tetgen import read_tetgen
            return read_tetgen(p, scale=scale, orient=orient)
        if os.path.isfile(stem + ".elem"):
            from .ansys import read_ansys
            return read_ansys(p, scale=scale, orient=orient)
        raise InputError(f"{p}: found neither {stem}.ele (TetGen) nor {stem}.elem (ANSYS)")
    _check_path(p)
    try:
        import meshio
    except ImportError:
        raise InputError(f"{p}: reading {ext or 'this'} volume meshes needs the optional package meshio"
                         " (pip install meshio); TetGen and ANSYS files are read without it") from None
    try:
        m = meshio.read(p)
    except (Exception, SystemExit) as exc:  # meshio raises many types (and may sys.exit); report uniformly
        raise InputError(f"{p}: meshio could not read the file ({type(exc).__name__}: {exc})") from None
    pts = np.asarray(m.points, dtype=np.float64)
    if pts.shape[1] == 2:
        raise InputError(f"{p}: 2-D points; a volume mesh needs 3-D points")
    mesh = VolumeMesh(pts[:, :3] * float(scale), np.arange(len(pts)), name=os.path.basename(p))
    flipped = []
    base = 0
    for block in m.cells:
        ctype, data = block.type, np.asarray(block.data)
        if ctype in ("vertex", "line", "triangle", "quad"):
            base += len(data)
            continue  # lower-dimensional cells (boundary faces, edges) carry no volume
        if ctype not in CELL_NODES:
            raise InputError(f"{p}: cell type {ctype!r} is not supported (supported: {sorted(CELL_NODES)})")
        ids = np.arange(base, base + len(data))
        base += len(data)
        cells = data.astype(np.int32)
        if orient:
            cells, fl = orient_cells(mesh.points, cells, ctype, ids, p)
            flipped.append(fl)
        if ctype in mesh.cells:
            mesh.cells[ctype] = np.vstack([mesh.cells[ctype], cells])
            mesh.cell_ids[ctype] = np.concatenate([mesh.cell_ids[ctype], ids])
        else:
            mesh.cells[ctype], mesh.cell_ids[ctype] = cells, ids
    if not mesh.cells:
        raise InputError(f"{p}: no volume cells (tetra, pyramid, wedge, hexahedron)")
    if flipped:
        mesh.flipped = np.sort(np.concatenate(flipped))
    return mesh
