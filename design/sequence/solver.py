"""Qualitative sequence design (paper S7.2-S7.3): which threshold orderings play a sequence.

A system of h hysterons is described by two orderings: ``s_max`` (actuators by ascending p_max)
and ``s_min`` (by ascending p_min). :func:`solve` finds every pair that can play a sequence ``w``
after some preparation (Rule 5), counting them exactly.

Internally symbols are integers ``0..h-1`` (order of first appearance) and sets of symbols are
Python ``int`` bitmasks, so the lookup tables and the search cost a few machine words per step
whatever the sequence length.
"""

from __future__ import annotations

import math
import sys
from time import perf_counter

from dataclasses import dataclass, field
from functools import lru_cache
from typing import Hashable, Iterator, Sequence

from ...errors import InputError


class DesignError(InputError):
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
    """Per-pair masks driving Rules 7 and 8 of Algorithm 1, indexed ``[B][A]``.

    For ``A`` already in the partial s_max and ``B`` appended next, with ``free`` the mask of
    symbols not yet in s_max (B included):

    * Rule 7: ``forbid[B][A] & free`` nonzero -> B cannot come next (a w_A^B holds a higher C).
    * Rule 8 (I): ``above[B][A] & free`` nonzero -> A above B in s_min.
    * Rule 8 (II): ``below[B][A] & free`` nonzero -> A below B in s_min.
    """

    h: int
    forbid: list[list[int]]
    above: list[list[int]]
    below: list[list[int]]


def build_constraints(t: Tables) -> Constraints:
    h = t.h
    full = (1 << h) - 1
    forbid = [[t.some[a][b] for a in range(h)] for b in range(h)]
    above = [[0] * h for _ in range(h)]
    below = [[0] * h for _ in range(h)]
    for x in range(h):
        for y in range(h):
            if not t.exists[x][y]:
                continue
            lacks = full & ~t.every[x][y] & ~(1 << x) & ~(1 << y)
            bit_y = 1 << y
            bit_x = 1 << x
            m = lacks
            while m:
                low = m & -m
                m ^= low
                z = low.bit_length() - 1
                if x != y:
                    # (I) with A=x, C=y, B=z: A<B<C in s_max and A<B in s_min needs B in
                    # every w_A^C, so a w_A^C lacking B forces A above B
                    above[z][x] |= bit_y
                # (II) with C=x, B=y, A=z: A<B<=C in s_max and A>B in s_min needs A in every
                # w_C^B, so a w_C^B lacking A forces A below B
                below[y][z] |= bit_x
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
    count_exact: bool = True  # False: solution_count is a lower bound (the count ran out of time)

    @property
    def feasible(self) -> bool:
        return self.solution_count > 0


def count_linear_extensions(down: Sequence[int], h: int) -> int:
    """Number of total orders of ``h`` symbols compatible with ``down`` (mask of predecessors).

    Forward dynamic programme over the down-sets (ideals) of the poset, layer by layer: exact
    with Python integers, and as cheap as the poset is constrained. Results are memoised on the
    poset, which recurs across the leaves of one search and across sequences.
    """
    return _count_le(tuple(down), h)


class _CountTimeout(Exception):
    pass


_LE_DEADLINE: list = [None]  # a perf_counter() time that ends a long count (see search)


@lru_cache(maxsize=1 << 16)
def _count_le(down: tuple[int, ...], h: int) -> int:
    up = [0] * h
    for x in range(h):
        m = down[x]
        while m:
            low = m & -m
            m ^= low
            up[low.bit_length() - 1] |= 1 << x
    memo: dict[int, int] = {0: 1}

    def count(rem: int) -> int:
        got = memo.get(rem)
        if got is not None:
            return got
        # split into connected components of the comparability graph: independent parts
        # interleave freely, so the count is a multinomial times the parts' counts
        low = rem & -rem
        comp = low
        frontier = low
        while frontier:
            b = frontier & -frontier
            frontier ^= b
            x = b.bit_length() - 1
            new = (up[x] | down[x]) & rem & ~comp
            comp |= new
            frontier |= new
        if comp != rem:
            rest = rem & ~comp
            a, b = comp.bit_count(), rest.bit_count()
            total = math.comb(a + b, a) * count(comp) * count(rest)
        else:
            total = 0
            m = rem
            while m:
                b = m & -m
                m ^= b
                if down[b.bit_length() - 1] & rem:
                    continue
                total += count(rem & ~b)
        memo[rem] = total
        if not len(memo) & 1023 and _LE_DEADLINE[0] is not None \
                and perf_counter() > _LE_DEADLINE[0]:
            raise _CountTimeout  # a poset with too many down-sets to count in time
        return total

    return count((1 << h) - 1)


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


