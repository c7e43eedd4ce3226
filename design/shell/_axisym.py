"""Compiled evaluation of the shell model's residual and tangent (neo-Hooke, mean dilatation).

felupe defines the model (:class:`snapbench.design.shell.model.ShellModel` builds its region, field
and quadrature); this module evaluates exactly the same equations in one compiled pass over
the cells, because felupe's general einsum pipeline spends ~20 ms per Newton iteration on a
few hundred cells, most of it call overhead. ``tests/test_shell.py`` checks that both agree.

The discrete potential is that of felupe's ``SolidBodyNearlyIncompressible`` evaluated at its
own state (a three-field u-p-J formulation with cell-wise constant p and J, condensed):

    Pi(u) = sum_cells [ int psi_iso(F) dV + K/2 (v_e - V_e)^2 / V_e ]  -  p_cav * V_cav(u)

with psi_iso = G/2 (J^(-2/3) tr C - 3), dV = 2 pi R dA, v_e the deformed cell volume and
V_cav the cavity volume (the follower pressure's potential in axisymmetry). Coordinates follow
felupe's axisymmetric convention: component 0 axial (z), component 1 radial (r).
"""

from __future__ import annotations

import math

import numpy as np
from numba import get_num_threads, njit, prange

# Gauss-Legendre on [-1, 1], 3 points: exact for the cavity-volume integrand (degree 5)
_XI = np.array([-math.sqrt(0.6), 0.0, math.sqrt(0.6)])
_WXI = np.array([5 / 9, 8 / 9, 5 / 9])
# a quadratic edge's shape functions (nodes at -1, 0, 1) and their derivatives at those points
_EDGE_N = np.array([[x * (x - 1.0) / 2.0, 1.0 - x * x, x * (x + 1.0) / 2.0] for x in _XI])
_EDGE_DN = np.array([[x - 0.5, -2.0 * x, x + 0.5] for x in _XI])


# inlined: as a call per quadrature point it cost cells() 8 %
@njit(cache=True, inline="always")
def gradient(u, conn, dhdX, h, R, e, q, f):
    """Deformation gradient of cell e at quadrature point q into f: (F_zZ, F_zR, F_rZ, F_rR,
    F_phiphi) in felupe's order (component 0 axial, 1 radial); arguments as for cells()."""
    a = 1.0
    b = 0.0
    c = 0.0
    d = 1.0
    ur = 0.0
    for n in range(9):
        k = conn[e, n]
        g0 = dhdX[e, q, n, 0]
        g1 = dhdX[e, q, n, 1]
        a += u[k, 0] * g0
        b += u[k, 0] * g1
        c += u[k, 1] * g0
        d += u[k, 1] * g1
        ur += u[k, 1] * h[q, n]
    f[0] = a
    f[1] = b
    f[2] = c
    f[3] = d
    f[4] = 1.0 + ur / R[e, q]


@njit(cache=True, inline="always")
def material_hessian(f, Jf, I1, g, g1, g2, mu, p, C):
    """C = d2/df2 of G/2 (J^-2/3 I1 - 3) + p J at fixed p on the five components of f, with
    Jf = dJ/df, g = J^-2/3 and g1, g2 its first two derivatives in J. Returns the factor
    G/2 g1 I1 + p that multiplies d2J/dF2 (the out-of-plane components need it too)."""
    a, b, c, d, ee = f[0], f[1], f[2], f[3], f[4]
    for i in range(5):
        for j in range(5):
            C[i, j] = 0.5 * mu * (g2 * I1 * Jf[i] * Jf[j]
                                  + 2.0 * g1 * (f[i] * Jf[j] + Jf[i] * f[j]))
        C[i, i] += mu * g
    cq = 0.5 * mu * g1 * I1 + p  # times d2J/df2
    C[0, 3] += cq * ee
    C[3, 0] += cq * ee
    C[0, 4] += cq * d
    C[4, 0] += cq * d
    C[1, 2] -= cq * ee
    C[2, 1] -= cq * ee
    C[1, 4] -= cq * c
    C[4, 1] -= cq * c
    C[2, 4] -= cq * b
    C[4, 2] -= cq * b
    C[3, 4] += cq * a
    C[4, 3] += cq * a
    return cq


