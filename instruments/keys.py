"""Piano-key contacts: Arduino digital inputs reported by Firmata, debounced, timestamped.

pyfirmata2 calls back on every port report; a level counts once it has been stable for
``keys.debounce_ms``, and the event carries the time of its first edge.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

from . import firmata_codec as fc
from .base import FirmataLink, InstrumentError
from .clock import Clock
from .config import KeysConfig


@dataclass(frozen=True)
class KeyEvent:
    t: float
    note: str
    kind: str  # "press" or "release"


class KeyContacts:
    NAME = "keys"

    def __init__(self, link: FirmataLink, cfg: KeysConfig, clock: Clock) -> None:
        self.cfg = cfg
        self.clock = clock
        self.link = link
        self._lock = threading.Lock()
        self._raw: dict[str, list[tuple[float, bool]]] = {n: [] for n in cfg.pins}
        self._state: dict[str, bool] = {n: False for n in cfg.pins}
        self._events: list[KeyEvent] = []
        for note, pin in cfg.pins.items():
            try:
                p = link.board.get_pin(f"d:{pin}:{'u' if cfg.pullup else 'i'}")
            except Exception as e:  # noqa: BLE001 - pyfirmata2's pin errors
                raise InstrumentError(self.NAME, f"pin {pin} for {note} unusable ({e})",
                                      "keys.pins in the rig config") from None
            # against the pull-up a closed contact pulls the pin to GND: pressed reads 0
            p.register_callback(lambda value, note=note: self._edge(note, bool(value) != cfg.pullup))
        # the board answers each port's report request with the port at once, but pyfirmata2
        # asks when the pin is made an input, before its callback exists here: ask again, now
        # that somebody listens, and wait for the answer; a first read then waits out the
        # debounce from it (a key held at connect is seen held)
        for port in sorted({pin // 8 for pin in cfg.pins.values()}):
            link.write(self.NAME, lambda port=port: link.board.sp.write(
                bytes([fc.REPORT_DIGITAL | port, 1])))
        link.sync()
        self._settled_at = clock.now() + cfg.debounce_ms / 1000.0

    def _edge(self, note: str, value: bool) -> None:
        with self._lock:
            raw = self._raw[note]
            if not raw or raw[-1][1] != value:
                raw.append((self.clock.now(), value))

    def poll(self) -> list[KeyEvent]:
        """Debounced press/release events since the last poll, in time order."""
        if getattr(self.clock, "virtual", False):
            # in virtual time the board's reports must be in before we judge stability
            self.link.sync()
        now = self.clock.now()
        hold = self.cfg.debounce_ms / 1000.0
        out = []
        with self._lock:
            for note, raw in self._raw.items():
                keep_from = len(raw)
                for i, (t, v) in enumerate(raw):
                    t_next = raw[i + 1][0] if i + 1 < len(raw) else None
                    stable = (t_next - t >= hold) if t_next is not None else (now - t >= hold)
                    if not stable:
                        if t_next is None:
                            keep_from = i  # still settling: look again next poll
                            break
                        continue
                    if v != self._state[note]:
                        self._state[note] = v
                        out.append(KeyEvent(t, note, "press" if v else "release"))
                del raw[:keep_from]
            self._events.extend(out)
        return sorted(out, key=lambda e: e.t)

    def pressed(self) -> dict[str, bool]:
        """Which keys are down now (debounced); the first call waits until the board's first
        report has been stable for ``keys.debounce_ms``."""
        self.clock.wait_until(self._settled_at)
        self.poll()
        return dict(self._state)
