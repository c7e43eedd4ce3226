"""Fatigue campaign (S3.4, Fig. 2B): cyclic loading through the valve, PV characterisations
at scheduled cycle counts.

The circuit is primed, zeroed and preconditioned once (S3.2 steps 1-7) and characterised at
N = 0. Then, for each scheduled count N_i: the stopcock is turned to the loading branch, the
valve plays the trapezoid until N_i cycles are done (in blocks, a checkpoint after each), the
stopcock is turned back to the measurement branch, the actuator rests for the recovery time
(the viscoelastic shift of S3.4 must not bias the result) and is characterised with
``cycles`` PV cycles. The schedule always holds 0 and the last cycle.

Days long, so every stage resumes: a loading block from the last cycle in the run file's
cycles table (a cycle is counted once it is logged, and none twice), the recovery wait with
the time the program was down counted, a characterisation from its next PV cycle.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..analysis.conditions import segment_thresholds, threshold_slopes
from ..analysis.fatigue import Trapezoid, loading_stats
from ..analysis.thresholds import AnalysisError
from ..instruments.transducer import LOG_RATE_HZ
from .engine import Checkpoint, Load, Note, Now, Prompt, VerifyVented, Wait
from .pv import PROMPTS as PV_PROMPTS, PVParams, Segment, _prime, measure, precondition, \
    prompt_keys as pv_prompt_keys
from .registry import Protocol, stored_params

LADDER = (1, 10, 100, 1000, 5000, 10_000, 20_000, 30_000, 40_000)  # the paper's counts
PROMPTS = {
    **PV_PROMPTS,
    "to-loading": "Turn the stopcock to the loading branch (the valve's water reservoir) "
                  "(S3.4).",
    "to-measurement": "Turn the stopcock back to the measurement branch (the syringe pump).",
}
RECOVERY_CHUNK_S = 60.0  # the recovery wait checkpoints this often (pause, abort, resume)


@dataclass(frozen=True)
class FatigueParams(PVParams):
    """PV parameters (``cycles``: PV cycles per characterisation) plus the loading: the
    trapezoid (kPa, s), how many loading cycles, when to characterise, the recovery time."""

    loading_cycles: int = 50_000
    low_kpa: float = 0.0
    high_kpa: float = 30.0
    rise_s: float = 1.0
    hold_high_s: float = 4.0
    fall_s: float = 1.0
    hold_low_s: float = 4.0
    schedule: tuple = ()  # loading-cycle counts to characterise at; () = the paper's ladder
    recovery_s: float = 3600.0
    ao_rate_hz: float = 100.0
    log_rate_hz: float = LOG_RATE_HZ
    checkpoint_cycles: int = 100
    trace_every: int = 1000
    plateau_tol_kpa: float = 1.0

    def __post_init__(self) -> None:
        object.__setattr__(self, "schedule", tuple(self.schedule))

    @property
    def shape(self) -> Trapezoid:
        return Trapezoid(self.low_kpa, self.high_kpa, self.rise_s, self.hold_high_s,
                         self.fall_s, self.hold_low_s)

    def counts(self) -> list[int]:
        """The loading-cycle counts at which the actuator is characterised, 0 and the last
        among them."""
        n = self.loading_cycles
        given = self.schedule or tuple(x for x in LADDER if x < n)
        return sorted({0, n, *(int(x) for x in given if 0 < x < n)})

    def check(self) -> None:
        super().check()
        if not isinstance(self.loading_cycles, int) or isinstance(self.loading_cycles, bool) \
                or not 1 <= self.loading_cycles <= 10_000_000:
            raise ValueError(f"loading cycles {self.loading_cycles!r}: an integer from 1 to "
                             "10,000,000")
        for name in ("low_kpa", "high_kpa", "rise_s", "hold_high_s", "fall_s", "hold_low_s",
                     "recovery_s", "ao_rate_hz", "log_rate_hz", "plateau_tol_kpa"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not np.isfinite(v):
                raise ValueError(f"{name} = {v!r}: expected a finite number")
        if not 0 <= self.low_kpa < self.high_kpa:
            raise ValueError(f"the trapezoid runs from low {self.low_kpa:g} to high "
                             f"{self.high_kpa:g} kPa: need 0 <= low < high")
        if min(self.rise_s, self.hold_high_s, self.fall_s, self.hold_low_s) <= 0:
            raise ValueError("rise, hold and fall times must all be > 0 s")
        if self.recovery_s < 0 or self.plateau_tol_kpa <= 0 or self.ao_rate_hz <= 0 \
                or self.log_rate_hz <= 0:
            raise ValueError("recovery >= 0 s, plateau tolerance > 0 kPa and rates > 0 Hz "
                             "are required")
        try:
            self.shape.samples(self.ao_rate_hz)
        except ValueError as e:
            raise ValueError(f"{e} (the valve's output rate)") from None
        for name in ("checkpoint_cycles", "trace_every"):
            v = getattr(self, name)
            if not isinstance(v, int) or isinstance(v, bool) or v < 1:
                raise ValueError(f"{name} must be an integer >= 1, got {v!r}")
        for x in self.schedule:
            if isinstance(x, bool) or not isinstance(x, int) or not 0 <= x <= self.loading_cycles:
                raise ValueError(f"schedule entry {x!r}: each must be an integer cycle count "
                                 f"from 0 to {self.loading_cycles}")


def segments(p: FatigueParams) -> list[Segment]:
    """One characterisation per scheduled count, labelled with it.

    Each zeroes the transducer first: the actuator rests relieved at ΔV = 0 on the measurement
    branch then, and a transducer's offset drifts over days (the simulated Keller's 0.05 kPa/h
    is 7 kPa over the 139 h of a full campaign, far more than the effect to be measured)."""
    return [Segment(p.rate_ul_s, p.cycles, {"loading_cycles": n}, zero=True)
            for n in p.counts()]


def prompt_keys(p: FatigueParams, resume: dict | None) -> list[str]:
    keys = pv_prompt_keys(resume)
    return keys + (["to-loading", "to-measurement"] if len(p.counts()) > 1 else [])


def fatigue_plan(p: FatigueParams, resume: dict | None = None):
    """The S3.4 campaign. ``resume``: the state to continue from (see :func:`resume_state`),
    None for a new campaign."""
    p.check()
    state = resume or {}
    phase = state.get("phase")
    counts = p.counts()
    c = p.cycles
    yield from _prime(p, pv_prompt_keys(resume)[:-2])
    if phase in (None, "precondition"):
        yield from precondition(p, state, {"char": 0, "loaded": 0})
        i0, pv_done, loaded, stage = 0, 0, 0, "measure"
    else:
        i0, pv_done = int(state.get("char", 0)), int(state.get("cycle", 0))
        loaded, stage = int(state.get("loaded", 0)), phase
    until = state.get("until")
    for i in range(i0, len(counts)):
        target = counts[i]
        if stage == "load":
            if loaded < target:
                yield Prompt("to-loading", PROMPTS["to-loading"], action=("stopcock", "valve"),
                             motor="loading")
                yield Note("campaign", {"stage": "loading", "from": loaded, "to": target})
            while loaded < target:
                n = min(p.checkpoint_cycles, target - loaded)
                yield Load(p.shape, loaded, n, ao_rate_hz=p.ao_rate_hz,
                           log_rate_hz=p.log_rate_hz, block_cycles=min(10, n),
                           trace_every=p.trace_every, tol_kpa=p.plateau_tol_kpa,
                           planned=p.loading_cycles)
                loaded += n
                yield VerifyVented()
                yield Checkpoint({"phase": "load", "char": i, "cycle": pv_done,
                                  "loaded": loaded})
            yield Prompt("to-measurement", PROMPTS["to-measurement"],
                         action=("stopcock", "pump"), motor="measurement")
            stage, until = "recover", None
        if stage == "recover":
            yield Note("campaign", {"stage": "recovery", "after": loaded,
                                    "seconds": p.recovery_s})
            yield from _recover(p, i, pv_done, loaded, until)
            stage = "measure"
        extra = {"char": i, "loaded": loaded}
        yield from measure(p, i, segments(p)[i], i * c, max(pv_done, i * c), extra)
        pv_done = (i + 1) * c
        stage = "load"


def _recover(p: FatigueParams, i: int, pv_done: int, loaded: int, until: float | None):
    """Rest ``p.recovery_s`` on the measurement branch (until clock time ``until`` when a
    resume continues a wait), in chunks with a checkpoint each."""
    now = yield Now()
    end = now + p.recovery_s if until is None else float(until)
    state = {"phase": "recover", "char": i, "cycle": pv_done, "loaded": loaded, "until": end}
    yield Checkpoint(state)
    while True:
        now = yield Now()
        if now >= end - 1e-9:
            break
        yield Wait(min(RECOVERY_CHUNK_S, end - now))
        yield Checkpoint(state)


def resume_state(run) -> tuple[dict, dict, float | None]:
    """Where a crashed campaign goes on, and what its simulated actuator has been through.

    The last checkpoint, except that loading continues after the last cycle in the cycles
    table (the unsealed ones a crash left are kept: they happened). Returns (state, simulated
    rig options: the loading stretches as (t_start, t_end, cycles), the clock time the last
    logged cycle ended: the resumed clock starts after it)."""
    state = dict(run.checkpoint)
    cyc = run.cycles
    logged = int(cyc["cycle"][-1]) + 1 if cyc.size else 0
    if logged > int(state.get("loaded", 0)):
        # loading went on after the last seal. It starts only once a characterisation is
        # complete, so a seal still in that characterisation ("measure", char i) means the
        # loading toward the next one (char i + 1)
        char = int(state.get("char", 0)) + (state.get("phase") == "measure")
        state.update(phase="load", char=char, loaded=logged)
    stretches = loading_stretches(run)
    return state, {"loading_history": stretches}, (stretches[-1][1] if stretches else None)


def loading_stretches(run) -> list[tuple[float, float, int]]:
    """The campaign's runs of consecutive loading cycles (s, s, count): a gap longer than a
    period between two logged cycles ends a stretch."""
    cyc = run.cycles
    if cyc.size == 0:
        return []
    p = _params(run)
    T = p.shape.period_s
    t = np.asarray(cyc["t_s"], float)
    cut = np.flatnonzero(np.diff(t) > 1.5 * T) + 1
    out = []
    for a, b in zip(np.concatenate([[0], cut]), np.concatenate([cut, [t.size]])):
        out.append((float(t[a]), float(t[b - 1] + T), int(b - a)))
    return out


def _params(run) -> FatigueParams:
    return stored_params(run, FatigueParams, "a valid campaign")


def _stopped(run) -> str | None:
    """Why a campaign that did not finish stopped, from its events (None if it finished)."""
    if run.finished:
        return None
    for e in reversed(run.events):
        d = e["data"]
        if e["kind"] == "fault":
            return f"{d.get('instrument')}: {d.get('what')}"
        if e["kind"] == "abort":
            return str(d.get("reason"))
    return "the program stopped (crash or power loss): resume it" if run.status in (
        "running", "crashed") else run.status


def analyze_fatigue(run) -> dict:
    """Thresholds against loading cycles (Fig. 2B(i)) with their trend per cycle, the N = 0
    values, and the loading log in numbers; works on a stopped campaign too."""
    p = _params(run)
    counts = p.counts()
    m = run.measurement()
    labels = [{"first_cycle": i * p.cycles, "cycles": p.cycles, "characterisation": i,
               "loading_cycles": n} for i, n in enumerate(counts)]
    rows = []
    if m["t_s"].size >= 5:
        rows = [r for r in segment_thresholds(m["t_s"], m["volume_ul"], m["p_kpa"],
                                              m["p_std_kpa"], m["cycle"], labels)
                if r["cycles_measured"] > 0]
    if not rows:
        raise AnalysisError("the campaign holds no characterisation yet")
    chars = [{"cycle": r["loading_cycles"], **{k: v for k, v in r.items()
                                               if k != "loading_cycles"}} for r in rows]
    slopes = threshold_slopes(rows, "loading_cycles") if len(rows) > 1 else {
        "p_max": None, "p_min": None}
    n0 = chars[0] if chars[0]["cycle"] == 0 else None
    cyc = run.cycles
    return {
        "cycles_completed": int(cyc["cycle"][-1]) + 1 if cyc.size else 0,
        "cycles_planned": p.loading_cycles,
        "stopped": _stopped(run),
        "characterisations": chars,
        "n0": None if n0 is None else {"p_max_kpa": n0["p_max_kpa"],
                                       "p_min_kpa": n0["p_min_kpa"]},
        "slope_p_max_kpa_per_cycle": slopes["p_max"],
        "slope_p_min_kpa_per_cycle": slopes["p_min"],
        "recovery_s": p.recovery_s,
        "loading": loading_stats(cyc),
    }


def _figure(run, analysis: dict, path: str):
    from ..analysis.figures import fatigue_figure

    return fatigue_figure(run.measurement(), _params(run).cycles, analysis, path)


PROTOCOL = Protocol(
    name="fatigue", title="fatigue campaign (S3.4, Fig. 2B)", params=FatigueParams,
    plan=fatigue_plan, prompt_keys=prompt_keys, prompts=PROMPTS, analyze=analyze_fatigue,
    figure=_figure, progress_steps=None, resume_state=resume_state,
    motor_prompts=("to-loading", "to-measurement"))
