"""Stability of an axisymmetric state against non-axisymmetric (Fourier mode n >= 1) motion.

The axisymmetric model cannot tilt, yet a real cone snaps back by tilting (S4.1, Fig. 2B).
About an axisymmetric equilibrium, a perturbation

    w = a(R, Z) cos(n phi) e_r + b(R, Z) cos(n phi) e_z + c(R, Z) sin(n phi) e_phi

decouples by Fourier mode: the second variation of the 3D potential is a quadratic form
w^T K_n w on the same (R, Z) mesh with three components per node. The state is stable
against mode n while K_n is positive definite; where an eigenvalue of K_n crosses zero the
shell bifurcates out of axisymmetry. The potential is the model's own (shell.py,
_axisym.py): neo-Hooke plus the cell-wise mean dilatation, taken per angle phi in 3D, and the
follower pressure's -p V_cav.

For n >= 1 the mode changes neither the cavity volume nor any cell's volume to first order,
so K_n is the same under volume and pressure control. The gradient of a perturbation in the
cylindrical basis splits into the cos-components (F_zZ, F_zR, F_rZ, F_rR, F_phiphi), whose
elasticity is the axisymmetric one, and the sin-components (F_rPhi, F_zPhi, F_phiR, F_phiZ),
which the axisymmetric model never sees. Matrices hold the second variation integrated over
the turn (the integral of cos^2 and sin^2 over it is pi); local dofs are 3 node + (0: z,
1: r, 2: phi). Neo-Hooke only, like the compiled kernel.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla
from numba import njit

from ._axisym import _EDGE_DN, _EDGE_N, _WXI, _pattern, gradient, material_hessian, scatter


@njit(cache=True)
def mode_cells(u, conn, dhdX, h, R, dA, V, mu, bulk, nm, ke):
    """Cell matrices ke (ncell, 27, 27) of mode nm about nodal displacements u (nnode, 2),
    arguments as for :func:`design.shell._axisym.cells`. Returns False if a cell is inverted."""
    ncell, nqp = R.shape
    fq = np.empty((nqp, 5))
    C = np.empty((5, 5))
    S = np.empty((4, 4))
    Bc = np.empty((5, 27))
    Bs = np.empty((4, 27))
    CB = np.empty((5, 27))
    SB = np.empty((4, 27))
    hv = np.empty(27)
    for e in range(ncell):
        v = 0.0
        for q in range(nqp):
            gradient(u, conn, dhdX, h, R, e, q, fq[q])
            a, b, c, d = fq[q, 0], fq[q, 1], fq[q, 2], fq[q, 3]
            J = (a * d - b * c) * fq[q, 4]
            if not J > 0.0:
                return False
            v += J * dA[e, q]
        p = bulk * (v / V[e] - 1.0)
        for i in range(27):
            hv[i] = 0.0
            for j in range(27):
                ke[e, i, j] = 0.0
        for q in range(nqp):
            a, b, c, d, ee = fq[q, 0], fq[q, 1], fq[q, 2], fq[q, 3], fq[q, 4]
            f = fq[q]
            det2 = a * d - b * c
            J = det2 * ee
            Jf = np.array([ee * d, -ee * c, -ee * b, ee * a, det2])
            I1 = a * a + b * b + c * c + d * d + ee * ee
            g = J ** (-2.0 / 3.0)
            g1 = -2.0 / 3.0 * g / J
            g2 = 10.0 / 9.0 * g / (J * J)
            w = 0.5 * dA[e, q]  # dA = 2 pi R dR dZ; the turn's integral of cos^2 is pi
            # the axisymmetric block, as in cells()
            cq = material_hessian(f, Jf, I1, g, g1, g2, mu, p, C)
            # the out-of-plane block (F_rPhi, F_zPhi, F_phiR, F_phiZ): they and their cofactors
            # vanish in the axisymmetric state, so only G J^-2/3 I and cq d2J/dF2 remain
            for i in range(4):
                for j in range(4):
                    S[i, j] = 0.0
                S[i, i] = mu * g
            S[0, 2] = S[2, 0] = -cq * a  # (F_rPhi, F_phiR): -F_zZ
            S[0, 3] = S[3, 0] = cq * b  # (F_rPhi, F_phiZ): F_zR
            S[1, 2] = S[2, 1] = cq * c  # (F_zPhi, F_phiR): F_rZ
            S[1, 3] = S[3, 1] = -cq * d  # (F_zPhi, F_phiZ): -F_rR
            for i in range(5):
                for j in range(27):
                    Bc[i, j] = 0.0
            for i in range(4):
                for j in range(27):
                    Bs[i, j] = 0.0
            for n in range(9):
                gz = dhdX[e, q, n, 0]
                gr = dhdX[e, q, n, 1]
                hr = h[q, n] / R[e, q]
                Bc[0, 3 * n] = gz
                Bc[1, 3 * n] = gr
                Bc[2, 3 * n + 1] = gz
                Bc[3, 3 * n + 1] = gr
                Bc[4, 3 * n + 1] = hr  # F_phiphi = (a + n c) / R
                Bc[4, 3 * n + 2] = nm * hr
                Bs[0, 3 * n + 1] = -nm * hr  # F_rPhi = -(n a + c) / R
                Bs[0, 3 * n + 2] = -hr
                Bs[1, 3 * n] = -nm * hr  # F_zPhi = -n b / R
                Bs[2, 3 * n + 2] = gr  # F_phiR = dc/dR
                Bs[3, 3 * n + 2] = gz  # F_phiZ = dc/dZ
            for j in range(27):
                t = 0.0
                for i in range(5):
                    t += Jf[i] * Bc[i, j]
                hv[j] += t * dA[e, q]
                for k in range(5):
                    s = 0.0
                    for m in range(5):
                        s += C[k, m] * Bc[m, j]
                    CB[k, j] = s * w
                for k in range(4):
                    s = 0.0
                    for m in range(4):
                        s += S[k, m] * Bs[m, j]
                    SB[k, j] = s * w
            for i in range(27):
                for j in range(i, 27):
                    s = 0.0
                    for k in range(5):
                        s += Bc[k, i] * CB[k, j]
                    for k in range(4):
                        s += Bs[k, i] * SB[k, j]
                    ke[e, i, j] += s
        # the cell's volume change in mode n, per angle: K/2 int (dv(phi))^2 / V(phi)
        kv = 0.5 * bulk / V[e]
        for i in range(27):
            for j in range(i, 27):
                ke[e, i, j] += kv * hv[i] * hv[j]
            for j in range(i):
                ke[e, i, j] = ke[e, j, i]
    return True


@njit(cache=True)
def mode_cavity(x, path, nm, hess):
    """Second variation of the cavity volume in mode nm (mm^3 per amplitude^2), per boundary edge
    (nedge, 9, 9) on local dofs 3 a + (z, r, phi); x: deformed nodal coordinates (z, r).

    With A, B, C the r-, z- and phi-amplitudes along the boundary (parameter s, from the
    clamped base to the axis), d2V = int w . (w_s x x_phi + x_s x w_phi) ds dphi gives
    d2V = pi int [2 r A B' + z' (A^2 + 2 n A C + C^2) - 2 n r' B C] ds, after integrating
    r B A' by parts (r A B vanishes at both ends: clamped, and on the axis). For n = 0 this
    is half the Hessian of the axisymmetric pi int r^2 dz."""
    for k in range(path.size // 2):
        i0 = 2 * k
        for i in range(9):
            for j in range(9):
                hess[k, i, j] = 0.0
        for q in range(3):
            w = _WXI[q] * np.pi
            N = _EDGE_N[q]
            dN = _EDGE_DN[q]
            r = 0.0
            rs = 0.0
            zs = 0.0
            for a in range(3):
                r += N[a] * x[path[i0 + a], 1]
                rs += dN[a] * x[path[i0 + a], 1]
                zs += dN[a] * x[path[i0 + a], 0]
            for a in range(3):
                for b in range(3):
                    Az, Ar, Ap = 3 * a, 3 * a + 1, 3 * a + 2
                    Bz, Br, Bp = 3 * b, 3 * b + 1, 3 * b + 2
                    # bilinear form M[i, j] with i from the first factor; symmetrised below
                    hess[k, Ar, Bz] += w * 2.0 * r * N[a] * dN[b]
                    hess[k, Ar, Br] += w * zs * N[a] * N[b]
                    hess[k, Ar, Bp] += w * 2.0 * nm * zs * N[a] * N[b]
                    hess[k, Ap, Bp] += w * zs * N[a] * N[b]
                    hess[k, Az, Bp] -= w * 2.0 * nm * rs * N[a] * N[b]
        for i in range(9):
            for j in range(i + 1, 9):
                s = 0.5 * (hess[k, i, j] + hess[k, j, i])
                hess[k, i, j] = s
                hess[k, j, i] = s


class ModeStiffness:
    """K_n of a :class:`design.shell.ShellModel` for modes n >= 1, on the dofs the mode
    leaves free: the clamped base is fixed; on the axis u_z = 0 and, for n = 1, the
    perturbation is a lateral translation (u_phi = -u_r); for n >= 2 the axis is fixed."""

    def __init__(self, model, n: int):
        if n < 1:
            raise ValueError("mode n >= 1: n = 0 is the axisymmetric model itself")
        c = model._c
        self.c, self.nm = c, int(n)
        nnode, ncell = c.points.shape[0], c.conn.shape[0]
        rz = model.rz
        tol = 1e-9 * model.g.ro_mm
        base = (np.abs(rz[:, 1]) < tol) & (rz[:, 0] > model.g.ro_mm - tol)
        axis = np.abs(rz[:, 0]) < tol
        # each of the 3 nnode dofs is a reduced dof (index, sign) or fixed (-1): on the axis
        # for n = 1, u_r and u_phi are one dof (a lateral translation, u_phi = -u_r)
        index = np.full(3 * nnode, -1, dtype=np.int64)
        sign = np.ones(3 * nnode)
        nfree = 0
        for k in range(nnode):
            if base[k] or (axis[k] and n >= 2):
                continue
            if axis[k]:
                index[3 * k + 1] = index[3 * k + 2] = nfree
                sign[3 * k + 2] = -1.0
                nfree += 1
                continue
            index[3 * k:3 * k + 3] = np.arange(nfree, nfree + 3)
            nfree += 3
        self.index, self.n, self._sign_dof = index, nfree, sign
        edof = (3 * c.conn[:, :, None] + np.arange(3)).reshape(ncell, 27)
        epath = np.stack([c.path[0:-2:2], c.path[1:-1:2], c.path[2::2]], axis=1)
        pdof = (3 * epath[:, :, None] + np.arange(3)).reshape(-1, 9)
        self._k_index, self._indices, self._indptr = _pattern(index[edof], index[pdof], nfree)
        # the signs of each block entry, in the order the cell and edge blocks are stored
        self._sign = np.r_[(sign[edof][:, :, None] * sign[edof][:, None, :]).ravel(),
                           (sign[pdof][:, :, None] * sign[pdof][:, None, :]).ravel()]
        self._vals = np.empty(self._sign.size)
        self._ke = self._vals[:ncell * 729].reshape(ncell, 27, 27)
        self._hv = self._vals[ncell * 729:].reshape(-1, 9, 9)
        self._data = np.empty(self._indices.size)

    def expand(self, q: np.ndarray) -> np.ndarray:
        """Mode amplitudes (nnode, 3) as (z, r, phi) per node from a vector of the mode's dofs."""
        w = np.where(self.index >= 0, q[np.maximum(self.index, 0)], 0.0) * self._sign_dof
        return w.reshape(-1, 3)

    def matrix(self, u_full: np.ndarray, p: float):
        """K_n (CSC, the mode's dofs) at nodal displacements u_full (nnode, 2), pressure p (kPa)."""
        c = self.c
        if not mode_cells(u_full, c.conn, c.dhdX, c.h, c.R, c.dA, c.V, c.mu, c.bulk,
                          float(self.nm), self._ke):
            raise ValueError("a cell is turned inside out")
        mode_cavity(c.points + u_full, c.path, float(self.nm), self._hv)
        self._hv *= -p
        scatter(self._vals * self._sign, self._k_index, self._data)
        # symmetric: the CSR arrays are also its CSC arrays
        return sp.csc_matrix((self._data.copy(), self._indices, self._indptr),
                             shape=(self.n, self.n))


def unstable(K) -> bool:
    """True if the symmetric K has a negative eigenvalue (from its inertia; where SuperLU
    had to pivot off the diagonal, from the eigenvalue nearest zero)."""
    count = negative_eigenvalues(K)
    return count > 0 if count >= 0 else lowest_eigenvalue(K) < 0


def first_loss(model, states, modes, stride: int = 8):
    """Where a traced stroke first becomes unstable in a Fourier mode n >= 1.

    states: the stroke's equilibria in order, (x, p) with x the free dofs and p in kPa;
    modes: the n to check. Every ``stride``-th state is checked (an instability that comes
    and goes between two of them is missed), then the bracket is bisected. Returns (k, f, n):
    mode n (the lowest of those unstable) loses stability a fraction f of the way from state
    k to state k + 1, f from the linear crossing of its eigenvalue nearest zero; (0, 0, n)
    if the first state is already unstable; None if no checked state is unstable.
    """
    if not states:
        return None
    stiff = {n: ModeStiffness(model, n) for n in sorted(modes)}

    def lost(k):
        x, p = states[k]
        u = model._put(x)
        return [n for n, S in stiff.items() if unstable(S.matrix(u, p))]

    bad = lost(0)
    if bad:
        return 0, 0.0, bad[0]
    good = 0
    for k in range(stride, len(states) - 1 + stride, stride):
        k = min(k, len(states) - 1)
        bad = lost(k)
        if not bad:
            good = k
            continue
        while k - good > 1:
            mid = (good + k) // 2
            now = lost(mid)
            if now:
                k, bad = mid, now
            else:
                good = mid
        n = bad[0]
        lam = []
        for j in (good, k):
            x, p = states[j]
            lam.append(lowest_eigenvalue(stiff[n].matrix(model._put(x), p)))
        f = lam[0] / (lam[0] - lam[1]) if lam[0] > 0 > lam[1] else 1.0
        return good, min(max(f, 0.0), 1.0), n
    return None


def negative_eigenvalues(K) -> int:
    """Number of negative eigenvalues of the symmetric sparse K (Sylvester's inertia from an
    LDL^T: SuperLU in symmetric mode with diagonal pivots); -1 if it had to pivot off the
    diagonal, where the count cannot be read off."""
    lu = spla.splu(K, permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                   options={"SymmetricMode": True})
    if not np.array_equal(lu.perm_r, lu.perm_c):
        return -1
    return int(np.count_nonzero(lu.U.diagonal() < 0))


def lowest_eigenvalue(K) -> float:
    """The eigenvalue of the symmetric K nearest zero (shift-invert)."""
    w = spla.eigsh(K, k=1, sigma=-1e-9, which="LM", return_eigenvectors=False)
    return float(w[0])