@njit(cache=True, parallel=True)
def cells(u, conn, dhdX, h, R, dA, V, mu, bulk, want_k, fe, ke, nblock=1):
    """Cell forces fe (ncell, 18) and, if want_k, stiffnesses ke (ncell, 18, 18), in place.

    u: nodal displacements (nnode, 2); conn: (ncell, 9); dhdX: (ncell, nqp, 9, 2) shape
    gradients in the undeformed configuration; h: (nqp, 9) shape values; R: (ncell, nqp)
    undeformed radius; dA: (ncell, nqp) = 2 pi R x plane area weight; V: (ncell,) undeformed
    cell volumes; mu (= G) and bulk in kPa. Returns the internal energy (mJ); NaN if a cell
    is turned inside out (J <= 0 at a quadrature point).

    The cells are split into ``nblock`` blocks run in parallel (one per numba thread:
    ``numba.set_num_threads``; a study worker sets 1, since the pool already fills the cores).
    """
    ncell = R.shape[0]
    nblock = max(1, min(nblock, ncell))
    parts = np.empty(nblock)
    for t in prange(nblock):
        parts[t] = _cell_block(u, conn, dhdX, h, R, dA, V, mu, bulk, want_k, fe, ke,
                               t * ncell // nblock, (t + 1) * ncell // nblock)
    return parts.sum()


@njit(cache=True, fastmath={"reassoc", "contract", "arcp"})
def _cell_block(u, conn, dhdX, h, R, dA, V, mu, bulk, want_k, fe, ke, first, stop):
    """:func:`cells` for the cells first..stop-1: their energy, NaN if one is inverted."""
    nqp = R.shape[1]
    f = np.empty(5)
    Jf = np.empty(5)
    P = np.empty(5)
    C = np.empty((5, 5))
    b0 = np.empty(9)
    b1 = np.empty(9)
    b2 = np.empty(9)
    D = np.empty((5, 18))
    kl = np.empty((18, 18))
    hv = np.empty(18)
    fq = np.empty((nqp, 5))
    energy = 0.0
    for e in range(first, stop):
        # pass 1: deformation gradient (F00, F01, F10, F11, F22) and the cell's volume
        v = 0.0
        for q in range(nqp):
            gradient(u, conn, dhdX, h, R, e, q, fq[q])
            a, b, c, d = fq[q, 0], fq[q, 1], fq[q, 2], fq[q, 3]
            J = (a * d - b * c) * fq[q, 4]
            if not J > 0.0:
                return np.nan
            v += J * dA[e, q]
        p = bulk * (v / V[e] - 1.0)
        energy += 0.5 * bulk * (v - V[e]) ** 2 / V[e]
        for i in range(18):
            fe[e, i] = 0.0
            hv[i] = 0.0
        if want_k:
            for i in range(18):
                for j in range(18):
                    kl[i, j] = 0.0
        # pass 2: forces, the cell's dJ vector and the stiffness
        for q in range(nqp):
            for i in range(5):
                f[i] = fq[q, i]
            a, b, c, d, ee = f[0], f[1], f[2], f[3], f[4]
            det2 = a * d - b * c
            J = det2 * ee
            Jf[0] = ee * d
            Jf[1] = -ee * c
            Jf[2] = -ee * b
            Jf[3] = ee * a
            Jf[4] = det2
            I1 = a * a + b * b + c * c + d * d + ee * ee
            g = J ** (-2.0 / 3.0)
            g1 = -2.0 / 3.0 * g / J
            g2 = 10.0 / 9.0 * g / (J * J)
            w = dA[e, q]
            energy += 0.5 * mu * (g * I1 - 3.0) * w
            for i in range(5):
                P[i] = 0.5 * mu * (g1 * I1 * Jf[i] + 2.0 * g * f[i]) + p * Jf[i]
            # B maps the cell dofs (node n, component k -> 2 n + k) to the five components;
            # it is sparse (an axial dof feeds f0, f1; a radial one f2, f3, f4), so it is
            # kept as its three nonzero rows of node values
            for n in range(9):
                b0[n] = dhdX[e, q, n, 0]
                b1[n] = dhdX[e, q, n, 1]
                b2[n] = h[q, n] / R[e, q]
            for n in range(9):
                fe[e, 2 * n] += (P[0] * b0[n] + P[1] * b1[n]) * w
                fe[e, 2 * n + 1] += (P[2] * b0[n] + P[3] * b1[n] + P[4] * b2[n]) * w
                hv[2 * n] += (Jf[0] * b0[n] + Jf[1] * b1[n]) * w
                hv[2 * n + 1] += (Jf[2] * b0[n] + Jf[3] * b1[n] + Jf[4] * b2[n]) * w
            if want_k:
                material_hessian(f, Jf, I1, g, g1, g2, mu, p, C)
                # D = C B w, column by column
                for n in range(9):
                    for i in range(5):
                        D[i, 2 * n] = (C[i, 0] * b0[n] + C[i, 1] * b1[n]) * w
                        D[i, 2 * n + 1] = (C[i, 2] * b0[n] + C[i, 3] * b1[n]
                                           + C[i, 4] * b2[n]) * w
                # ke += B^T D
                for m in range(9):
                    x0, x1, x2 = b0[m], b1[m], b2[m]
                    for j in range(18):
                        kl[2 * m, j] += x0 * D[0, j] + x1 * D[1, j]
                        kl[2 * m + 1, j] += x0 * D[2, j] + x1 * D[3, j] + x2 * D[4, j]
        if want_k:
            kv = bulk / V[e]
            for i in range(18):
                for j in range(18):
                    ke[e, i, j] = kl[i, j] + kv * hv[i] * hv[j]
    return energy


@njit(cache=True)
def max_log_strain(u, conn, dhdX, h, R):
    """The largest principal logarithmic strain ln(lambda_max) over every quadrature point
    (the in-plane stretches and the hoop stretch) at nodal displacements u (nnode, 2), and the
    cell where it is."""
    ncell, nqp = R.shape
    best = 0.0
    where = 0
    f = np.empty(5)
    for e in range(ncell):
        for q in range(nqp):
            gradient(u, conn, dhdX, h, R, e, q, f)
            a, b, c, d = f[0], f[1], f[2], f[3]
            tr = a * a + b * b + c * c + d * d
            det = a * d - b * c
            lam2 = 0.5 * (tr + math.sqrt(max(tr * tr - 4.0 * det * det, 0.0)))
            here = max(0.5 * math.log(lam2), math.log(max(f[4], 1e-300)))
            if here > best:
                best = here
                where = e
    return best, where


@njit(cache=True)
def cavity(x, path, want_h, grad, hess):
    """Cavity volume V = int pi r^2 dz along the deformed inner boundary (quadratic edges,
    3-point Gauss: exact), its gradient (len(path), 2) and, if want_h, its Hessian
    (nedge, 6, 6) per edge, in place. x: deformed nodal coordinates (nnode, 2) as (z, r);
    path: boundary nodes in order, edges (path[2k], path[2k+1], path[2k+2])."""
    npath = path.size
    for i in range(npath):
        grad[i, 0] = 0.0
        grad[i, 1] = 0.0
    vol = 0.0
    for k in range(npath // 2):
        i0 = 2 * k
        z0, z1, z2 = x[path[i0], 0], x[path[i0 + 1], 0], x[path[i0 + 2], 0]
        r0, r1, r2 = x[path[i0], 1], x[path[i0 + 1], 1], x[path[i0 + 2], 1]
        if want_h:
            for i in range(6):
                for j in range(6):
                    hess[k, i, j] = 0.0
        for q in range(3):
            w = _WXI[q] * math.pi
            N = _EDGE_N[q]
            dN = _EDGE_DN[q]
            r = N[0] * r0 + N[1] * r1 + N[2] * r2
            dz = dN[0] * z0 + dN[1] * z1 + dN[2] * z2
            vol += w * r * r * dz
            for a in range(3):
                grad[i0 + a, 0] += w * r * r * dN[a]
                grad[i0 + a, 1] += w * 2.0 * r * N[a] * dz
            if want_h:
                # local dofs 2 a (z) and 2 a + 1 (r)
                for a in range(3):
                    for b in range(3):
                        hess[k, 2 * a + 1, 2 * b + 1] += w * 2.0 * N[a] * N[b] * dz
                        hess[k, 2 * a + 1, 2 * b] += w * 2.0 * r * N[a] * dN[b]
                        hess[k, 2 * a, 2 * b + 1] += w * 2.0 * r * dN[a] * N[b]
    return vol


@njit(cache=True)
def scatter(values, index, out):
    """out[index[i]] += values[i] for index[i] >= 0 (out zeroed first)."""
    for i in range(out.size):
        out[i] = 0.0
    for i in range(values.size):
        k = index[i]
        if k >= 0:
            out[k] += values[i]


def _pattern(cell_dofs, edge_dofs, n):
    """CSR sparsity of the matrix that cell blocks (rows of ``cell_dofs``, -1 = not in it) and
    cavity-edge blocks (``edge_dofs``) assemble into (n x n): (index of every block entry in
    the CSR data, -1 where dropped; column indices; row pointers)."""
    k, j = cell_dofs.shape[1], edge_dofs.shape[1]
    rows = np.r_[np.repeat(cell_dofs, k, axis=1).ravel(), np.repeat(edge_dofs, j, axis=1).ravel()]
    cols = np.r_[np.tile(cell_dofs, (1, k)).ravel(), np.tile(edge_dofs, (1, j)).ravel()]
    keep = (rows >= 0) & (cols >= 0)
    uniq, inv = np.unique((rows * n + cols)[keep], return_inverse=True)
    index = np.full(rows.size, -1, dtype=np.int64)
    index[keep] = inv
    indptr = np.r_[0, np.cumsum(np.bincount(uniq // n, minlength=n))]
    return index, (uniq % n).astype(np.int32), indptr.astype(np.int32)


class Compiled:
    """The residual, tangent and cavity volume of a :class:`ShellModel` (neo-Hooke only),
    evaluated by the kernels above; the sparsity pattern and scatter maps are built once."""

    def __init__(self, model):
        import scipy.sparse as sp

        u = model.u
        region = u.region
        self.conn = np.ascontiguousarray(model.fmesh.cells, dtype=np.int64)
        self.points = np.ascontiguousarray(model.fmesh.points, dtype=float)
        self.dhdX = np.ascontiguousarray(region.dhdX.transpose(3, 2, 0, 1))
        self.h = np.ascontiguousarray(region.h[:, :, 0].T)
        self.R = np.ascontiguousarray(u.radius.T)
        self.dA = np.ascontiguousarray((2 * np.pi * u.radius * region.dV).T)
        self.V = self.dA.sum(axis=1)
        self.mu = float(model.material.g_kpa)
        self.bulk = float(model.material.bulk_ratio * model.material.g_kpa)
        self.path = np.ascontiguousarray(model.path_nodes, dtype=np.int64)
        nnode, ncell = self.points.shape[0], self.conn.shape[0]
        ndof = 2 * nnode
        free = np.full(ndof, -1, dtype=np.int64)
        free[model.dof1] = np.arange(model.dof1.size)
        self.n = n = model.dof1.size
        edof = (2 * self.conn[:, :, None] + np.arange(2)).reshape(ncell, 18)
        self.fe_index = free[edof].ravel()
        self.g_index = free[(2 * self.path[:, None] + np.arange(2))].ravel()
        nedge = self.path.size // 2
        epath = np.stack([self.path[0:-2:2], self.path[1:-1:2], self.path[2::2]], axis=1)
        pdof = (2 * epath[:, :, None] + np.arange(2)).reshape(nedge, 6)
        self.k_index, *self._pattern = _pattern(free[edof], free[pdof], n)
        self.vals = np.empty(self.k_index.size)
        self.ke = self.vals[:ncell * 324].reshape(ncell, 18, 18)
        self.hess = self.vals[ncell * 324:].reshape(nedge, 6, 6)
        self.fe = np.empty((ncell, 18))
        self.grad = np.empty((self.path.size, 2))
        self.data = np.empty(self._pattern[0].size)
        self._sp = sp
        self.energy = 0.0
        # static condensation of the cells' centre nodes: the reduced system has the other
        # free dofs ("b"), numbered in order
        self.cen_free = free[2 * self.conn[:, 8:9] + np.arange(2)]  # (ncell, 2)
        if (self.cen_free < 0).any():
            raise ValueError("a cell's centre node is constrained: cannot condense it")
        is_c = np.zeros(n, bool)
        is_c[self.cen_free.ravel()] = True
        self.b_free = np.flatnonzero(~is_c)
        self.nb = nb = self.b_free.size
        b_of = np.full(n, -1, dtype=np.int64)
        b_of[self.b_free] = np.arange(nb)
        b_of_full = np.where(free >= 0, b_of[np.maximum(free, 0)], -1)
        self.b_local = np.ascontiguousarray(b_of_full[edof[:, :16]])
        self.kr_index, *self._pattern_r = _pattern(self.b_local, b_of_full[pdof], nb)
        self.vals_r = np.empty(self.kr_index.size)
        self.ke_r = self.vals_r[:ncell * 256].reshape(ncell, 16, 16)
        self.hess_r = self.vals_r[ncell * 256:].reshape(nedge, 6, 6)
        self.fe_r = np.empty((ncell, 16))
        self.fe_r_index = self.b_local.ravel()
        self.kcc_inv = np.empty((ncell, 2, 2))
        self.kcb = np.empty((ncell, 2, 16))
        self.fc = np.empty((ncell, 2))
        indices, indptr = self._pattern_r
        # where each row's diagonal sits in the CSR data (the snaps add their inertia there)
        rows = np.repeat(np.arange(nb), np.diff(indptr))
        keys = rows * nb + indices
        self.diag_r = np.searchsorted(keys, np.arange(nb) * (nb + 1))
        # the reduced stiffness is symmetric: its CSR entries with column <= row, read as CSC,
        # are its upper triangle, which is all the LDL^T factorisation takes
        self.tri_r = np.flatnonzero(indices <= rows)
        self._pattern_tri = (indices[self.tri_r].copy(),
                             np.r_[0, np.cumsum(np.bincount(rows[self.tri_r], minlength=nb))]
                             .astype(np.int32))
        self._ldl = None  # qdldl solver: ordering and elimination tree, kept for the pattern
        self.ldl_generation = 0

    def evaluate(self, u_full: np.ndarray, want_k: bool) -> float:
        """Cell forces (and stiffnesses) at nodal displacements u_full (nnode, 2)."""
        self.energy = cells(u_full, self.conn, self.dhdX, self.h, self.R, self.dA, self.V,
                            self.mu, self.bulk, want_k, self.fe, self.ke, get_num_threads())
        return self.energy

    def max_strain(self, u_full: np.ndarray) -> tuple[float, np.ndarray]:
        """Largest principal logarithmic strain at u_full (S4.4 quotes 0.37 for Fig. 2A), and
        where: the reference (z, r) of its cell's centre, mm."""
        best, e = max_log_strain(u_full, self.conn, self.dhdX, self.h, self.R)
        return float(best), self.points[self.conn[e]].mean(axis=0)

    def internal_force(self) -> np.ndarray:
        out = np.empty(self.n)
        scatter(self.fe.ravel(), self.fe_index, out)
        return out

    def cavity(self, u_full: np.ndarray, want_h: bool) -> float:
        """Cavity volume (mm^3); its gradient and (if want_h) Hessian are kept."""
        return cavity(self.points + u_full, self.path, want_h, self.grad, self.hess)

    def load_vector(self) -> np.ndarray:
        """dV/du on the free dofs at the state of the last :meth:`cavity` call."""
        out = np.empty(self.n)
        scatter(self.grad.ravel(), self.g_index, out)
        return out

    def stiffness(self, p: float):
        """CSR matrix d(f_int - p dV/du)/du from the last evaluate(want_k) and cavity(want_h)."""
        self.hess *= -p
        scatter(self.vals, self.k_index, self.data)
        indices, indptr = self._pattern
        return self._sp.csr_matrix((self.data.copy(), indices, indptr), shape=(self.n, self.n))


@njit(cache=True)
def parity(perm):
    """+1 for an even permutation, -1 for an odd one."""
    seen = np.zeros(perm.size, np.bool_)
    odd = False
    for i in range(perm.size):
        if not seen[i]:
            j = i
            length = 0
            while not seen[j]:
                seen[j] = True
                j = perm[j]
                length += 1
            if length % 2 == 0:
                odd = not odd
    return -1 if odd else 1


@njit(cache=True)
def condense(ke, fe, shift_c, force_c, ke_r, fe_r, kcc_inv, kcb, fc):
    """Static condensation of each cell's centre node (local dofs 16, 17: a bubble that no
    other cell shares) in place: ke_r = K_bb - K_bc K_cc^-1 K_cb, fe_r = f_b - K_bc K_cc^-1 f_c,
    with ``shift_c`` added to K_cc's diagonal and ``force_c`` to f_c (inertia in the snaps).
    Keeps K_cc^-1, K_cb and f_c for the recovery. Returns the sign of prod det K_cc."""
    ncell = ke.shape[0]
    sign = 1
    for e in range(ncell):
        a = ke[e, 16, 16] + shift_c[e, 0]
        b = ke[e, 16, 17]
        c = ke[e, 17, 16]
        d = ke[e, 17, 17] + shift_c[e, 1]
        det = a * d - b * c
        if det < 0:
            sign = -sign
        kcc_inv[e, 0, 0] = d / det
        kcc_inv[e, 0, 1] = -b / det
        kcc_inv[e, 1, 0] = -c / det
        kcc_inv[e, 1, 1] = a / det
        fc[e, 0] = fe[e, 16] + force_c[e, 0]
        fc[e, 1] = fe[e, 17] + force_c[e, 1]
        for j in range(16):
            kcb[e, 0, j] = ke[e, 16, j]
            kcb[e, 1, j] = ke[e, 17, j]
        # X = K_cc^-1 K_cb (2 x 16), y = K_cc^-1 f_c
        y0 = kcc_inv[e, 0, 0] * fc[e, 0] + kcc_inv[e, 0, 1] * fc[e, 1]
        y1 = kcc_inv[e, 1, 0] * fc[e, 0] + kcc_inv[e, 1, 1] * fc[e, 1]
        for i in range(16):
            fe_r[e, i] = fe[e, i] - ke[e, i, 16] * y0 - ke[e, i, 17] * y1
        for j in range(16):
            x0 = kcc_inv[e, 0, 0] * kcb[e, 0, j] + kcc_inv[e, 0, 1] * kcb[e, 1, j]
            x1 = kcc_inv[e, 1, 0] * kcb[e, 0, j] + kcc_inv[e, 1, 1] * kcb[e, 1, j]
            for i in range(16):
                ke_r[e, i, j] = ke[e, i, j] - ke[e, i, 16] * x0 - ke[e, i, 17] * x1
    return sign


@njit(cache=True)
def recover(du_b, b_local, kcc_inv, kcb, fc, with_residual):
    """Centre-node corrections (ncell, 2) from the reduced ones: du_c = -K_cc^-1 (f_c + K_cb
    du_b) (f_c left out for a right-hand side without residual)."""
    ncell = kcb.shape[0]
    out = np.empty((ncell, 2))
    for e in range(ncell):
        r0 = fc[e, 0] if with_residual else 0.0
        r1 = fc[e, 1] if with_residual else 0.0
        for j in range(16):
            k = b_local[e, j]
            if k >= 0:
                r0 += kcb[e, 0, j] * du_b[k]
                r1 += kcb[e, 1, j] * du_b[k]
        out[e, 0] = -(kcc_inv[e, 0, 0] * r0 + kcc_inv[e, 0, 1] * r1)
        out[e, 1] = -(kcc_inv[e, 1, 0] * r0 + kcc_inv[e, 1, 1] * r1)
    return out


@njit(cache=True)
def csr_matvec(data, indices, indptr, x):
    """y = A x for A in CSR arrays."""
    n = indptr.size - 1
    y = np.empty(n)
    for i in range(n):
        s = 0.0
        for k in range(indptr[i], indptr[i + 1]):
            s += data[k] * x[indices[k]]
        y[i] = s
    return y


@njit(cache=True)
def reduce_row(cu, b_free, cen_free, b_local, kcc_inv, kcb, fc, with_residual):
    """(c_b', shift): c.du = c_b.du_b + c_c.du_c with du_c = -K_cc^-1 (f_c + K_cb du_b), so
    c_b' = c_b - K_bc K_cc^-T c_c and the right-hand side gains c_c K_cc^-1 f_c."""
    out = np.empty(b_free.size)
    for i in range(b_free.size):
        out[i] = cu[b_free[i]]
    shift = 0.0
    for e in range(cen_free.shape[0]):
        c0 = cu[cen_free[e, 0]]
        c1 = cu[cen_free[e, 1]]
        if c0 == 0.0 and c1 == 0.0:
            continue
        # y = K_cc^-T c_c
        y0 = kcc_inv[e, 0, 0] * c0 + kcc_inv[e, 1, 0] * c1
        y1 = kcc_inv[e, 0, 1] * c0 + kcc_inv[e, 1, 1] * c1
        if with_residual:
            shift += y0 * fc[e, 0] + y1 * fc[e, 1]
        for j in range(16):
            k = b_local[e, j]
            if k >= 0:
                out[k] -= kcb[e, 0, j] * y0 + kcb[e, 1, j] * y1
    return out, shift


class Condensed:
    """The linearisation of R(u, p) (+ an extra force and diagonal stiffness: the inertia of a
    snap) at one state, with the cells' centre nodes condensed out. :meth:`full` expands a
    correction of the reduced dofs to all free dofs."""

    def __init__(self, c: Compiled, u_full, p, shift=None, force=None, ldl=True):
        self.ldl = ldl  # factorise by LDL^T (else the caller's LU)
        ncell = c.conn.shape[0]
        c.evaluate(u_full, True)
        c.cavity(u_full, True)
        g = c.load_vector()
        zeros = np.zeros((ncell, 2))
        shift_c = zeros if shift is None else shift[c.cen_free]
        force_c = zeros if force is None else force[c.cen_free]
        self.sign_c = condense(c.ke, c.fe, shift_c, force_c, c.ke_r, c.fe_r, c.kcc_inv, c.kcb,
                               c.fc)
        c.hess_r[:] = c.hess
        c.hess_r *= -p
        data = np.empty(len(c._pattern_r[0]))
        scatter(c.vals_r, c.kr_index, data)
        b = c.b_free
        if shift is not None:
            data[c.diag_r] += shift[b]
        self._data = data
        self._K = None
        r = np.empty(c.nb)
        scatter(c.fe_r.ravel(), c.fe_r_index, r)
        self.r = r - p * g[b] + (0.0 if force is None else force[b])
        self.g = g[b]
        self.c = c
        self.kcc_inv, self.kcb, self.fc = c.kcc_inv.copy(), c.kcb.copy(), c.fc.copy()

    @property
    def K(self):
        """The reduced stiffness (CSR; built when first asked)."""
        if self._K is None:
            c = self.c
            self._K = c._sp.csr_matrix((self._data, *c._pattern_r), shape=(c.nb, c.nb))
        return self._K

    def matvec(self, x: np.ndarray) -> np.ndarray:
        """K x without building K."""
        indices, indptr = self.c._pattern_r
        return csr_matvec(self._data, indices, indptr, x)

    def factor(self):
        """LDL^T factorisation of the reduced stiffness (see :class:`SymmetricFactor`)."""
        return SymmetricFactor(self.c, self._data)

    def row(self, cu, r, with_residual=True):
        """A constraint row c.du = r of the full system on the reduced dofs: the centre part
        is carried over through du_c = -K_cc^-1 (f_c + K_cb du_b)."""
        c = self.c
        out, shift = reduce_row(cu, c.b_free, c.cen_free, c.b_local, self.kcc_inv, self.kcb,
                                self.fc, with_residual)
        return out, r + shift

    def full(self, du_b, with_residual=True):
        c = self.c
        du = np.empty(c.n)
        du[c.b_free] = du_b
        du[c.cen_free.ravel()] = recover(du_b, c.b_local, self.kcc_inv, self.kcb, self.fc,
                                         with_residual).ravel()
        return du


class SymmetricFactor:
    """K = L D L^T of the reduced stiffness by qdldl, without pivoting. The fill-reducing
    ordering and elimination tree depend on the sparsity pattern alone, so they are computed
    once per model and each factorisation is numeric only: 3x faster than SuperLU's LU
    here (benchmarks/bench_shell.py). The sign of det K is that of prod D.

    The model keeps one qdldl solver, so a factorisation is valid until the next one of the
    same model: :meth:`solve` refuses a stale one rather than solving with the wrong matrix.
    Without pivoting a factorisation of an indefinite K can be inaccurate or fail; callers
    check their solves (``shell._factor_solve``) and fall back to SuperLU.
    """

    def __init__(self, c: Compiled, data: np.ndarray):
        import qdldl

        if c._ldl is None:
            c._upper = c._sp.csc_matrix((data[c.tri_r], *c._pattern_tri), shape=(c.nb, c.nb))
            c._ldl = qdldl.Solver(c._upper, upper=True)
        else:
            # qdldl copies the values in, so one matrix object serves every factorisation
            np.take(data, c.tri_r, out=c._upper.data)
            c._ldl.update(c._upper, upper=True)
        c.ldl_generation += 1
        self.c, self.generation = c, c.ldl_generation
        self._sign = None

    @property
    def sign(self) -> int:
        """Sign of det K (read off D when first asked: that costs a copy of L)."""
        if self._sign is None:
            self._check()
            d = self.c._ldl.factors()[1]
            self._sign = -1 if np.count_nonzero(d < 0) % 2 else 1
        return self._sign

    def solve(self, b: np.ndarray) -> np.ndarray:
        self._check()
        x = self.c._ldl.solve(b)
        if not np.all(np.isfinite(x)):
            raise RuntimeError("LDL^T factorisation broke down (a zero pivot)")
        return x

    def _check(self):
        if self.generation != self.c.ldl_generation:
            raise RuntimeError("stale factorisation: the model has factorised since")
