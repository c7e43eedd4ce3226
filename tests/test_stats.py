"""S7.5: Stirling numbers, Algorithm 3 and the alpha pattern of Fig. S24A."""

import itertools
import math

import pytest

from snapbench.design.sequence import stats
from snapbench.design.sequence.solver import DesignError


def stirling_formula(n, h):
    """Eq. 10 in exact integer arithmetic."""
    s = sum((-1) ** k * math.comb(h, k) * (h - k) ** n for k in range(h + 1))
    assert s % math.factorial(h) == 0
    return s // math.factorial(h)


@pytest.mark.parametrize("n,h", [(9, 6), (10, 4), (14, 5), (30, 12), (200, 100), (1000, 37)])
def test_stirling_exact(n, h):
    assert stats.stirling2(n, h) == stirling_formula(n, h)


def test_stirling_far_beyond_64_bits():
    s = stats.stirling2(300, 150)
    assert s > 2**64 * 10**100
    assert s == stirling_formula(300, 150)
    assert stats.stirling2(10, 4) == 34105


def rgs_brute(n, h):
    out = []
    for w in itertools.product(range(h), repeat=n):
        seen = -1
        ok = True
        for x in w:
            if x > seen + 1:
                ok = False
                break
            seen = max(seen, x)
        if ok and seen == h - 1:
            out.append(list(w))
    return out


@pytest.mark.parametrize("n,h", [(5, 3), (6, 2), (6, 4), (7, 7)])
def test_algorithm3_is_a_bijection_onto_restricted_growth_strings(n, h):
    got = [stats.generate_sequence(n, h, i) for i in range(stats.stirling2(n, h))]
    assert sorted(map(tuple, got)) == sorted(map(tuple, rgs_brute(n, h)))
    assert len(set(map(tuple, got))) == len(got)


def test_algorithm3_huge_index():
    n, h = 120, 40
    top = stats.stirling2(n, h) - 1
    w = stats.generate_sequence(n, h, top)
    assert len(w) == n and len(set(w)) == h
    with pytest.raises(DesignError):
        stats.generate_sequence(n, h, top + 1)


def alpha_exhaustive(n, h):
    return stats.cell_stats(n, h, exhaustive=True, metrics="alpha").alpha


def test_alpha_pattern_exhaustive_to_n10():
    """alpha = 1 for h<=2 and n-2<=h<=n; alpha < 1 exactly at (7,3),(8,3),(8,4) and n>8, 2<h<n-2."""
    for n in range(1, 11):
        for h in range(1, n + 1):
            a = alpha_exhaustive(n, h)
            below = (n, h) in {(7, 3), (8, 3), (8, 4)} or (n > 8 and 2 < h < n - 2)
            assert (a < 1) == below, (n, h, a)


def test_min_alpha_below_half_at_n14_monte_carlo():
    cell = stats.cell_stats(14, 5, exhaustive=False, samples=2000, seed=1, metrics="alpha")
    assert cell.alpha < 0.5


def test_cell_metrics_consistent_with_paper_definitions():
    cell = stats.cell_stats(6, 3, exhaustive=True)
    assert cell.sequences == stats.stirling2(6, 3) == 90
    assert cell.alpha == 1.0
    assert cell.mu > 1 and 0 < cell.eta


def test_monte_carlo_indices_distinct_and_seeded():
    a = stats.sample_indices(20, 8, 500, seed=4)
    assert a == stats.sample_indices(20, 8, 500, seed=4)
    assert len(set(a)) == 500
    assert all(0 <= i < stats.stirling2(20, 8) for i in a)


def test_the_compiled_counting_search_is_the_search():
    """The compiled path (every solution counted, none listed) explores and counts exactly
    what the Python search does, on random sequences up to its symbol limit, and both
    agree with brute force on small ones."""
    import random

    from oracles import rule5_pairs
    from snapbench.design.sequence import solver

    rng = random.Random(7)
    for trial in range(300):
        h = rng.randint(1, solver.KERNEL_MAX_H)
        n = rng.randint(h, 3 * h)
        w = list(range(h)) + [rng.randrange(h) for _ in range(n - h)]
        rng.shuffle(w)
        _, codes = solver.encode(w)
        fast = solver.search(codes, h, max_solutions=0, count=True)[:2]
        slow = solver.search(codes, h, max_solutions=0, count=True, deadline=1e18)[:2]
        assert fast == slow, (w, fast, slow)
        if h <= 4 and trial % 5 == 0:
            assert fast[1] == len(rule5_pairs(w))
