"""PV characterisation (S3.2) as a plan.

Steps 1-3 are operator prompts; step 4 draws 2 mL from the reservoir; step 5 waits 15 s and
closes the reservoir branch; step 6 zeroes the transducer; step 7 preconditions against the
Mullins effect with strokes 50 % beyond the measurement range until two successive inflation
curves differ by less than a tolerance. Then N cycles of inflation and deflation at the chosen
flow rate, step by step, with a sync event at the start and end of every stroke.

What a bench can do wrong is checked as the run goes: after every cycle the volume balance
(a leak loses water, so the deflation ends below the pressure the inflation started from) and
at every checkpoint that the valve vents when told (a stuck valve). Either stops the run safely
with the reason. A checkpoint follows every cycle, preconditioning included, so a resume goes
back at most one cycle.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

from ..analysis.balance import loss_since_ul
from ..analysis.cycles import cycle_average
from ..analysis.slope import initial_slope
from ..analysis.thresholds import AnalysisError, analyze
from ..instruments.base import InstrumentError
from .engine import (Checkpoint, Draw, MarkVolumeZero, Note, Prompt, Stroke, VerifyVented, Wait,
                     Zero, curve_change)
from .registry import Protocol, stored_params

PROMPTS = {
    "assemble": "Close the clamping assembly under water and connect it to the water-filled "
                "setup (S3.2 step 1).",
    "degas": "Pull a partial vacuum with the 20 %-filled syringe to trap air bubbles, then "
             "release it slowly (steps 2-3).",
    "resume": "Resuming: relieve the actuator (open the stopcock to the reservoir), check it is "
              "connected and that the syringe plunger is back at its start.",
    "reservoir": "Connect the branch to the water reservoir and open the stopcock to it "
                 "(S3.2 step 3).",
    "close-reservoir": "Close the stopcock branch to the reservoir so the pump feeds only the "
                       "actuator (step 5).",
}


def prompt_keys(resume: dict | None) -> list[str]:
    """The prompts a run asks, in order: a new run (``resume`` None) or a resumed one."""
    first = ["assemble", "degas"] if resume is None else ["resume"]
    return first + ["reservoir", "close-reservoir"]


@dataclass(frozen=True)
class PVParams:
    volume_ul: float = 800.0  # measurement stroke
    rate_ul_s: float = 50.0
    cycles: int = 5
    draw_ul: float = 2000.0
    draw_rate_ul_s: float = 90.0
    settle_s: float = 15.0
    precondition_factor: float = 1.5  # at least 50 % beyond the measurement range
    precondition_tol_kpa: float = 0.02  # RMS change between successive curves
    precondition_max: int = 12
    zero_s: float = 1.0
    leak_tol_ul: float = 3.0  # volume a cycle may lose before the run stops (a leak)

    def check(self) -> None:
        """ValueError naming the parameter, its value and the allowed range."""
        for name in ("volume_ul", "rate_ul_s", "draw_ul", "draw_rate_ul_s", "settle_s",
                     "precondition_factor", "precondition_tol_kpa", "zero_s", "leak_tol_ul"):
            v = getattr(self, name)
            if not isinstance(v, (int, float)) or isinstance(v, bool) or not v == v \
                    or v in (float("inf"), float("-inf")):
                raise ValueError(f"{name} = {v!r}: expected a finite number")
        if not 0 < self.volume_ul <= self.draw_ul / self.precondition_factor:
            raise ValueError(
                f"volume_ul {self.volume_ul:g} must be > 0 and, with preconditioning at "
                f"{self.precondition_factor:g}x, fit in the {self.draw_ul:g} µL drawn "
                f"(at most {self.draw_ul / self.precondition_factor:g} µL)")
        if not 0 < self.rate_ul_s <= 90:
            raise ValueError(f"rate_ul_s {self.rate_ul_s:g} must be in (0, 90] µL/s")
        if not isinstance(self.cycles, int) or self.cycles < 1:
            raise ValueError(f"cycles must be an integer >= 1, got {self.cycles!r}")
        if not isinstance(self.precondition_max, int) or self.precondition_max < 2:
            raise ValueError(f"precondition_max must be an integer >= 2, got "
                             f"{self.precondition_max!r}")
        if self.precondition_factor < 1 or self.settle_s < 0 or self.zero_s <= 0 \
                or self.leak_tol_ul <= 0:
            raise ValueError("precondition_factor >= 1, settle_s >= 0, zero_s > 0 and "
                             "leak_tol_ul > 0 are required")

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass(frozen=True)
class SettledPVParams(PVParams):
    """PV parameters for comparing conditions measured one after another (rates, loads):
    preconditioned further than a PV run, since softening still under way while the
    conditions go by reads as a dependence on them. At the PV tolerance the simulated
    actuator still changes by 0.013 kPa RMS per cycle, as much as 40 µL/s of the default rate
    dependence or 0.004 kPa/N of a load slope; 0.005 is just above the noise floor of that
    change (0.0035 kPa on the simulated rig)."""

    precondition_tol_kpa: float = 0.005
    precondition_max: int = 20


def _prime(p: PVParams, first: list[str]):
    for key in first:
        yield Prompt(key, PROMPTS[key])
    yield VerifyVented()
    yield Prompt("reservoir", PROMPTS["reservoir"], action=("stopcock", "reservoir"))
    yield Draw(p.draw_ul, p.draw_rate_ul_s)
    yield Wait(p.settle_s)
    yield Prompt("close-reservoir", PROMPTS["close-reservoir"], action=("stopcock", "pump"))
    yield MarkVolumeZero()
    yield Zero(p.zero_s)


def _balanced(p: PVParams, before, up, down, phase: str, cycle: int):
    """The volume balance of one cycle against the deflation ``before`` it at the same rate
    (None for a cycle that has none: the first of a run or of a rate): a Note, or the run
    stops on a leak."""
    if before is None:
        return
    loss = loss_since_ul([s.p_kpa for s in before], [s.volume_ul for s in up],
                         [s.p_kpa for s in up], [s.p_kpa for s in down])
    yield Note("balance", {"phase": phase, "cycle": cycle, "lost_ul": loss})
    if loss == loss and loss > p.leak_tol_ul:
        raise InstrumentError(
            "circuit", f"{loss:.1f} µL lost over {phase} cycle {cycle + 1} (a leak: more than "
            f"the {p.leak_tol_ul:g} µL a cycle may lose)",
            "the clamping assembly, the stopcock and the tube fittings")


@dataclass(frozen=True)
class Segment:
    """A run of measurement cycles under one condition (a flow rate, a load).

    ``label``: what the condition is, for the run file's ``segment`` events and the analysis;
    ``before``: prompts at the segment's start (and again when a resume starts inside it);
    ``each_cycle``: prompts before every cycle of it; ``zero``: the transducer is zeroed again at
    its start (the actuator is relieved there, at ΔV = 0), as a PV run of its own would.
    """

    rate_ul_s: float
    cycles: int
    label: dict = field(default_factory=dict)
    before: tuple = ()
    each_cycle: tuple = ()
    zero: bool = False  # zero the transducer at the segment's start (the actuator relieved)


def pv_plan(p: PVParams, resume: dict | None = None):
    """The S3.2 procedure. ``resume`` is the last checkpoint of the run being continued ({} if
    it had none), or None for a new run."""
    yield from characterise(p, [Segment(p.rate_ul_s, p.cycles)], resume)


def characterise(p: PVParams, segments: list[Segment], resume: dict | None = None):
    """Prime, zero and precondition once (at ``p.rate_ul_s``), then measure every segment's
    cycles in turn; cycles are numbered through all segments, and a checkpoint follows each."""
    p.check()
    state = resume or {}
    phase = state.get("phase")
    start = int(state.get("cycle", 0))
    total = sum(s.cycles for s in segments)
    if phase == "measure" and start >= total:
        return  # everything was measured before the run stopped
    yield from _prime(p, prompt_keys(resume)[:-2])
    if phase != "measure":
        yield from precondition(p, state)
        start = 0
    c0 = 0
    for i, seg in enumerate(segments):
        yield from measure(p, i, seg, c0, start)
        c0 += seg.cycles


def precondition(p: PVParams, state: dict, extra: dict | None = None):
    """Step 7: strokes ``precondition_factor`` beyond the measurement range until two
    successive inflations differ by less than ``precondition_tol_kpa`` (RMS), a checkpoint
    after each; ends with the checkpoint that starts the measurement. ``state``: a resumed
    run's checkpoint ({} for a new one); ``extra``: more state for every checkpoint."""
    extra = extra or {}
    pre = p.volume_ul * p.precondition_factor
    prev = None
    first = int(state.get("cycle", 0)) if state.get("phase") == "precondition" else 0
    done = False
    # a resume compares afresh (the curves before a re-prime are not comparable), so it
    # gets at least two more cycles
    last_down = None
    for k in range(first, max(first + 2, p.precondition_max)):
        up = yield Stroke(pre, p.rate_ul_s, cycle=k, stroke=2 * k, phase=1)
        down = yield Stroke(-pre, p.rate_ul_s, cycle=k, stroke=2 * k + 1, phase=1)
        yield from _balanced(p, last_down, up, down, "preconditioning", k)
        last_down = down
        if prev is not None:
            change = curve_change(prev, up)
            yield Note("precondition", {"cycle": k, "rms_change_kpa": change})
            done = change < p.precondition_tol_kpa
        prev = up
        if done:
            break
        yield VerifyVented()
        yield Checkpoint({"phase": "precondition", "cycle": k + 1, **extra})
    yield Note("precondition", {"cycles": k + 1, "converged": done})
    yield VerifyVented()
    yield Checkpoint({"phase": "measure", "cycle": 0, **extra})


