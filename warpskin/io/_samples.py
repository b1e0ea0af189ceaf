"""Checks and conversions shared by the recorders (:mod:`warpskin.io.usd`, :mod:`warpskin.io.memory`).

Every recorder accepts NumPy arrays, Warp arrays (anything with a ``.numpy()`` method) and nested
sequences, and rejects bad shapes with :class:`InputError` and non-finite positions with
:class:`SimulationError`, both naming the prim path (and the time for samples).
"""

from __future__ import annotations

import math
import re

import numpy as np

from ..errors import InputError, SimulationError

_NAME = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")


def as_array(x, dtype=None) -> np.ndarray:
    """``x`` as a NumPy array (Warp arrays through ``.numpy()``)."""
    if hasattr(x, "numpy") and not isinstance(x, np.ndarray):
        x = x.numpy()
    return np.asarray(x, dtype=dtype)


def check_path(path: str) -> str:
    """A prim path relative to the root: names of letters, digits and '_' joined by '/'."""
    if not isinstance(path, str) or not path.strip("/"):
        raise InputError(f"recorder path {path!r}: must be a non-empty relative path such as 'skin' or 'bodies/jaw'")
    parts = path.strip("/").split("/")
    for part in parts:
        if not _NAME.match(part):
            raise InputError(
                f"recorder path {path!r}: {part!r} is not a valid prim name "
                "(letters, digits and '_', not starting with a digit)"
            )
    return "/".join(parts)


def check_value_name(path: str, name: str) -> str:
    """A custom value name: identifiers, optionally namespaced with ':' (``'activation'``, ``'jaw:torque'``)."""
    if not isinstance(name, str) or not all(_NAME.match(p) for p in name.split(":")):
        raise InputError(f"value name {name!r} on {path!r}: use letters, digits, '_' and ':' namespaces")
    return name


def check_time(path: str, time) -> float:
    t = float(time)
    if not math.isfinite(t):
        raise InputError(f"{path}: sample time {time!r} is not finite")
    return t


def check_color(path: str, color):
    if color is None:
        return None
    c = as_array(color, np.float64).reshape(-1)
    if c.shape != (3,) or not np.all(np.isfinite(c)) or np.any(c < 0) or np.any(c > 1):
        raise InputError(f"{path}: color must be three numbers in [0, 1] (r, g, b), got {color!r}")
    return c


def check_positive(path: str, what: str, value) -> float:
    v = float(value)
    if not (math.isfinite(v) and v > 0):
        raise InputError(f"{path}: {what} must be a positive number, got {value!r}")
    return v


def check_points(path: str, points, time=None, n: int | None = None, what: str = "points") -> np.ndarray:
    """Positions (n, 3) float64; ``n`` fixes the count. Non-finite values at a sample time are a
    :class:`SimulationError` (the simulation blew up), at set-up an :class:`InputError`."""
    p = as_array(points, np.float64)
    if p.ndim != 2 or p.shape[1] != 3:
        raise InputError(f"{path}: {what} must have shape (n, 3), got {p.shape}")
    if n is not None and len(p) != n:
        raise InputError(f"{path}: expected {n} {what}, got {len(p)}" + ("" if time is None else f" at t={time:g} s"))
    if not np.all(np.isfinite(p)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(p), axis=1))[0])
        if time is None:
            raise InputError(f"{path}: {what} {bad} is not finite")
        raise SimulationError(f"{path}: {what} {bad} is not finite at t={time:g} s")
    return p


def check_faces(path: str, faces, n_points: int) -> np.ndarray:
    f = as_array(faces)
    if f.size == 0:
        f = f.reshape(0, 3)
    if f.ndim != 2 or f.shape[1] != 3 or (f.size and not np.issubdtype(f.dtype, np.integer)):
        raise InputError(f"{path}: faces must be an integer array of shape (m, 3), got {f.shape} {f.dtype}")
    f = f.astype(np.int64)
    if f.size and (f.min() < 0 or f.max() >= n_points):
        bad = int(np.flatnonzero(np.any((f < 0) | (f >= n_points), axis=1))[0])
        raise InputError(f"{path}: face {bad} {f[bad].tolist()} indexes outside the {n_points} points")
    return f


def check_pose(path: str, position, quat_xyzw, time) -> tuple[np.ndarray, np.ndarray]:
    """A world position (3,) and a unit quaternion (x, y, z, w), normalised."""
    p = as_array(position, np.float64).reshape(-1)
    q = as_array(quat_xyzw, np.float64).reshape(-1)
    if p.shape != (3,) or q.shape != (4,):
        raise InputError(f"{path}: pose needs a position (3,) and a quaternion (x, y, z, w), got {p.shape} and {q.shape}")
    if not (np.all(np.isfinite(p)) and np.all(np.isfinite(q))):
        raise SimulationError(f"{path}: pose is not finite at t={time:g} s")
    norm = float(np.linalg.norm(q))
    if abs(norm - 1.0) > 1e-3:
        raise InputError(f"{path}: quaternion {q.tolist()} at t={time:g} s is not unit length (|q| = {norm:g})")
    return p, q / norm


def check_segments(path: str, segments, time) -> np.ndarray:
    s = as_array(segments, np.float64)
    if s.size == 0:
        return s.reshape(0, 2, 3)
    if s.ndim != 3 or s.shape[1:] != (2, 3):
        raise InputError(f"{path}: segments must have shape (k, 2, 3), got {s.shape}")
    if not np.all(np.isfinite(s)):
        bad = int(np.flatnonzero(~np.all(np.isfinite(s), axis=(1, 2)))[0])
        raise SimulationError(f"{path}: segment {bad} is not finite at t={time:g} s")
    return s


def check_point_values(path: str, values: dict, n: int, time) -> dict:
    """Per-point arrays: (n,) or (n, k) with k in 2..4, float or integer."""
    out = {}
    for name, v in values.items():
        check_value_name(path, name)
        a = as_array(v)
        if a.dtype == bool:
            a = a.astype(np.int32)
        if a.shape[:1] != (n,) or a.ndim > 2 or (a.ndim == 2 and a.shape[1] not in (2, 3, 4)):
            raise InputError(f"{path}: per-point value {name!r} must have shape ({n},) or ({n}, 2..4), got {a.shape}")
        if not (np.issubdtype(a.dtype, np.floating) or np.issubdtype(a.dtype, np.integer)):
            raise InputError(f"{path}: per-point value {name!r} must be numeric, got {a.dtype}")
        out[name] = a.copy()
    return out


def check_value(path: str, name: str, value):
    """A custom per-frame value: a bool, int or float scalar, or a 1-D or (k, 3) numeric array."""
    check_value_name(path, name)
    if isinstance(value, (bool, np.bool_)):
        return bool(value)
    if isinstance(value, (int, np.integer)):
        return int(value)
    if isinstance(value, (float, np.floating)):
        return float(value)
    a = as_array(value)
    if a.ndim == 0 and a.dtype.kind in "biuf":
        return check_value(path, name, a.item())
    if a.dtype.kind not in "biuf" or a.ndim not in (1, 2) or (a.ndim == 2 and a.shape[1] != 3):
        raise InputError(f"value {name!r} on {path!r}: use a number or a numeric array of shape (k,) or (k, 3), got {a.shape} {a.dtype}")
    return a.astype(np.int64 if a.dtype.kind in "biu" else np.float64)
