"""The counting search of :func:`.solver.search` compiled (numba): the same Algorithm 1 over
the same bitmask tables, visiting the same partial orderings in the same order, for the one
case the statistics of S7.5 need (every solution counted, none listed, no deadline) and
systems of at most :data:`MAX_H` symbols (int64 masks, and counts of linear extensions by a
dynamic programme over the 2^h subsets, exact in int64 there: h! <= 3.6e6, and a sum over
at most h! leaves). Loaded on first use; compiled once per machine (cached on disk)."""

from __future__ import annotations

import numpy as np
from numba import njit

MAX_H = 10


@njit(cache=True, nogil=True)
def _bit(m):
    """Index of the single set bit of m."""
    i = 0
    while m > 1:
        m >>= 1
        i += 1
    return i


@njit(cache=True, nogil=True)
def _closure(mask, rel):
    """mask with rel[x] added for every x in it (one step of the transitive closure)."""
    out = mask
    m = mask
    while m:
        low = m & -m
        m ^= low
        out |= rel[_bit(low)]
    return out


@njit(cache=True, nogil=True)
def _linear_extensions(down, h, f):
    """Total orders of h symbols compatible with ``down`` (masks of predecessors): f[S] the
    orders of the down-set S, over the subsets in increasing order."""
    full = (1 << h) - 1
    f[:] = 0
    f[0] = 1
    for s in range(full):
        if f[s] == 0:
            continue
        for x in range(h):
            bx = 1 << x
            if s & bx == 0 and down[x] & ~s == 0:
                f[s | bx] += f[s]
    return f[full]


@njit(cache=True, nogil=True)
def count_search(forbid, above, below, h):
    """(partial s_max explored, the root included; solutions) of Algorithm 1 with the
    transitively closed s_min relation (:func:`.solver.search`'s ``visit``, iteratively).
    ``forbid``, ``above``, ``below``: int64 [h, h] masks indexed [B, A]."""
    full = (1 << h) - 1
    up = np.zeros((h + 1, h), np.int64)
    down = np.zeros((h + 1, h), np.int64)
    order = np.zeros(h, np.int64)
    cand = np.zeros(h + 1, np.int64)
    placed = np.zeros(h + 1, np.int64)
    f = np.zeros(1 << h, np.int64)
    explored = 1
    total = 0
    d = 0
    cand[0] = full
    while d >= 0:
        if placed[d] == full:
            total += _linear_extensions(down[d], h, f)
            d -= 1
            continue
        m0 = cand[d]
        if m0 == 0:
            d -= 1
            continue
        bit = m0 & -m0
        cand[d] = m0 ^ bit
        b = _bit(bit)
        free = full & ~placed[d]
        lo = 0
        hi = 0
        ok = True
        for i in range(d):
            a = order[i]
            if forbid[b, a] & free:
                ok = False  # Rule 7
                break
            if above[b, a] & free:
                hi |= 1 << a
            if below[b, a] & free:
                lo |= 1 << a
        if not ok:
            continue
        lc = _closure(lo, down[d])
        hc = _closure(hi, up[d])
        if lc & hc:
            continue  # Rule 8 conflict
        up[d + 1, :] = up[d, :]
        down[d + 1, :] = down[d, :]
        if lc or hc:
            m = lc
            while m:
                low = m & -m
                m ^= low
                up[d + 1, _bit(low)] |= hc | bit
            m = hc
            while m:
                low = m & -m
                m ^= low
                down[d + 1, _bit(low)] |= lc | bit
            up[d + 1, b] = hc
            down[d + 1, b] = lc
        explored += 1
        order[d] = b
        placed[d + 1] = placed[d] | bit
        cand[d + 1] = full & ~placed[d + 1]
        d += 1
    return explored, total


def count(k, h: int) -> tuple[int, int]:
    """:func:`count_search` of :class:`.solver.Constraints` ``k``."""
    return tuple(int(x) for x in count_search(np.array(k.forbid, np.int64),
                                              np.array(k.above, np.int64),
                                              np.array(k.below, np.int64), h))


def warm_up() -> None:
    """Compile (or load from the cache) before anything is timed."""
    z = np.zeros((2, 2), np.int64)
    count_search(z, z, z, 2)
