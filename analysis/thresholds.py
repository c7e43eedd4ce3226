"""Snapping thresholds from PV data (S5): pure functions on arrays, kPa and µL throughout.

A record (volume, pressure[, time]) is split into strokes by the direction the volume runs.
On a loading stroke (inflation) the isobaric threshold p_max is the first local maximum of the
pressure, on an unloading stroke p_min the first local minimum; each is the apex of a quadratic
fitted around the extremum. The volume jump of the isobaric snap is read between that point and
the interpolated point where the stroke comes back to the same pressure. Isochoric snaps
(volume control, ▶ ◀ of Fig. 2A) are the sudden pressure jumps at nearly constant volume.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


class AnalysisError(ValueError):
    pass


@dataclass
class SnapEvent:
    kind: str  # "isobaric" or "isochoric"
    pressure_kpa: float
    volume_ul: float
    dp_kpa: float | None = None  # pressure jump of an isochoric snap
    dv_ul: float | None = None  # volume jump of an isobaric snap
    i_start: float | None = None  # fractional sample index of the snap's start in its stroke
    i_end: float | None = None  # ... and of its end (isobaric: where p comes back)


@dataclass
class Stroke:
    direction: str  # "loading" (volume increasing) or "unloading"
    volume_ul: np.ndarray
    pressure_kpa: np.ndarray
    start: int  # index in the record
    events: list[SnapEvent] = field(default_factory=list)


def clean(volume, pressure, time=None):
    """Drop NaN rows, keep time order (sorting by time when given)."""
    v = np.asarray(volume, float)
    p = np.asarray(pressure, float)
    if v.shape != p.shape or v.ndim != 1:
        raise AnalysisError("volume and pressure must be 1-D arrays of the same length")
    ok = np.isfinite(v) & np.isfinite(p)
    t = None
    if time is not None:
        t = np.asarray(time, float)
        ok &= np.isfinite(t)
        v, p, t = v[ok], p[ok], t[ok]
        order = np.argsort(t, kind="stable")
        v, p, t = v[order], p[order], t[order]
    else:
        v, p = v[ok], p[ok]
    if v.size < 5:
        raise AnalysisError(f"only {v.size} valid (finite) samples: need at least 5")
    return v, p, t


def split_strokes(volume: np.ndarray, pressure: np.ndarray, *, min_points: int = 5) -> list[Stroke]:
    """Strokes of monotone volume, in time order; repeated volumes stay with their stroke."""
    dv = np.diff(volume)
    span = float(np.ptp(volume))
    if span <= 0:
        raise AnalysisError("the volume never changes: cannot split into strokes")
    tol = 1e-9 * span
    sign = np.where(dv > tol, 1, np.where(dv < -tol, -1, 0))
    # carry the last nonzero direction over flat stretches
    nz = np.flatnonzero(sign)
    if nz.size == 0:
        raise AnalysisError("the volume never changes: cannot split into strokes")
    filled = sign.copy()
    idx = np.where(sign != 0, np.arange(sign.size), -1)
    np.maximum.accumulate(idx, out=idx)
    filled = np.where(idx >= 0, sign[np.maximum(idx, 0)], sign[nz[0]])
    cuts = np.flatnonzero(np.diff(filled) != 0) + 1
    bounds = [0, *cuts.tolist(), filled.size]
    strokes = []
    for a, b in zip(bounds[:-1], bounds[1:]):
        sl = slice(a, b + 1)
        if b + 1 - a < min_points:
            continue
        d = "loading" if filled[a] > 0 else "unloading"
        strokes.append(Stroke(d, volume[sl], pressure[sl], a))
    return strokes


def noise_level(p: np.ndarray) -> float:
    """Robust noise scale (kPa) from second differences (insensitive to smooth trends)."""
    if p.size < 4:
        return 0.0
    d2 = np.diff(p, 2)
    return float(1.4826 * np.median(np.abs(d2 - np.median(d2))) / np.sqrt(6))


def _smooth(p: np.ndarray, w: int) -> np.ndarray:
    if w <= 1:
        return p
    k = np.ones(w) / w
    pad = np.pad(p, (w // 2, w - 1 - w // 2), mode="edge")
    return np.convolve(pad, k, mode="valid")


def _quadratic_apex(v: np.ndarray, p: np.ndarray, i: int, half: int) -> tuple[float, float]:
    """Apex (v, p) of a quadratic fitted to points i-half..i+half (falls back to the point)."""
    a, b = max(0, i - half), min(p.size, i + half + 1)
    vv, pp = v[a:b], p[a:b]
    if vv.size >= 3 and np.ptp(vv) > 0:
        x0 = vv.mean()
        scale = np.ptp(vv)
        c2, c1, c0 = np.polyfit((vv - x0) / scale, pp, 2)
        if c2 != 0:
            xa = -c1 / (2 * c2)
            if -0.6 <= xa <= 0.6:
                return float(x0 + xa * scale), float(c0 - c1 * c1 / (4 * c2))
    return float(v[i]), float(p[i])


def _jumps(v: np.ndarray, p: np.ndarray, sigma: float, sign: int) -> list[int]:
    """Indices k where p jumps by > threshold between samples k and k+1 (sign -1: drops)."""
    dp = np.diff(p) * sign
    dv = np.abs(np.diff(v))
    span = float(np.ptp(p)) or 1.0
    typical = float(np.median(dv[dv > 0])) if np.any(dv > 0) else 1.0
    thr = max(8 * sigma, 0.04 * span)
    cand = np.flatnonzero((dp > thr) & (dv <= 3 * typical))
    # one event per jump: merge neighbours
    out: list[int] = []
    for k in cand:
        if out and k - out[-1] <= 2:
            if dp[k] > dp[out[-1]]:
                out[-1] = k
            continue
        out.append(int(k))
    return out


FIT_HALF_UL = 6.5  # volume span each side of an extremum for the quadratic fit (µL)
# chosen from benchmarks/bench_thresholds.py: wider windows bias the asymmetric p_min valley,
# narrower ones follow the noise; 6.5 µL is 3 points at the paper's 2.1 µL steps


def stroke_events(s: Stroke, *, window: int | None = None,
                  fit_half: int | None = None) -> list[SnapEvent]:
    """Every snap of one stroke: isobaric extrema and isochoric jumps, in stroke order.

    ``window`` is the smoothing width used to find extrema (points); ``fit_half`` the number of
    raw points each side of the extremum in the quadratic fit (default: FIT_HALF_UL of volume).
    """
    from scipy.signal import find_peaks

    v, p = s.volume_ul, s.pressure_kpa
    n = p.size
    sigma = noise_level(p)
    loading = s.direction == "loading"
    sgn = 1 if loading else -1  # maxima on loading, minima on unloading
    dv_all = np.abs(np.diff(v))
    step = float(np.median(dv_all[dv_all > 0])) if np.any(dv_all > 0) else 1.0
    if fit_half is None:
        fit_half = max(2, int(round(FIT_HALF_UL / step)))
    w = window or max(3, min(n // 20, 15))
    q = _smooth(p * sgn, w)
    span = float(np.ptp(p)) or 1.0
    prom_min = max(6 * sigma, 0.02 * span)
    events: list[SnapEvent] = []
    peaks, props = find_peaks(q, prominence=prom_min)
    for i, rb in zip(peaks, props["right_bases"]):
        a, b = max(0, i - w), min(n, i + w + 1)
        k = a + int(np.argmax(p[a:b] * sgn))
        va, pa = _quadratic_apex(v, p, k, fit_half)
        # volume jump: where the stroke comes back to the same pressure after its fall
        j = int(rb)
        after = np.flatnonzero((p[j:] * sgn) >= pa * sgn)
        dv = i_end = None
        if after.size and j + int(after[0]) > 0:
            m = j + int(after[0])
            p0, p1 = p[m - 1], p[m]
            f = float(np.clip(0.0 if p1 == p0 else (pa - p0) / (p1 - p0), 0, 1))
            vend = v[m - 1] + f * (v[m] - v[m - 1])
            dv = float(abs(vend - va))
            i_end = m - 1 + f
        events.append(SnapEvent("isobaric", pa, va, dv_ul=dv, i_start=float(k), i_end=i_end))
    for k in _jumps(v, p, sigma, -sgn):
        pre = p[max(0, k - 1): k + 1].mean() if k > 0 else p[k]
        post = p[k + 1: min(n, k + 3)].mean()
        # the snap happened between samples k and k+1: take the midpoint volume
        vk = 0.5 * (v[k] + v[k + 1])
        events.append(SnapEvent("isochoric", float(p[k]), float(vk), dp_kpa=float(post - pre)))
    events.sort(key=lambda e: (e.volume_ul if loading else -e.volume_ul))
    s.events = events
    return events


def _sorted(s: Stroke):
    order = np.argsort(s.volume_ul)
    return s.volume_ul[order], s.pressure_kpa[order]


def _at(arr: np.ndarray, i: float) -> float:
    return float(np.interp(i, np.arange(arr.size), arr))


def analyze(volume, pressure, time=None, *, events: bool = False, allvd=None, allie=None,
            y=None) -> dict:
    """Thresholds of a PV record with several cycles: averages, spreads and per-cycle values.

    Returns kPa and µL: ``p_max_kpa``, ``p_min_kpa``, their standard deviations over cycles,
    ``dv_pmax_ul``, ``dv_pmin_ul``, ``isochoric`` (``v_inflation_ul``, ``v_deflation_ul``,
    ``dp_inflation_kpa``, ``dp_deflation_kpa``) and ``cycles``; with ``events=True`` also
    ``strokes`` with every snap event.

    With a dissipation history ``allvd`` (simulation results) the isochoric snaps come from the
    dissipation-peak method of S5.2 instead of pressure jumps. With apex displacement ``y``
    (mm) and internal energy ``allie`` the isobaric snaps also get their stroke ``dy_*_mm`` and
    released energy ``du_*`` (S5.1: minus the change of internal energy plus the fluid work
    p*ΔV; ALLIE units, p*ΔV taken as kPa*µL = mJ).
    """
    v0 = np.asarray(volume, float)
    p0 = np.asarray(pressure, float)
    extra_series = {"y": y, "allie": allie, "allvd": allvd}
    aux = {}
    if any(a is not None for a in extra_series.values()):
        # auxiliary series must stay aligned with the rows kept: no time sorting here
        ok = np.isfinite(v0) & np.isfinite(p0)
        for k, a in extra_series.items():
            if a is None:
                aux[k] = None
                continue
            a = np.asarray(a, float)
            if a.shape != v0.shape:
                raise AnalysisError(f"{k} must have one value per volume sample")
            aux[k] = a[ok]
        t_aux = None if time is None else np.asarray(time, float)[ok]
        v, p, _ = clean(v0[ok], p0[ok])
    else:
        aux = {"y": None, "allie": None, "allvd": None}
        t_aux = None
        v, p, _ = clean(volume, pressure, time)
    strokes = split_strokes(v, p)
    if not strokes:
        raise AnalysisError("no stroke with at least 5 samples")
    for s in strokes:
        stroke_events(s)
        if aux["allvd"] is not None:
            from .dissipation import dissipation_snaps

            sl = slice(s.start, s.start + s.volume_ul.size)
            iso = next((e for e in s.events if e.kind == "isobaric"), None)
            snaps = dissipation_snaps(
                s.volume_ul, aux["allvd"][sl], t=None if t_aux is None else t_aux[sl],
                p=s.pressure_kpa, allie=None if aux["allie"] is None else aux["allie"][sl],
                p_extreme_index=None if iso is None else int(iso.i_start))
            s.events = [e for e in s.events if e.kind != "isochoric"] + [
                SnapEvent("isochoric", float(np.interp(d.v_start_ul, *_sorted(s))),
                          d.v_start_ul, dp_kpa=d.dp_kpa) for d in snaps]
            s.events.sort(key=lambda e: e.volume_ul if s.direction == "loading" else -e.volume_ul)
    cycles = []
    current: dict = {}
    for s in strokes:
        first_iso = next((e for e in s.events if e.kind == "isobaric"), None)
        first_jump = next((e for e in s.events if e.kind == "isochoric"), None)
        tag = "pmax" if s.direction == "loading" else "pmin"
        extra = {}
        if first_iso is not None and first_iso.i_end is not None:
            sl = slice(s.start, s.start + s.volume_ul.size)
            if aux["y"] is not None:
                ys = aux["y"][sl]
                extra[f"dy_{tag}_mm"] = abs(_at(ys, first_iso.i_end) - _at(ys, first_iso.i_start))
            if aux["allie"] is not None:
                us = aux["allie"][sl]
                du_in = _at(us, first_iso.i_end) - _at(us, first_iso.i_start)
                signed_dv = _at(s.volume_ul, first_iso.i_end) - _at(s.volume_ul, first_iso.i_start)
                extra[f"du_{tag}"] = float(-du_in + first_iso.pressure_kpa * signed_dv * 1e-3)
        if s.direction == "loading":
            if current:
                cycles.append(current)
            current = {"p_max_kpa": first_iso.pressure_kpa if first_iso else None,
                       "dv_pmax_ul": first_iso.dv_ul if first_iso else None,
                       "v_inflation_ul": first_jump.volume_ul if first_jump else None,
                       "dp_inflation_kpa": first_jump.dp_kpa if first_jump else None, **extra}
        else:
            current.update({"p_min_kpa": first_iso.pressure_kpa if first_iso else None,
                            "dv_pmin_ul": first_iso.dv_ul if first_iso else None,
                            "v_deflation_ul": first_jump.volume_ul if first_jump else None,
                            "dp_deflation_kpa": first_jump.dp_kpa if first_jump else None,
                            **extra})
    if current:
        cycles.append(current)

    def stat(key):
        vals = [c[key] for c in cycles if c.get(key) is not None]
        if not vals:
            return None, None
        return float(np.mean(vals)), float(np.std(vals, ddof=1)) if len(vals) > 1 else 0.0

    out = {}
    out["p_max_kpa"], out["p_max_std_kpa"] = stat("p_max_kpa")
    out["p_min_kpa"], out["p_min_std_kpa"] = stat("p_min_kpa")
    out["dv_pmax_ul"] = stat("dv_pmax_ul")[0]
    out["dv_pmin_ul"] = stat("dv_pmin_ul")[0]
    for key in ("dy_pmax_mm", "dy_pmin_mm", "du_pmax", "du_pmin"):
        if any(key in c for c in cycles):
            out[key] = stat(key)[0]
    out["isochoric"] = {
        "v_inflation_ul": stat("v_inflation_ul")[0],
        "v_deflation_ul": stat("v_deflation_ul")[0],
        "dp_inflation_kpa": stat("dp_inflation_kpa")[0],
        "dp_deflation_kpa": stat("dp_deflation_kpa")[0],
    }
    out["cycles"] = cycles
    if events:
        out["strokes"] = [
            {"direction": s.direction,
             "events": [{"kind": e.kind, "pressure_kpa": e.pressure_kpa, "volume_ul": e.volume_ul}
                        for e in s.events]}
            for s in strokes
        ]
    return out
