"""The skin: a mesh whose vertices follow rigid frames and points (FEM nodes), on a Warp device.

Master degrees of freedom are ordered frames first, then points:
``u = [(v_0, ω_0), …, (v_{F-1}, ω_{F-1}), ẋ_0, …, ẋ_{P-1}]`` — 6 per frame (linear, angular; the
world velocity of the frame's origin and the world angular velocity) and 3 per point; the assembled
Jacobian ``G`` is (3·V, 6·F + 3·P) with rows 3v..3v+2 for vertex v.

Frame poses are (F, 7) arrays ``[px, py, pz, qx, qy, qz, qw]`` (metres, unit quaternion), points
(P, 3) positions in metres.
"""

from __future__ import annotations

import numpy as np

from ..device import init_warp, resolve_device
from ..errors import InputError
from .weights import SkinWeights

BLENDINGS = {"linear": 0, "dual-quaternion": 1, "dib": 2}


def _blending_mode(blending: str) -> int:
    key = blending.lower().replace("_", "-")
    aliases = {"lbs": "linear", "dq": "dual-quaternion", "dqs": "dual-quaternion", "dlb": "dual-quaternion",
               "dual-quaternion-iterative": "dib", "iterative": "dib"}
    key = aliases.get(key, key)
    if key not in BLENDINGS:
        raise InputError(f"blending {blending!r} is not one of: linear, dual-quaternion, dib (iterative dual quaternions)")
    return BLENDINGS[key]


