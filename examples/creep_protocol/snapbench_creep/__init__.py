"""Stress relaxation at constant volume: fill the actuator to a volume below its snap, hold
the pump there, log the pressure as it decays, and fit p(t) = p_inf + A exp(-t / tau).

A snapbench protocol from outside the suite (docs/protocols.md). It uses only what
snapbench documents as stable: ``Protocol`` and ``stored_params`` from
``snapbench.protocols.registry``, the plan messages of ``snapbench.protocols.engine``
(Prompt, VerifyVented, Draw, Wait, MarkVolumeZero, Zero, Stroke, Now, Log, Note,
Checkpoint), the run file's ``measurement()`` and ``samples``, and ``canvas`` and ``save``
from ``snapbench.analysis.figures``.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

from snapbench.analysis.thresholds import AnalysisError
from snapbench.protocols.engine import (Checkpoint, Draw, Log, MarkVolumeZero, Note, Now,
                                        Prompt, Stroke, VerifyVented, Wait, Zero)
from snapbench.protocols.registry import Protocol, stored_params

PROMPTS = {
    "assemble": "Close the clamping assembly under water and connect it to the water-filled "
                "setup.",
    "resume": "Resuming: relieve the actuator (open the stopcock to the reservoir), check it "
              "is connected and that the syringe plunger is back at its start.",
    "reservoir": "Open the stopcock to the water reservoir.",
    "close-reservoir": "Close the stopcock branch to the reservoir so the pump feeds only "
                       "the actuator.",
    "resume-hold": "Resuming the hold: leave the actuator connected and the stopcock to the "
                   "pump; the plunger has not moved.",
}


@dataclass(frozen=True)
class CreepParams:
    """Fill to --volume-ul at --rate-ul-s, hold for --hold-s logging the pressure (the run
    file sealed every --checkpoint-s), then empty."""

    volume_ul: float = field(default=200.0, metadata={
        "help": "Volume to fill to and hold, µL (below the actuator's snap)."})
    rate_ul_s: float = field(default=50.0, metadata={"help": "Flow rate of the fill, µL/s."})
    hold_s: float = field(default=300.0, metadata={
        "help": "How long the volume is held, s (a few time constants)."})
    checkpoint_s: float = field(default=10.0, metadata={
        "help": "Seal the run file every this many seconds of the hold."})
    draw_ul: float = field(default=1000.0, metadata={"help": "Water drawn first, µL."})
    settle_s: float = field(default=15.0, metadata={"help": "Settling after the draw, s."})

    def check(self) -> None:
        """ValueError naming the parameter that is out of range."""
        for name in ("volume_ul", "rate_ul_s", "hold_s", "checkpoint_s", "draw_ul"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not 0 < v < 1e7:
                raise ValueError(f"{name} = {v!r}: expected a positive number")
        if self.volume_ul > self.draw_ul:
            raise ValueError(f"volume_ul {self.volume_ul:g} is more than the "
                             f"{self.draw_ul:g} µL drawn")
        if not 0 < self.rate_ul_s <= 90:
            raise ValueError(f"rate_ul_s {self.rate_ul_s:g} must be in (0, 90] µL/s")
        if not 0 <= self.settle_s < 1e4:
            raise ValueError(f"settle_s {self.settle_s!r}: expected 0 or more seconds")

    def as_dict(self) -> dict:
        return asdict(self)


def _in_hold(resume: dict | None) -> bool:
    return bool(resume) and resume.get("phase") == "hold"


def prompt_keys(p: CreepParams, resume: dict | None) -> list[str]:
    if _in_hold(resume):
        return ["resume-hold"]
    return (["assemble"] if resume is None else ["resume"]) + ["reservoir", "close-reservoir"]


def plan(p: CreepParams, resume: dict | None):
    """The fill (a measured stroke), the hold (Log, sealed every checkpoint_s: a resume
    continues it to the same end on the run's clock, which ran on while the rig was down,
    and so did the actuator's relaxation; with the first attempt's zero, since none can be
    taken under pressure), the emptying."""
    if resume and resume.get("phase") == "done":
        return
    if _in_hold(resume):
        yield Prompt("resume-hold", PROMPTS["resume-hold"])
        yield Zero(offset_v=float(resume["offset_v"]))  # under pressure: no new zero
        t0, offset = float(resume["t_hold_s"]), float(resume["offset_v"])
    else:
        yield Prompt(prompt_keys(p, resume)[0], PROMPTS[prompt_keys(p, resume)[0]])
        yield VerifyVented()
        yield Prompt("reservoir", PROMPTS["reservoir"], action=("stopcock", "reservoir"))
        yield Draw(p.draw_ul, 90.0)
        yield Wait(p.settle_s)
        yield Prompt("close-reservoir", PROMPTS["close-reservoir"], action=("stopcock", "pump"))
        yield MarkVolumeZero()
        offset = yield Zero(1.0)
        yield Stroke(p.volume_ul, p.rate_ul_s, cycle=0, stroke=0)
        t0 = yield Now()
        yield Note("hold", {"volume_ul": p.volume_ul, "hold_s": p.hold_s})
    state = {"phase": "hold", "t_hold_s": t0, "volume_ul": p.volume_ul, "offset_v": offset}
    yield Checkpoint(state)
    while True:
        left = t0 + p.hold_s - (yield Now())
        if left <= 1e-6:
            break
        yield Log(min(p.checkpoint_s, left), cycle=0)
        yield Checkpoint(state)
    yield Stroke(-p.volume_ul, p.rate_ul_s, cycle=0, stroke=1)
    yield Checkpoint({"phase": "done"})


def resume_state(run):
    """A resume inside the hold tells the simulated rig that the actuator still holds the
    volume (on hardware the plunger simply has not moved)."""
    cp = run.checkpoint
    return cp, ({"held_ul": float(cp["volume_ul"])} if _in_hold(cp) else {}), None


def _hold(run):
    """(time since the hold began s, pressure kPa) of the hold's rows."""
    stored_params(run, CreepParams, "a creep test")
    start = [e for e in run.events if e["kind"] == "hold"]
    s = run.samples
    rows = (s["phase"] == 2) & (s["superseded"] == 0)
    if not start or rows.sum() < 20:
        raise AnalysisError("the run holds no hold yet (fewer than 20 logged rows)")
    t = s["t_s"][rows] - start[0]["t_s"]
    return t, s["p_kpa"][rows]


