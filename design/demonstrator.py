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

from ..errors import InputError
from ..records.actuators import MATERIALS  # noqa: F401 - nominal G, kPa (S4.4)


TABLE_S5 = {  # note: (theta_s deg, t_s/r_o), the paper's piano actuators
    "D4": (52.9, 0.094), "G4": (39.7, 0.079), "A4": (40.0, 0.102),
    "B4": (44.5, 0.125), "C5": (45.3, 0.136), "D5": (46.3, 0.144),
}


class DemonstratorError(InputError):
    """No placement satisfies the constraints; the message says which one binds."""


@dataclass
class Actuator:
    name: str
    p_max_kpa: float
    p_min_kpa: float
    theta_deg: float
    ts_over_ro: float


def allowed(chart, g_kpa: float, *, stroke_min: float = 0.35, dtheta_max: float = 0.002,
            dts_max: float = 1.0, supply_kpa: float = 60.0, n: int = 121,
            p_min_floor_kpa: float = 0.0, inset=(0.0, 0.0)) -> dict:
    """Raster points of the chart that satisfy the geometric constraints, with their
    thresholds in kPa: arrays theta, ts, p_max, p_min. ``p_min_floor_kpa``: the least p_min
    (a p_min at 0 kPa would need a vacuum to reset); ``inset`` (degrees, t_s/r_o): the chart
    must also hold the points that far away on either axis (a geometry whose manufacturing
    errors can take it off the chart's data is not placed)."""
    T, S, pmax = chart.field("p_max", n)
    pmin = chart.field("p_min", n)[2]
    dy = chart.field("dy", n)[2] if "dy" in chart.quantities else np.full_like(pmax, np.nan)
    dth = T[0, 1] - T[0, 0]
    dts = S[1, 0] - S[0, 0]
    d_theta = np.gradient(pmax, dth, axis=1)
    d_ts = np.gradient(pmax, dts, axis=0)
    ok = (np.isfinite(pmax) & np.isfinite(pmin) & (pmin > 0)
          & (pmin * g_kpa >= p_min_floor_kpa) & (pmax > pmin)
          & (np.abs(d_theta) < dtheta_max) & (np.abs(d_ts) < dts_max)
          & (dy >= stroke_min) & (pmax * g_kpa <= supply_kpa))
    if any(inset):
        a, b = inset
        for dt, ds in ((a, b), (a, -b), (-a, b), (-a, -b)):
            ok &= np.isfinite(chart.value("p_max", T + dt, S + ds))
    return {"theta": T[ok], "ts": S[ok], "p_max": pmax[ok] * g_kpa, "p_min": pmin[ok] * g_kpa}


def _gap(a: float, gap_kpa: float, margin: float) -> float:
    return max(gap_kpa, margin * a)


def place(s_max: list, s_min: list, cand: dict, *, gap_kpa: float = 1.8,
          margin: float = 0.10, q_bin: float = 0.1, budget: int = 200_000) -> list[int]:
    """Indices into ``cand`` for the notes of s_max (in that order): p_max ascending along
    s_max and p_min ascending along s_min, neighbours apart by the gap and the margin.

    Depth-first over the notes in s_max order. For each note the candidates are grouped by
    p_min in bins of ``q_bin`` kPa; from each bin that the notes placed so far allow, the one
    with the lowest p_max above the last note's (plus its gap) is tried, since a lower p_max
    leaves the later notes the most room. So the search is exhaustive up to the binning of
    p_min: when it finds nothing, no placement exists (to within q_bin).
    """
    rank = {x: i for i, x in enumerate(s_min)}
    P, Q = np.asarray(cand["p_max"], float), np.asarray(cand["p_min"], float)
    n = len(s_max)
    # candidates sorted by p_min bin, then p_max: the first of a bin that passes a mask is
    # the bin's lowest p_max
    order = np.lexsort((P, np.floor(Q / q_bin)))
    P, Q = P[order], Q[order]
    key = np.floor(Q / q_bin).astype(int)
    room = np.maximum(gap_kpa, margin * Q)  # each candidate's gap to the next p_min up
    chosen: list[int] = []
    visited = [0]
    failed: dict = {}  # remaining notes' p_min bounds -> the lowest p_max floor that failed

    def bounds(r):
        """The p_min interval the notes placed so far leave a note of s_min rank r."""
        lo, hi = -np.inf, np.inf
        for j, i in enumerate(chosen):
            if rank[s_max[j]] < r:
                lo = max(lo, Q[i] + room[i])
            else:
                hi = min(hi, Q[i])  # the note's p_min + its gap must stay below
        return lo, hi

    def fits(lo, hi, p_floor):
        return (P >= p_floor - 1e-9) & (Q >= lo - 1e-9) & (Q + room <= hi + 1e-9)

    def dfs(k: int, p_floor: float) -> bool:
        if k == n:
            return True
        rest = tuple(bounds(rank[x]) for x in s_max[k:])
        # the future depends only on the floor and these bounds: a failed state with a lower
        # floor and the same bounds proves this one fails too
        if failed.get(rest, np.inf) <= p_floor:
            return False
        visited[0] += 1
        if visited[0] > budget:
            raise DemonstratorError(f"the placement search gave up after {budget} partial "
                                    f"placements without an answer either way")
        masks = [fits(lo, hi, p_floor) for lo, hi in rest]
        if all(m.any() for m in masks):
            hit = np.flatnonzero(masks[0])
            _, first = np.unique(key[hit], return_index=True)
            for i in hit[first]:
                chosen.append(int(i))
                if dfs(k + 1, P[i] + _gap(P[i], gap_kpa, margin)):
                    return True
                chosen.pop()
        failed[rest] = min(failed.get(rest, np.inf), p_floor)
        return False

    if not dfs(0, -np.inf):
        raise DemonstratorError(
            f"no placement of {n} actuators keeps p_max and p_min {gap_kpa} kPa"
            + (f" and {margin:.0%}" if margin else "") + f" apart inside the allowed region ({P.size} candidate geometries, "
            f"p_min {Q.min():.1f} to {Q.max():.1f} kPa, p_max {P.min():.1f} to {P.max():.1f} "
            f"kPa)")
    assert _ordered(Q[chosen], [rank[x] for x in s_max], gap_kpa, margin)
    return [int(order[i]) for i in chosen]


def _ordered(q, ranks, gap_kpa, margin) -> bool:
    by_rank = [x for _, x in sorted(zip(ranks, q))]
    return all(hi - lo >= _gap(lo, gap_kpa, margin) - 1e-9
               for lo, hi in zip(by_rank, by_rank[1:]))


def design_actuators(chart, s_max: list, s_min: list, g_kpa: float, **kw):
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
