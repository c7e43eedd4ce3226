"""Piano performance (S7.4, S8, Fig. 4): one valve plays a melody on actuators that share its
supply line.

The signal is planned before the run from the actuators' measured thresholds
(:mod:`design.performance`: the orderings must play the melody, every level must fall between
thresholds with their margins and inside the valve's range; otherwise the performance is
refused and nothing moves) and stored in the parameters. The plan connects the transducer to
the line, zeroes it on the vented line, plays the levels one step each while the key contacts
and the supply pressure are recorded, and vents. The analysis compares the notes that sounded
with the melody, note for note.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from ..analysis.thresholds import AnalysisError
from ..instruments.transducer import LOG_RATE_HZ
from .engine import Note, Play, Prompt, VerifyVented, Zero
from .registry import Protocol, stored_params

PROMPTS = {
    "line": "Connect the actuators and the transducer to the valve's supply line; keys on "
            "their contacts (S8).",
}


@dataclass(frozen=True)
class PianoParams:
    """The melody, the actuators' measured thresholds (note -> {p_max_kpa, p_min_kpa,
    p_max_std_kpa, p_min_std_kpa, source}) and the planned signal: ``steps`` ([kind, note]
    each, the preparation's ``preparation_steps`` first) at ``levels_kpa``, each held
    ``step_s``."""

    notes: tuple = ()
    thresholds: dict = field(default_factory=dict)
    steps: tuple = ()
    levels_kpa: tuple = ()
    preparation_steps: int = 0
    preparation_notes: tuple = ()
    s_max: tuple = ()
    s_min: tuple = ()
    step_s: float = 0.25
    gap_kpa: float = 1.8
    k_sigma: float = 3.0
    log_rate_hz: float = LOG_RATE_HZ

    def __post_init__(self) -> None:
        for name in ("notes", "steps", "levels_kpa", "preparation_notes", "s_max", "s_min"):
            object.__setattr__(self, name, tuple(tuple(x) if isinstance(x, list) else x
                                                 for x in getattr(self, name)))

    def check(self) -> None:
        if not self.notes:
            raise ValueError("no notes to play")
        if not isinstance(self.step_s, (int, float)) or not 0.02 <= self.step_s <= 60:
            raise ValueError(f"step {self.step_s!r} s: from 0.02 to 60 s")
        if len(self.steps) != len(self.levels_kpa) or not 0 <= self.preparation_steps <= len(
                self.steps):
            raise ValueError("the planned signal's steps and levels do not match")
        if not all(isinstance(v, (int, float)) and np.isfinite(v) and v >= 0
                   for v in self.levels_kpa):
            raise ValueError("the planned levels must be finite pressures >= 0 kPa")

    def as_dict(self) -> dict:
        return asdict(self)


def piano_plan(p: PianoParams, resume: dict | None = None):
    p.check()
    yield Prompt("line", PROMPTS["line"], action=("stopcock", "valve"))
    yield VerifyVented()
    yield Zero(1.0)  # the line is vented: the transducer's zero
    yield Note("performance", {"steps": len(p.levels_kpa),
                               "preparation_steps": p.preparation_steps, "step_s": p.step_s})
    yield Play(tuple(p.levels_kpa), p.step_s, log_rate_hz=p.log_rate_hz)
    yield VerifyVented()


def _params(run) -> PianoParams:
    return stored_params(run, PianoParams, "a performance")


def key_events(run) -> list[dict]:
    return [{"t_s": e["t_s"], **e["data"]} for e in run.events if e["kind"] == "key"]


def analyze_piano(run) -> dict:
    """The notes that sounded against the melody, note for note; inter-onset intervals (s);
    ``min_interval_s``: the longest a snap took after its step began, the shortest step the
    valve and the actuators allow."""
    p = _params(run)
    steps = [e for e in run.events if e["kind"] == "step"]
    if not steps:
        raise AnalysisError("the performance has not begun")
    starts = {e["data"]["step"]: e["t_s"] for e in steps}
    keys = key_events(run)
    t_perf = starts.get(p.preparation_steps, float("inf"))
    presses = [k for k in keys if k["edge"] == "press"]
    prep = [k["note"] for k in presses if k["t_s"] < t_perf]
    perf = [k for k in presses if k["t_s"] >= t_perf]
    played = [k["note"] for k in perf]
    onsets = np.array([k["t_s"] for k in perf])
    delays = [k["t_s"] - starts[k["step"]] for k in keys if k.get("step") in starts]
    first_wrong = next((i for i, (a, b) in enumerate(zip(played, p.notes)) if a != b),
                       None if len(played) == len(p.notes) else min(len(played), len(p.notes)))
    return {
        "intended": list(p.notes),
        "played": played,
        "correct": played == list(p.notes) and prep == list(p.preparation_notes),
        "first_wrong_note": first_wrong,
        "preparation": {"intended": list(p.preparation_notes), "played": prep},
        "inter_onset_s": [float(x) for x in np.diff(onsets)],
        "min_interval_s": float(max(delays)) if delays else None,
        "step_s": p.step_s,
        "steps": len(p.levels_kpa),
        "s_max": list(p.s_max), "s_min": list(p.s_min),
        "levels_kpa": [float(x) for x in p.levels_kpa],
        "thresholds": p.thresholds,
    }


def _figure(run, analysis: dict, path: str):
    from ..analysis.figures import piano_figure

    s = run.samples
    m = (s["phase"] == 2) & (s["superseded"] == 0)
    return piano_figure(s["t_s"][m], s["p_kpa"][m], key_events(run), analysis, path)


PROTOCOL = Protocol(
    name="piano", title="piano performance (S7.4, S8, Fig. 4F)", params=PianoParams,
    plan=piano_plan, prompt_keys=lambda params, resume: ["line"], prompts=PROMPTS,
    analyze=analyze_piano, figure=_figure, progress_steps=None, resumable=False)
