"""The shell at finite non-axisymmetric amplitude: displacement harmonics on the axisymmetric mesh.

Issue #9, part 2. Where the axisymmetric path loses stability to a Fourier mode n (S4.1;
:mod:`._fourier`), a real shell follows the bifurcated branch. On the same (R, Z) mesh the
displacement is written as harmonics in the angle phi, symmetric about the plane phi = 0
(the plane of the first mode):

    u_z = sum_k Z_k(R, Z) cos(k phi),  u_r = sum_k A_k(R, Z) cos(k phi),
    u_phi = sum_{k >= 1} C_k(R, Z) sin(k phi),

k in a chosen set of harmonics that starts with 0 (e.g. 0..N, or 0, 3, 6 under a
three-fold symmetry). The 3D deformation gradient in the cylindrical basis at (R, phi, Z) is
exact at any amplitude:

    F = [[1 + u_z,Z, u_z,R, u_z,phi / R],
         [u_r,Z, 1 + u_r,R, (u_r,phi - u_phi) / R],
         [u_phi,Z, u_phi,R, 1 + (u_r + u_phi,phi) / R]]     (rows z, r, phi; columns Z, R, Phi)

and the potential is the axisymmetric model's (:mod:`._axisym`): neo-Hooke and the cell-wise
mean dilatation, here per angle, integrated at M angles: the midpoints of [0, pi / s], since
the integrand is even in phi and repeats every 2 pi / s when every harmonic is a multiple of
s. The potential is minus p times the cavity volume, which is integrated exactly at finite
amplitude (a cubic in the harmonics: 2 s M > 3 k_max suffices).

At zero amplitude the harmonic-0 block is the axisymmetric model and each harmonic k >= 1
decouples with the stiffness K_k of :class:`._fourier.ModeStiffness` (tests check both, and
the residual and tangent against finite differences at a random non-axisymmetric state).
The class offers the interface :class:`.model._Tracer` traces (residual, tangent, volume,
linearise), so the same continuation and snaps follow a bifurcated branch.

Local dofs of a cell: 27 ih + 3 node + comp, comp 0: z, 1: r, 2: phi (as in _fourier); of a
cavity edge: 9 ih + 3 node + comp. Neo-Hooke only, like the compiled kernel.
"""

from __future__ import annotations

import math

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numba import njit, prange

from ._axisym import _EDGE_DN, _EDGE_N, _WXI, _pattern, scatter
from ._fourier import ModeStiffness


@njit(cache=True, inline="always")
def _columns(e, q, n, c, s, k, dhdX, h, R, rows, vals):
    """Nonzero rows (components 3 i + A of F) of the three columns of node n in harmonic k
    (cos c, sin s at the angle) into rows, vals (3, 4); returns nothing, unused slots -1."""
    g0 = dhdX[e, q, n, 0]
    g1 = dhdX[e, q, n, 1]
    hr = h[q, n] / R[e, q]
    rows[0, 0], vals[0, 0] = 0, g0 * c  # u_z: F_zZ, F_zR, F_zPhi
    rows[0, 1], vals[0, 1] = 1, g1 * c
    rows[0, 2], vals[0, 2] = 2, -k * hr * s
    rows[0, 3], vals[0, 3] = -1, 0.0
    rows[1, 0], vals[1, 0] = 3, g0 * c  # u_r: F_rZ, F_rR, F_rPhi, F_phiPhi
    rows[1, 1], vals[1, 1] = 4, g1 * c
    rows[1, 2], vals[1, 2] = 5, -k * hr * s
    rows[1, 3], vals[1, 3] = 8, hr * c
    rows[2, 0], vals[2, 0] = 6, g0 * s  # u_phi: F_phiZ, F_phiR, F_rPhi, F_phiPhi
    rows[2, 1], vals[2, 1] = 7, g1 * s
    rows[2, 2], vals[2, 2] = 5, -hr * s
    rows[2, 3], vals[2, 3] = 8, k * hr * c


@njit(cache=True, inline="always")
def _cofactor(f, out):
    """Cofactor of the 3 x 3 F (row-major f) into out; returns det F."""
    out[0] = f[4] * f[8] - f[5] * f[7]
    out[1] = f[5] * f[6] - f[3] * f[8]
    out[2] = f[3] * f[7] - f[4] * f[6]
    out[3] = f[2] * f[7] - f[1] * f[8]
    out[4] = f[0] * f[8] - f[2] * f[6]
    out[5] = f[1] * f[6] - f[0] * f[7]
    out[6] = f[1] * f[5] - f[2] * f[4]
    out[7] = f[2] * f[3] - f[0] * f[5]
    out[8] = f[0] * f[4] - f[1] * f[3]
    return f[0] * out[0] + f[1] * out[1] + f[2] * out[2]


