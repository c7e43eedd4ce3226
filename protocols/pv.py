"""PV characterisation (S3.2) as a plan.

Steps 1-3 are operator prompts; step 4 draws 2 mL from the reservoir; step 5 waits 15 s and
closes the reservoir branch; step 6 zeroes the transducer; step 7 preconditions against the
Mullins effect with strokes 50 % beyond the measurement range until two successive inflation
curves differ by less than a tolerance. Then N cycles of inflation and deflation at the chosen
flow rate, step by step, with a sync event at the start and end of every stroke.
"""

from __future__ import annotations

from dataclasses import asdict, dataclass

from .engine import Checkpoint, Draw, MarkVolumeZero, Note, Prompt, Stroke, Wait, Zero, curve_change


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

    def check(self) -> None:
        if not 0 < self.volume_ul <= self.draw_ul / self.precondition_factor:
            raise ValueError(
                f"volume_ul {self.volume_ul} must be > 0 and, with preconditioning at "
                f"{self.precondition_factor}x, fit in the {self.draw_ul} µL drawn")
        if not 0 < self.rate_ul_s <= 90:
            raise ValueError(f"rate_ul_s {self.rate_ul_s} must be in (0, 90] µL/s")
        if self.cycles < 1:
            raise ValueError(f"cycles must be >= 1, got {self.cycles}")

    def as_dict(self) -> dict:
        return asdict(self)


def _prime(p: PVParams, resuming: bool):
    yield Prompt("reservoir", "Connect the branch to the water reservoir and open the stopcock "
                 "to it (S3.2 step 3).", action=("stopcock", "reservoir"))
    yield Draw(p.draw_ul, p.draw_rate_ul_s)
    yield Wait(p.settle_s)
    yield Prompt("close-reservoir", "Close the stopcock branch to the reservoir so the pump "
                 "feeds only the actuator (step 5).", action=("stopcock", "pump"))
    yield MarkVolumeZero()
    yield Zero(p.zero_s)


def pv_plan(p: PVParams, resume: dict | None = None):
    """The S3.2 procedure. ``resume`` is the last checkpoint of a crashed run."""
    p.check()
    start = 0
    if resume and resume.get("phase") == "measure":
        start = int(resume.get("cycle", 0))
        yield Prompt("resume", f"Resuming at measurement cycle {start + 1}: check the actuator "
                     "is connected and the syringe plunger is back at its start.")
        yield from _prime(p, True)
    else:
        yield Prompt("assemble", "Close the clamping assembly under water and connect it to the "
                     "water-filled setup (S3.2 step 1).")
        yield Prompt("degas", "Pull a partial vacuum with the 20 %-filled syringe to trap air "
                     "bubbles, then release it slowly (steps 2-3).")
        yield from _prime(p, False)
        pre = p.volume_ul * p.precondition_factor
        prev = None
        for k in range(p.precondition_max):
            up = yield Stroke(pre, p.rate_ul_s, cycle=k, stroke=2 * k, phase=1)
            yield Stroke(-pre, p.rate_ul_s, cycle=k, stroke=2 * k + 1, phase=1)
            if prev is not None:
                change = curve_change(prev, up)
                yield Note("precondition", {"cycle": k, "rms_change_kpa": change})
                if change < p.precondition_tol_kpa:
                    break
            prev = up
        yield Checkpoint({"phase": "measure", "cycle": 0})
    for c in range(start, p.cycles):
        yield Note("sync", {"edge": "start", "cycle": c, "stroke": 2 * c})
        yield Stroke(p.volume_ul, p.rate_ul_s, cycle=c, stroke=2 * c)
        yield Note("sync", {"edge": "end", "cycle": c, "stroke": 2 * c})
        yield Note("sync", {"edge": "start", "cycle": c, "stroke": 2 * c + 1})
        yield Stroke(-p.volume_ul, p.rate_ul_s, cycle=c, stroke=2 * c + 1)
        yield Note("sync", {"edge": "end", "cycle": c, "stroke": 2 * c + 1})
        yield Checkpoint({"phase": "measure", "cycle": c + 1})
