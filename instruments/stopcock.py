"""A motorised stopcock: the loading/measurement branch of a fatigue campaign (S3.4) turned by
an Arduino digital output instead of the operator (``[stopcock] motor_pin``)."""

from __future__ import annotations

from .base import FirmataLink, InstrumentError
from .clock import Clock
from .config import StopcockConfig

BRANCHES = ("loading", "measurement")


class MotorStopcock:
    NAME = "stopcock"

    def __init__(self, link: FirmataLink, cfg: StopcockConfig, clock: Clock) -> None:
        self.cfg = cfg
        self.clock = clock
        self._link = link
        try:
            self._pin = link.board.get_pin(f"d:{cfg.motor_pin}:o")
        except Exception as e:  # noqa: BLE001 - pyfirmata2's pin errors
            raise InstrumentError(self.NAME, f"pin {cfg.motor_pin} unusable ({e})",
                                  "stopcock.motor_pin in the rig config") from None

    def turn(self, branch: str) -> None:
        """Select ``branch`` ("loading" or "measurement") and wait ``turn_s`` for the valve."""
        if branch not in BRANCHES:
            raise ValueError(f"stopcock branch {branch!r}: expected loading or measurement")
        level = self.cfg.loading_level if branch == "loading" else 1 - self.cfg.loading_level
        self._link.write(self.NAME, lambda: self._pin.write(level))
        self.clock.sleep(self.cfg.turn_s)