MAX_SYMBOLS = 500  # the search recurses once per actuator
KERNEL_MAX_H = 10  # counting searches up to this many symbols run compiled (_kernel.MAX_H)


class _Stop(Exception):
    pass


class SearchLimit(RuntimeError):
    """The search passed its deadline before finishing."""


def search(
    codes: Sequence[int],
    h: int,
    *,
    max_solutions: int = 100,
    count: bool = True,
    stop_at_first: bool = False,
    constraints: Constraints | None = None,
    deadline: float | None = None,
    count_deadline: float | None = None,
    exact: list | None = None,
) -> tuple[int, int, list[tuple[list[int], list[int]]]]:
    """Algorithm 1 with bitmask state and a transitively closed s_min relation.

    ``deadline`` (a ``time.perf_counter()`` value) makes the search raise SearchLimit once
    passed; it is checked every 4096 partial orderings. ``count_deadline`` instead ends the
    counting there: the search goes on only as far as listing needs, the count returned is then
    a lower bound, and ``exact`` (a list) receives False.

    Returns ``(explored, solution_count, listed)`` where ``explored`` counts the partial
    s_max visited (the root included, as GETORDERING calls in the paper) and ``listed`` holds up
    to ``max_solutions`` pairs of integer orderings. With ``count=False`` the count is the number
    of complete s_max reached (each has at least one s_min); ``stop_at_first`` ends at the first.

    Appending B to the partial s_max forces some placed A below B in s_min (set L) and others
    above it (set H). B has no s_min relation yet, so with L and H closed downward and upward
    the only possible cycle is an element in both, and the closure update is one pass.
    """
    if h > MAX_SYMBOLS:
        raise DesignError(f"{h} distinct symbols: at most {MAX_SYMBOLS} are supported")
    k = constraints or build_constraints(build_tables(codes, h))
    if (count and max_solutions == 0 and not stop_at_first and deadline is None
            and count_deadline is None and h <= KERNEL_MAX_H):
        # counting only, no time limit: the same search compiled (S7.5's statistics)
        from . import _kernel

        explored, total = _kernel.count(k, h)
        return explored, total, []
    forbid, above, below = k.forbid, k.above, k.below
    full = (1 << h) - 1
    listed: list[tuple[list[int], list[int]]] = []
    order: list[int] = []
    tally = [1, 0]  # explored (root included), solutions

    # up[x] / down[x]: masks of the symbols that must lie above / below x in s_min
    counting = [count]

    def visit(placed: int, up: list[int], down: list[int]) -> None:
        if placed == full:
            if counting[0]:
                try:
                    tally[1] += _count_le(tuple(down), h)
                except _CountTimeout:
                    counting[0] = False  # the count so far is a lower bound
                    if exact is not None:
                        exact.append(False)
            elif not count:
                tally[1] += 1
            if len(listed) < max_solutions:
                for s_min in linear_extensions(down, h):
                    listed.append((list(order), s_min))
                    if len(listed) >= max_solutions:
                        break
            if stop_at_first:
                raise _Stop
            return
        free = full & ~placed
        placed_list = tuple(order)
        m0 = free
        while m0:
            bit = m0 & -m0
            m0 ^= bit
            b = bit.bit_length() - 1
            fb, ab, bb = forbid[b], above[b], below[b]
            lo = hi = 0
            for a in placed_list:
                if fb[a] & free:
                    break  # Rule 7
                if ab[a] & free:
                    hi |= 1 << a
                if bb[a] & free:
                    lo |= 1 << a
            else:
                lc = lo
                m = lo
                while m:
                    low = m & -m
                    m ^= low
                    lc |= down[low.bit_length() - 1]
                hc = hi
                m = hi
                while m:
                    low = m & -m
                    m ^= low
                    hc |= up[low.bit_length() - 1]
                if lc & hc:
                    continue  # Rule 8 conflict: an actuator both below and above B in s_min
                nup, ndown = up, down
                if lc or hc:
                    nup = up[:]
                    ndown = down[:]
                    m = lc
                    while m:
                        low = m & -m
                        m ^= low
                        nup[low.bit_length() - 1] |= hc | bit
                    m = hc
                    while m:
                        low = m & -m
                        m ^= low
                        ndown[low.bit_length() - 1] |= lc | bit
                    nup[b] = hc
                    ndown[b] = lc
                tally[0] += 1
                if not tally[0] & 1023:
                    now = perf_counter()
                    if deadline is not None and not tally[0] & 4095 and now > deadline:
                        raise SearchLimit(f"search passed its deadline after {tally[0]} "
                                          "orderings")
                    if counting[0] and count_deadline is not None and now > count_deadline:
                        counting[0] = False  # the count so far is a lower bound
                        if exact is not None:
                            exact.append(False)
                    if not counting[0] and count and len(listed) >= max_solutions:
                        raise _Stop
                order.append(b)
                visit(placed | bit, nup, ndown)
                order.pop()

    limit = sys.getrecursionlimit()
    if limit < 2 * h + 100:  # the search and a count of linear extensions recurse per symbol
        sys.setrecursionlimit(2 * h + 100)
    _LE_DEADLINE[0] = count_deadline
    try:
        visit(0, [0] * h, [0] * h)
    except _Stop:
        pass
    finally:
        _LE_DEADLINE[0] = None
    return tally[0], tally[1], listed


