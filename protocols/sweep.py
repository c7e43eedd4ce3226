"""Flow-rate sweep (S3.2, Fig. S6): the PV protocol repeated across flow rates.

One priming, zeroing and preconditioning (at ``rate_ul_s``), then ``cycles`` measurement
cycles at each rate of ``rates_ul_s`` in turn, a checkpoint after every cycle. The analysis
gives the thresholds at each rate with their spread, the noise and the time each rate took,
and the slope of each threshold against rate with its standard error.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..analysis.conditions import segment_thresholds, threshold_slopes
from ..analysis.thresholds import AnalysisError
from .pv import (PROMPTS, Segment, SettledPVParams, characterise, measure_steps, prompt_keys,
                 stored_segments)
from .registry import Protocol

RATES_UL_S = (16.0, 30.0, 50.0, 70.0, 90.0)  # the paper's range: 16 µL/s to the rig's 90


@dataclass(frozen=True)
class SweepParams(SettledPVParams):
    """PV parameters plus the rates (µL/s); ``cycles`` is per rate."""

    rates_ul_s: tuple = RATES_UL_S

    def __post_init__(self) -> None:
        # a run file stores the rates as a JSON list
        object.__setattr__(self, "rates_ul_s", tuple(self.rates_ul_s))

    def check(self) -> None:
        super().check()
        rates = self.rates_ul_s
        if not rates:
            raise ValueError("rates_ul_s is empty: give at least two flow rates")
        for r in rates:
            if isinstance(r, bool) or not isinstance(r, (int, float)) or not 0 < r <= 90:
                raise ValueError(f"flow rate {r!r} µL/s: each must be in (0, 90] µL/s")
        if len(set(rates)) < 2:
            raise ValueError(f"rates_ul_s {list(rates)}: a sweep needs at least two "
                             "different flow rates")


def segments(p: SweepParams) -> list[Segment]:
    # zeroed at every rate: a slow drift of the transducer's offset would otherwise read as a
    # rate dependence (the rates are measured in order, so rate and time go together)
    return [Segment(float(r), p.cycles, {"rate_ul_s": float(r)}, zero=True)
            for r in p.rates_ul_s]


def sweep_plan(p: SweepParams, resume: dict | None = None):
    yield from characterise(p, segments(p), resume)


def segment_labels(run) -> list[dict]:
    return stored_segments(run, SweepParams, segments)


def analyze_sweep(run) -> dict:
    """``{"flows": [per rate], "slope_p_max_kpa_per_ul_s": [b, se], "slope_p_min_...": ...}``."""
    m = run.measurement()
    if m["t_s"].size < 5:
        raise AnalysisError("the sweep holds no measurement yet")
    rows = segment_thresholds(m["t_s"], m["volume_ul"], m["p_kpa"], m["p_std_kpa"],
                              m["cycle"], segment_labels(run))
    slopes = threshold_slopes(rows, "rate_ul_s")
    return {"flows": rows, "slope_p_max_kpa_per_ul_s": slopes["p_max"],
            "slope_p_min_kpa_per_ul_s": slopes["p_min"]}


def _figure(run, analysis: dict, path: str):
    from ..analysis.figures import sweep_figure

    m = run.measurement()
    return sweep_figure(m, segment_labels(run), analysis, path)


PROTOCOL = Protocol(
    name="sweep", title="flow-rate sweep (S3.2, Fig. S6)", params=SweepParams, plan=sweep_plan,
    prompt_keys=lambda params, resume: prompt_keys(resume), prompts=PROMPTS,
    analyze=analyze_sweep, figure=_figure,
    progress_steps=lambda p, ul, resume: measure_steps(p, p.cycles * len(p.rates_ul_s), ul,
                                                       resume))