@njit(cache=True, inline="always")
def _eps(i, j, k):
    return 1.0 if (j - i) % 3 == 1 else -1.0


@njit(cache=True)
def _cell(e, U, conn, dhdX, h, R, dA, V, mu, bulk, ks, cs, sn, want_k, fe, ke):
    """One cell of :func:`cells`: its energy (NaN if it is inverted at a point)."""
    nh = ks.size
    nqp = R.shape[1]
    L = 27 * nh
    M = cs.shape[0]
    wa = 1.0 / M  # dA holds the turn's 2 pi: each angle carries 1 / M of it
    fq = np.empty((nqp, 9))
    jq = np.empty(nqp)
    cof = np.empty(9)
    P = np.empty(9)
    A = np.empty((9, 9))
    AB = np.empty((9, L))
    hv = np.empty(L)
    rows = np.empty((3, 4), np.int64)
    vals = np.empty((3, 4))
    brow = np.empty((L, 4), np.int64)
    bval = np.empty((L, 4))
    for i in range(L):
        fe[e, i] = 0.0
    if want_k:
        for i in range(L):
            for j in range(L):
                ke[e, i, j] = 0.0
    energy = 0.0
    for ja in range(M):
        # pass 1: F at every point, the cell's volume at this angle
        v = 0.0
        for q in range(nqp):
            f = fq[q]
            for i in range(9):
                f[i] = 0.0
            f[0] = f[4] = f[8] = 1.0
            for ih in range(nh):
                c, s, k = cs[ja, ih], sn[ja, ih], ks[ih]
                for n in range(9):
                    node = conn[e, n]
                    _columns(e, q, n, c, s, k, dhdX, h, R, rows, vals)
                    for comp in range(3):
                        a = U[ih, node, comp]
                        if a != 0.0:
                            for t in range(4):
                                if rows[comp, t] >= 0:
                                    f[rows[comp, t]] += vals[comp, t] * a
            J = _cofactor(f, cof)
            if not J > 0.0:
                return np.nan
            jq[q] = J
            v += J * dA[e, q]
        p = bulk * (v / V[e] - 1.0)
        energy += wa * 0.5 * bulk * (v - V[e]) ** 2 / V[e]
        for i in range(L):
            hv[i] = 0.0
        # pass 2: forces, the cell's dv vector and the stiffness
        for q in range(nqp):
            f = fq[q]
            J = _cofactor(f, cof)
            I1 = 0.0
            for i in range(9):
                I1 += f[i] * f[i]
            g = J ** (-2.0 / 3.0)
            g1 = -2.0 / 3.0 * g / J
            g2 = 10.0 / 9.0 * g / (J * J)
            w = dA[e, q]
            energy += wa * 0.5 * mu * (g * I1 - 3.0) * w
            for i in range(9):
                P[i] = 0.5 * mu * (g1 * I1 * cof[i] + 2.0 * g * f[i]) + p * cof[i]
            for ih in range(nh):
                c, s, k = cs[ja, ih], sn[ja, ih], ks[ih]
                for n in range(9):
                    _columns(e, q, n, c, s, k, dhdX, h, R, rows, vals)
                    for comp in range(3):
                        l = 27 * ih + 3 * n + comp
                        tf = 0.0
                        tj = 0.0
                        for t in range(4):
                            r = rows[comp, t]
                            brow[l, t] = r
                            bval[l, t] = vals[comp, t]
                            if r >= 0:
                                tf += P[r] * vals[comp, t]
                                tj += cof[r] * vals[comp, t]
                        fe[e, l] += wa * w * tf
                        hv[l] += w * tj
            if want_k:
                cq = 0.5 * mu * g1 * I1 + p  # times d2J/dF2
                for a in range(9):
                    for b in range(9):
                        A[a, b] = 0.5 * mu * (g2 * I1 * cof[a] * cof[b]
                                              + 2.0 * g1 * (f[a] * cof[b] + cof[a] * f[b]))
                    A[a, a] += mu * g
                for i in range(3):
                    for a in range(3):
                        for j in range(3):
                            if j == i:
                                continue
                            kk = 3 - i - j
                            for b in range(3):
                                if b == a:
                                    continue
                                cc = 3 - a - b
                                A[3 * i + a, 3 * j + b] += (cq * _eps(i, j, kk) * _eps(a, b, cc)
                                                            * f[3 * kk + cc])
                for m in range(L):
                    for a in range(9):
                        t = 0.0
                        for u in range(4):
                            r = brow[m, u]
                            if r >= 0:
                                t += A[a, r] * bval[m, u]
                        AB[a, m] = t * wa * w
                for l in range(L):
                    for u in range(4):
                        r = brow[l, u]
                        if r < 0:
                            continue
                        bv = bval[l, u]
                        if bv == 0.0:
                            continue
                        for m in range(l, L):
                            ke[e, l, m] += bv * AB[r, m]
        if want_k:
            kv = wa * bulk / V[e]
            for l in range(L):
                for m in range(l, L):
                    ke[e, l, m] += kv * hv[l] * hv[m]
    if want_k:
        for l in range(L):
            for m in range(l):
                ke[e, l, m] = ke[e, m, l]
    return energy