def measure(p: PVParams, i: int, seg: Segment, c0: int, start: int, extra: dict | None = None):
    """Segment ``i``: its cycles ``c0 .. c0 + seg.cycles - 1`` from ``start`` on (those
    before were measured before a resume), a checkpoint after each with ``extra`` state."""
    extra = extra or {}
    c1 = c0 + seg.cycles
    if start >= c1:
        return
    last_down = None
    yield Note("segment", {"segment": i, "first_cycle": c0, "cycles": seg.cycles,
                           "rate_ul_s": seg.rate_ul_s, **seg.label})
    if seg.zero:
        yield Zero(p.zero_s)  # each rate as its own S3.2 run: its own step 6
    for msg in seg.before:
        yield msg
    for c in range(max(start, c0), c1):
        for msg in seg.each_cycle:
            yield msg
        yield Note("sync", {"edge": "start", "cycle": c, "stroke": 2 * c})
        up = yield Stroke(p.volume_ul, seg.rate_ul_s, cycle=c, stroke=2 * c)
        yield Note("sync", {"edge": "end", "cycle": c, "stroke": 2 * c})
        yield Note("sync", {"edge": "start", "cycle": c, "stroke": 2 * c + 1})
        down = yield Stroke(-p.volume_ul, seg.rate_ul_s, cycle=c, stroke=2 * c + 1)
        yield Note("sync", {"edge": "end", "cycle": c, "stroke": 2 * c + 1})
        yield from _balanced(p, last_down, up, down, "measurement", c)
        last_down = down
        yield VerifyVented()
        yield Checkpoint({"phase": "measure", "cycle": c + 1, **extra})