def solve(w: Sequence[Hashable], *, max_solutions: int = 100,
          count_budget_s: float | None = None) -> SolveResult:
    """Every (s_max, s_min) that can play ``w`` after some preparation (Rule 5).

    At most ``max_solutions`` solutions are listed. ``solution_count`` is exact unless
    counting would take longer than ``count_budget_s`` (None: no limit): then it is the
    count so far, a lower bound, and ``count_exact`` is False. Listing never waits for the
    count: weakly constrained sequences (many symbols, few repeats) have astronomically many
    solutions, and the first ones are found at once.
    """
    if max_solutions < 0:
        raise DesignError(f"max_solutions must be >= 0, got {max_solutions}")
    alphabet, codes = encode(w)
    exact: list = []
    deadline = None if count_budget_s is None else perf_counter() + count_budget_s
    explored, total, listed = search(codes, len(alphabet), max_solutions=max_solutions,
                                     count_deadline=deadline, exact=exact)
    sols = [Solution([alphabet[i] for i in sm], [alphabet[i] for i in sn]) for sm, sn in listed]
    return SolveResult(list(w), alphabet, explored, total, sols, count_exact=not exact)


def is_playable(codes: Sequence[int], h: int) -> bool:
    """True when some ordering plays ``codes`` (stops at the first one)."""
    _, total, _ = search(codes, h, max_solutions=0, count=False, stop_at_first=True)
    return total > 0


# --- infeasible sequences: a small witness and the rule it breaks -------------------------------


def _window_playable(codes: Sequence[int]) -> bool:
    alphabet, sub = encode(list(codes))
    return is_playable(sub, len(alphabet))


def shortest_unplayable(codes: Sequence[int]) -> tuple[int, int] | None:
    """(start, stop) of a shortest unplayable window ``codes[start:stop]``, or None.

    Playability is inherited by sub-windows, so the shortest unplayable prefix (binary search)
    ends the first witness; its shortest unplayable suffix (binary search) is inclusion-minimal.
    Shorter windows elsewhere are then looked for length by length.
    """
    n = len(codes)
    if _window_playable(codes):
        return None
    lo, hi = 1, n  # smallest stop with codes[:stop] unplayable
    while lo < hi:
        mid = (lo + hi) // 2
        if _window_playable(codes[:mid]):
            lo = mid + 1
        else:
            hi = mid
    stop = lo
    lo, hi = 0, stop - 1  # largest start with codes[start:stop] unplayable
    while lo < hi:
        mid = (lo + hi + 1) // 2
        if _window_playable(codes[mid:stop]):
            hi = mid - 1
        else:
            lo = mid
    best = (lo, stop)
    length = stop - lo - 1
    while length >= 3:
        hit = next(
            (s for s in range(0, n - length + 1) if not _window_playable(codes[s : s + length])),
            None,
        )
        if hit is None:
            break
        best = (hit, hit + length)
        length -= 1
    return best


