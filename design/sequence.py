"""Qualitative sequence design (paper S7.2-S7.3): which threshold orderings play a sequence.

A system of h hysterons is described by two orderings: ``s_max`` (actuators by ascending p_max)
and ``s_min`` (by ascending p_min). :func:`solve` finds every pair that can play a sequence ``w``
after some preparation (Rule 5), counting them exactly.

Internally symbols are integers ``0..h-1`` (order of first appearance) and sets of symbols are
Python ``int`` bitmasks, so the lookup tables and the search cost a few machine words per step
whatever the sequence length.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Hashable, Iterator, Sequence


class DesignError(ValueError):
    """Bad input to a design function (the CLI maps it to exit status 2)."""


def encode(w: Sequence[Hashable]) -> tuple[list[Hashable], list[int]]:
    """Map a sequence of symbols to integers in order of first appearance.

    Returns ``(alphabet, codes)`` with ``alphabet[codes[i]] == w[i]``.
    """
    if len(w) == 0:
        raise DesignError("the sequence is empty: give at least one note")
    index: dict[Hashable, int] = {}
    codes = []
    for s in w:
        if s not in index:
            index[s] = len(index)
        codes.append(index[s])
    return list(index), codes


@dataclass(frozen=True)
class Tables:
    """Lookup tables over the subwords w_A^B of one sequence (S7.2 notation).

    ``exists[a][b]``: some w_a^b exists. ``some[a][b]`` / ``every[a][b]``: bitmask of the
    symbols strictly inside at least one / every w_a^b (``every`` is 0 where none exists).
    """

    h: int
    exists: list[list[bool]]
    some: list[list[int]]
    every: list[list[int]]


def build_tables(codes: Sequence[int], h: int) -> Tables:
    """One pass over ``codes``: O(n * depth) with a move-to-front recency list.

    The symbols seen since the last occurrence of ``a`` are exactly those more recent than ``a``
    in the recency list, so each w_a^b ending at the current ``b`` is read off the list prefix.
    """
    exists = [[False] * h for _ in range(h)]
    some = [[0] * h for _ in range(h)]
    every = [[-1] * h for _ in range(h)]
    recency: list[int] = []  # most recent first
    for b in codes:
        inside = 0
        for a in recency:
            if a == b:
                # w_b^b: everything more recent than the previous b
                exists[b][b] = True
                some[b][b] |= inside
                every[b][b] &= inside
                break
            # a is more recent than b (or b never seen): the span from a to here is a w_a^b
            exists[a][b] = True
            some[a][b] |= inside
            every[a][b] &= inside
            inside |= 1 << a
        if recency and recency[0] == b:
            continue
        if b in recency:
            recency.remove(b)
        recency.insert(0, b)
    for a in range(h):
        for b in range(h):
            if not exists[a][b]:
                every[a][b] = 0
    return Tables(h, exists, some, every)


@dataclass(frozen=True)
class Constraints:
    """Per-pair masks driving Rules 7 and 8 of Algorithm 1.

    For ``A`` already in the partial s_max and ``B`` appended next, with ``free`` the mask of
    symbols not yet in s_max (B included):

    * Rule 7: ``forbid[A][B] & free`` nonzero -> B cannot come next (a w_A^B holds a higher C).
    * Rule 8 (I): ``above[A][B] & free`` nonzero -> A above B in s_min.
    * Rule 8 (II): ``below[A][B] & free`` nonzero -> A below B in s_min.
    """

    h: int
    forbid: list[list[int]]
    above: list[list[int]]
    below: list[list[int]]


def build_constraints(t: Tables) -> Constraints:
    h = t.h
    forbid = [[0] * h for _ in range(h)]
    above = [[0] * h for _ in range(h)]
    below = [[0] * h for _ in range(h)]
    for a in range(h):
        for b in range(h):
            if a == b:
                continue
            forbid[a][b] = t.some[a][b] & ~(1 << b)
            m1 = 0
            m2 = 0
            bit_a, bit_b = 1 << a, 1 << b
            for c in range(h):
                # (I) A<B<C in s_max and A<B in s_min needs B inside every w_A^C
                if c != b and c != a and t.exists[a][c] and not (t.every[a][c] & bit_b):
                    m1 |= 1 << c
                # (II) A<B<=C in s_max and A>B in s_min needs A inside every w_C^B
                if c != a and t.exists[c][b] and not (t.every[c][b] & bit_a):
                    m2 |= 1 << c
            above[a][b] = m1
            below[a][b] = m2
    return Constraints(h, forbid, above, below)


@dataclass
class Solution:
    """One playable system: orderings as lists of symbols, ascending threshold."""

    s_max: list[Hashable]
    s_min: list[Hashable]


@dataclass
class SolveResult:
    sequence: list[Hashable]
    alphabet: list[Hashable]
    explored: int
    solution_count: int
    solutions: list[Solution] = field(default_factory=list)

    @property
    def feasible(self) -> bool:
        return self.solution_count > 0


def _add_edge(lo: int, hi: int, up: list[int], down: list[int]) -> bool:
    """Record ``lo < hi`` in s_min in transitively closed form; False on a cycle.

    ``up[x]`` is the mask of symbols that must lie above x, ``down[x]`` those below.
    """
    if (up[hi] >> lo) & 1 or lo == hi:
        return False
    if (up[lo] >> hi) & 1:
        return True
    lows = down[lo] | (1 << lo)
    highs = up[hi] | (1 << hi)
    m = lows
    while m:
        x = (m & -m).bit_length() - 1
        m &= m - 1
        up[x] |= highs
    m = highs
    while m:
        x = (m & -m).bit_length() - 1
        m &= m - 1
        down[x] |= lows
    return True


def count_linear_extensions(down: Sequence[int], h: int) -> int:
    """Number of total orders of ``h`` symbols compatible with ``down`` (mask of predecessors).

    Dynamic programme over the down-sets of the poset (exact, Python integers).
    """
    full = (1 << h) - 1
    memo: dict[int, int] = {0: 1}
    # iterative DFS over remaining-sets to avoid recursion limits
    stack = [full]
    while stack:
        rem = stack[-1]
        if rem in memo:
            stack.pop()
            continue
        total = 0
        pending = False
        m = rem
        while m:
            x = (m & -m).bit_length() - 1
            m &= m - 1
            if down[x] & rem & ~(1 << x):
                continue
            sub = rem & ~(1 << x)
            v = memo.get(sub)
            if v is None:
                stack.append(sub)
                pending = True
            elif not pending:
                total += v
        if not pending:
            memo[rem] = total
            stack.pop()
    return memo[full]


def linear_extensions(down: Sequence[int], h: int) -> Iterator[list[int]]:
    """Yield the compatible total orders (ascending), smallest symbol first at each choice."""
    order: list[int] = []
    full = (1 << h) - 1

    def rec(rem: int) -> Iterator[list[int]]:
        if rem == 0:
            yield list(order)
            return
        m = rem
        while m:
            x = (m & -m).bit_length() - 1
            m &= m - 1
            if down[x] & rem:
                continue
            order.append(x)
            yield from rec(rem & ~(1 << x))
            order.pop()

    yield from rec(full)


def search(
    codes: Sequence[int],
    h: int,
    *,
    max_solutions: int = 100,
    count: bool = True,
    stop_at_first: bool = False,
    constraints: Constraints | None = None,
) -> tuple[int, int, list[tuple[list[int], list[int]]]]:
    """Algorithm 1 with bitmask state and a transitively closed s_min relation.

    Returns ``(explored, solution_count, listed)`` where ``explored`` counts the partial
    s_max visited (the root included, as GETORDERING calls in the paper) and ``listed`` holds up
    to ``max_solutions`` pairs of integer orderings. With ``count=False`` the count is the number
    of complete s_max reached (each has at least one s_min); ``stop_at_first`` ends at the first.
    """
    k = constraints or build_constraints(build_tables(codes, h))
    forbid, above, below = k.forbid, k.above, k.below
    full = (1 << h) - 1
    total = 0
    listed: list[tuple[list[int], list[int]]] = []
    order: list[int] = []
    # explicit stack of (placed_mask, up, down, next candidate index)
    stack: list[tuple[int, list[int], list[int], int]] = [(0, [0] * h, [0] * h, 0)]
    explored = 1
    while stack:
        placed, up, down, start = stack[-1]
        if placed == full:
            stack.pop()
            if count:
                n_min = count_linear_extensions(down, h)
            else:
                n_min = 1
            total += n_min
            if len(listed) < max_solutions:
                for s_min in linear_extensions(down, h):
                    listed.append((list(order), s_min))
                    if len(listed) >= max_solutions:
                        break
            if stop_at_first:
                return explored, total, listed
            order.pop()
            continue
        free = full & ~placed
        advanced = False
        for b in range(start, h):
            if (placed >> b) & 1:
                continue
            ok = True
            m = placed
            while m:
                a = (m & -m).bit_length() - 1
                m &= m - 1
                if forbid[a][b] & free:
                    ok = False
                    break
            if not ok:
                continue
            nup = list(up)
            ndown = list(down)
            m = placed
            while m and ok:
                a = (m & -m).bit_length() - 1
                m &= m - 1
                if above[a][b] & free:
                    ok = _add_edge(b, a, nup, ndown)
                if ok and below[a][b] & free:
                    ok = _add_edge(a, b, nup, ndown)
            if not ok:
                continue
            stack[-1] = (placed, up, down, b + 1)
            stack.append((placed | (1 << b), nup, ndown, 0))
            order.append(b)
            explored += 1
            advanced = True
            break
        if not advanced:
            stack.pop()
            if placed:
                order.pop()
    return explored, total, listed


def solve(w: Sequence[Hashable], *, max_solutions: int = 100) -> SolveResult:
    """Every (s_max, s_min) that can play ``w`` after some preparation (Rule 5).

    ``solution_count`` is exact; at most ``max_solutions`` solutions are listed.
    """
    if max_solutions < 0:
        raise DesignError(f"max_solutions must be >= 0, got {max_solutions}")
    alphabet, codes = encode(w)
    explored, total, listed = search(codes, len(alphabet), max_solutions=max_solutions)
    sols = [Solution([alphabet[i] for i in sm], [alphabet[i] for i in sn]) for sm, sn in listed]
    return SolveResult(list(w), alphabet, explored, total, sols)


def is_playable(codes: Sequence[int], h: int) -> bool:
    """True when some ordering plays ``codes`` (stops at the first one)."""
    _, total, _ = search(codes, h, max_solutions=0, count=False, stop_at_first=True)
    return total > 0
