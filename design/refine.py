"""Refining a chart design against the shell model (S6.2 with the model in the loop).

The chart is the study smoothed by S6.1's Gaussian filter (sigma 5 % of the domain), so a
design read off it carries the filter's bias, largest where a threshold bends fastest
(docs/shell-model.md, Round trip). Refinement removes it: simulate the design, correct the
geometry by a Broyden step that starts from the chart's own sensitivities, repeat until the
simulated thresholds are on target. Each iteration is one PV cycle (seconds at the study's
mesh), so it is an option of ``design invert``, not its default.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

# thresholds (p_max/G, p_min/G) of a geometry (theta_s in degrees, t_s/r_o)
Model = Callable[[float, float], tuple]


@dataclass
class Refined:
    theta_deg: float  # the refined geometry
    ts_over_ro: float
    p_max_over_g: float | None  # simulated there
    p_min_over_g: float | None
    converged: bool
    iterations: int  # simulations run (a failed one included)
    reason: str = ""  # why it stopped short, when it did
    history: list = field(default_factory=list)  # (theta, t_s/r_o, p_max/G, p_min/G) per run


def on_target(p, target, rtol: float, atol: float) -> bool:
    """Both thresholds within rtol of their targets (atol, in units of G, for a p_min near
    zero, where a relative tolerance means nothing)."""
    return all(x is not None and abs(x - t) <= max(rtol * abs(t), atol)
               for x, t in zip(p, target))


def refine(theta_deg: float, ts_over_ro: float, jacobian, target, model: Model, *,
           bounds, ts_limit: Callable[[float], float] | None = None, rtol: float = 0.01,
           atol: float = 1e-5, max_iter: int = 5, max_step=(2.5, 0.01)) -> Refined:
    """Broyden iteration on (theta_s, t_s/r_o) until ``model`` gives the (p_max/G, p_min/G)
    ``target``.

    ``jacobian``: d(p_max, p_min)/d(theta, t_s/r_o) at the start (the chart's, per degree
    and per unit t_s/r_o); ``bounds``: ((theta_lo, theta_hi), (ts_lo, ts_hi)) the geometry
    stays in; ``ts_limit(theta)``: eq. 1's largest t_s/r_o; ``max_step``: the largest move
    per iteration (one grid spacing of S6.1 by default), since the chart's slopes are of
    the smoothed field."""
    x = np.array([theta_deg, ts_over_ro], float)
    target = np.asarray(target, float)
    J = np.array(jacobian, float)
    lo = np.array([b[0] for b in bounds], float)
    hi = np.array([b[1] for b in bounds], float)
    step_cap = np.asarray(max_step, float)
    hist = []
    f_old = x_old = None
    reason = ""
    runs = 0
    for it in range(1, max_iter + 1):
        runs = it
        try:
            p = model(float(x[0]), float(x[1]))
        except Exception as e:  # a snap that does not come to rest, a bad geometry: say so
            reason = f"the simulation at ({x[0]:.2f} deg, {x[1]:.4f}) failed: {e}"
            break
        hist.append((float(x[0]), float(x[1]), *p))
        if on_target(p, target, rtol, atol):
            return Refined(*x, *p, True, it, "", hist)
        if it == max_iter:
            reason = f"not on target after {max_iter} simulations"
            break
        if any(v is None for v in p):
            reason = "the simulation found no " + (
                "p_max" if p[0] is None else "p_min") + " at this geometry"
            break
        f = np.asarray(p, float) - target
        if f_old is not None:
            dx, df = x - x_old, f - f_old
            if dx @ dx > 0:
                J = J + np.outer(df - J @ dx, dx) / (dx @ dx)
        try:
            dx = -np.linalg.solve(J, f)
        except np.linalg.LinAlgError:
            reason = "the thresholds do not change independently here (singular slopes)"
            break
        if not np.all(np.isfinite(dx)):
            reason = "the slopes are not finite here"
            break
        dx *= min(1.0, float(np.min(step_cap / np.maximum(np.abs(dx), 1e-300))))
        x_new = np.clip(x + dx, lo, hi)
        if ts_limit is not None:
            x_new[1] = min(x_new[1], ts_limit(x_new[0]))
        if np.allclose(x_new, x, rtol=0, atol=1e-9):
            reason = "the next step leaves the domain"
            break
        x_old, f_old, x = x, f, x_new
    if not hist:
        return Refined(theta_deg, ts_over_ro, None, None, False, runs, reason, hist)
    best = min(hist, key=lambda h: math.inf if None in h[2:] else
               max(abs(a - t) / max(rtol * abs(t), atol) for a, t in zip(h[2:], target)))
    return Refined(best[0], best[1], best[2], best[3], False, runs, reason, hist)


@dataclass(frozen=True)
class ShellThresholds:
    """The shell model's (p_max/G, p_min/G) at ``mesh`` elements across: the ``model`` that
    ``refine`` calls (a class, so that a process pool can send it to its workers)."""
    mesh: int

    def __call__(self, theta_deg: float, ts_over_ro: float):
        from .shell.geometry import Geometry
        from .shell.model import ShellModel, simulate, thresholds

        r = thresholds(simulate(ShellModel(Geometry(theta_deg, ts_over_ro * 10.0),
                                           n_thick=self.mesh)))
        return r["p_max_over_g"], r["p_min_over_g"]


@dataclass(frozen=True)
class Corrected:
    """A ``model`` plus a calibrated discrepancy ``delta(theta, t_s/r_o) -> (dp_max/G,
    dp_min/G)`` (:class:`.calibration.Discrepancy`): what ``refine`` matches to the target
    when the chart is calibrated."""
    model: Model
    delta: Callable

    def __call__(self, theta_deg: float, ts_over_ro: float):
        p = self.model(theta_deg, ts_over_ro)
        d = self.delta(theta_deg, ts_over_ro)
        return tuple(None if x is None else x + dx for x, dx in zip(p, d))


def eq1_limit(theta_deg: float) -> float:
    """Eq. 1's largest t_s/r_o at theta_s (Table S1, ours)."""
    from .shell.geometry import Geometry

    return Geometry(theta_deg, 1.0).ts_limit_mm / 10.0


