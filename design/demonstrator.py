"""Demonstrator design (S8): threshold orderings from the sequence solver, thresholds placed
under the practical constraints, geometry from the selection chart.

Constraints (S4.4, S8), for actuators of one material G and radius r_o:

- consecutive thresholds of the same kind differ by at least ``gap_kpa`` (1.8 kPa) and by the
  10 % safety margin of S4.4 (the model's spread across material models);
- the geometry is robust to manufacturing: 1/G dp_max/dtheta_s < 0.002 per degree and
  r_o/G dp_max/dt_s < 1 (i.e. 1/G dp_max/d(t_s/r_o) < 1);
- the apex travels at least 0.35 r_o between the states at p_max and at p_min;
- p_max stays within the supply.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

MATERIALS = {"pdms": 701.0, "dragon-skin-30": 262.0}  # initial shear modulus G, kPa (S4.4)

TABLE_S5 = {  # note: (theta_s deg, t_s/r_o), the paper's piano actuators
    "D4": (52.9, 0.094), "G4": (39.7, 0.079), "A4": (40.0, 0.102),
    "B4": (44.5, 0.125), "C5": (45.3, 0.136), "D5": (46.3, 0.144),
}


class DemonstratorError(ValueError):
    """No placement satisfies the constraints; the message says which one binds."""


@dataclass
class Actuator:
    name: str
    p_max_kpa: float
    p_min_kpa: float
    theta_deg: float
    ts_over_ro: float


def allowed(chart, g_kpa: float, *, stroke_min: float = 0.35, dtheta_max: float = 0.002,
            dts_max: float = 1.0, supply_kpa: float = 60.0, n: int = 121) -> dict:
    """Raster points of the chart that satisfy the geometric constraints, with their
    thresholds in kPa: arrays theta, ts, p_max, p_min."""
    T, S, pmax = chart.field("p_max", n)
    pmin = chart.field("p_min", n)[2]
    dy = chart.field("dy", n)[2] if "dy" in chart._interp else np.full_like(pmax, np.nan)
    dth = T[0, 1] - T[0, 0]
    dts = S[1, 0] - S[0, 0]
    d_theta = np.gradient(pmax, dth, axis=1)
    d_ts = np.gradient(pmax, dts, axis=0)
    ok = (np.isfinite(pmax) & np.isfinite(pmin) & (pmin > 0) & (pmax > pmin)
          & (np.abs(d_theta) < dtheta_max) & (np.abs(d_ts) < dts_max)
          & (dy >= stroke_min) & (pmax * g_kpa <= supply_kpa))
    return {"theta": T[ok], "ts": S[ok], "p_max": pmax[ok] * g_kpa, "p_min": pmin[ok] * g_kpa,
            "n_raster": int(np.isfinite(pmax).sum())}


def _gap(a: float, gap_kpa: float, margin: float) -> float:
    return max(gap_kpa, margin * a)


def place(s_max: list, s_min: list, cand: dict, *, gap_kpa: float = 1.8,
          margin: float = 0.10) -> list[int]:
    """Indices into ``cand`` for the notes of s_max (in that order): p_max ascending along
    s_max and p_min ascending along s_min, neighbours apart by the gap and margin. Depth-first,
    each note taking the lowest p_max that leaves the rest feasible."""
    rank_min = {x: i for i, x in enumerate(s_min)}
    P, Q = cand["p_max"], cand["p_min"]
    order = np.argsort(P, kind="stable")
    chosen: list[int] = []

    def fits(k: int, i: int) -> bool:
        note = s_max[k]
        if k and P[i] < P[chosen[-1]] + _gap(P[chosen[-1]], gap_kpa, margin):
            return False
        for j, prev in zip(chosen, s_max):
            if rank_min[note] > rank_min[prev]:
                if Q[i] < Q[j] + _gap(Q[j], gap_kpa, margin):
                    return False
            elif Q[j] < Q[i] + _gap(Q[i], gap_kpa, margin):
                return False
        return True

    budget = [20000]

    def dfs(k: int) -> bool:
        if k == len(s_max):
            return True
        tried = 0
        for i in order:
            if budget[0] <= 0:
                return False
            budget[0] -= 1
            if fits(k, i):
                chosen.append(int(i))
                if dfs(k + 1):
                    return True
                chosen.pop()
                tried += 1
                if tried >= 40:  # enough alternatives at this depth
                    break
        return False

    if not dfs(0):
        raise DemonstratorError(
            f"no placement of {len(s_max)} actuators keeps p_max and p_min {gap_kpa} kPa and "
            f"{margin:.0%} apart inside the allowed region ({P.size} candidate geometries)")
    return chosen


def design_actuators(chart, s_max: list, s_min: list, g_kpa: float, ro_mm: float, **kw):
    """Actuators (in s_max order) realising the orderings with the chart's geometries."""
    gap = {k: kw.pop(k) for k in ("gap_kpa", "margin") if k in kw}
    cand = allowed(chart, g_kpa, **kw)
    if cand["p_max"].size == 0:
        raise DemonstratorError("no geometry of the chart satisfies the stroke, sensitivity "
                                "and supply constraints together")
    idx = place(s_max, s_min, cand, **gap)
    return [Actuator(str(note), float(cand["p_max"][i]), float(cand["p_min"][i]),
                     float(cand["theta"][i]), float(cand["ts"][i]))
            for note, i in zip(s_max, idx)]


def table_s5_orderings(chart) -> tuple[list, list]:
    """(s_max, s_min) the chart predicts for the paper's six geometries."""
    pm = {k: float(chart.value("p_max", *v)) for k, v in TABLE_S5.items()}
    pn = {k: float(chart.value("p_min", *v)) for k, v in TABLE_S5.items()}
    return sorted(pm, key=pm.get), sorted(pn, key=pn.get)
