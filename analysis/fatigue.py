"""Cyclic loading (S3.4, Fig. 2B): the loading signal, one summary per loading cycle, and the
campaign's trends. Pure functions of arrays; kPa, s.

A loading cycle is a trapezoid: a rise from ``low`` to ``high`` over ``rise_s``, a hold of
``hold_high_s``, a fall over ``fall_s`` and a hold of ``hold_low_s`` (the paper: 0 to 30 kPa,
1 s flanks, 4 s holds: 10 s a cycle, 139 h for 50,000). Each cycle is summarised from the
mains-period means of the transducer: its peak and trough, the mean of the second half of
each hold (the plateaus), whether the step between the plateaus came within ``tol_kpa`` of the
signal's, and the 10-90 % rise and fall times.

The step, not the plateaus themselves: a transducer's zero drifts over the days of a campaign
(the simulated Keller's 0.05 kPa/h is 1 kPa in 20 h), which moves both plateaus alike, while a
burst or a leak (the top not reached) or a valve that does not vent (the bottom not reached)
shrinks the step.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..records.runfile import SUMMARY_FIELDS

SUMMARY_DTYPE = np.dtype([(k, v) for k, v in SUMMARY_FIELDS.items()])


@dataclass(frozen=True)
class Trapezoid:
    """One loading cycle (kPa, s)."""

    low_kpa: float = 0.0
    high_kpa: float = 30.0
    rise_s: float = 1.0
    hold_high_s: float = 4.0
    fall_s: float = 1.0
    hold_low_s: float = 4.0

    @property
    def period_s(self) -> float:
        return self.rise_s + self.hold_high_s + self.fall_s + self.hold_low_s

    def samples(self, rate_hz: float) -> np.ndarray:
        """One period sampled at ``rate_hz`` (kPa), starting with the rise; each value holds
        for 1/rate_hz (what a DAQ output's buffer holds)."""
        n = int(round(self.period_s * rate_hz))
        if abs(n - self.period_s * rate_hz) > 1e-6:
            raise ValueError(f"the period {self.period_s:g} s is not a whole number of "
                             f"samples at {rate_hz:g} Hz")
        t = (np.arange(n) + 1) / rate_hz  # each value is where the ramp is at its sample's end
        return self.at(t)

    def at(self, t: np.ndarray) -> np.ndarray:
        """The signal at times ``t`` (s) since a cycle's start (periodic)."""
        tt = np.mod(np.asarray(t, float), self.period_s)
        a, b, c = self.rise_s, self.rise_s + self.hold_high_s, \
            self.rise_s + self.hold_high_s + self.fall_s
        lo, hi = self.low_kpa, self.high_kpa
        rise = lo + (hi - lo) * np.clip(tt / max(self.rise_s, 1e-12), 0, 1)
        fall = hi - (hi - lo) * np.clip((tt - b) / max(self.fall_s, 1e-12), 0, 1)
        return np.where(tt < a, rise, np.where(tt < b, hi, np.where(tt < c, fall, lo)))


def cycle_summaries(t_s, p_kpa, t0_s: float, first: int, n: int, shape: Trapezoid,
                    tol_kpa: float = 1.0) -> np.ndarray:
    """Summaries (SUMMARY_DTYPE) of cycles ``first .. first + n - 1`` of a loading that
    began at ``t0_s``, from the means (``t_s``, ``p_kpa``) that fall inside them.

    ``cycle`` counts within this loading; the caller adds the campaign's offset. A cycle with
    no sample in a hold gets NaN plateaus and ``reached`` 0.
    """
    t = np.asarray(t_s, float)
    p = np.asarray(p_kpa, float)
    T = shape.period_s
    out = np.zeros(n, SUMMARY_DTYPE)
    out["cycle"] = first + np.arange(n)
    out["t_s"] = t0_s + out["cycle"] * T
    if n == 0:
        return out
    rel = t - t0_s
    k = np.floor(rel / T + 1e-9).astype(np.int64) - first
    inside = (k >= 0) & (k < n)
    t, p, k, rel = t[inside], p[inside], k[inside], rel[inside]
    phase = rel - (k + first) * T
    counts = np.bincount(k, minlength=n)
    has = counts > 0
    starts = np.concatenate([[0], np.cumsum(counts)[:-1]])
    peak = np.full(n, np.nan)
    trough = np.full(n, np.nan)
    if p.size:
        peak[has] = np.maximum.reduceat(p, starts[has])
        trough[has] = np.minimum.reduceat(p, starts[has])
    out["peak_kpa"], out["trough_kpa"] = peak, trough
    a = shape.rise_s
    b = a + shape.hold_high_s
    c = b + shape.fall_s
    hi_m = (phase >= a + 0.5 * shape.hold_high_s) & (phase < b)
    lo_m = phase >= c + 0.5 * shape.hold_low_s
    out["high_kpa"] = _mean_by(k, p, hi_m, n)
    out["low_kpa"] = _mean_by(k, p, lo_m, n)
    span = shape.high_kpa - shape.low_kpa
    out["rise_s"] = _crossing_span(k, phase, p, n, shape.low_kpa, span, 0.0, b, rising=True)
    out["fall_s"] = _crossing_span(k, phase, p, n, shape.low_kpa, span, b, T, rising=False)
    with np.errstate(invalid="ignore"):
        out["reached"] = np.abs(out["high_kpa"] - out["low_kpa"] - span) <= tol_kpa
    return out


def _mean_by(k, p, m, n) -> np.ndarray:
    s = np.bincount(k[m], weights=p[m], minlength=n)
    c = np.bincount(k[m], minlength=n)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(c > 0, s / np.maximum(c, 1), np.nan)


def _crossing_span(k, phase, p, n, low, span, a, b, *, rising: bool) -> np.ndarray:
    """10-90 % time of each cycle's flank within phase [a, b): first crossings, interpolated
    between means."""
    m = (phase >= a) & (phase < b)
    kk, ph, pp = k[m], phase[m], p[m]
    times = []
    for frac in ((0.1, 0.9) if rising else (0.9, 0.1)):
        level = low + frac * span
        hit = pp >= level if rising else pp <= level
        # first hit per cycle, with the sample before it (same cycle) for interpolation
        idx = np.flatnonzero(hit)
        first = np.full(n, -1, np.int64)
        if idx.size:
            cyc = kk[idx]
            u, pos = np.unique(cyc, return_index=True)
            first[u] = idx[pos]
        ok = first > 0
        ok[ok] &= kk[np.maximum(first[ok] - 1, 0)] == np.flatnonzero(ok)
        tt = np.full(n, np.nan)
        j = first[ok]
        p1, p0 = pp[j], pp[j - 1]
        t1, t0 = ph[j], ph[j - 1]
        with np.errstate(invalid="ignore", divide="ignore"):
            w = np.where(p1 != p0, (level - p0) / (p1 - p0), 1.0)
        tt[ok] = t0 + np.clip(w, 0, 1) * (t1 - t0)
        times.append(tt)
    return times[1] - times[0]


def loading_stats(summaries: np.ndarray) -> dict:
    """The loading log in numbers: cycles, how many missed a plateau, and the plateaus', peaks'
    and flank times' means and ranges (kPa, s)."""
    s = summaries
    out = {"cycles_logged": int(s.size), "missed_plateau": int(np.sum(s["reached"] == 0))}
    for key in ("high_kpa", "low_kpa", "peak_kpa", "rise_s", "fall_s"):
        v = np.asarray(s[key], float)
        v = v[np.isfinite(v)]
        out[key] = ({"mean": float(v.mean()), "min": float(v.min()), "max": float(v.max())}
                    if v.size else None)
    return out
