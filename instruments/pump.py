"""Syringe pump: a stepper on AccelStepperFirmata, in µL and µL/s.

A stroke runs the stepper at constant speed, so the syringe moves in increments of one step
(2.1 µL on the paper's rig) at regular intervals; :class:`Move` gives the time of every step.
Position is tracked in steps from the connect-time fill; software travel limits keep the
plunger inside the syringe. Every move ends with the firmware's move-complete report, waited
for with a timeout.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

import numpy as np

from . import firmata_codec as fc
from .base import FirmataLink, InstrumentError
from .clock import Clock
from .config import PumpConfig


@dataclass(frozen=True)
class Move:
    """A constant-speed move: ``steps`` (signed, + dispenses) from ``t_start`` (s)."""

    t_start: float
    steps: int
    steps_per_s: float
    ul_per_step: float

    @property
    def duration_s(self) -> float:
        return abs(self.steps) / self.steps_per_s

    @property
    def t_end(self) -> float:
        return self.t_start + self.duration_s

    def step_times(self) -> np.ndarray:
        """Time (s) at which each step has been made, ascending."""
        return self.t_start + np.arange(1, abs(self.steps) + 1) / self.steps_per_s

    def volumes_ul(self, start_ul: float) -> np.ndarray:
        """Cumulative dispensed volume (µL) after each step."""
        sign = 1 if self.steps >= 0 else -1
        return start_ul + sign * self.ul_per_step * np.arange(1, abs(self.steps) + 1)


class SyringePump:
    NAME = "pump"

    def __init__(self, link: FirmataLink, cfg: PumpConfig, clock: Clock) -> None:
        self.link = link
        self.cfg = cfg
        self.clock = clock
        self.ul_per_step = cfg.ul_per_step
        self.position = 0  # steps since connect, + = dispensed
        self._done = threading.Event()
        self._reported: int | None = None
        self._move: Move | None = None
        link.on_stepper_reply(self._reply)
        dev = cfg.device
        link.sysex(self.NAME, fc.ACCELSTEPPER, fc.stepper_config(
            dev, cfg.step_pin, cfg.dir_pin, half_step=cfg.microsteps == 2,
            enable_pin=cfg.enable_pin))
        link.sysex(self.NAME, fc.ACCELSTEPPER, fc.stepper_zero(dev))
        link.sysex(self.NAME, fc.ACCELSTEPPER, fc.stepper_acceleration(dev, 0.0))
        if cfg.enable_pin is not None:
            link.sysex(self.NAME, fc.ACCELSTEPPER, fc.stepper_enable(dev, True))

    # --- state -------------------------------------------------------------------------------

    @property
    def dispensed_ul(self) -> float:
        return self.position * self.ul_per_step

    @property
    def fill_ul(self) -> float:
        """Water in the syringe now (µL)."""
        return self.cfg.start_fill_ul - self.dispensed_ul

    @property
    def moving(self) -> bool:
        return self._move is not None

    def _reply(self, data: list[int]) -> None:
        if len(data) < 7 or data[1] != self.cfg.device:
            return
        if data[0] in (fc.STEPPER_MOVE_COMPLETE, fc.STEPPER_REPORT_POSITION):
            self._reported = fc.decode_signed(data[2:7])
            if data[0] == fc.STEPPER_MOVE_COMPLETE:
                self._done.set()

    # --- motion ------------------------------------------------------------------------------

    def _steps_for(self, volume_ul: float) -> int:
        if not np.isfinite(volume_ul):
            raise ValueError(f"pump: volume {volume_ul} µL is not a number")
        return int(round(volume_ul / self.ul_per_step))

    def start(self, volume_ul: float, rate_ul_s: float) -> Move:
        """Start a stroke of ``volume_ul`` (+ dispense, - draw) at ``rate_ul_s``; returns at once."""
        return self._start(self._steps_for(volume_ul), rate_ul_s, target=None)

    def start_to(self, dispensed_ul: float, rate_ul_s: float) -> Move:
        """Start a move to an absolute plunger position, ``dispensed_ul`` from where it was at
        connect (the firmware's own count: a host that lost track still lands there)."""
        target = self._steps_for(dispensed_ul)
        return self._start(target - self.position, rate_ul_s, target=target)

    def _start(self, steps: int, rate_ul_s: float, *, target: int | None) -> Move:
        if self._move is not None:
            raise InstrumentError(self.NAME, "a move is already running",
                                  "that the previous stroke was waited for")
        if not 0 < rate_ul_s <= self.cfg.max_rate_ul_s:
            raise ValueError(
                f"pump: rate {rate_ul_s} µL/s outside (0, {self.cfg.max_rate_ul_s}] µL/s "
                "(pump.max_rate_ul_s)")
        new_fill = self.fill_ul - steps * self.ul_per_step
        if new_fill < -1e-9 or new_fill > self.cfg.capacity_ul + 1e-9:
            raise InstrumentError(
                self.NAME,
                f"refusing to move {steps * self.ul_per_step:+.1f} µL: the syringe would hold "
                f"{new_fill:.1f} µL, outside 0-{self.cfg.capacity_ul:g} µL",
                "the syringe fill (pump.start_fill_ul) and the stroke volume")
        speed = rate_ul_s / self.ul_per_step
        dev = self.cfg.device
        self._done.clear()
        self.link.sysex(self.NAME, fc.ACCELSTEPPER, fc.stepper_speed(dev, speed))
        t0 = self.clock.now()
        self.link.sysex(self.NAME, fc.ACCELSTEPPER, fc.stepper_step(dev, steps) if target is None
                        else fc.stepper_to(dev, target))
        self._move = Move(t0, steps, speed, self.ul_per_step)
        if steps == 0:
            self._done.set()
        return self._move

    def wait(self, timeout_s: float | None = None) -> None:
        """Wait for the running move's completion report; InstrumentError on timeout."""
        move = self._move
        if move is None:
            return
        self.clock.wait_until(move.t_end)
        margin = self.cfg.move_timeout_margin_s if timeout_s is None else timeout_s
        if not self._done.wait(margin):
            self._move = None
            self.link.ensure(self.NAME, "during a move")
            raise self._missing_report(move, margin)
        self.position += move.steps
        if self._reported is not None and self._reported != self.position:
            # the firmware's count is the truth for where the plunger is
            self.position = self._reported
        self._move = None

    def _missing_report(self, move: Move, margin_s: float) -> InstrumentError:
        """What the board says of a move whose completion report did not come: asked for its
        position, so that the error tells a late report from a slow or a missing move."""
        start, end = self.position, self.position + move.steps
        self._reported = None
        try:
            self.link.sysex(self.NAME, fc.ACCELSTEPPER, fc.stepper_report_position(self.cfg.device))
            self.link.sync()
        except InstrumentError:
            pass
        seen = self._reported
        what = (f"no move-complete report within {margin_s:g} s of the move's expected end "
                f"({move.steps:+d} steps from position {start} in {move.duration_s:.2f} s); ")
        if seen is None:
            return InstrumentError(
                self.NAME, what + "asked for its position, the board sent none",
                "that the board runs firmware with AccelStepper (snapbench's does) and "
                "pump.device")
        if seen == end:
            return InstrumentError(
                self.NAME, what + f"the board reports position {seen}, the move's end: its "
                "report came late", "the board's speed (an emulated or overloaded board runs "
                "behind the clock) and pump.move_timeout_margin_s")
        if seen == start:
            return InstrumentError(
                self.NAME, what + f"the board reports position {seen}: it has not moved",
                "the stepper configuration (pump.device, pump.step_pin, pump.dir_pin) and "
                "that the firmware has AccelStepper (snapbench's does)")
        return InstrumentError(
            self.NAME, what + f"the board reports position {seen} on the way from {start} to "
            f"{end}: still moving, slower than asked", "whether something set an acceleration, "
            "and the board's speed (an emulated or overloaded board runs behind the clock); "
            "pump.move_timeout_margin_s")

    def move(self, volume_ul: float, rate_ul_s: float) -> Move:
        m = self.start(volume_ul, rate_ul_s)
        self.wait()
        return m

    def move_to(self, dispensed_ul: float, rate_ul_s: float) -> Move:
        """Move to an absolute position (:meth:`start_to`) and wait for it."""
        m = self.start_to(dispensed_ul, rate_ul_s)
        self.wait()
        return m

    def dispense(self, volume_ul: float, rate_ul_s: float) -> Move:
        if volume_ul < 0:
            raise ValueError(f"pump: dispense volume must be >= 0, got {volume_ul} µL")
        return self.move(volume_ul, rate_ul_s)

    def draw(self, volume_ul: float, rate_ul_s: float) -> Move:
        if volume_ul < 0:
            raise ValueError(f"pump: draw volume must be >= 0, got {volume_ul} µL")
        return self.move(-volume_ul, rate_ul_s)

    def stop(self) -> None:
        """Stop now (the safe state). Never raises on a dead link."""
        move = self._move
        try:
            self.link.sysex(self.NAME, fc.ACCELSTEPPER, fc.stepper_stop(self.cfg.device))
        except InstrumentError:
            self._move = None
            return
        if move is not None:
            self._done.wait(0.5)
            if self._reported is not None:
                self.position = self._reported
            self._move = None
