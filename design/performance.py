"""A performance on measured actuators (S7.4, S8): can their thresholds play the melody, and at
which pressures.

Two checks stand between measured thresholds and a valve that moves:

* **qualitative**: the measured orderings (actuators sorted by p_max and by p_min) must be
  able to play the melody (#2's solver and signal generator). If they cannot, the orderings
  that can are searched for the one closest to the measured (fewest pairs swapped), and the
  swapped pairs are named with their measured pressures;
* **quantitative**: every step of the symbolic signal becomes a pressure. ``("up", X)`` is set
  between p_max of X and the next p_max above it, ``("down", X)`` between p_min of X and the
  next p_min below it (the signal's steps are guaranteed rises and falls: only thresholds of
  one kind need separating). Each threshold keeps a margin of ``max(gap / 2, k sigma)``
  (sigma: its measured spread over cycles; gap: the paper's 1.8 kPa minimum), so two
  neighbours closer than their margins together cannot be separated, and a level outside the
  supply's range (below 0 kPa: a vacuum; above the valve's ceiling) cannot be made. Either
  refuses the performance with the reason.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Sequence

from .sequence.signal import make_signal
from .sequence.solver import DesignError, explain_unplayable, solve


class Refused(Exception):
    """The measured actuators cannot play this melody (the CLI exits 1, the reason on
    stderr); nothing has moved."""


@dataclass(frozen=True)
class Measured:
    """One actuator's measured thresholds (kPa) and their spread over cycles (kPa)."""

    p_max: float
    p_min: float
    p_max_std: float = 0.0
    p_min_std: float = 0.0


def orderings(th: dict[str, Measured]) -> tuple[list[str], list[str]]:
    """(s_max, s_min): the actuators by ascending measured p_max and p_min."""
    return (sorted(th, key=lambda n: th[n].p_max), sorted(th, key=lambda n: th[n].p_min))


def check_orderings(notes: Sequence[str], th: dict[str, Measured]):
    """The symbolic signal the measured orderings play ``notes`` with; Refused naming the
    actuators out of order (and by how much) when they cannot."""
    missing = sorted(set(notes) - set(th))
    if missing:
        raise Refused(f"the melody needs {', '.join(missing)}, which the piano has no "
                      f"characterised actuator for (it has {', '.join(sorted(th))})")
    used = {n: th[n] for n in dict.fromkeys(notes)}
    s_max, s_min = orderings(used)
    try:
        return make_signal(list(notes), s_max, s_min), s_max, s_min
    except DesignError:
        pass
    why = explain_unplayable(list(notes))
    if why is not None:
        raise Refused("no actuators can play this melody: " + why.splitlines()[0] + " "
                      + why.splitlines()[1])
    sols = solve(list(notes), max_solutions=500).solutions
    best = min(sols, key=lambda s: len(_swaps(s.s_max, s_max)) + len(_swaps(s.s_min, s_min)))
    parts = []
    for kind, want, got in (("p_max", best.s_max, s_max), ("p_min", best.s_min, s_min)):
        for a, b in _swaps(want, got):
            va, vb = getattr(used[a], kind), getattr(used[b], kind)
            parts.append(f"{kind} of {a} ({va:.2f} kPa) must be below {b}'s ({vb:.2f} kPa), "
                         f"{va - vb:.2f} kPa the other way")
    raise Refused(f"the measured orderings (s_max {' < '.join(s_max)}; s_min "
                  f"{' < '.join(s_min)}) cannot play this melody; the nearest that can needs: "
                  + "; ".join(parts))


def _swaps(want: list, got: list) -> list[tuple]:
    """Pairs (a, b) that ``want`` orders a before b and ``got`` b before a."""
    pos = {x: i for i, x in enumerate(got)}
    return [(a, b) for i, a in enumerate(want) for b in want[i + 1:] if pos[a] > pos[b]]


def place_levels(steps, th: dict[str, Measured], *, gap_kpa: float = 1.8, k_sigma: float = 3.0,
                 low_kpa: float = 0.0, high_kpa: float = 60.0) -> list[float]:
    """The pressure (kPa) of every symbolic step, or Refused (see the module docstring)."""
    names = sorted({x for _, x in steps})
    sub = {n: th[n] for n in names}
    s_max, s_min = orderings(sub)

    def margin(n, kind):
        std = getattr(sub[n], f"{kind}_std") or 0.0
        return max(gap_kpa / 2, k_sigma * std)

    def window(x, kind, order):
        i = order.index(x)
        v = getattr(sub[x], kind)
        m = margin(x, kind)
        if kind == "p_max":
            lo = v + m
            if i + 1 < len(order):
                y = order[i + 1]
                hi = getattr(sub[y], kind) - margin(y, kind)
                if hi < lo:
                    raise Refused(
                        f"p_max of {x} ({v:.2f} kPa) and {y} ({getattr(sub[y], kind):.2f} kPa) "
                        f"are {getattr(sub[y], kind) - v:.2f} kPa apart: too close to separate "
                        f"(they need {m + margin(y, kind):.2f} kPa, their margins together)")
                return lo, hi
            if lo > high_kpa:
                raise Refused(f"raising {x} past its p_max ({v:.2f} kPa) needs {lo:.2f} kPa, "
                              f"above the valve's ceiling {high_kpa:g} kPa")
            return lo, min(high_kpa, v + 2 * m)
        hi = v - m
        if i > 0:
            y = order[i - 1]
            lo = getattr(sub[y], kind) + margin(y, kind)
            if hi < lo:
                raise Refused(
                    f"p_min of {y} ({getattr(sub[y], kind):.2f} kPa) and {x} ({v:.2f} kPa) "
                    f"are {v - getattr(sub[y], kind):.2f} kPa apart: too close to separate "
                    f"(they need {m + margin(y, kind):.2f} kPa, their margins together)")
            return lo, hi
        if hi < low_kpa:
            raise Refused(f"resetting {x} needs the supply below its p_min ({v:.2f} kPa) by "
                          f"{m:.2f} kPa, i.e. {hi:.2f} kPa: a vacuum the valve cannot make "
                          f"(its range is {low_kpa:g} to {high_kpa:g} kPa)")
        return max(low_kpa, v - 2 * m), hi

    out = []
    for kind, x in steps:
        if kind not in ("up", "down"):
            raise DesignError(f"unknown step kind {kind!r}")
        lo, hi = window(x, "p_max" if kind == "up" else "p_min",
                        s_max if kind == "up" else s_min)
        out.append(0.5 * (lo + hi))
    return out


def plan_performance(notes: Sequence[str], th: dict[str, Measured], **kw):
    """(signal, levels of the preparation's and then the performance's steps, s_max, s_min)
    for measured actuators; Refused before anything moves."""
    sig, s_max, s_min = check_orderings(notes, th)
    steps = list(sig.preparation) + list(sig.performance)
    return sig, place_levels(steps, th, **kw), s_max, s_min
