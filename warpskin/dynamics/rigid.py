"""Rigid-body helpers (NumPy, float64): quaternions (x, y, z, w), mass properties of closed triangle
meshes, and kinematic paths (keyframes or a function of time)."""

from __future__ import annotations

import numpy as np

from ..errors import InputError


def quat_normalize(q):
    q = np.asarray(q, dtype=np.float64)
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n == 0):
        raise InputError("quaternion of zero length")
    return q / n


def quat_mul(a, b):
    """Hamilton product a ⊗ b of (x, y, z, w) quaternions."""
    ax, ay, az, aw = np.moveaxis(np.asarray(a, dtype=np.float64), -1, 0)
    bx, by, bz, bw = np.moveaxis(np.asarray(b, dtype=np.float64), -1, 0)
    return np.stack([aw * bx + ax * bw + ay * bz - az * by, aw * by - ax * bz + ay * bw + az * bx,
                     aw * bz + ax * by - ay * bx + az * bw, aw * bw - ax * bx - ay * by - az * bz], axis=-1)


def quat_to_matrix(q):
    """Rotation matrices (..., 3, 3) of unit quaternions (..., 4) (x, y, z, w)."""
    x, y, z, w = np.moveaxis(np.asarray(q, dtype=np.float64), -1, 0)
    return np.stack([
        np.stack([1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)], -1),
        np.stack([2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)], -1),
        np.stack([2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)], -1)], -2)


def quat_exp(theta):
    """Unit quaternion of the rotation vector ``theta`` (..., 3) (rad)."""
    theta = np.asarray(theta, dtype=np.float64)
    a = np.linalg.norm(theta, axis=-1, keepdims=True)
    half = 0.5 * a
    s = np.where(a > 1e-12, np.sin(half) / np.where(a > 1e-12, a, 1.0), 0.5 - a * a / 48.0)
    return np.concatenate([theta * s, np.cos(half)], axis=-1)


def quat_log(q):
    """Rotation vector (..., 3) of a unit quaternion (shortest arc)."""
    q = np.asarray(q, dtype=np.float64)
    q = np.where(q[..., 3:4] < 0, -q, q)
    v = q[..., :3]
    s = np.linalg.norm(v, axis=-1, keepdims=True)
    ang = 2 * np.arctan2(s, q[..., 3:4])
    return np.where(s > 1e-12, v * ang / np.where(s > 1e-12, s, 1.0), 2 * v)


def skew(v):
    v = np.asarray(v, dtype=np.float64)
    z = np.zeros(v.shape[:-1])
    return np.stack([np.stack([z, -v[..., 2], v[..., 1]], -1), np.stack([v[..., 2], z, -v[..., 0]], -1),
                     np.stack([-v[..., 1], v[..., 0], z], -1)], -2)


def mesh_mass_properties(mesh, density: float):
    """Mass (kg), centre of mass (3,) (m) and inertia about the COM (3, 3) (kg m²) of a closed mesh.

    Sums signed tetrahedra (origin, triangle); needs a closed, outward-wound mesh of density kg/m³.
    """
    mesh.require_closed("rigid-body mass properties")
    if density <= 0:
        raise InputError(f"density must be > 0 kg/m^3, got {density}")
    p = mesh.points
    f = mesh.faces
    a, b, c = p[f[:, 0]], p[f[:, 1]], p[f[:, 2]]
    det = np.einsum("ij,ij->i", a, np.cross(b, c))  # 6 × signed volume
    vol = det.sum() / 6.0
    if vol <= 0:
        raise InputError(f"mesh {mesh.name!r} encloses a non-positive volume ({vol:.3g} m^3): inward-wound faces?")
    com = ((a + b + c) * det[:, None]).sum(axis=0) / 24.0 / vol
    A = np.stack([a, b, c], axis=2)  # columns a, b, c
    Mc = np.array([[2.0, 1, 1], [1, 2, 1], [1, 1, 2]])
    cov = np.einsum("n,nij,jk,nlk->il", det, A, Mc, A) / 120.0  # ∫ x xᵀ dV about the origin
    mass = density * vol
    cov_c = density * cov - mass * np.outer(com, com)
    inertia = np.trace(cov_c) * np.eye(3) - cov_c
    return mass, com, inertia


class KinematicPath:
    """Prescribed pose of a kinematic body: either keyframes (times (k,), positions (k,3), quats (k,4))
    interpolated linearly / by slerp, or a function ``t -> (position (3,), quat (4,))``."""

    def __init__(self, fn=None, *, times=None, positions=None, quats=None):
        if fn is None:
            times = np.asarray(times, dtype=np.float64)
            if times.ndim != 1 or len(times) < 1 or np.any(np.diff(times) <= 0):
                raise InputError("keyframe times must be a strictly increasing 1-D array")
            positions = np.asarray(positions, dtype=np.float64).reshape(len(times), 3)
            quats = quat_normalize(np.asarray(quats, dtype=np.float64).reshape(len(times), 4))
            self.times, self.positions, self.quats = times, positions, quats
        self.fn = fn

    def pose(self, t: float):
        if self.fn is not None:
            p, q = self.fn(t)
            return np.asarray(p, dtype=np.float64), quat_normalize(q)
        T = self.times
        if t <= T[0]:
            return self.positions[0].copy(), self.quats[0].copy()
        if t >= T[-1]:
            return self.positions[-1].copy(), self.quats[-1].copy()
        i = int(np.searchsorted(T, t) - 1)
        s = (t - T[i]) / (T[i + 1] - T[i])
        p = (1 - s) * self.positions[i] + s * self.positions[i + 1]
        q0, q1 = self.quats[i], self.quats[i + 1]
        if np.dot(q0, q1) < 0:
            q1 = -q1
        dq = quat_mul(q1, q0 * np.array([-1, -1, -1, 1.0]))
        return p, quat_normalize(quat_mul(quat_exp(s * quat_log(dq)), q0))

    def velocity(self, t0: float, t1: float):
        """Mean (v, ω) world over [t0, t1] and the pose at t1."""
        p0, q0 = self.pose(t0)
        p1, q1 = self.pose(t1)
        h = t1 - t0
        dq = quat_mul(q1, q0 * np.array([-1, -1, -1, 1.0]))
        return (p1 - p0) / h, quat_log(dq) / h, p1, q1
