"""Attachments eliminated from the step: u = P ũ + ū.

Mixed into :class:`~warpskin.dynamics.solver.ImplicitEulerSolver`. Free (reduced) dofs are the unattached
nodes and dynamic bodies; P (ndof × nred) holds each attachment's G (identity, [I −[r]×] for a node on a
dynamic body, the element weights N for an embedded node), ū the prescribed velocities of kinematic
bodies and the nodes attached to them.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from .rigid import quat_exp, quat_mul, quat_to_matrix, skew


class AttachmentMixin:
    def _build_reduction_static(self):
        """Free (reduced) dofs: unattached nodes and dynamic bodies."""
        m = self.model
        att = m.attachments
        free_node = np.ones(m.node_count, dtype=bool)
        free_node[list(att.keys())] = False
        self._free_nodes = np.flatnonzero(free_node)
        cols = np.full(self.ndof, -1, dtype=np.int64)
        k = 0
        for nd in self._free_nodes:
            cols[3 * nd: 3 * nd + 3] = np.arange(k, k + 3)
            k += 3
        for b in np.flatnonzero(self.dyn):
            cols[self._body_dofs(b)] = np.arange(k, k + 6)
            k += 6
        self._red_col = cols
        self.nred = k
        self._body_attached = [nd for nd, a in att.items() if a[0] == "body"]
        self._embedded = [nd for nd, a in att.items() if a[0] == "element"]
        self._P_static = not any(self.dyn[att[nd][1]] for nd in self._body_attached)
        self._S = None

    # ---------------- kinematics
    def _poses_from(self, s_in, u, h, kin):
        """Tentative body poses and node positions for full velocity u (ndof,)."""
        m = self.model
        nb = m.body_count
        bp = s_in.body_q[:, :3].copy()
        bq = s_in.body_q[:, 3:].copy()
        for b in range(nb):
            if self.dyn[b]:
                d = self._body_dofs(b)
                bp[b] = s_in.body_q[b, :3] + h * u[d[:3]]
                bq[b] = quat_mul(quat_exp(h * u[d[3:]]), s_in.body_q[b, 3:])
            elif b in kin:
                bp[b], bq[b] = kin[b][2], kin[b][3]
        x = s_in.node_q + h * u[: self.n3].reshape(-1, 3)
        self._place_attached(x, bp, bq, s_in.node_q)
        return x, bp, bq

    def _place_attached(self, x, bp, bq, x_old):
        m = self.model
        for nd, a in m.attachments.items():
            if a[0] == "world":
                x[nd] = x_old[nd]
            elif a[0] == "body":
                x[nd] = bp[a[1]] + quat_to_matrix(bq[a[1]]) @ a[2]
        for nd in self._embedded:
            a = m.attachments[nd]
            x[nd] = a[3] @ x[a[2]]

    def _build_P(self, x, bp):
        """Sparse P (ndof × nred) for the current configuration (built once when it cannot change: no node
        attached to a dynamic body). Callers must not modify it."""
        if self._P_static and getattr(self, "_P_const", None) is not None:
            return self._P_const
        m = self.model
        rows, cols, vals = [], [], []
        free = self._red_col >= 0
        idx = np.flatnonzero(free)
        rows.append(idx)
        cols.append(self._red_col[idx])
        vals.append(np.ones(len(idx)))
        for nd in self._body_attached:
            b = m.attachments[nd][1]
            if not self.dyn[b]:
                continue
            r = x[nd] - bp[b]
            G = np.hstack([np.eye(3), -skew(r)])
            bc = self._red_col[self._body_dofs(b)]
            rows.append(np.repeat(3 * nd + np.arange(3), 6))
            cols.append(np.tile(bc, 3))
            vals.append(G.ravel())
        P = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                          shape=(self.ndof, self.nred))
        P = self._embed_map() @ P if self._embedded else P
        if self._P_static:
            self._P_const = P
        return P

    def _embed_map(self):
        """T (ndof × ndof): identity, with embedded node rows replaced by their masters' weights N."""
        if getattr(self, "_T", None) is None:
            m = self.model
            keep = np.ones(self.ndof, bool)
            rows, cols, vals = [], [], []
            for nd in self._embedded:
                _, _, masters, N = m.attachments[nd]
                keep[3 * nd: 3 * nd + 3] = False
                for mn, w in zip(masters, N):
                    rows.append(3 * nd + np.arange(3))
                    cols.append(3 * mn + np.arange(3))
                    vals.append(np.full(3, w))
            d = np.flatnonzero(keep)
            rows.append(d)
            cols.append(d)
            vals.append(np.ones(len(d)))
            self._T = sp.csr_matrix((np.concatenate(vals), (np.concatenate(rows), np.concatenate(cols))),
                                    shape=(self.ndof, self.ndof))
        return self._T

    def _ubar(self, x, bp, kin):
        """Prescribed velocities: kinematic bodies and the nodes attached to them (or embedded in them)."""
        m = self.model
        ub = np.zeros(self.ndof)
        for b, (v, w, _, _) in kin.items():
            d = self._body_dofs(b)
            ub[d[:3]], ub[d[3:]] = v, w
        for nd in self._body_attached:
            b = m.attachments[nd][1]
            if b in kin:
                v, w = kin[b][0], kin[b][1]
                ub[3 * nd: 3 * nd + 3] = v + np.cross(w, x[nd] - bp[b])
        return self._embed_map() @ ub if self._embedded else ub
