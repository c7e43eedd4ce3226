"""Frictionless self-contact of the cavity surface (S4.5), in the axisymmetric model.

The paper's 3D model carries "a self-contact interaction on the inner surface" that "governs
the isochoric snapping transitions on deflation" (S4.5, Fig. S13); without it the traced
cavity surface folds through itself at the inner hinge (``ShellModel.cavity_crossings``).
Here each node of the deformed cavity polyline is kept off every segment that does not touch
it by a penalty on its signed gap g (mm, positive on the cavity side): the contact pressure is

    p_c(g) = k (c0 - g)^2 / (2 c0)      for 0 <= g < c0,
    p_c(g) = k (c0 / 2 - g)             for g < 0,

zero beyond the clearance c0 and C^1 everywhere (the exponential-like "softened" law S4.5's
Abaqus model uses, made piecewise polynomial). The node's share of the surface,
A = 2 pi r (L_left + L_right) / 2 in the reference state, carries it, so the contact energy is
E = sum A w(g) with w' = -p_c. Friction is left out: S4.5 measured its effect on the
thresholds at under 0.5 % (Fig. S13).

Units: mm, kPa; forces in the model's 360-degree convention (the cavity load vector dV/du).
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

# the penalty k = STIFFNESS * G / t_s and clearance c0 = CLEARANCE * t_s: at a contact
# pressure of G a node overlaps by t_s / 200
STIFFNESS = 200.0
CLEARANCE = 0.01
DEPTH = 0.5  # a node deeper than DEPTH * t_s behind a segment is not in contact with it


class SelfContact:
    """Node-to-segment self-contact of one model's cavity boundary (``path_nodes``)."""

    def __init__(self, model, stiffness: float = STIFFNESS, clearance: float = CLEARANCE):
        g = model.g
        self.k = stiffness * model.material.g_kpa / g.ts_mm
        self.c0 = clearance * g.ts_mm
        self.depth = DEPTH * g.ts_mm
        path = np.asarray(model.path_nodes)
        self.X = model.rz[path]  # reference (r, z) of the polyline, mm
        L = np.linalg.norm(np.diff(self.X, axis=0), axis=1)
        trib = 0.5 * (np.r_[0.0, L] + np.r_[L, 0.0])
        self.area = 2 * np.pi * self.X[:, 0] * trib  # mm^2
        m = path.size
        # the free dof of each polyline coordinate (r, z), -1 where fixed; felupe's nodal
        # displacements are (u_z, u_r)
        free = np.full(2 * model.rz.shape[0], -1, dtype=np.int64)
        free[model.dof1] = np.arange(model.dof1.size)
        self.dofs = np.stack([free[2 * path + 1], free[2 * path]], axis=1)  # (m, 2): r, z
        self.path = path
        self.n = model.dof1.size
        k, j = np.meshgrid(np.arange(m), np.arange(m - 1), indexing="ij")
        keep = (j != k) & (j != k - 1)  # segments that do not touch the node
        self.pk, self.pj = k[keep], j[keep]
        self.active = 0  # contact pairs at the last evaluation

    def points(self, u_full: np.ndarray) -> np.ndarray:
        return self.X + u_full[self.path, ::-1]

    def _pairs(self, P):
        """For each node in contact, its closest segment: (node, segment, gap)."""
        a, b, c = P[self.pk], P[self.pj], P[self.pj + 1]
        d, q = c - b, a - b
        L2 = np.einsum("ij,ij->i", d, d)
        t = np.einsum("ij,ij->i", q, d) / L2
        gap = (d[:, 0] * q[:, 1] - d[:, 1] * q[:, 0]) / np.sqrt(L2)
        hit = (t >= 0) & (t <= 1) & (gap < self.c0) & (gap > -self.depth)
        if not hit.any():
            return np.empty(0, np.int64), np.empty(0, np.int64), np.empty(0)
        k, j, g = self.pk[hit], self.pj[hit], gap[hit]
        # one segment per node: the nearest
        order = np.lexsort((np.abs(g), k))
        first = np.r_[True, k[order][1:] != k[order][:-1]]
        sel = order[first]
        return k[sel], j[sel], g[sel]

    def _law(self, g):
        """(w, p_c, -dp_c/dg) at gaps g."""
        k, c0 = self.k, self.c0
        open_ = g >= 0
        w = np.where(open_, k * (c0 - g) ** 3 / (6 * c0),
                     k * c0 ** 2 / 6 + k * (c0 / 2) * (-g) + 0.5 * k * g * g)
        p = np.where(open_, k * (c0 - g) ** 2 / (2 * c0), k * (c0 / 2 - g))
        dp = np.where(open_, k * (c0 - g) / c0, k)
        return w, p, dp

    @staticmethod
    def _gap_grad(a, b, c):
        """Gradient of the signed gap of node a to segment (b, c) over (a, b, c): (n, 6)."""
        d, q = c - b, a - b
        L = np.sqrt(np.einsum("ij,ij->i", d, d))
        g = (d[:, 0] * q[:, 1] - d[:, 1] * q[:, 0]) / L
        dq = np.stack([-d[:, 1], d[:, 0]], axis=1) / L[:, None]
        dd = np.stack([q[:, 1], -q[:, 0]], axis=1) / L[:, None] - (g / L ** 2)[:, None] * d
        return np.concatenate([dq, -dq - dd, dd], axis=1)

    def evaluate(self, u_full: np.ndarray, want_k: bool):
        """(energy mJ, force on the free dofs (n,), stiffness CSR (n, n) or None)."""
        P = self.points(u_full)
        k, j, g = self._pairs(P)
        self.active = k.size
        f = np.zeros(self.n)
        if k.size == 0:
            return 0.0, f, (sp.csr_matrix((self.n, self.n)) if want_k else None)
        A = self.area[k]
        w, p, dp = self._law(g)
        a, b, c = P[k], P[j], P[j + 1]
        grad = self._gap_grad(a, b, c)  # (n, 6)
        idx = np.concatenate([self.dofs[k], self.dofs[j], self.dofs[j + 1]], axis=1)
        fe = -(A * p)[:, None] * grad
        ok = idx >= 0
        np.add.at(f, idx[ok], fe[ok])
        if not want_k:
            return float(np.sum(A * w)), f, None
        # d^2 g by central differences of the exact gradient (6 coordinates, h = 1e-7 t_s)
        h = 1e-7 * max(self.c0 / CLEARANCE, 1e-9)
        X = np.concatenate([a, b, c], axis=1)
        H = np.empty((k.size, 6, 6))
        for i in range(6):
            Xp, Xm = X.copy(), X.copy()
            Xp[:, i] += h
            Xm[:, i] -= h
            H[:, i, :] = (self._gap_grad(Xp[:, :2], Xp[:, 2:4], Xp[:, 4:])
                          - self._gap_grad(Xm[:, :2], Xm[:, 2:4], Xm[:, 4:])) / (2 * h)
        H = 0.5 * (H + H.transpose(0, 2, 1))
        ke = A[:, None, None] * (dp[:, None, None] * grad[:, :, None] * grad[:, None, :]
                                 - p[:, None, None] * H)
        rows = np.repeat(idx[:, :, None], 6, axis=2)
        cols = np.repeat(idx[:, None, :], 6, axis=1)
        ok = (rows >= 0) & (cols >= 0)
        K = sp.csr_matrix((ke[ok], (rows[ok], cols[ok])), shape=(self.n, self.n))
        return float(np.sum(A * w)), f, K