def fit_relaxation(t, p) -> dict:
    """p(t) = p_inf + A exp(-t / tau), least squares (scipy): tau (s) with its standard
    error, the relaxed fraction A / (p_inf + A) and the residuals' RMS (kPa)."""
    from scipy.optimize import curve_fit

    t, p = np.asarray(t, float), np.asarray(p, float)

    def model(x, p_inf, a, tau):
        return p_inf + a * np.exp(-x / tau)

    guess = (float(p[-1]), float(p[0] - p[-1]), max(float(t[-1] - t[0]) / 4, 1e-3))
    try:
        (p_inf, a, tau), cov = curve_fit(model, t, p, p0=guess, maxfev=20000)
    except (RuntimeError, ValueError) as e:
        raise AnalysisError(f"the relaxation does not fit an exponential: {e}") from None
    res = p - model(t, p_inf, a, tau)
    return {"tau_s": float(tau), "tau_se_s": float(np.sqrt(cov[2, 2])),
            "p_inf_kpa": float(p_inf), "relaxing_kpa": float(a),
            "relaxed_fraction": float(a / (p_inf + a)), "rms_kpa": float(np.sqrt(np.mean(res ** 2))),
            "hold_rows": int(t.size), "hold_s": float(t[-1])}


def analyze(run) -> dict:
    t, p = _hold(run)
    return fit_relaxation(t, p)


def figure(run, analysis: dict, target):
    """The hold's pressure against time, with the fitted exponential."""
    from snapbench.analysis.figures import canvas, save

    t, p = _hold(run)
    fig, (ax,) = canvas(target, 1, (7.0, 4.4))
    ax.plot(t, p, ".", ms=1.5, color="tab:blue", alpha=0.5, label="hold")
    a = analysis
    ax.plot(t, a["p_inf_kpa"] + a["relaxing_kpa"] * np.exp(-t / a["tau_s"]), color="k",
            lw=1.2, label=f"fit: tau {a['tau_s']:.1f} ± {a['tau_se_s']:.1f} s, "
                          f"{100 * a['relaxed_fraction']:.1f} % relaxes")
    ax.set(xlabel="time in the hold (s)", ylabel="pressure p (kPa)",
           title="stress relaxation at constant volume")
    ax.legend(fontsize=8)
    return save(fig, target)


PROTOCOL = Protocol(
    name="creep", title="stress relaxation at constant volume", params=CreepParams,
    plan=plan, prompt_keys=prompt_keys, prompts=PROMPTS, analyze=analyze, figure=figure,
    resume_state=resume_state)