def _job(chart, design, target, model, kw) -> tuple:
    s = design.sensitivity
    J = [[s["dp_max_dtheta_per_deg"], s["dp_max_dts_over_ro"]],
         [s["dp_min_dtheta_per_deg"], s["dp_min_dts_over_ro"]]]
    if model is None:
        model = ShellThresholds(int(chart.provenance.get("mesh", 4)))
        if getattr(chart, "discrepancy", None) is not None:  # a calibrated chart
            model = Corrected(model, chart.discrepancy)
    bounds = (tuple(map(float, chart.theta_axis[[0, -1]])),
              tuple(map(float, chart.ts_axis[[0, -1]])))
    return (design.theta_deg, design.ts_over_ro, J, tuple(target), model,
            dict(bounds=bounds, ts_limit=eq1_limit, **kw))


def _run(job) -> Refined:
    *args, kw = job
    return refine(*args, **kw)


def refine_design(chart, design, target, model: Model | None = None, **kw) -> Refined:
    """``refine`` from a chart ``Design``: the chart's slopes there, its domain, eq. 1's
    limit, and by default the shell model at the mesh of the chart's study (plus the
    discrepancy, on a calibrated chart)."""
    return _run(_job(chart, design, target, model, kw))


def refine_designs(chart, pairs, *, workers: int = 2, progress: bool = False,
                   **kw) -> list[Refined]:
    """``refine_design`` with the shell model for each (design, target) of ``pairs``,
    ``workers`` at a time (one process each, one thread per process), in the order given;
    ``progress``: a bar on stderr, one tick per design."""
    from concurrent.futures import as_completed

    from tqdm import tqdm

    from .shell.study import shell_pool

    jobs = [_job(chart, d, t, None, kw) for d, t in pairs]
    bar = tqdm(total=len(jobs), unit="design", desc="refine", disable=not progress)
    if workers <= 1 or len(jobs) <= 1:
        out = []
        for j in jobs:
            out.append(_run(j))
            bar.update(1)
        bar.close()
        return out
    with shell_pool(min(workers, len(jobs))) as pool:
        futures = {pool.submit(_run, j): k for k, j in enumerate(jobs)}
        out = [None] * len(jobs)
        for f in as_completed(futures):
            out[futures[f]] = f.result()
            bar.update(1)
    bar.close()
    return out
