"""Piano-key contacts: Arduino digital inputs reported by Firmata, debounced, timestamped.

pyfirmata2 calls back on every port report; a level counts once it has been stable for
``keys.debounce_ms``, and the event carries the time of its first edge.
"""

from __future__ import annotations

import threading
from dataclasses import dataclass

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
            p.register_callback(lambda value, note=note: self._edge(note, bool(value)))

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
        self.poll()
        return dict(self._state)
