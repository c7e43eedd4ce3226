"""Isochoric thresholds of simulations from the dissipation history (S5.2, the ALLVD method).

In a volume-controlled dynamic simulation an isochoric snap shows as a peak in the rate of
energy dissipated by damping (Abaqus ALLVD). A peak counts as a snap when

* its rate is at least 10x the quasi-static level (the mean rate before the isobaric threshold);
* on both sides there is a dwell: a continuous stretch over at least 2 % of the volume scale
  where the rate stays below half the peak, with the rate never above the peak in between (peaks
  without a dwell between them are one snap; the highest is kept);
* the energy dissipated between its two dwells is at least 1/10 of the largest such energy.

Its start (the isochoric threshold) and end are where the rate falls below 10x the quasi-static
level on either side, or the lowest point between two snaps when it never does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .thresholds import AnalysisError

RATE_FACTOR = 10.0
DWELL_RATE = 0.5
DWELL_SPAN = 0.02
ENERGY_FRACTION = 0.1


@dataclass(frozen=True)
class DissipationSnap:
    v_start_ul: float  # the isochoric threshold
    v_end_ul: float
    dp_kpa: float | None
    du: float | None  # change of internal energy (ALLIE) over the snap, input units
    peak_rate: float


def dissipation_snaps(v, allvd, *, t=None, p=None, allie=None, p_extreme_index: int | None = None,
                      ) -> list[DissipationSnap]:
    """Isochoric snaps of one stroke (volume monotone) from its dissipation history.

    ``v`` volume (µL), ``allvd`` cumulative dissipated energy, optional ``t`` (rate per time;
    else per sample), ``p`` pressure (kPa, for dp), ``allie`` internal energy (for du), and the
    index of the isobaric extremum that bounds the quasi-static interval (default: the
    pressure extremum's index, else the first 20 % of the stroke).
    """
    v = np.asarray(v, float)
    e = np.asarray(allvd, float)
    n = v.size
    if n < 5 or e.size != n:
        raise AnalysisError("dissipation analysis needs >= 5 points of volume and ALLVD")
    x = np.asarray(t, float) if t is not None else np.arange(n, dtype=float)
    dx = np.gradient(x)
    dx[dx == 0] = np.finfo(float).eps
    rate = np.maximum(np.gradient(e) / dx, 0.0)
    if p_extreme_index is None:
        if p is not None:
            pp = np.asarray(p, float)
            loading = v[-1] >= v[0]
            p_extreme_index = int(np.argmax(pp) if loading else np.argmin(pp))
        else:
            p_extreme_index = max(2, n // 5)
    qs = float(np.mean(rate[: max(2, p_extreme_index)]))
    floor = RATE_FACTOR * max(qs, np.finfo(float).tiny)
    span = DWELL_SPAN * float(np.ptp(v))

    def has_dwell(i: int, step: int) -> bool:
        peak = rate[i]
        j = i + step
        start = None
        while 0 <= j < n:
            if rate[j] > peak:
                return False
            if rate[j] <= DWELL_RATE * peak:
                if start is None:
                    start = j
                if abs(v[j] - v[start]) >= span:
                    return True
            else:
                start = None
            j += step
        return False

    cand = [i for i in range(1, n - 1)
            if rate[i] >= rate[i - 1] and rate[i] >= rate[i + 1] and rate[i] >= floor]
    peaks = [i for i in cand if has_dwell(i, -1) and has_dwell(i, +1)]
    # merge peaks not separated by a dwell (keep the highest)
    merged: list[int] = []
    for i in peaks:
        if merged:
            a = merged[-1]
            seg = rate[a:i + 1]
            sep = False
            run_start = None
            for k in range(seg.size):
                if seg[k] <= DWELL_RATE * min(rate[a], rate[i]):
                    run_start = k if run_start is None else run_start
                    if abs(v[a + k] - v[a + run_start]) >= span:
                        sep = True
                        break
                else:
                    run_start = None
            if not sep:
                if rate[i] > rate[a]:
                    merged[-1] = i
                continue
        merged.append(i)
    # snap extents
    snaps = []
    for idx, i in enumerate(merged):
        lo_lim = merged[idx - 1] if idx else 0
        hi_lim = merged[idx + 1] if idx + 1 < len(merged) else n - 1
        a = i
        while a > lo_lim and rate[a] >= floor:
            a -= 1
        if a == lo_lim and idx:
            a = lo_lim + int(np.argmin(rate[lo_lim:i + 1]))
        b = i
        while b < hi_lim and rate[b] >= floor:
            b += 1
        if b == hi_lim and idx + 1 < len(merged):
            b = i + int(np.argmin(rate[i:hi_lim + 1]))
        snaps.append((a, b, i))
    if not snaps:
        return []
    energy = [e[b] - e[a] for a, b, _ in snaps]
    keep = [s for s, en in zip(snaps, energy) if en >= ENERGY_FRACTION * max(energy)]
    out = []
    for a, b, i in keep:
        dp = float(p[b] - p[a]) if p is not None else None
        du = float(allie[b] - allie[a]) if allie is not None else None
        out.append(DissipationSnap(float(v[a]), float(v[b]), dp, du, float(rate[i])))
    return out
