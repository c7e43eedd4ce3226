"""The live feed: the engine's event stream in a shared-memory ring, read by the live window.

One writer (the engine's thread, through :class:`FeedWriter`, a sink), one reader (the live
window's GUI timer, in its own process, through :class:`FeedReader`). The writer never waits
and never allocates per row: it writes the row into the mapped file, then bumps a counter. A
reader that falls more than the ring's length behind (a frozen window) loses the oldest rows
and is told how many; the run loses nothing, its run file has every row.

The other way, the window's buttons leave commands (pause, resume, abort) in a small queue of
the same file that the engine polls (:class:`engine.Control`), and the window says how it is
(starting, showing, failed with a reason, closed).

Layout (little-endian, one file, mapped by both processes): a header of 64 int64 slots, a
512-byte message, the sample ring (``SAMPLE_CAP`` rows of ``COLUMNS`` float64), the event
ring (``EVENT_CAP`` bytes of records: uint32 length, then JSON).
"""

from __future__ import annotations

import json
import mmap
import os
import tempfile

import numpy as np

MAGIC = 0x534E4150_46454544  # "SNAPFEED"
COLUMNS = ("t_s", "volume_ul", "p_kpa", "cycle", "phase", "stroke")
SAMPLE_CAP = 1 << 18  # rows (12.6 MB): a PV run is ~10^4 steps, a piano minute 3000 means
EVENT_CAP = 1 << 22  # bytes (4 MB)
_HEADER = 64 * 8
_MESSAGE = 512
# header slots
_MAGIC, _SAMPLES, _EVENT_BYTES, _CMD_SEQ, _VIEWER, _RUN, _READ = 0, 1, 2, 3, 4, 5, 6
_CMD_RING = 8  # slots 8..15: the last 8 commands
VIEWER_STATES = ("starting", "showing", "failed", "closed")
RUN_STATES = ("running", "finished")
_CODES = {"pause": 1, "resume": 2, "abort": 3}
_NAMES = {v: k for k, v in _CODES.items()}


def _size(sample_cap: int, event_cap: int) -> int:
    return _HEADER + _MESSAGE + sample_cap * len(COLUMNS) * 8 + event_cap


class _Mapped:
    def __init__(self, path: str, sample_cap: int, event_cap: int, *, create: bool) -> None:
        self.path = path
        self.sample_cap = sample_cap
        self.event_cap = event_cap
        size = _size(sample_cap, event_cap)
        fd = os.open(path, (os.O_RDWR | os.O_CREAT | os.O_EXCL) if create else os.O_RDWR, 0o600)
        try:
            if create:
                os.ftruncate(fd, size)
            elif os.fstat(fd).st_size != size:
                raise ValueError(f"{path}: not a live feed of this snapbench (size)")
            self._mm = mmap.mmap(fd, size)
        finally:
            os.close(fd)
        self.header = np.frombuffer(self._mm, np.int64, 64, 0)
        self._message = np.frombuffer(self._mm, np.uint8, _MESSAGE, _HEADER)
        off = _HEADER + _MESSAGE
        self.samples = np.frombuffer(self._mm, np.float64, sample_cap * len(COLUMNS),
                                     off).reshape(sample_cap, len(COLUMNS))
        self.events = np.frombuffer(self._mm, np.uint8, event_cap,
                                    off + sample_cap * len(COLUMNS) * 8)
        if create:
            self.header[_MAGIC] = MAGIC
        elif self.header[_MAGIC] != MAGIC:
            raise ValueError(f"{path}: not a live feed (no magic number)")

    # the viewer's state and message -------------------------------------------------------

    @property
    def viewer(self) -> str:
        return VIEWER_STATES[int(self.header[_VIEWER]) % len(VIEWER_STATES)]

    @property
    def message(self) -> str:
        raw = bytes(self._message)
        return raw.split(b"\0", 1)[0].decode("utf-8", "replace")

    @property
    def finished(self) -> bool:
        return int(self.header[_RUN]) == 1

    def close(self) -> None:
        del self.header, self._message, self.samples, self.events
        self._mm.close()