def stored_segments(run, params_cls, segments_of) -> list[dict]:
    """The segments a run's plan measured, rebuilt from its stored parameters: ``segment``,
    ``first_cycle``, ``cycles`` and the label of each. AnalysisError for parameters that do
    not make a valid plan (a damaged or foreign file)."""
    p = stored_params(run, params_cls)
    out, c0 = [], 0
    for i, s in enumerate(segments_of(p)):
        out.append({"segment": i, "first_cycle": c0, "cycles": s.cycles, **s.label})
        c0 += s.cycles
    return out


def measure_steps(p: PVParams, cycles: int, ul_per_step: float, resume: dict | None) -> int:
    """Pump steps the measurement still has to make, for the progress bar."""
    done = int((resume or {}).get("cycle", 0)) if (resume or {}).get("phase") == "measure" else 0
    return max(0, cycles - done) * 2 * int(round(p.volume_ul / ul_per_step))


def analyze_pv(run) -> dict:
    """Thresholds of a run file's measurement phase (kPa, µL), with the cycle-averaged curve."""
    m = run.measurement()
    if m["t_s"].size < 5:
        raise AnalysisError(f"the run holds {m['t_s'].size} measurement steps; nothing to "
                            "analyse yet")
    res = analyze(m["volume_ul"], m["p_kpa"], m["t_s"])
    res["curve"] = cycle_average(m["volume_ul"], m["p_kpa"], m["stroke"], m["direction"])
    res["initial_slope"] = initial_slope(m["volume_ul"], m["p_kpa"], p_max_kpa=res["p_max_kpa"])
    return res


def _figure(run, analysis: dict, path: str):
    from ..analysis.figures import pv_figure

    m = run.measurement()
    return pv_figure(m["volume_ul"], m["p_kpa"], m["direction"], analysis, path,
              title=f"PV characterisation ({len(analysis.get('cycles', []))} cycles)")


PROTOCOL = Protocol(
    name="pv", title="PV characterisation (S3.2)", params=PVParams, plan=pv_plan,
    prompt_keys=lambda params, resume: prompt_keys(resume), prompts=PROMPTS,
    analyze=analyze_pv, figure=_figure,
    progress_steps=lambda p, ul, resume: measure_steps(p, p.cycles, ul, resume))
