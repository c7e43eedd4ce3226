"""External-load test (S3.3, Fig. S7): PV cycles with a weight on the lever.

S3.2 steps 1-7 without a load (prime, zero, precondition), then for each mass (step 8) the
operator places the weight; before every cycle (step 10) the peg is relieved and re-seated
on the apex; five cycles per load by default (steps 9-12). F_y = m g weight_arm / peg_arm
from the rig config's ``[lever]``. The analysis compares the measured dp/dF_y with the
first-order model of S5.3 (eq. 8-9): dy/dV of the unloaded curve at each threshold.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..analysis.conditions import (first_order_load_slopes, segment_thresholds,
                                   threshold_slopes)
from ..analysis.thresholds import AnalysisError
from .engine import Prompt, Zero
from .pv import (PROMPTS as PV_PROMPTS, Segment, SettledPVParams, characterise, measure_steps,
                 prompt_keys, stored_segments)
from .registry import Protocol

PROMPTS = {
    **PV_PROMPTS,
    "weight": "Place the weight on the lever and position the actuator above the peg so the "
              "lever's lowest and highest angles are equal (S3.3 step 8).",
    "unload": "Take the weight off the lever so that nothing presses the apex: the "
              "transducer is zeroed next.",
    "peg": "Push the lever down to break contact, seat the peg on the centre of the cap and "
           "release the lever (S3.3 step 10).",
}


@dataclass(frozen=True)
class LoadParams(SettledPVParams):
    """PV parameters plus the masses (g) and the forces on the apex they make (N); ``cycles``
    is per load."""

    masses_g: tuple = (0.0, 20.0, 50.0, 100.0)
    forces_n: tuple = ()

    def __post_init__(self) -> None:
        object.__setattr__(self, "masses_g", tuple(self.masses_g))
        object.__setattr__(self, "forces_n", tuple(self.forces_n))

    def check(self) -> None:
        super().check()
        if not self.masses_g:
            raise ValueError("masses_g is empty: give at least one mass (g)")
        for m in self.masses_g:
            if isinstance(m, bool) or not isinstance(m, (int, float)) or not 0 <= m < 1e5:
                raise ValueError(f"mass {m!r} g: each must be a number >= 0 g (and < 100 kg)")
        if len(self.forces_n) != len(self.masses_g):
            raise ValueError("forces_n must give one force per mass (from the rig's [lever])")


def segments(p: LoadParams) -> list[Segment]:
    """One segment per load. Each starts with the transducer zeroed on the unloaded, relieved
    actuator (the weight off, then placed): the loads are measured in order, so a zero that
    drifts over the run would otherwise read as a load dependence (0.05 kPa/h over a default
    run's 11 min is +0.007 kPa/N), and under a weight the apex reads 2 kPa/N even at dV = 0."""
    out = []
    for m, f in zip(p.masses_g, p.forces_n):
        what = ("Take every weight off the lever" if m == 0 else f"Place the {m:g} g weight")
        weight = Prompt("weight", f"{what}: F_y = {f:.3f} N. " + PROMPTS["weight"],
                        action=("load", float(f)))
        before = ((weight, Zero(p.zero_s)) if m == 0 else
                  (Prompt("unload", PROMPTS["unload"], action=("load", 0.0)), Zero(p.zero_s),
                   weight))
        out.append(Segment(p.rate_ul_s, p.cycles, {"mass_g": float(m), "f_y_n": float(f)},
                           before=before, each_cycle=(Prompt("peg", PROMPTS["peg"]),)))
    return out


def load_plan(p: LoadParams, resume: dict | None = None):
    yield from characterise(p, segments(p), resume)


def _keys(p: LoadParams, resume: dict | None) -> list[str]:
    keys = prompt_keys(resume) + ["weight"]
    return keys + (["unload"] if any(m > 0 for m in p.masses_g) else []) + ["peg"]


def _labels(run) -> list[dict]:
    return stored_segments(run, LoadParams, segments)


def analyze_load(run) -> dict:
    """``{"loads": [per mass], "dpmax_dfy_kpa_per_n": {"measured": [b, se], "model": m},
    "dpmin_dfy_kpa_per_n": {...}}``; the model needs the unloaded curve (mass 0) and the
    apex height along it (the run's ``actuator.apex``), else it is None."""
    m = run.measurement()
    if m["t_s"].size < 5:
        raise AnalysisError("the load test holds no measurement yet")
    rows = segment_thresholds(m["t_s"], m["volume_ul"], m["p_kpa"], m["p_std_kpa"],
                              m["cycle"], _labels(run), stroke=m["stroke"],
                              direction=m["direction"])
    slopes = threshold_slopes(rows, "f_y_n") if len({r["f_y_n"] for r in rows}) > 1 else {
        "p_max": None, "p_min": None}
    unloaded = next((r for r in rows if r["f_y_n"] == 0 and r.get("p_max_kpa") is not None),
                    None)
    apex = _apex(run)
    model = (first_order_load_slopes(apex, unloaded.get("v_pmax_ul"), unloaded.get("v_pmin_ul"))
             if unloaded and apex else {"p_max": None, "p_min": None})
    return {"loads": rows, "apex_source": (apex or {}).get("source"),
            "dpmax_dfy_kpa_per_n": {"measured": slopes["p_max"], "model": model["p_max"]},
            "dpmin_dfy_kpa_per_n": {"measured": slopes["p_min"], "model": model["p_min"]}}


def _apex(run) -> dict | None:
    import json

    try:
        meta = json.loads(run.attrs.get("actuator", "{}"))
    except ValueError:
        return None
    apex = meta.get("apex") if isinstance(meta, dict) else None
    return apex if isinstance(apex, dict) else None


def _figure(run, analysis: dict, path: str):
    from ..analysis.figures import load_figure

    return load_figure(run.measurement(), _labels(run), analysis, path)


PROTOCOL = Protocol(
    name="load", title="external-load test (S3.3, Fig. S7)", params=LoadParams, plan=load_plan,
    prompt_keys=_keys, prompts=PROMPTS, analyze=analyze_load, figure=_figure,
    progress_steps=lambda p, ul, resume: measure_steps(p, p.cycles * len(p.masses_g), ul,
                                                       resume))