class Skin:
    """A skinned mesh bound to F frames and P points.

    Args:
        rest_points: (V, 3) rest positions p0 of the skin vertices, metres.
        weights: the connections (:func:`make_skin_weights` or :func:`compute_skin_weights`).
        frame_rest_poses: (F, 7) rest poses T0 of the frames.
        point_rest_positions: (P, 3) rest positions X of the points.
        faces: optional (M, 3) triangles of the skin mesh (for output and markers).
        blending: ``"linear"``, ``"dual-quaternion"`` (Kavan's DLB) or ``"dib"`` (the iterative dual-
            quaternion blend, a fixed 3 iterations; its G comes from Warp's reverse mode, exactly).
        device: Warp device (``"cpu"``, ``"cuda:0"``).
        precision: ``"float32"`` (default) or ``"float64"`` (reference and finite-difference checks).
        frame_table: layout of the per-frame deltas the position kernels gather from: ``"soa"``
            (structure of arrays, the CUDA default, chosen from the layout experiment in docs/benchmarks.md
            but not yet timed itself), ``"aos"`` (one struct per
            frame, the CPU default: 1.5x faster there), or None for the device's default.
    """

    def __init__(
        self,
        rest_points,
        weights: SkinWeights,
        *,
        frame_rest_poses=None,
        point_rest_positions=None,
        faces=None,
        blending: str = "linear",
        device=None,
        precision: str = "float32",
        frame_table: str | None = None,
    ):
        wp = init_warp()
        from ..kernels.skinning import skinning_kernels

        if precision not in ("float32", "float64"):
            raise InputError(f"precision must be 'float32' or 'float64', not {precision!r}")
        self.device = resolve_device(device)
        self.scalar = wp.float32 if precision == "float32" else wp.float64
        self.np_dtype = np.float32 if precision == "float32" else np.float64
        self.K = skinning_kernels(self.scalar)
        self.mode = _blending_mode(blending)
        self.blending = [k for k, v in BLENDINGS.items() if v == self.mode][0]

        p0 = np.asarray(rest_points, dtype=np.float64)
        if p0.ndim != 2 or p0.shape[1] != 3:
            raise InputError(f"rest_points must have shape (V, 3), got {p0.shape}")
        if not np.isfinite(p0).all():
            raise InputError("rest_points contain NaN or infinite values")
        if weights.num_vertices != len(p0):
            raise InputError(f"weights are for {weights.num_vertices} vertices, the skin has {len(p0)}")
        F, P = weights.num_frames, weights.num_points
        T0 = np.zeros((0, 7)) if frame_rest_poses is None else self._check_poses(frame_rest_poses, "frame_rest_poses")
        if len(T0) != F:
            raise InputError(f"frame_rest_poses has {len(T0)} frames, the weights use {F}")
        X = np.zeros((0, 3)) if point_rest_positions is None else np.asarray(point_rest_positions, np.float64).reshape(-1, 3)
        if len(X) != P:
            raise InputError(f"point_rest_positions has {len(X)} points, the weights use {P}")
        if not np.isfinite(X).all():
            raise InputError("point_rest_positions contain NaN or infinite values")
        self.faces = None if faces is None else np.asarray(faces, np.int32).reshape(-1, 3)
        if self.faces is not None and len(self.faces) and (self.faces.min() < 0 or self.faces.max() >= len(p0)):
            raise InputError(f"faces index vertices outside 0..{len(p0) - 1}")

        self.weights = weights
        self.num_vertices, self.num_frames, self.num_points = len(p0), F, P
        self.rest_points = p0
        self.frame_rest_poses = T0
        self.point_rest_positions = X
        K, dev, s = self.K, self.device, self.np_dtype
        self._p0 = wp.array(p0.astype(s), dtype=K.vec3, device=dev)
        self._start = wp.array(weights.start, dtype=wp.int32, device=dev)
        counts = np.diff(weights.start)
        #: connections per vertex when all vertices have the same number (lets the kernel skip ``start``)
        self._stride = int(counts[0]) if len(counts) and counts[0] > 0 and (counts == counts[0]).all() else 0
        # 4 connections per vertex (the usual influence cap): also keep them as one vec4 per vertex
        self._conn4 = self._weight4 = None
        if self._stride == 4:
            self._conn4 = wp.array(weights.master.reshape(-1, 4), dtype=wp.vec4i, device=dev)
            self._weight4 = wp.array(weights.weight.reshape(-1, 4).astype(s), dtype=K.vec4, device=dev)
        self._conn = wp.array(weights.master, dtype=wp.int32, device=dev)
        self._weight = wp.array(weights.weight.astype(s), dtype=self.scalar, device=dev)
        self._T0 = wp.array(T0.astype(s), dtype=K.transform, device=dev)
        self._X = wp.array(X.astype(s), dtype=K.vec3, device=dev)
        # per-frame deltas, recomputed from the poses at each evaluation
        self._pose = wp.array(T0.astype(s), dtype=K.transform, device=dev)
        self._x = wp.array(X.astype(s), dtype=K.vec3, device=dev)
        self._dR = wp.zeros(F, dtype=K.mat33, device=dev)
        self._dt = wp.zeros(F, dtype=K.vec3, device=dev)
        self._dq_r = wp.zeros(F, dtype=K.quat, device=dev)
        self._dq_d = wp.zeros(F, dtype=K.quat, device=dev)
        # the same deltas as structure-of-arrays tables, read by the position kernels
        # (structure of arrays on CUDA, arrays of structs on the CPU: see kernels/skinning.py)
        if frame_table not in (None, "soa", "aos"):
            raise InputError(f"frame_table must be None (by device), 'soa' or 'aos', not {frame_table!r}")
        self.frame_table = frame_table or ("soa" if dev.is_cuda else "aos")
        if self.frame_table == "soa":
            self._lbs_tab = wp.zeros((12, F), dtype=self.scalar, device=dev)
            self._dq_tab = wp.zeros((8, F), dtype=self.scalar, device=dev)
        else:
            self._lbs_tab = wp.zeros(F, dtype=K.mat34, device=dev)
            self._dq_tab = wp.zeros(F, dtype=K.vec8, device=dev)
        #: private copies of the frame wrenches used by the Gᵀ scatter on CUDA
        self.scatter_copies = 256 if (dev.is_cuda and F) else 1
        self._private = None
        if self.mode == 2:
            from ..kernels.skinning import DIB_MAX_FRAMES

            vert = np.repeat(np.arange(len(p0)), np.diff(weights.start))
            frames = np.bincount(vert[weights.master >= 0], minlength=len(p0))
            if len(frames) and frames.max() > DIB_MAX_FRAMES:
                v = int(np.argmax(frames))
                raise InputError(f"dib blending supports at most {DIB_MAX_FRAMES} frames per vertex; "
                                 f"vertex {v} has {int(frames[v])} (cap the influences)")
            self._twist = wp.zeros(weights.num_connections, dtype=K.vec6, device=dev)

    # ------------------------------------------------------------------ inputs
    @staticmethod
    def _check_poses(poses, name):
        T = np.asarray(poses, dtype=np.float64)
        if T.ndim == 1 and T.size % 7 == 0:
            T = T.reshape(-1, 7)
        if T.ndim != 2 or T.shape[1] != 7:
            raise InputError(f"{name} must have shape (F, 7) [px, py, pz, qx, qy, qz, qw], got {T.shape}")
        if not np.isfinite(T).all():
            raise InputError(f"{name} contain NaN or infinite values")
        qn = np.linalg.norm(T[:, 3:], axis=1)
        if (np.abs(qn - 1.0) > 1e-3).any():
            k = int(np.nonzero(np.abs(qn - 1.0) > 1e-3)[0][0])
            raise InputError(f"{name}: quaternion of frame {k} is not unit length (|q| = {qn[k]:.6g})")
        return T

    def _to_device(self, a, shape_last, dtype, name, n):
        wp = init_warp()
        if isinstance(a, wp.array):
            if a.shape[0] != n:
                raise InputError(f"{name} has {a.shape[0]} entries, expected {n}")
            return a
        a = np.asarray(a, dtype=np.float64).reshape(-1, shape_last)
        if len(a) != n:
            raise InputError(f"{name} has {len(a)} entries, expected {n}")
        if not np.isfinite(a).all():
            raise InputError(f"{name} contain NaN or infinite values")
        return wp.array(a.astype(self.np_dtype), dtype=dtype, device=self.device)

    def set_masters(self, frame_poses=None, points=None):
        """Set the masters' current state and update the per-frame deltas ΔT_k = T_k T0_k⁻¹.

        ``frame_poses`` (F, 7) or a Warp transform array; ``points`` (P, 3) or a Warp vec3 array.
        Omitted masters keep their previous state (initially the rest state).
        """
        wp = init_warp()
        if frame_poses is not None:
            if isinstance(frame_poses, wp.array):
                self._pose = self._to_device(frame_poses, 7, self.K.transform, "frame_poses", self.num_frames)
            else:
                self._pose = self._to_device(self._check_poses(frame_poses, "frame_poses"), 7, self.K.transform, "frame_poses", self.num_frames)
        if points is not None:
            self._x = self._to_device(points, 3, self.K.vec3, "points", self.num_points)
        self.launch_frame_deltas()

    def launch_frame_deltas(self):
        """Recompute the per-frame deltas from the current pose array (no allocation; capturable)."""
        wp = init_warp()
        if self.num_frames:
            wp.launch(
                self.K.frame_deltas,
                self.num_frames,
                inputs=[self._pose, self._T0],
                outputs=[self._dR, self._dt, self._dq_r, self._dq_d, self._lbs_tab, self._dq_tab],
                device=self.device,
            )

    def _common(self):
        return [self.mode, self._p0, self._start, self._conn, self._weight, self._dR, self._dt, self._dq_r, self._dq_d]

    # ------------------------------------------------------------------ forward map
    def launch_positions(self, out):
        """Skin positions into the Warp array ``out`` (V vec3) from the current masters (capturable)."""
        wp = init_warp()
        common = [self._stride, self._p0, self._start, self._conn, self._weight]
        if self.mode == 2:
            wp.launch(self.K.skin_positions_dib, self.num_vertices,
                      inputs=[self._p0, self._start, self._conn, self._weight, self._dq_r, self._dt, self._pose, self._x, self._X,
                              self._twist], outputs=[out], device=self.device)
        elif self.mode == 0 and self._conn4 is not None:
            wp.launch(self.K.skin_positions_linear4, self.num_vertices,
                      inputs=[self._p0, self._conn4, self._weight4, self._lbs_tab, self._x, self._X], outputs=[out], device=self.device)
        elif self.mode == 0:
            wp.launch(self.K.skin_positions_linear, self.num_vertices, inputs=[*common, self._lbs_tab, self._x, self._X],
                      outputs=[out], device=self.device)
        elif self._conn4 is not None:
            wp.launch(self.K.skin_positions_dq4, self.num_vertices,
                      inputs=[self._p0, self._conn4, self._weight4, self._dq_tab, self._x, self._X], outputs=[out], device=self.device)
        else:
            wp.launch(self.K.skin_positions_dq, self.num_vertices, inputs=[*common, self._dq_tab, self._x, self._X],
                      outputs=[out], device=self.device)
        return out

    def positions(self, frame_poses=None, points=None, *, out=None):
        """Skin vertex positions (V, 3) for the given masters; returns a NumPy array unless ``out`` is a Warp array."""
        wp = init_warp()
        self.set_masters(frame_poses, points)
        res = out if out is not None else wp.empty(self.num_vertices, dtype=self.K.vec3, device=self.device)
        self.launch_positions(res)
        return res if out is not None else res.numpy().astype(np.float64)

    def velocities(self, frame_poses=None, frame_velocities=None, points=None, point_velocities=None):
        """Skin vertex velocities ẋ = G u (V, 3); ``frame_velocities`` (F, 6) as (v, ω), ``point_velocities`` (P, 3)."""
        wp = init_warp()
        if self.mode == 2:
            return self._dib_velocities(frame_poses, frame_velocities, points, point_velocities)
        self.set_masters(frame_poses, points)
        fv = self._to_device(np.zeros((self.num_frames, 6)) if frame_velocities is None else frame_velocities, 6, self.K.vec6, "frame_velocities", self.num_frames)
        pv = self._to_device(np.zeros((self.num_points, 3)) if point_velocities is None else point_velocities, 3, self.K.vec3, "point_velocities", self.num_points)
        out = wp.empty(self.num_vertices, dtype=self.K.vec3, device=self.device)
        wp.launch(self.K.skin_velocities, self.num_vertices, inputs=[*self._common(), self._pose, fv, pv], outputs=[out], device=self.device)
        return out.numpy().astype(np.float64)

    # ------------------------------------------------------------------ Jacobian and its transpose
    def jacobian_blocks(self, frame_poses=None, points=None):
        """Per-connection 3x3 blocks (lin, ang), each (C, 3, 3), of G at the given masters."""
        wp = init_warp()
        self.set_masters(frame_poses, points)
        if self.mode == 2:
            return self._dib_blocks()
        C = self.weights.num_connections
        lin = wp.zeros(C, dtype=self.K.mat33, device=self.device)
        ang = wp.zeros(C, dtype=self.K.mat33, device=self.device)
        wp.launch(self.K.skin_blocks, self.num_vertices, inputs=[*self._common(), self._pose], outputs=[lin, ang], device=self.device)
        return lin.numpy().astype(np.float64), ang.numpy().astype(np.float64)

    @property
    def num_master_dofs(self) -> int:
        return 6 * self.num_frames + 3 * self.num_points

    def jacobian(self, frame_poses=None, points=None):
        """The velocity Jacobian G as a ``scipy.sparse.csr_matrix`` of shape (3V, 6F + 3P)."""
        import scipy.sparse as sp

        lin, ang = self.jacobian_blocks(frame_poses, points)
        w = self.weights
        vert = np.repeat(np.arange(self.num_vertices), np.diff(w.start))
        m = w.master.astype(np.int64)
        col0 = np.where(m >= 0, 6 * m, 6 * self.num_frames + 3 * (-1 - m))
        rows, cols, vals = [], [], []
        ii, jj = np.meshgrid(np.arange(3), np.arange(3), indexing="ij")
        r = 3 * vert[:, None, None] + ii[None]
        rows.append(r)
        cols.append(col0[:, None, None] + jj[None])
        vals.append(lin)
        fr = m >= 0
        rows.append(r[fr])
        cols.append(col0[fr, None, None] + 3 + jj[None])
        vals.append(ang[fr])
        rows = np.concatenate([a.reshape(-1) for a in rows])
        cols = np.concatenate([a.reshape(-1) for a in cols])
        vals = np.concatenate([a.reshape(-1) for a in vals])
        G = sp.coo_matrix((vals, (rows, cols)), shape=(3 * self.num_vertices, self.num_master_dofs)).tocsr()
        G.eliminate_zeros()
        return G

    def launch_scatter(self, forces, frame_wrench, point_force):
        """Accumulate Gᵀ f into ``frame_wrench`` (F vec6: f, τ) and ``point_force`` (P vec3) (capturable).

        On CUDA the frame wrenches are first summed into private copies (fewer atomic collisions on
        the few frame accumulators), then reduced.
        """
        wp = init_warp()
        if self.mode == 2:
            raise InputError("dib blending has no device-side scatter; use Skin.scatter_forces")
        copies = self.scatter_copies
        target = frame_wrench
        if copies > 1:
            if getattr(self, "_private", None) is None:
                self._private = wp.zeros(copies * self.num_frames, dtype=self.K.vec6, device=self.device)
            self._private.zero_()
            target = self._private
        wp.launch(
            self.K.skin_scatter,
            self.num_vertices,
            inputs=[*self._common(), self._pose, forces, copies],
            outputs=[target, point_force],
            device=self.device,
        )
        if copies > 1 and self.num_frames:
            wp.launch(self.K.sum_copies, self.num_frames, inputs=[copies, self._private], outputs=[frame_wrench], device=self.device)

    def scatter_forces(self, forces, frame_poses=None, points=None):
        """Map skin-vertex forces (V, 3) in newtons to the masters: f_m = Gᵀ f (eq. 8).

        Returns ``(frame_wrenches (F, 6) as (force, torque about the frame origin), point_forces (P, 3))``.
        """
        wp = init_warp()
        self.set_masters(frame_poses, points)
        if self.mode == 2:
            f = np.asarray(forces, np.float64).reshape(-1, 3)
            if len(f) != self.num_vertices or not np.isfinite(f).all():
                raise InputError(f"forces must be finite and of shape ({self.num_vertices}, 3)")
            return self._dib_scatter(f)
        f = self._to_device(forces, 3, self.K.vec3, "forces", self.num_vertices)
        fw = wp.zeros(self.num_frames, dtype=self.K.vec6, device=self.device)
        pf = wp.zeros(self.num_points, dtype=self.K.vec3, device=self.device)
        self.launch_scatter(f, fw, pf)
        return fw.numpy().astype(np.float64).reshape(-1, 6), pf.numpy().astype(np.float64).reshape(-1, 3)

    # ------------------------------------------------------------------ DIB through Warp's reverse mode
    def _dib_backward(self, seeds):
        """For each seed (V, 3): per-connection gradient (C, 6) of Σ_v seed_v · x_v w.r.t. the twists."""
        wp = init_warp()
        out = wp.zeros(self.num_vertices, dtype=self.K.vec3, device=self.device, requires_grad=True)
        twist = wp.zeros(self.weights.num_connections, dtype=self.K.vec6, device=self.device, requires_grad=True)
        tape = wp.Tape()
        with tape:
            wp.launch(self.K.skin_positions_dib, self.num_vertices,
                      inputs=[self._p0, self._start, self._conn, self._weight, self._dq_r, self._dt, self._pose, self._x, self._X,
                              twist], outputs=[out], device=self.device)
        grads = []
        for seed in seeds:
            tape.backward(grads={out: wp.array(np.asarray(seed).astype(self.np_dtype), dtype=self.K.vec3, device=self.device)})
            grads.append(twist.grad.numpy().astype(np.float64).reshape(-1, 6))
            tape.zero()
        return grads

    def _dib_blocks(self):
        V = self.num_vertices
        grads = self._dib_backward([np.tile(np.eye(3)[i], (V, 1)) for i in range(3)])
        C = self.weights.num_connections
        lin = np.zeros((C, 3, 3))
        ang = np.zeros((C, 3, 3))
        for i, g in enumerate(grads):
            lin[:, i, :] = g[:, :3]
            ang[:, i, :] = g[:, 3:]
        pt = self.weights.master < 0
        lin[pt] = self.weights.weight[pt, None, None] * np.eye(3)
        ang[pt] = 0.0
        return lin, ang

    def _dib_velocities(self, frame_poses, frame_velocities, points, point_velocities):
        F, P = self.num_frames, self.num_points
        u = np.concatenate([np.zeros(6 * F) if frame_velocities is None else np.asarray(frame_velocities, np.float64).reshape(-1),
                            np.zeros(3 * P) if point_velocities is None else np.asarray(point_velocities, np.float64).reshape(-1)])
        if len(u) != self.num_master_dofs or not np.isfinite(u).all():
            raise InputError(f"frame and point velocities must be finite, {F} × 6 and {P} × 3")
        return (self.jacobian(frame_poses, points) @ u).reshape(-1, 3)

    def _dib_scatter(self, f):
        (g,) = self._dib_backward([f])
        w = self.weights
        vert = np.repeat(np.arange(self.num_vertices), np.diff(w.start))
        wrench = np.zeros((self.num_frames, 6))
        pf = np.zeros((self.num_points, 3))
        fr = w.master >= 0
        np.add.at(wrench, w.master[fr], g[fr])
        np.add.at(pf, -1 - w.master[~fr], w.weight[~fr, None] * f[vert[~fr]])
        return wrench, pf