def _words(seq: Sequence) -> str:
    return " ".join(map(str, seq))


def explain_unplayable(w: Sequence[Hashable]) -> str | None:
    """Human-readable reason why no ordering plays ``w``, or None when it is playable."""
    alphabet, codes = encode(w)
    span = shortest_unplayable(codes)
    if span is None:
        return None
    start, stop = span
    part = list(w)[start:stop]
    sub_alpha, sub = encode(part)
    h = len(sub_alpha)
    t = build_tables(sub, h)
    k = build_constraints(t)
    lines = [
        "no ordering of the snapping thresholds can play this sequence.",
        f"Shortest unplayable passage: notes {start + 1}-{stop} of {len(codes)}: {_words(part)}",
    ]
    import itertools

    rule6 = 0
    cycles = 0
    example = None
    # classify every p_max order for small passages; beyond 7 symbols only the first 5040
    for perm in itertools.islice(itertools.permutations(range(h)), 5040):
        reason = _why_fails(perm, t, k, sub_alpha)
        if reason[0] == "rule6":
            rule6 += 1
        else:
            cycles += 1
        if example is None or (reason[0] == "cycle" and example[1][0] == "rule6"):
            example = (perm, reason)
    lines.append(
        f"{'Each' if h <= 7 else 'Among the first'} of the {rule6 + cycles} possible p_max "
        f"orders fails: {rule6} because a note "
        f"would sound uninvited on the way up (Rule 6: between a note and a later, higher one "
        f"the melody may not hold a note higher than both), {cycles} because the p_min order "
        f"would have to contradict itself (Rules 2-4)."
    )
    perm, reason = example
    lines.append(f"Example, p_max order {_words(sub_alpha[x] for x in perm)}: {reason[1]}")
    return "\n".join(lines)


def _why_fails(perm, t: Tables, k: Constraints, names) -> tuple[str, str]:
    h = len(perm)
    pos = {x: i for i, x in enumerate(perm)}
    # Rule 6: A < B < C in s_max and some w_A^B contains C
    for a in range(h):
        for b in range(h):
            if a == b or pos[a] >= pos[b]:
                continue
            higher = [c for c in range(h) if pos[c] > pos[b] and (t.some[a][b] >> c) & 1]
            if higher:
                c = higher[0]
                return "rule6", (
                    f"going from {names[a]} up to {names[b]} passes p_max of {names[c]}, "
                    f"which sounds, but the melody has {names[a]} ... {names[b]} without it."
                )
    # s_min requirements with reasons
    edges: dict[tuple[int, int], str] = {}
    for i in range(h):
        for j in range(i + 1, h):
            a, b = perm[i], perm[j]
            free = 0
            for x in perm[j:]:
                free |= 1 << x
            if k.above[b][a] & free:
                c = (k.above[b][a] & free & -(k.above[b][a] & free)).bit_length() - 1
                edges[(b, a)] = (
                    f"p_min {names[a]} > p_min {names[b]} (else every {names[a]}...{names[c]} "
                    f"passage would have to contain {names[b]}, Rule 2)"
                )
            if k.below[b][a] & free:
                c = (k.below[b][a] & free & -(k.below[b][a] & free)).bit_length() - 1
                edges[(a, b)] = (
                    f"p_min {names[a]} < p_min {names[b]} (else every {names[c]}...{names[b]} "
                    f"passage would have to contain {names[a]}, Rule {4 if c == b else 3})"
                )
    # find a cycle in the "lo < hi" graph
    succ: dict[int, list[int]] = {x: [] for x in range(h)}
    for lo, hi in edges:
        succ[lo].append(hi)
    state = [0] * h
    path: list[int] = []

    def dfs(x: int) -> list[int] | None:
        state[x] = 1
        path.append(x)
        for y in succ[x]:
            if state[y] == 1:
                return path[path.index(y) :] + [y]
            if state[y] == 0:
                found = dfs(y)
                if found:
                    return found
        state[x] = 2
        path.pop()
        return None

    for x in range(h):
        if state[x] == 0:
            cyc = dfs(x)
            if cyc:
                why = "; ".join(edges[(cyc[i], cyc[i + 1])] for i in range(len(cyc) - 1))
                return "cycle", f"it needs {why}, which cannot all hold."
    return "cycle", "the p_min requirements contradict each other."
