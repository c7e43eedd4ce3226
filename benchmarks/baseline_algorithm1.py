"""Baseline: a plain transcription of the paper's Algorithm 1 (S7.3), kept for benchmarks.

It follows the pseudocode line by line, with what S7.3 itself prescribes: the binary lookup
table ("for any three actuators A, B and C ... whether w_A^B contains C"), built once per
sequence by scanning the subwords w_A^B, so that each test of lines 14, 17 and 22 is one
lookup; the sets S_A copied (shallowly: line 10's S^{i+1} <- S^i, each S_A replaced, never
changed in place) at every recursion; and s_min enumerated at every leaf. The only other
fixes are those the pseudocode needs to be runnable (0-based loops, the leaf enumeration).
Do not optimise this file further: it is the yardstick the fast solver is measured against.
"""

from __future__ import annotations


def lookup_table(w):
    """The binary lookup table: ``table[(A, B)] = (exists, in_one, in_all)``: whether any
    subword w_A^B exists, the actuators C inside at least one of them, and those inside all
    of them."""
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
            table[(a, b)] = (bool(subs), set().union(*subs),
                             set.intersection(*subs) if subs else set())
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
        S_next = dict(S)
        for A in s_max:
            for C in symbols:
                if C in s_max:
                    continue
                # Rule 7
                if C != B and C in table[(A, B)][1]:
                    can_be_next = False
                # Rule 8 (I)
                if C != B and table[(A, C)][0] and B not in table[(A, C)][2]:
                    S_next[B] = S_next[B] | {A} | S_next[A]
                    if B in S_next[B]:
                        can_be_next = False
                # Rule 8 (II)
                if table[(C, B)][0] and A not in table[(C, B)][2]:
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
