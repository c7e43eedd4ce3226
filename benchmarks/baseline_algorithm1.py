"""Baseline: a plain transcription of the paper's Algorithm 1 (S7.3), kept for benchmarks.

It follows the pseudocode line by line: a lookup table of sets built by scanning the subwords
w_A^B, the sets S_A copied at every recursion, and s_min enumerated at every leaf. The only
fixes are those the pseudocode needs to be runnable (0-based loops, the leaf enumeration).
Do not optimise this file: it is the yardstick the fast solver is measured against.
"""

from __future__ import annotations

import copy


def lookup_table(w):
    """table[(A, B)] = list of the symbol sets inside each w_A^B."""
    symbols = sorted(set(w), key=w.index)
    table = {}
    for a in symbols:
        for b in symbols:
            subs = []
            for i, x in enumerate(w):
                if x != a:
                    continue
                for j in range(i + 1, len(w)):
                    if w[j] == b:
                        subs.append(set(w[i + 1 : j]))
                        break
                    if w[j] == a:
                        break
            table[(a, b)] = subs
    return table


def compatible_s_min(symbols, S):
    """All orderings where every element of S[A] lies above A."""
    out = []

    def rec(prefix, rest):
        if not rest:
            out.append(list(prefix))
            return
        for a in rest:
            # a may come next if it is not required above any remaining element
            if any(a in S[b] for b in rest if b != a):
                continue
            rec(prefix + [a], [x for x in rest if x != a])

    rec([], list(symbols))
    return out


class Counter:
    calls = 0


def get_ordering(w, table, symbols, s_max=None, S=None, counter=None):
    if s_max is None:
        s_max = []
    if S is None:
        S = {a: set() for a in symbols}
    if counter is not None:
        counter.calls += 1
    phi = []
    if len(s_max) == len(symbols):
        for s_min in compatible_s_min(symbols, S):
            phi.append((list(s_max), s_min))
        return phi
    for B in symbols:
        if B in s_max:
            continue
        can_be_next = True
        S_next = copy.deepcopy(S)
        for A in s_max:
            for C in symbols:
                if C in s_max:
                    continue
                # Rule 7
                if C != B and any(C in sub for sub in table[(A, B)]):
                    can_be_next = False
                # Rule 8 (I)
                if C != B and table[(A, C)] and not all(B in sub for sub in table[(A, C)]):
                    S_next[B] = S_next[B] | {A} | S_next[A]
                    if B in S_next[B]:
                        can_be_next = False
                # Rule 8 (II)
                if table[(C, B)] and not all(A in sub for sub in table[(C, B)]):
                    S_next[A] = S_next[A] | {B} | S_next[B]
                    if A in S_next[A]:
                        can_be_next = False
        if can_be_next:
            phi += get_ordering(w, table, symbols, s_max + [B], S_next, counter)
    return phi


def solve(w):
    """(explored, solutions) for sequence ``w``."""
    symbols = sorted(set(w), key=w.index)
    counter = Counter()
    sols = get_ordering(w, lookup_table(w), symbols, counter=counter)
    return counter.calls, sols
