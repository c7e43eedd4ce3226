"""Sequence statistics of S7.5: which fraction of sequences a hysteron system can play.

Sequences of length n with exactly h distinct symbols are taken up to relabelling, as
restricted-growth strings; there are S(n, h) of them (Stirling numbers of the second kind,
computed exactly with Python integers). Algorithm 3 maps an integer to its sequence, so sampling
integers uniformly samples sequences uniformly.

Metrics (Fig. S24): alpha, the fraction of sampled sequences with a solution; mu, the mean number
of solutions (s_max, s_min) over the playable ones; eta, the mean number of partial orderings
explored by the solver divided by (h!)^2.
"""

from __future__ import annotations

import math
import random
import time
from dataclasses import asdict, dataclass
from functools import lru_cache
from typing import Iterator

from .sequence import DesignError, search

EXHAUSTIVE_LIMIT = 10_000


@lru_cache(maxsize=None)
def _stirling_row(n: int) -> tuple[int, ...]:
    if n == 0:
        return (1,)
    prev = _stirling_row(n - 1)
    row = [0] * (n + 1)
    for h in range(1, n + 1):
        row[h] = h * (prev[h] if h < len(prev) else 0) + prev[h - 1]
    return tuple(row)


def stirling2(n: int, h: int) -> int:
    """S(n, h), exact (eq. 11: S(n,h) = h S(n-1,h) + S(n-1,h-1))."""
    if n < 0 or h < 0:
        raise DesignError(f"S(n, h) needs n, h >= 0, got n={n}, h={h}")
    if h > n:
        return 0
    # build rows bottom-up so a large n never hits the recursion limit
    for k in range(0, n + 1, 256):
        _stirling_row(k)
    return _stirling_row(n)[h]


def generate_sequence(n: int, h: int, i: int) -> list[int]:
    """Algorithm 3: the i-th restricted-growth string of length n with h symbols (iterative)."""
    total = stirling2(n, h)
    if not 0 <= i < total:
        raise DesignError(f"index {i} out of range [0, S({n},{h})-1] = [0, {total - 1}]")
    tail: list[int] = []
    while n > 1 and h > 1:
        sub = stirling2(n - 1, h)
        if i >= h * sub:
            i -= h * sub
            tail.append(h - 1)
            h -= 1
        else:
            hi = i // sub
            i -= hi * sub
            tail.append(hi)
        n -= 1
    return [0] * n + tail[::-1]


def all_sequences(n: int, h: int) -> Iterator[list[int]]:
    """Every restricted-growth string of length n with exactly h symbols, in Algorithm 3 order."""
    for i in range(stirling2(n, h)):
        yield generate_sequence(n, h, i)


def sample_indices(n: int, h: int, samples: int, seed: int | None) -> list[int]:
    """``samples`` distinct uniform integers in [0, S(n,h)) (all of them when fewer exist)."""
    total = stirling2(n, h)
    if samples >= total:
        return list(range(total))
    rng = random.Random(seed)
    picked: set[int] = set()
    while len(picked) < samples:
        picked.add(rng.randrange(total))
    return sorted(picked)


@dataclass
class CellStats:
    n: int
    h: int
    population: int
    sequences: int
    feasible: int
    alpha: float
    mu: float | None
    eta: float | None
    exhaustive: bool
    seconds: float

    def as_json(self) -> dict:
        d = asdict(self)
        d["population"] = int(self.population)
        return d


def evaluate(codes: list[int], h: int, metrics: str = "all") -> tuple[bool, int, int]:
    """(playable, number of solutions, partial orderings explored) for one sequence.

    With ``metrics="alpha"`` the search stops at the first solution (count and explored are
    then not the full ones).
    """
    if metrics == "alpha":
        explored, count, _ = search(codes, h, max_solutions=0, count=False, stop_at_first=True)
    else:
        explored, count, _ = search(codes, h, max_solutions=0, count=True)
    return count > 0, count, explored


def cell_stats(
    n: int,
    h: int,
    *,
    exhaustive: bool | None = None,
    samples: int = EXHAUSTIVE_LIMIT,
    seed: int | None = None,
    metrics: str = "all",
) -> CellStats:
    """Metrics for one (n, h) cell; exhaustive by default when S(n, h) <= 10^4.

    ``metrics="alpha"`` computes alpha only (mu and eta are then None), stopping each search
    at its first solution.
    """
    if metrics not in ("all", "alpha"):
        raise DesignError(f"metrics must be 'all' or 'alpha', got {metrics!r}")
    if n < 1 or h < 1 or h > n:
        raise DesignError(f"need 1 <= h <= n, got n={n}, h={h}")
    if samples < 1:
        raise DesignError(f"samples must be >= 1, got {samples}")
    population = stirling2(n, h)
    if exhaustive is None:
        exhaustive = population <= EXHAUSTIVE_LIMIT
    t0 = time.perf_counter()
    if exhaustive:
        indices: Iterator[int] | list[int] = range(population)
    else:
        indices = sample_indices(n, h, samples, seed)
    feasible = 0
    total_solutions = 0
    explored_total = 0
    count = 0
    for i in indices:
        ok, sols, explored = evaluate(generate_sequence(n, h, i), h, metrics)
        count += 1
        feasible += ok
        total_solutions += sols
        explored_total += explored
    seconds = time.perf_counter() - t0
    denom = math.factorial(h) ** 2
    return CellStats(
        n=n,
        h=h,
        population=population,
        sequences=count,
        feasible=feasible,
        alpha=feasible / count,
        mu=(total_solutions / feasible) if feasible and metrics == "all" else None,
        eta=explored_total / count / denom if metrics == "all" else None,
        exhaustive=bool(exhaustive),
        seconds=seconds,
    )
