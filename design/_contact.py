"""Self-contact of the cavity surface: a penalty on node-to-segment penetration.

Without it, a fold at a hinge can push one part of the cavity surface through another (S4.5:
the paper's model needs self-contact "for thick and deep shells when folds appear on the
inside of the conical shell"). The cavity surface is the chain of boundary nodes
(``ShellModel.path_nodes``); each pair of consecutive nodes is a straight segment. A node s
penetrates a segment (a, b) when it lies on the material side of the segment's line,

    g = ((b - a) x (s - a)) / |b - a| < 0        (x: the 2D cross product, r then z),

its projection xi falls on the segment (tapered over its ends: :func:`_taper`) and the penetration is shallower than
``depth`` (deeper "penetrations" are parts of the surface facing each other across the
material, not contact). Each penetration stores the energy

    E = k w_s phi(xi) e(g),   e ~ g^2 / 2 (smoothed at first touch),   w_s = 2 pi r_s l_s   (undeformed: the node's share of the surface),

with k = kappa G / h (h the cell thickness), so the overlap stays a small fraction of h.
The candidate pairs are fixed when the model is built (every node against every segment
within ``band`` of it along the surface, except the two it belongs to),
so the stiffness keeps one sparsity pattern. Force and stiffness are E's exact gradient and
Hessian on the active set.

Coordinates follow felupe's axisymmetric convention as in ``_axisym``: per node (z, r).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

KAPPA = 10.0  # penalty k = KAPPA G / h, with EPS: a contact pressure of G leaves an overlap of 0.45 h
EPS = 1.0  # the penalty's smoothing depth, as a share of h (stiffer or sharper settings stall the
# snaps' Newton iterations where a contact comes on: bench_contact)


def candidates(path_rz: np.ndarray, band: float) -> tuple[np.ndarray, np.ndarray]:
    """Triples (s, a, b) of path positions for the contact check, and each node's weight
    2 pi r l (mm^2) from the undeformed path (n, 2) in (r, z)."""
    n = len(path_rz)
    seg = np.hypot(*np.diff(path_rz, axis=0).T)
    arc = np.r_[0.0, np.cumsum(seg)]
    share = 0.5 * (np.r_[seg, 0.0] + np.r_[0.0, seg])
    weight = 2 * math.pi * np.maximum(path_rz[:, 0], 0.25 * share) * share
    triples = []
    for s in range(n):
        for a in range(n - 1):
            if s in (a, a + 1):  # (a neighbour stays in: a crease may close at one node)
                continue
            mid = 0.5 * (arc[a] + arc[a + 1])
            if abs(arc[s] - mid) <= band:
                triples.append((s, a, a + 1))
    return np.array(triples, dtype=np.int64).reshape(-1, 3), weight


TAPER = 0.25  # the penalty fades in over xi in [-TAPER, TAPER] (and at the far end)


@njit(cache=True)
def _taper(xi):
    """Weight phi(xi) of a segment for a node projecting at xi, and its first two
    derivatives: 1 on the segment's middle, a cubic smoothstep across each end, so that
    neighbouring segments share a node sliding past their common vertex (the force stays
    continuous; a hard 0 <= xi <= 1 makes it jump and Newton stall)."""
    d = TAPER
    if xi <= -d or xi >= 1.0 + d:
        return 0.0, 0.0, 0.0
    if d <= xi <= 1.0 - d:
        return 1.0, 0.0, 0.0
    if xi < d:
        t, sgn = (xi + d) / (2 * d), 1.0
    else:
        t, sgn = (1.0 + d - xi) / (2 * d), -1.0
    # quintic smoothstep: the stiffness stays continuous too (a kink in it slows Newton to
    # linear convergence)
    return (t ** 3 * (10 - 15 * t + 6 * t * t), sgn * 30 * t * t * (1 - t) ** 2 / (2 * d),
            60 * t * (1 - t) * (1 - 2 * t) / (4 * d * d))


@njit(cache=True)
def _penalty(g, eps):
    """e(g) per unit k w, and de/dg, d2e/dg2, for the signed distance g (mm): zero for g >= 0;
    for a penetration delta = -g, delta^3 / (6 eps) up to eps, then delta^2/2 - eps delta/2 +
    eps^2/6 (C2: the stiffness grows from zero instead of jumping on contact)."""
    dlt = -g
    if dlt <= eps:
        return dlt ** 3 / (6 * eps), -dlt * dlt / (2 * eps), dlt / eps
    return 0.5 * dlt * dlt - 0.5 * eps * dlt + eps * eps / 6, -(dlt - 0.5 * eps), 1.0


@njit(cache=True)
def evaluate(x, path, triples, weight, k, depth, eps, want_k, fc, kc):
    """Contact energy (mJ) at deformed nodal coordinates x (nnode, 2) as (z, r); forces fc
    (ntriple, 6) and, if want_k, stiffnesses kc (ntriple, 6, 6) on each triple's dofs
    [s_z, s_r, a_z, a_r, b_z, b_r], in place (zero where inactive).

    Per triple E = k w_s phi(xi) e(g) for g < 0 (g: signed distance of s from the segment's
    line, xi: its projection on the segment, phi: :func:`_taper`, e: :func:`_penalty`, about
    g^2 / 2 once deeper than ``eps``)."""
    energy = 0.0
    y = np.empty(6)
    gN = np.empty(6)
    gL = np.empty(6)
    gP = np.empty(6)
    dg = np.empty(6)
    dx = np.empty(6)
    hN = np.zeros((6, 6))
    hP = np.zeros((6, 6))
    hB = np.zeros((6, 6))  # d2 |d|^2 / 2
    # N = d_r q_z - d_z q_r and P = d.q with d = b - a, q = s - a: constant second derivatives
    for i in range(2):
        # P: d_i q_i -> s_i b_i (+1), s_i a_i (-1), b_i a_i (-1), a_i a_i (+2)
        hP[i, 4 + i] = hP[4 + i, i] = 1.0
        hP[i, 2 + i] = hP[2 + i, i] = -1.0
        hP[4 + i, 2 + i] = hP[2 + i, 4 + i] = -1.0
        hP[2 + i, 2 + i] = 2.0
        hB[4 + i, 4 + i] = hB[2 + i, 2 + i] = 1.0
        hB[4 + i, 2 + i] = hB[2 + i, 4 + i] = -1.0
    # N: (d_r, q_z) +1: (b_r, s_z) +, (b_r, a_z) -, (a_r, s_z) -, (a_r, a_z) +
    #    (d_z, q_r) -1: (b_z, s_r) -, (b_z, a_r) +, (a_z, s_r) +, (a_z, a_r) -
    hN[5, 0] = hN[0, 5] = 1.0
    hN[5, 2] = hN[2, 5] = -1.0
    hN[3, 0] = hN[0, 3] = -1.0
    hN[4, 1] = hN[1, 4] = -1.0
    hN[4, 3] = hN[3, 4] = 1.0
    hN[2, 1] = hN[1, 2] = 1.0
    hN[3, 2] = hN[2, 3] = 0.0  # (a_r, a_z) +1 and (a_z, a_r) -1 cancel
    for t in range(triples.shape[0]):
        for i in range(6):
            fc[t, i] = 0.0
        if want_k:
            for i in range(6):
                for j in range(6):
                    kc[t, i, j] = 0.0
        s, a, b = path[triples[t, 0]], path[triples[t, 1]], path[triples[t, 2]]
        y[0], y[1] = x[s, 0], x[s, 1]
        y[2], y[3] = x[a, 0], x[a, 1]
        y[4], y[5] = x[b, 0], x[b, 1]
        dz, dr = y[4] - y[2], y[5] - y[3]
        qz, qr = y[0] - y[2], y[1] - y[3]
        L2 = dz * dz + dr * dr
        if L2 <= 0.0:
            continue
        P = qz * dz + qr * dr
        xi = P / L2
        phi, phi1, phi2 = _taper(xi)
        if phi == 0.0:
            continue
        L = math.sqrt(L2)
        N = dr * qz - dz * qr
        g = N / L
        if g >= 0.0 or g <= -depth:
            continue
        w = k * weight[triples[t, 0]]
        e0, e1, e2 = _penalty(g, eps)
        energy += w * phi * e0
        gN[0], gN[1] = dr, -dz  # s
        gN[4], gN[5] = -qr, qz  # b
        gN[2], gN[3] = -gN[0] - gN[4], -gN[1] - gN[5]  # a: N is translation invariant
        gL[0], gL[1] = 0.0, 0.0
        gL[4], gL[5] = dz / L, dr / L
        gL[2], gL[3] = -gL[4], -gL[5]
        gP[0], gP[1] = dz, dr
        gP[4], gP[5] = qz, qr
        gP[2], gP[3] = -dz - qz, -dr - qr
        for i in range(6):
            dg[i] = gN[i] / L - N * gL[i] / L2
            # d xi = dP / L2 - P d(L2) / L2^2, d(L2) = 2 L dL
            dx[i] = gP[i] / L2 - 2.0 * P * gL[i] / (L2 * L)
            fc[t, i] = w * (phi * e1 * dg[i] + e0 * phi1 * dx[i])
        if not want_k:
            continue
        for i in range(6):
            for j in range(6):
                # d2L = (hB - gL gL^T) / L, from L^2 = 2 (|d|^2 / 2)
                hL = (hB[i, j] - gL[i] * gL[j]) / L
                hg = (hN[i, j] / L - (gN[i] * gL[j] + gL[i] * gN[j]) / L2
                      - N * hL / L2 + 2.0 * N * gL[i] * gL[j] / (L2 * L))
                # L2 = |d|^2: d(L2) = 2 L gL, d2(L2) = 2 hB
                dL2i, dL2j = 2.0 * L * gL[i], 2.0 * L * gL[j]
                hx = (hP[i, j] / L2 - (gP[i] * dL2j + dL2i * gP[j]) / (L2 * L2)
                      - P * 2.0 * hB[i, j] / (L2 * L2) + 2.0 * P * dL2i * dL2j / (L2 ** 3))
                kc[t, i, j] = w * (phi * (e2 * dg[i] * dg[j] + e1 * hg)
                                   + e1 * phi1 * (dg[i] * dx[j] + dx[i] * dg[j])
                                   + e0 * (phi2 * dx[i] * dx[j] + phi1 * hx))
    return energy
