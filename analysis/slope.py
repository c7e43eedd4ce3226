"""The PV curve's initial slope dp/dV at V = 0, from the loading strokes that start at rest.

The paper fits G of a casting "on the initial slope of the PV curve" (Fig. 2A): the slope at
V -> 0 is G/r_o^3 times the chart's dimensionless initial slope at the actuator's geometry
(design/chart.py, ``slope0``), so a measured curve gives G and its thresholds over G apart.
Pure functions on arrays, kPa and µL.
"""

from __future__ import annotations

import numpy as np

FIT_RISE = 0.5  # each stroke is fitted over its first half of the rise to p_max


def initial_slope(volume_ul, p_kpa, *, p_max_kpa: float | None = None,
                  min_points: int = 6) -> dict | None:
    """dp/dV at the start of the loading strokes that start at the record's lowest volume
    (each a quadratic p = a + b V + c V^2 over its first ``FIT_RISE`` of the rise to p_max, b
    its slope at V = 0): ``{"kpa_per_ul", "sd_kpa_per_ul", "fit_ul", "strokes"}``, the
    standard error over strokes (the fit's own where there is one stroke); None where no
    stroke has the points."""
    v = np.asarray(volume_ul, float)
    p = np.asarray(p_kpa, float)
    ok = np.isfinite(v) & np.isfinite(p)
    v, p = v[ok], p[ok]
    if v.size < min_points:
        return None
    dv = np.diff(v)
    steps = np.abs(dv[dv != 0])
    tol = max(2.0 * float(np.median(steps)) if steps.size else 0.0, 1e-3 * float(np.ptp(v)))
    rising = np.concatenate([[False], dv > 0])
    starts = np.flatnonzero(rising & ~np.concatenate([[False], rising[:-1]])) - 1
    slopes, errs, spans = [], [], []
    for s in starts:
        e = s + 1
        while e < v.size and rising[e]:
            e += 1
        w, q = v[s:e] - v[s], p[s:e]
        if v[s] - v.min() > tol or w.size < min_points:
            continue  # not a stroke from rest
        top = p_max_kpa if p_max_kpa is not None else float(q.max())
        above = np.flatnonzero(q - q[0] >= FIT_RISE * (top - q[0]))
        n = int(above[0]) + 1 if above.size else 0
        if n < min_points:
            continue
        coef, cov = np.polyfit(w[:n], q[:n], 2, cov=True)
        slopes.append(float(coef[1]))
        errs.append(float(np.sqrt(cov[1, 1])))
        spans.append(float(w[n - 1]))
    if not slopes:
        return None
    b = np.array(slopes)
    sd = (float(b.std(ddof=1) / np.sqrt(b.size)) if b.size > 1 else errs[0])
    return {"kpa_per_ul": float(b.mean()), "sd_kpa_per_ul": max(sd, float(np.mean(errs)) /
                                                                  np.sqrt(b.size)),
            "fit_ul": float(np.mean(spans)), "strokes": int(b.size)}


def shear_modulus(slope: dict, slope0: float, ro_mm: float) -> tuple[float, float]:
    """G (kPa) and its standard error from a measured initial slope (:func:`initial_slope`)
    and the chart's dimensionless one at the actuator's geometry: G = dp/dV r_o^3 / slope0."""
    g = slope["kpa_per_ul"] * ro_mm ** 3 / slope0
    return float(g), float(abs(g) * slope["sd_kpa_per_ul"] / abs(slope["kpa_per_ul"]))