class FeedWriter(_Mapped):
    """The engine's side: a sink for its events and a :class:`engine.Control`."""

    def __init__(self, path: str | None = None, *, sample_cap: int = SAMPLE_CAP,
                 event_cap: int = EVENT_CAP) -> None:
        if path is None:
            folder = "/dev/shm" if os.path.isdir("/dev/shm") else None
            fd, path = tempfile.mkstemp(prefix="snapbench-live-", suffix=".feed", dir=folder)
            os.close(fd)
            os.unlink(path)  # created again, exclusively, at its full size
        super().__init__(path, sample_cap, event_cap, create=True)
        self._n = 0
        self._e = 0
        self._seen = 0
        self._stroke = -1
        self._row = np.zeros(len(COLUMNS))

    def __call__(self, ev: dict) -> None:
        kind = ev["type"]
        if kind == "sample":
            self._sample(ev["t_s"], ev["volume_ul"], ev["p_kpa"], ev["cycle"], ev["phase"],
                         self._stroke)
            return
        if kind == "stream":
            self._stream(ev)
            return
        if kind == "stroke_start":
            self._stroke = int(ev["stroke"])
        elif kind == "cycles":
            r = ev["rows"]
            ev = {"type": "cycles", "t_s": ev["t_s"],
                  **{k: r[k].tolist() for k in ("cycle", "t_s", "peak_kpa", "high_kpa",
                                                "low_kpa")}}
        self.event(ev)

    def _sample(self, t, v, p, cycle, phase, stroke) -> None:
        row = self._row
        row[0], row[1], row[2], row[3], row[4], row[5] = t, v, p, cycle, phase, stroke
        self.samples[self._n % self.sample_cap] = row
        self._n += 1
        self.header[_SAMPLES] = self._n  # after the row: a reader never sees it half written

    def _stream(self, ev: dict) -> None:
        t = np.asarray(ev["t_s"], float)
        n = min(t.size, self.sample_cap)
        block = np.empty((n, len(COLUMNS)))
        block[:, 0] = t[-n:]
        block[:, 1] = np.nan
        block[:, 2] = np.asarray(ev["p_kpa"], float)[-n:]
        block[:, 3] = ev["cycle"]
        block[:, 4] = 2
        block[:, 5] = -1
        i = self._n % self.sample_cap
        k = min(n, self.sample_cap - i)
        self.samples[i:i + k] = block[:k]
        self.samples[:n - k] = block[k:]
        self._n += n
        self.header[_SAMPLES] = self._n

    def event(self, ev: dict) -> None:
        """Any JSON-able event (numpy scalars and arrays are converted)."""
        payload = json.dumps(ev, default=_plain, separators=(",", ":")).encode()
        if len(payload) + 4 > self.event_cap // 4:
            return  # never one event that would push out a quarter of the ring
        rec = len(payload).to_bytes(4, "little") + payload
        self._put(self._e, rec)
        self._e += len(rec)
        self.header[_EVENT_BYTES] = self._e

    def _put(self, pos: int, data: bytes) -> None:
        cap = self.event_cap
        i = pos % cap
        buf = np.frombuffer(data, np.uint8)
        k = min(buf.size, cap - i)
        self.events[i:i + k] = buf[:k]
        self.events[:buf.size - k] = buf[k:]

    def poll(self) -> str | None:
        """The newest command the window left since the last poll ("pause", "resume",
        "abort"), or "detached" once the window has failed or closed."""
        seq = int(self.header[_CMD_SEQ])
        cmd = None
        while self._seen < seq:
            self._seen += 1
            name = _NAMES.get(int(self.header[_CMD_RING + self._seen % 8]))
            # an abort is never overtaken by a later click
            cmd = "abort" if "abort" in (cmd, name) else name
        if cmd is None and self.viewer in ("failed", "closed"):
            return "detached"
        return cmd

    def behind(self) -> int:
        """Rows written that the window has not read yet (a slow or frozen window)."""
        return self._n - int(self.header[_READ])

    def finish(self) -> None:
        """The run has ended (the window keeps what it shows)."""
        self.header[_RUN] = 1

    def remove(self) -> None:
        """Unlink the file (a window that has it mapped keeps its copy)."""
        try:
            os.unlink(self.path)
        except FileNotFoundError:
            pass


class FeedReader(_Mapped):
    """The window's side: what arrived since the last read, and the buttons' commands."""

    def __init__(self, path: str, *, sample_cap: int = SAMPLE_CAP,
                 event_cap: int = EVENT_CAP) -> None:
        super().__init__(path, sample_cap, event_cap, create=False)
        self._n = 0
        self._e = 0
        self.lost_samples = 0
        self.lost_events = 0

    def read(self) -> tuple[np.ndarray, list[dict]]:
        """(new sample rows (k, 6) in ``COLUMNS`` order, new events), oldest first."""
        n = int(self.header[_SAMPLES])
        if n - self._n > self.sample_cap:  # lapped: the oldest are gone
            self.lost_samples += n - self.sample_cap - self._n
            self._n = n - self.sample_cap
        idx = np.arange(self._n, n) % self.sample_cap
        rows = self.samples[idx]  # a copy
        if int(self.header[_SAMPLES]) - self._n > self.sample_cap:
            # overwritten while copied: keep the rows that were still whole
            keep = int(self.header[_SAMPLES]) - self.sample_cap - self._n
            self.lost_samples += keep
            rows = rows[keep:]
        self._n = n
        self.header[_READ] = n
        return rows, self._read_events()

    def _read_events(self) -> list[dict]:
        e = int(self.header[_EVENT_BYTES])
        cap = self.event_cap
        if e - self._e > cap:
            self.lost_events += 1  # records cannot be counted once lapped
            self._e = e
            return []
        out = []
        raw = self._get(self._e, e - self._e)
        if int(self.header[_EVENT_BYTES]) - self._e > cap:
            self.lost_events += 1
            self._e = int(self.header[_EVENT_BYTES])
            return []
        i = 0
        while i + 4 <= len(raw):
            k = int.from_bytes(raw[i:i + 4], "little")
            if i + 4 + k > len(raw):
                break
            try:
                out.append(json.loads(raw[i + 4:i + 4 + k]))
            except ValueError:
                self.lost_events += 1
            i += 4 + k
        self._e += i
        return out

    def _get(self, pos: int, n: int) -> bytes:
        cap = self.event_cap
        i = pos % cap
        k = min(n, cap - i)
        return bytes(self.events[i:i + k]) + bytes(self.events[:n - k])

    def command(self, name: str) -> None:
        """Leave ``name`` ("pause", "resume", "abort") for the engine."""
        seq = int(self.header[_CMD_SEQ]) + 1
        self.header[_CMD_RING + seq % 8] = _CODES[name]
        self.header[_CMD_SEQ] = seq

    def set_viewer(self, state: str, message: str = "") -> None:
        raw = message.encode()[:_MESSAGE - 1]
        self._message[:] = 0
        self._message[:len(raw)] = np.frombuffer(raw, np.uint8)
        self.header[_VIEWER] = VIEWER_STATES.index(state)


def _plain(x):
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, np.generic):
        return x.item()
    if isinstance(x, (tuple, set)):
        return list(x)
    return str(x)