@njit(cache=True, parallel=True)
def cells(U, conn, dhdX, h, R, dA, V, mu, bulk, ks, cs, sn, want_k, fe, ke):
    """Cell forces fe (ncell, 27 nh) and, if want_k, stiffnesses ke (ncell, 27 nh, 27 nh) in
    place, at harmonic amplitudes U (nh, nnode, 3) as (z, r, phi) in mm; ks (nh,) the
    harmonics, cs, sn (M, nh) their cos and sin at the M angles; the rest as for
    :func:`._axisym.cells`. Returns the internal energy (mJ), NaN if a cell is inverted."""
    ncell = R.shape[0]
    parts = np.empty(ncell)
    for e in prange(ncell):
        parts[e] = _cell(e, U, conn, dhdX, h, R, dA, V, mu, bulk, ks, cs, sn, want_k, fe, ke)
    return parts.sum()


@njit(cache=True)
def cavity(X, U, path, ks, cs, sn, want_h, grad, hess):
    """Cavity volume (mm^3) at finite amplitude, its gradient grad (npath, nh, 3) and, if
    want_h, its Hessian hess (nedge, 9 nh, 9 nh) per boundary edge, in place.

    With rho = R + u_r, w = u_phi and z = Z + u_z on the cavity surface (parameter s from the
    clamped base to the axis) the enclosed volume, by the divergence theorem with the field
    (x, y, 0) / 2 (no flux through the base plane), is

        V = 1/2 int int [z_s (rho^2 + rho w_phi + w^2 - w rho_phi) + z_phi (w rho_s - rho w_s)] ds dphi

    which is pi int r^2 dz in axisymmetry. X: reference nodal coordinates (nnode, 2) as (z, r)."""
    nh = ks.size
    M = cs.shape[0]
    npath = path.size
    for i in range(npath):
        for ih in range(nh):
            for c in range(3):
                grad[i, ih, c] = 0.0
    nloc = 9 * nh
    y = np.empty(8)
    d = np.empty(8)
    H = np.empty((8, 8))
    frow = np.empty((nloc, 3), np.int64)
    fval = np.empty((nloc, 3))
    vol = 0.0
    for ed in range(npath // 2):
        i0 = 2 * ed
        if want_h:
            for i in range(nloc):
                for j in range(nloc):
                    hess[ed, i, j] = 0.0
        for qq in range(3):
            N = _EDGE_N[qq]
            dN = _EDGE_DN[qq]
            for ja in range(M):
                wt = _WXI[qq] * 2.0 * math.pi / M
                # fields: rho, rho_s, rho_phi, z_s, z_phi, w, w_s, w_phi
                for i in range(8):
                    y[i] = 0.0
                for a in range(3):
                    node = path[i0 + a]
                    y[0] += N[a] * X[node, 1]
                    y[1] += dN[a] * X[node, 1]
                    y[3] += dN[a] * X[node, 0]
                for ih in range(nh):
                    c, s, k = cs[ja, ih], sn[ja, ih], ks[ih]
                    for a in range(3):
                        node = path[i0 + a]
                        uz, ur, up = U[ih, node, 0], U[ih, node, 1], U[ih, node, 2]
                        y[0] += N[a] * ur * c
                        y[1] += dN[a] * ur * c
                        y[2] -= k * N[a] * ur * s
                        y[3] += dN[a] * uz * c
                        y[4] -= k * N[a] * uz * s
                        y[5] += N[a] * up * s
                        y[6] += dN[a] * up * s
                        y[7] += k * N[a] * up * c
                        l = 9 * ih + 3 * a
                        frow[l, 0], fval[l, 0] = 3, dN[a] * c  # u_z: z_s, z_phi
                        frow[l, 1], fval[l, 1] = 4, -k * N[a] * s
                        frow[l, 2], fval[l, 2] = -1, 0.0
                        frow[l + 1, 0], fval[l + 1, 0] = 0, N[a] * c  # u_r: rho, rho_s, rho_phi
                        frow[l + 1, 1], fval[l + 1, 1] = 1, dN[a] * c
                        frow[l + 1, 2], fval[l + 1, 2] = 2, -k * N[a] * s
                        frow[l + 2, 0], fval[l + 2, 0] = 5, N[a] * s  # u_phi: w, w_s, w_phi
                        frow[l + 2, 1], fval[l + 2, 1] = 6, dN[a] * s
                        frow[l + 2, 2], fval[l + 2, 2] = 7, k * N[a] * c
                rho, rs, rp, zs, zp, w, ws, wp = y[0], y[1], y[2], y[3], y[4], y[5], y[6], y[7]
                vol += wt * 0.5 * (zs * (rho * rho + rho * wp + w * w - w * rp)
                                   + zp * (w * rs - rho * ws))
                d[0] = 0.5 * (zs * (2.0 * rho + wp) - zp * ws)
                d[1] = 0.5 * zp * w
                d[2] = -0.5 * zs * w
                d[3] = 0.5 * (rho * rho + rho * wp + w * w - w * rp)
                d[4] = 0.5 * (w * rs - rho * ws)
                d[5] = 0.5 * (zs * (2.0 * w - rp) + zp * rs)
                d[6] = -0.5 * zp * rho
                d[7] = 0.5 * zs * rho
                for ih in range(nh):
                    for a in range(3):
                        node = path[i0 + a]
                        for comp in range(3):
                            l = 9 * ih + 3 * a + comp
                            t = 0.0
                            for u in range(3):
                                if frow[l, u] >= 0:
                                    t += d[frow[l, u]] * fval[l, u]
                            grad[i0 + a, ih, comp] += wt * t
                if want_h:
                    for i in range(8):
                        for j in range(8):
                            H[i, j] = 0.0
                    H[0, 0] = zs
                    H[0, 3] = rho + 0.5 * wp
                    H[0, 7] = 0.5 * zs
                    H[0, 4] = -0.5 * ws
                    H[0, 6] = -0.5 * zp
                    H[1, 4] = 0.5 * w
                    H[1, 5] = 0.5 * zp
                    H[2, 3] = -0.5 * w
                    H[2, 5] = -0.5 * zs
                    H[3, 5] = w - 0.5 * rp
                    H[3, 7] = 0.5 * rho
                    H[4, 5] = 0.5 * rs
                    H[4, 6] = -0.5 * rho
                    H[5, 5] = zs
                    for i in range(8):
                        for j in range(i):
                            H[i, j] = H[j, i]
                    for l in range(nloc):
                        for u in range(3):
                            r = frow[l, u]
                            if r < 0 or fval[l, u] == 0.0:
                                continue
                            for m in range(nloc):
                                t = 0.0
                                for v in range(3):
                                    r2 = frow[m, v]
                                    if r2 >= 0:
                                        t += H[r, r2] * fval[m, v]
                                hess[ed, l, m] += wt * fval[l, u] * t
    return vol


class CoupledModel:
    """A :class:`design.shell.model.ShellModel` with displacement harmonics ``harmonics``
    (0 first) integrated at ``angles`` angles in [0, pi / s], s the largest common divisor of
    the harmonics k >= 1 (the pattern's symmetry); the free dofs are the axisymmetric
    model's, then each harmonic k >= 1's (those of ``ModeStiffness(model, k)``, with its
    conditions on the axis). Same interface as the model for :class:`.model._Tracer`."""

    sign_c = 1

    def __init__(self, model, harmonics=(0, 1, 2, 3, 4), angles: int | None = None):
        """``angles``: default enough for the harmonics' products (at least 4). The attribute
        ``imperfection`` (free dofs, mN = kPa mm^2, or None) is a dead load on the shell,
        set by :meth:`seed`."""
        ks = tuple(int(k) for k in harmonics)
        if not ks or ks[0] != 0 or len(set(ks)) != len(ks) or min(ks) < 0:
            raise ValueError("harmonics: distinct, non-negative, starting with 0")
        kmax = max(ks)
        # harmonics that are all multiples of s repeat every 2 pi / s: the angles need only
        # cover [0, pi / s], and M of them there integrate harmonics below 2 s M exactly
        sym = int(np.gcd.reduce(np.array(ks[1:]))) if kmax else 1
        M = int(angles) if angles else max(4, -(-(2 * kmax + 2) // sym))
        if 2 * sym * M <= 3 * kmax:
            raise ValueError(f"{M} angles cannot integrate the cavity volume of harmonic "
                             f"{kmax} exactly: at least {3 * kmax // (2 * sym) + 1}")
        self.base, self.g, self.material = model, model.g, model.material
        c = self.c = model._c
        self.harmonics, self.angles, self.symmetry = ks, M, sym
        self.ks = np.array(ks, dtype=float)
        phi = (np.arange(M) + 0.5) * np.pi / (M * sym)
        self.cs = np.ascontiguousarray(np.cos(np.outer(phi, self.ks)))
        self.sn = np.ascontiguousarray(np.sin(np.outer(phi, self.ks)))
        nnode, ncell = c.points.shape[0], c.conn.shape[0]
        nh = len(ks)
        index = np.full((nh, nnode, 3), -1, dtype=np.int64)
        sign = np.ones((nh, nnode, 3))
        free0 = np.full(2 * nnode, -1, dtype=np.int64)
        free0[model.dof1] = np.arange(model.n)
        index[0, :, :2] = free0.reshape(nnode, 2)
        offset = model.n
        self.blocks = [(0, model.n)]  # (first dof, count) of each harmonic
        self.modes = {}
        for ih, k in enumerate(ks[1:], start=1):
            S = ModeStiffness(model, k)
            self.modes[k] = S
            idx = S.index.reshape(nnode, 3)
            index[ih] = np.where(idx >= 0, idx + offset, -1)
            sign[ih] = S._sign_dof.reshape(nnode, 3)
            self.blocks.append((offset, S.n))
            offset += S.n
        self.n = offset
        self.index, self.sign = index, sign
        # local dof l of a cell: 27 ih + 3 node + comp; of a cavity edge: 9 ih + 3 node + comp
        edof = index[:, c.conn, :].transpose(1, 0, 2, 3).reshape(ncell, 27 * nh)
        esign = sign[:, c.conn, :].transpose(1, 0, 2, 3).reshape(ncell, 27 * nh)
        epath = np.stack([c.path[0:-2:2], c.path[1:-1:2], c.path[2::2]], axis=1)
        nedge = epath.shape[0]
        pdof = index[:, epath, :].transpose(1, 0, 2, 3).reshape(nedge, 9 * nh)
        psign = sign[:, epath, :].transpose(1, 0, 2, 3).reshape(nedge, 9 * nh)
        self._k_index, self._indices, self._indptr = _pattern(edof, pdof, self.n)
        self._ksign = np.r_[(esign[:, :, None] * esign[:, None, :]).ravel(),
                            (psign[:, :, None] * psign[:, None, :]).ravel()]
        self._vals = np.empty(self._ksign.size)
        L = 27 * nh
        self._ke = self._vals[:ncell * L * L].reshape(ncell, L, L)
        self._hess = self._vals[ncell * L * L:].reshape(nedge, 9 * nh, 9 * nh)
        self._fe = np.empty((ncell, L))
        self._fe_index, self._fe_sign = edof.ravel(), esign.ravel()
        gdof = index[:, c.path, :].transpose(1, 0, 2)  # (npath, nh, 3)
        self._g_index, self._g_sign = gdof.ravel(), sign[:, c.path, :].transpose(1, 0, 2).ravel()
        self._grad = np.empty((c.path.size, nh, 3))
        self._data = np.empty(self._indices.size)
        self._U = np.zeros((nh, nnode, 3))
        self.imperfection = None

    # --- dofs ---------------------------------------------------------------------------
    def expand(self, x: np.ndarray) -> np.ndarray:
        """Harmonic amplitudes U (nh, nnode, 3) as (z, r, phi) in mm from the free dofs x."""
        U = np.where(self.index >= 0, x[np.maximum(self.index, 0)], 0.0) * self.sign
        return np.ascontiguousarray(U)

    def embed(self, x0: np.ndarray, modes: dict | None = None) -> np.ndarray:
        """Free dofs from the axisymmetric model's x0 and, optionally, {k: q_k} on the dofs
        of ``ModeStiffness(model, k)``."""
        x = np.zeros(self.n)
        x[:self.base.n] = x0
        for k, q in (modes or {}).items():
            first, count = self.blocks[self.harmonics.index(k)]
            x[first:first + count] = q
        return x

    def part(self, x: np.ndarray, k: int) -> np.ndarray:
        """The dofs of harmonic k in x (a view)."""
        first, count = self.blocks[self.harmonics.index(k)]
        return x[first:first + count]

    def amplitude(self, x: np.ndarray) -> float:
        """Largest nodal displacement of the harmonics k >= 1 (mm): 0 on the axisymmetric path."""
        return float(np.abs(x[self.base.n:]).max()) if self.n > self.base.n else 0.0

    # --- the model's interface -----------------------------------------------------------
    def _eval(self, x, want_k):
        c = self.c
        if x is not None:
            self._U = self.expand(x)
        e = cells(self._U, c.conn, c.dhdX, c.h, c.R, c.dA, c.V, c.mu, c.bulk, self.ks,
                  self.cs, self.sn, want_k, self._fe, self._ke)
        v = cavity(c.points, self._U, c.path, self.ks, self.cs, self.sn, want_k,
                   self._grad, self._hess)
        return e, v

    def _vector(self, local, index, sign):
        out = np.empty(self.n)
        scatter(local.ravel() * sign, index, out)
        return out

    def energy(self, x: np.ndarray) -> float:
        """Elastic energy (mJ) at x; NaN if a cell is inverted."""
        return float(self._eval(x, False)[0])

    def volume(self, x: np.ndarray | None = None) -> float:
        """Cavity volume (mm^3) at x (or at the last state evaluated)."""
        if x is not None:
            self._U = self.expand(x)
        return float(cavity(self.c.points, self._U, self.c.path, self.ks, self.cs, self.sn,
                            False, self._grad, self._hess))

    def residual(self, x: np.ndarray, p: float) -> np.ndarray:
        """Out-of-balance force on the free dofs at x and cavity pressure p (kPa)."""
        e, _ = self._eval(x, False)
        if not np.isfinite(e):
            return np.full(self.n, np.nan)
        r = (self._vector(self._fe, self._fe_index, self._fe_sign)
             - p * self._vector(self._grad, self._g_index, self._g_sign))
        return r if self.imperfection is None else r - self.imperfection

    def seed(self, k: int, size: float, u_full, p: float) -> np.ndarray:
        """An imperfection in harmonic k: the dead load that holds the state u_full (nnode,
        2) at p (kPa) displaced by ``size`` (mm, largest nodal value) in its softest mode k,
        w: K_k w = lambda w. Seeded at a stable state shortly before a bifurcation, it is a
        small imperfection in the shape of the critical mode. Returns w (the mode's dofs)."""
        Kk = self.modes[k].matrix(u_full, p)
        lam, vec = spla.eigsh(Kk, k=1, sigma=-1e-9, which="LM", v0=np.ones(Kk.shape[0]))
        w = vec[:, 0]
        w = size * w / w[np.argmax(np.abs(w))]  # its largest component +size: reproducible
        self.imperfection = self.embed(np.zeros(self.base.n), {k: lam[0] * w})
        return w

    def tangent(self, x: np.ndarray, p: float):
        """(dR/dx as CSC, dR/dp, dV/dx) at x and p."""
        e, _ = self._eval(x, True)
        if not np.isfinite(e):
            raise ValueError("a cell is turned inside out")
        self._hess *= -p
        scatter(self._vals * self._ksign, self._k_index, self._data)
        g = self._vector(self._grad, self._g_index, self._g_sign)
        K = sp.csr_matrix((self._data.copy(), self._indices, self._indptr),
                          shape=(self.n, self.n))
        return K, -g, g

    def linearise(self, x: np.ndarray, p: float, shift=None, force=None):
        """The Newton system at (x, p), uncondensed and factorised by LU (measured: qdldl's
        LDL^T is no faster on this pattern, whose every node couples to all harmonics)."""
        from .model import _Whole

        return _Whole(self, x, p, shift, force)
