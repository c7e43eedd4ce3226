"""Cycle statistics: the cycle-averaged PV curve and per-stroke bookkeeping."""

from __future__ import annotations

import numpy as np


def cycle_average(volume_ul, p_kpa, stroke, direction) -> dict[str, dict[str, list]]:
    """Average of the strokes of each direction, step by step (strokes share the step grid).

    Returns ``{"loading": {"volume_ul", "p_kpa", "p_std_kpa"}, "unloading": {...}}``; strokes
    of unequal length are averaged over their common steps.
    """
    volume_ul, p_kpa = np.asarray(volume_ul, float), np.asarray(p_kpa, float)
    stroke, direction = np.asarray(stroke), np.asarray(direction)
    out = {}
    for name, d in (("loading", 1), ("unloading", -1)):
        ids = [s for s in np.unique(stroke[direction == d])]
        if not ids:
            continue
        rows = [np.flatnonzero((stroke == s) & (direction == d)) for s in ids]
        n = min(r.size for r in rows)
        vol = np.mean([volume_ul[r[:n]] for r in rows], axis=0)
        pp = np.array([p_kpa[r[:n]] for r in rows])
        out[name] = {"volume_ul": vol.tolist(), "p_kpa": pp.mean(axis=0).tolist(),
                     "p_std_kpa": (pp.std(axis=0, ddof=1) if len(rows) > 1
                                   else np.zeros(n)).tolist()}
    return out


def over_actuators(results: list[dict]) -> dict:
    """Mean and standard deviation across actuators (one analysis result each, kPa / µL)."""
    out: dict = {"actuators": len(results)}
    for key in ("p_max_kpa", "p_min_kpa", "dv_pmax_ul", "dv_pmin_ul"):
        vals = [r[key] for r in results if r.get(key) is not None]
        stem = key.rsplit("_", 1)
        out[key] = float(np.mean(vals)) if vals else None
        out[f"{stem[0]}_std_{stem[1]}"] = float(np.std(vals, ddof=1)) if len(vals) > 1 else None
    return out
