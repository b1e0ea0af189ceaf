"""Structured box meshes (hexes, or hexes split into 6 tets) for tests, benchmarks and examples."""

from __future__ import annotations

import numpy as np

from ..errors import InputError

# 6-tet split of a VTK hex sharing the diagonal 0-6 (all positively oriented)
_HEX_TO_TETS = np.array([[0, 1, 2, 6], [0, 2, 3, 6], [0, 3, 7, 6], [0, 7, 4, 6], [0, 4, 5, 6], [0, 5, 1, 6]])


def box_hex_mesh(counts, size, origin=(0.0, 0.0, 0.0)):
    """Nodes (n, 3) m and VTK hexes (m, 8) of a box ``size`` (3,) m split into ``counts`` (3,) cells."""
    nx, ny, nz = (int(c) for c in counts)
    if min(nx, ny, nz) < 1:
        raise InputError(f"box mesh cell counts must be >= 1, got {counts}")
    axes = [np.linspace(o, o + s, c + 1) for o, s, c in zip(origin, size, (nx, ny, nz))]
    X = np.stack(np.meshgrid(*axes, indexing="ij"), -1).reshape(-1, 3)
    i, j, k = (a.ravel() for a in np.meshgrid(np.arange(nx), np.arange(ny), np.arange(nz), indexing="ij"))

    def idx(a, b, c):
        return (a * (ny + 1) + b) * (nz + 1) + c

    el = np.stack([idx(i, j, k), idx(i + 1, j, k), idx(i + 1, j + 1, k), idx(i, j + 1, k),
                   idx(i, j, k + 1), idx(i + 1, j, k + 1), idx(i + 1, j + 1, k + 1), idx(i, j + 1, k + 1)], axis=1)
    return X, el.astype(np.int32)


def box_tet_mesh(counts, size, origin=(0.0, 0.0, 0.0)):
    """Like :func:`box_hex_mesh` but each hex split into 6 positively oriented tets."""
    X, hexes = box_hex_mesh(counts, size, origin)
    return X, hexes[:, _HEX_TO_TETS].reshape(-1, 4).astype(np.int32)
