"""Where a window's data comes from: the live feed of a run in progress, or a run file
(finished, or still being written by another process: followed as it grows, SWMR).

Both give ``read() -> (rows, events)`` with rows (k, 6: t_s, volume_ul, p_kpa, cycle, phase,
stroke) and the engine's event dicts, oldest first, only what is new since the last read.
"""

from __future__ import annotations

import json

import h5py
import numpy as np

from ..errors import InputError
from ..protocols import registry
from ..records import runfile

from .feed import FeedReader


class LiveSource:
    """A run in progress, through its feed; the buttons' commands go back the same way."""

    def __init__(self, reader: FeedReader) -> None:
        self.reader = reader

    def read(self):
        return self.reader.read()

    @property
    def finished(self) -> bool:
        return self.reader.finished

    @property
    def lost(self) -> int:
        return self.reader.lost_samples

    def command(self, name: str) -> None:
        self.reader.command(name)

    def closed(self) -> None:
        self.reader.set_viewer("closed")


class FileSource:
    """A run file, read incrementally: each read takes only the rows appended since the last
    (``Dataset.refresh`` on a SWMR reader), never the whole file again.

    The file is checked first by :func:`runfile.read` (in a child process, with a time limit:
    a damaged file is one RunFileError, never a hang); ``error`` says why following stopped if
    the file later stops being readable."""

    command = None

    def __init__(self, path: str) -> None:
        self.path = str(path)
        run = runfile.read(self.path)  # RunFileError for anything that is not a run file
        self.version = run.format_version
        self.finished = run.finished or run.status != "running"
        self.lost = 0
        self.error: str | None = None
        kind = str(run.attrs.get("protocol", ""))
        try:
            title = registry.get("pv" if kind == "import" else kind).title
        except InputError:
            title = kind
        from ..records.actuators import described

        self._info = {"type": "run", "t_s": 0.0, "protocol": kind,
                      "title": title, "params": run.parameters,
                      "path": self.path, "status": run.status,
                      "actuator": described(run.attrs.get("actuator", "{}"))}
        self._sent_info = False
        self._n = {"samples": 0, "events": 0, "cycles": 0}
        self.f = None
        self._once = None
        if self.version >= 2:
            self.f = _open(self.path)
        else:  # version 1 is never written any more: its rows once, as read
            m = run.samples
            self._once = np.column_stack([m["t_s"], m["volume_ul"], m["p_kpa"], m["cycle"],
                                          m["phase"], m["stroke"]]).astype(float)

    def read(self):
        events: list[dict] = []
        if not self._sent_info:
            events.append(self._info)
            self._sent_info = True
        if self.f is None or self.error:
            once, self._once = self._once, None
            return (once if once is not None else np.zeros((0, 6))), events
        try:
            rows = self._new("samples")
            ev = self._new("events")
            cyc = self._new("cycles") if "cycles" in self.f else None
            status = self.f["status"]
            status.refresh()
            state = bytes(status[()]).decode(errors="replace").strip("\x00")
        except Exception as e:  # noqa: BLE001 - the HDF5 library on a file that went bad
            self.error = f"{self.path}: stopped following ({type(e).__name__}: {e})"
            self.finished = True
            return np.zeros((0, 6)), events
        out = np.zeros((0, 6))
        if rows is not None and rows.size:
            rows = rows[rows["superseded"] == 0]
            out = np.column_stack([rows["t_s"], rows["volume_ul"], rows["p_kpa"],
                                   rows["cycle"], rows["phase"], rows["stroke"]]).astype(float)
        for e in ev if ev is not None else []:
            try:
                data = json.loads(bytes(e["data"]).decode())
            except ValueError:
                continue
            if isinstance(data, dict):
                events.append({**data, "type": bytes(e["kind"]).decode("ascii", "replace"),
                               "t_s": float(e["t_s"])})
        if cyc is not None and cyc.size:
            events.append({"type": "cycles", "t_s": float(cyc["t_s"][-1]),
                           **{k: cyc[k].tolist() for k in ("cycle", "t_s", "peak_kpa",
                                                           "high_kpa", "low_kpa")}})
        if state != "running" and not (out.size or (ev is not None and ev.size)):
            self.finished = True
            events.append({"type": "safe", "t_s": 0.0, "status": state})
        return out, events

    def _new(self, name: str):
        ds = self.f[name]
        ds.refresh()
        n = ds.shape[0]
        a = self._n[name]
        if n <= a:
            return None
        self._n[name] = n
        return ds[a:n]

    def close(self) -> None:
        if self.f:
            self.f.close()


def _open(path: str) -> h5py.File:
    """A SWMR reader (what follows a file another process writes), else a plain one."""
    try:
        return h5py.File(path, "r", swmr=True, locking=False)
    except (OSError, ValueError, RuntimeError):
        return runfile._open_for_reading(path)
