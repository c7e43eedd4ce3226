"""Solver speed: fast Algorithm 1 vs the plain transcription vs brute force, side by side.

Exhaustive cell (n, h) = (9, 6): every one of the S(9,6) = 2646 sequences is solved by both
solvers (the fast one's counting search compiled, design/sequence/_kernel.py, loaded before
the clock starts; the baseline is the fair transcription, baseline_algorithm1.py), with alpha, mu and eta computed from each; results must agree exactly. Brute force
(checking Rule 5 on all (h!)^2 = 518,400 ordering pairs) is timed on a few sequences only and
compared per sequence.

    ./dev bench bench_solver [--brute 3]
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time

sys.path.insert(0, os.path.dirname(__file__))
sys.path.insert(0, os.path.join(os.path.dirname(__file__), "..", "tests"))

import baseline_algorithm1 as baseline  # noqa: E402
from oracles import rule5_pairs  # noqa: E402

from snapbench.design.sequence import stats


def metrics(results, h):
    feasible = sum(1 for _, c in results if c)
    total = sum(c for _, c in results)
    explored = sum(e for e, _ in results)
    return feasible / len(results), total / feasible, explored / len(results) / math.factorial(h) ** 2


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--n", type=int, default=9)
    ap.add_argument("--h", type=int, default=6)
    ap.add_argument("--brute", type=int, default=3, help="sequences for the brute-force timing")
    args = ap.parse_args()
    n, h = args.n, args.h
    seqs = list(stats.all_sequences(n, h))
    from snapbench.design.sequence import _kernel

    _kernel.warm_up()  # compiled once per machine (numba's disk cache), not per run

    t0 = time.perf_counter()
    fast = []
    for w in seqs:
        ok, count, explored = stats.evaluate(w, h)
        fast.append((explored, count))
    t_fast = time.perf_counter() - t0

    t0 = time.perf_counter()
    slow = []
    for w in seqs:
        explored, sols = baseline.solve(w)
        slow.append((explored, len(sols)))
    t_slow = time.perf_counter() - t0

    assert [c for _, c in fast] == [c for _, c in slow], "solution counts differ"
    assert [e for e, _ in fast] == [e for e, _ in slow], "explored counts differ"
    a, mu, eta = metrics(fast, h)

    picks = seqs[:: max(1, len(seqs) // max(1, args.brute))][: args.brute]
    t0 = time.perf_counter()
    for w in picks:
        assert len(rule5_pairs(w)) == stats.evaluate(w, h)[1], "brute force disagrees"
    t_brute = (time.perf_counter() - t0) / len(picks)
    per_fast = t_fast / len(seqs)
    per_slow = t_slow / len(seqs)

    print(f"# solver benchmark, exhaustive (n, h) = ({n}, {h}): {len(seqs)} sequences")
    print(f"# machine: {platform.processor() or platform.machine()}, {os.cpu_count()} cores, "
          f"Python {platform.python_version()}")
    print(f"# alpha = {a:.6f}, mu = {mu:.4f}, eta = {eta:.4g} (identical for both solvers)")
    print()
    print("| solver | per sequence | ratio to fast |")
    print("|---|---|---|")
    print(f"| fast (snapbench.design.sequence.solver) | {per_fast * 1e6:.0f} us | 1.0 |")
    print(f"| plain transcription of Algorithm 1 | {per_slow * 1e6:.0f} us | "
          f"{per_slow / per_fast:.1f} |")
    print(f"| brute force over (h!)^2 pairs ({len(picks)} seqs) | {t_brute * 1e6:.0f} us | "
          f"{t_brute / per_fast:.0f} |")
    print()
    print(f"speedup over the transcription, whole cell: {t_slow / t_fast:.1f}x")


if __name__ == "__main__":
    main()
