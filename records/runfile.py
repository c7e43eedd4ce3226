"""One HDF5 file per run: appended while acquiring, readable while written, sealed at every
checkpoint, continued in place by a resume. Schema for third parties: docs/run-format.md.

* root attributes, written once at creation: ``format`` ("snapbench-run"), ``format_version``
  (2), ``protocol``, ``parameters``, ``rig``, ``calibration``, ``actuator`` (JSON),
  ``software``, ``notes``, ``start_time``.
* ``status`` and ``end_time`` (scalars); ``samples`` (one row per pump step, and the
  decimated trace of a cyclic loading), ``cycles`` (one summary row per loading cycle of a
  fatigue campaign), ``events`` (the event log) and ``seals`` (one row per checkpoint): 1-D
  compound datasets, chunked, appended to.

**Seals.** At a checkpoint the writer flushes and fsyncs the rows, then appends a seal (the row
counts, a digest of every row so far and the plan's state) and fsyncs again. A reader trusts
the rows a verified seal covers. What follows the last seal (the stroke a crash interrupted)
is kept when it is plausible and marked ``superseded`` once a resume has measured it again;
rows a power cut left as zeros or garbage are not plausible and are left out.

**Resume in place.** :func:`rebase` rewrites a crashed or stopped run as a plain file (a copy
of a crash image is kept beside it first), with its tail marked; :meth:`RunWriter.append_to`
then continues it under the next attempt number. Every row of every attempt stays in the one
file, and a killed resume leaves it resumable again.

Every read goes through :func:`read`, which runs the HDF5 library in a child process with a
time limit (a damaged file can make it retry for minutes or crash) and turns any failure into
one :class:`RunFileError`. HDF5's own file locks are off on both sides: a reader (a live
viewer, a second `analyze`) must never stop a resume from opening the file, and a second
writer is kept out by ``RUN.h5.lock`` instead (:class:`LockFile`).
"""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import shutil
import time
from dataclasses import dataclass, field
from datetime import datetime, timezone
from pathlib import Path

import h5py
import numpy as np

from .. import __version__
from ..errors import InputError, bounded, one_line

FORMAT = "snapbench-run"
FORMAT_VERSION = 3  # 3: the cycles table; its seals count and digest it too
SAMPLE_FIELDS = {
    "t_s": "f8", "volume_ul": "f8", "p_kpa": "f8", "p_std_kpa": "f8", "count": "i4",
    "cycle": "i4", "stroke": "i4", "direction": "i1", "phase": "i1", "attempt": "i1",
    "superseded": "i1",
}
SAMPLE_DTYPE = np.dtype([(k, v) for k, v in SAMPLE_FIELDS.items()])
EVENT_DTYPE = np.dtype([("t_s", "f8"), ("kind", "S16"), ("data", "S512"), ("attempt", "i1")])
# one row per loading cycle of a fatigue campaign (analysis/fatigue.py computes them)
SUMMARY_FIELDS = {
    "cycle": "i8", "t_s": "f8", "peak_kpa": "f4", "trough_kpa": "f4", "high_kpa": "f4",
    "low_kpa": "f4", "rise_s": "f4", "fall_s": "f4", "reached": "i1",
}
CYCLE_FIELDS = {**SUMMARY_FIELDS, "attempt": "i1"}
CYCLE_DTYPE = np.dtype([(k, v) for k, v in CYCLE_FIELDS.items()])
SEAL_DTYPE = np.dtype([("t_s", "f8"), ("wall_s", "f8"), ("samples", "i8"), ("events", "i8"),
                       ("cycles", "i8"), ("digest", "S48"), ("state", "S1024")])
SEAL_DTYPE_V2 = np.dtype([("t_s", "f8"), ("wall_s", "f8"), ("samples", "i8"), ("events", "i8"),
                          ("digest", "S32"), ("state", "S1024")])
STATUSES = ("running", "complete", "aborted", "crashed", "resumed")
FINISHED = ("complete", "resumed")
CHUNK = 1024
# the oldest format that keeps SWMR: HDF5 1.10 and later read it (Debian's h5dump, MATLAB,
# HDFView, an older h5py); "latest" would take the newest encodings of whichever HDF5 the
# installed h5py wheel bundles (2.0 writes datatype messages that 1.10 cannot read)
LIBVER = ("v110", "latest")
READ_TIMEOUT_S = 8.0  # plus one second per 50 MB: the limit on opening and reading a run file
MAX_ATTEMPTS = 100


class RunFileError(InputError):
    pass


def now_iso() -> str:
    return datetime.now(timezone.utc).isoformat(timespec="seconds")


# --- digests ---------------------------------------------------------------------------------


class _Digest:
    """Running digest of the rows written so far (samples with ``superseded`` zeroed, since a
    resume marks rows after they were sealed, and events)."""

    def __init__(self) -> None:
        self.samples = hashlib.blake2b(digest_size=8)
        self.events = hashlib.blake2b(digest_size=8)
        self.cycles = hashlib.blake2b(digest_size=8)

    def add_samples(self, block: np.ndarray) -> None:
        b = np.array(block, SAMPLE_DTYPE, copy=True)
        b["superseded"] = 0
        self.samples.update(b.tobytes())

    def add_events(self, block: np.ndarray) -> None:
        self.events.update(np.ascontiguousarray(block, EVENT_DTYPE).tobytes())

    def add_cycles(self, block: np.ndarray) -> None:
        self.cycles.update(np.ascontiguousarray(block, CYCLE_DTYPE).tobytes())

    def hexdigest(self) -> str:
        """48 hex digits; a version-2 seal is the first 32 (it had no cycles)."""
        return self.samples.hexdigest() + self.events.hexdigest() + self.cycles.hexdigest()


def _verified_seals(samples: np.ndarray, events: np.ndarray, cycles: np.ndarray,
                    seals: np.ndarray) -> int:
    """Index of the last seal whose counts fit the file and whose digest matches, or -1.

    Seals are checked in order; the first that fails ends the trust (a later seal cannot be
    good if the rows of an earlier one are not)."""
    d = _Digest()
    ns = ne = nc = 0
    last = -1
    for k, s in enumerate(seals):
        n_s, n_e, n_c = int(s["samples"]), int(s["events"]), int(s["cycles"])
        if not (ns <= n_s <= samples.size and ne <= n_e <= events.size
                and nc <= n_c <= cycles.size):
            break
        d.add_samples(samples[ns:n_s])
        d.add_events(events[ne:n_e])
        d.add_cycles(cycles[nc:n_c])
        ns, ne, nc = n_s, n_e, n_c
        want = bytes(s["digest"]).rstrip(b"\0")
        if d.hexdigest().encode()[:len(want)] != want or len(want) not in (32, 48):
            break
        last = k
    return last


def _plausible_samples(tail: np.ndarray, t_prev: float) -> int:
    """How many rows at the start of an unsealed tail look like measured steps."""
    if tail.size == 0:
        return 0
    t = tail["t_s"]
    finite = (np.isfinite(t) & np.isfinite(tail["volume_ul"]) & np.isfinite(tail["p_kpa"])
              & np.isfinite(tail["p_std_kpa"]))
    # a loading trace (phase 2) has no syringe volume (NaN) and no direction (0)
    trace = tail["phase"] == 2
    finite = finite | (trace & np.isnan(tail["volume_ul"]) & np.isfinite(t)
                       & np.isfinite(tail["p_kpa"]) & np.isfinite(tail["p_std_kpa"]))
    ok = (finite & (tail["count"] >= 1)
          & np.where(trace, tail["direction"] == 0, np.isin(tail["direction"], (-1, 1)))
          & np.isin(tail["phase"], (0, 1, 2)) & (tail["attempt"] >= 0)
          & (np.abs(tail["p_kpa"]) < 1e6) & ~(np.abs(tail["volume_ul"]) >= 1e9))
    with np.errstate(invalid="ignore"):
        ok &= np.diff(np.concatenate([[t_prev], t])) > 0
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if bad.size else tail.size


def _plausible_cycles(tail: np.ndarray, next_cycle: int, t_prev: float) -> int:
    """How many rows at the start of an unsealed cycles tail are summaries that continue the
    count (each the next cycle, later than the last)."""
    if tail.size == 0:
        return 0
    want = next_cycle + np.arange(tail.size)
    with np.errstate(invalid="ignore"):
        ok = ((tail["cycle"] == want) & np.isfinite(tail["t_s"])
              & (np.diff(np.concatenate([[t_prev], tail["t_s"]])) > 0)
              & np.isin(tail["reached"], (0, 1)) & (tail["attempt"] >= 0))
    bad = np.flatnonzero(~ok)
    return int(bad[0]) if bad.size else tail.size


def _plausible_events(tail: np.ndarray) -> int:
    """How many rows at the start of an unsealed event tail are events (a time, a kind, a
    JSON object); a power cut's zeros have none."""
    n = 0
    for row in tail:
        try:
            kind = bytes(row["kind"]).decode("ascii")
            data = json.loads(bytes(row["data"]).decode())
        except (UnicodeDecodeError, ValueError):
            break
        if not (np.isfinite(row["t_s"]) and kind and kind.isprintable()
                and isinstance(data, dict)):
            break
        n += 1
    return n


# --- writing -----------------------------------------------------------------------------------


def _create_datasets(f: h5py.File, status: str) -> None:
    f.create_dataset("status", data=np.bytes_(status.encode()), dtype="S16")
    f.create_dataset("end_time", data=np.bytes_(b""), dtype="S32")
    for name, dt, chunk in (("samples", SAMPLE_DTYPE, CHUNK), ("events", EVENT_DTYPE, 64),
                            ("cycles", CYCLE_DTYPE, CHUNK), ("seals", SEAL_DTYPE, 16)):
        f.create_dataset(name, shape=(0,), maxshape=(None,), dtype=dt, chunks=(chunk,))


def _fsync_file(f: h5py.File) -> None:
    f.flush()
    with contextlib.suppress(Exception):  # a driver without a file handle cannot be synced
        os.fsync(f.id.get_vfd_handle())


def _fsync_dir(path: Path) -> None:
    with contextlib.suppress(OSError):
        fd = os.open(path.parent, os.O_RDONLY)
        try:
            os.fsync(fd)
        finally:
            os.close(fd)


class RunWriter:
    """Append-only SWMR writer of one attempt of a run. ``close`` sets the status."""

    def __init__(self, path: str | Path, *, protocol: str, parameters: dict, rig: dict,
                 calibration: dict | None = None, actuator: dict | None = None,
                 notes: str = "", extra_attrs: dict | None = None) -> None:
        """Create a new run file (attempt 0)."""
        self.path = Path(path)
        f = h5py.File(self.path, "w", libver=LIBVER, locking=False)
        try:
            self._create(f, protocol, parameters, rig, calibration, actuator, notes,
                         extra_attrs)
        except BaseException:
            # interrupted before the file held anything: no half-made file is left behind
            f.close()
            self.path.unlink(missing_ok=True)
            raise

    def _create(self, f, protocol, parameters, rig, calibration, actuator, notes,
                extra_attrs) -> None:
        a = f.attrs
        a["format"] = FORMAT
        a["format_version"] = FORMAT_VERSION
        a["protocol"] = protocol
        a["parameters"] = json.dumps(parameters)
        a["rig"] = json.dumps(rig, default=str)
        a["calibration"] = json.dumps(calibration or {})
        a["actuator"] = json.dumps(actuator or {})
        a["software"] = f"snapbench {__version__}"
        a["notes"] = notes
        a["start_time"] = now_iso()
        for k, v in (extra_attrs or {}).items():
            a[k] = v
        _create_datasets(f, "running")
        self._open(f, attempt=0, digest=_Digest())

    @classmethod
    def append_to(cls, path: str | Path) -> "RunWriter":
        """Continue a run that :func:`rebase` prepared, as its next attempt."""
        path = Path(path)
        run = read(path)
        if run.format_version != FORMAT_VERSION or run.rebased is None:
            raise RunFileError(f"{path}: not prepared for a resume (rebase it first)")
        d = _Digest()
        d.add_samples(run.raw_samples)
        d.add_events(run.raw_events)
        d.add_cycles(run.raw_cycles)
        self = cls.__new__(cls)
        self.path = path
        try:
            f = h5py.File(path, "a", libver=LIBVER, locking=False)
        except OSError as e:
            raise RunFileError(f"{path}: cannot be opened for writing ({one_line(str(e), 160)})"
                               ) from None
        if (f["samples"].shape[0], f["events"].shape[0], f["cycles"].shape[0]) != (
                run.raw_samples.size, run.raw_events.size, run.raw_cycles.size):
            f.close()  # every row of a rebased file is trusted: anything else is not ours
            raise RunFileError(f"{path}: changed since it was prepared for the resume")
        del f.attrs["rebased_for_attempt"]  # attributes are fixed once SWMR starts
        f["status"][()] = np.bytes_(b"running")
        f["end_time"][()] = np.bytes_(b"")
        self._open(f, attempt=run.rebased, digest=d)
        return self

    def _open(self, f: h5py.File, *, attempt: int, digest: _Digest) -> None:
        f.swmr_mode = True
        self.f = f
        self.attempt = attempt
        self._samples = f["samples"]
        self._events = f["events"]
        self._seals = f["seals"]
        self._cycles = f["cycles"]
        self.n = self._samples.shape[0]
        self.n_events = self._events.shape[0]
        self.n_cycles = self._cycles.shape[0]
        self._pending_cycles: list[np.ndarray] = []
        self._digest = digest
        self._pending: list[np.ndarray] = []
        self._pending_rows = 0
        self._flushed_at = time.monotonic()
        self.closed = False
        _fsync_file(f)

    def _write(self, ds, start: int, block: np.ndarray) -> None:
        k = block.shape[0]
        ds.resize((start + k,))
        # the low-level write: h5py's slicing costs more than the disk on a per-step append
        fspace = ds.id.get_space()
        fspace.select_hyperslab((start,), (k,))
        ds.id.write(h5py.h5s.create_simple((k,)), fspace, block)

    FLUSH_INTERVAL_S = 0.05  # wall time: how stale a reader's view of the samples may be
    FLUSH_ROWS = 4096

    def append(self, rows: dict[str, np.ndarray]) -> None:
        """Append sample rows (same length per field; ``attempt`` and ``superseded`` are the
        writer's). They reach the file, flushed for readers, within ``FLUSH_INTERVAL_S`` of
        wall time, and always before a seal, an event or the close: a crash can cost at most
        that much of the stroke it interrupts, which a resume measures again anyway."""
        k = len(next(iter(rows.values())))
        if k == 0:
            return
        block = np.zeros(k, SAMPLE_DTYPE)
        for name in SAMPLE_FIELDS:
            if name not in ("attempt", "superseded"):
                block[name] = np.asarray(rows[name])
        block["attempt"] = self.attempt
        self._pending.append(block)
        self._pending_rows += k
        self._digest.add_samples(block)
        self.n += k
        if (self._pending_rows >= self.FLUSH_ROWS
                or time.monotonic() - self._flushed_at >= self.FLUSH_INTERVAL_S):
            self.flush()

    def append_cycles(self, rows: np.ndarray) -> None:
        """Append loading-cycle summaries (the fields of ``CYCLE_DTYPE`` but ``attempt``),
        written with the next flush of the samples."""
        if len(rows) == 0:
            return
        block = np.zeros(len(rows), CYCLE_DTYPE)
        for name in CYCLE_FIELDS:
            if name != "attempt":
                block[name] = rows[name]
        block["attempt"] = self.attempt
        self._pending_cycles.append(block)
        self._digest.add_cycles(block)
        self.n_cycles += block.size
        if time.monotonic() - self._flushed_at >= self.FLUSH_INTERVAL_S:
            self.flush()

    def flush(self) -> None:
        """Write the buffered rows and flush the file (readers see everything)."""
        if self._pending:
            block = np.concatenate(self._pending) if len(self._pending) > 1 else self._pending[0]
            self._write(self._samples, self.n - block.size, block)
            self._pending = []
            self._pending_rows = 0
        if self._pending_cycles:
            block = np.concatenate(self._pending_cycles)
            self._write(self._cycles, self.n_cycles - block.size, block)
            self._pending_cycles = []
        self.f.flush()
        self._flushed_at = time.monotonic()

    def event(self, t_s: float, kind: str, **data) -> None:
        """Log one event. ``kind``: at most 16 ASCII characters (ValueError otherwise: a
        protocol's kinds are its own names, not data). ``data``: a JSON object; one longer than
        512 bytes is stored as ``{"truncated": its first 400 bytes as text}``."""
        tag = kind.encode("ascii")
        if not 0 < len(tag) <= 16:
            raise ValueError(f"event kind {kind!r}: 1 to 16 ASCII characters")
        payload = json.dumps(data, default=str).encode()
        if len(payload) > 512:
            payload = json.dumps({"truncated": payload[:400].decode(errors="ignore")}).encode()
        row = np.array([(t_s, tag, payload, self.attempt)], EVENT_DTYPE)
        self._write(self._events, self.n_events, row)
        self._digest.add_events(row)
        self.n_events += 1
        self.flush()

    def seal(self, t_s: float, state: dict) -> None:
        """A checkpoint: every row so far is made durable, then sealed with ``state`` (the
        plan's position, JSON) so that a resume can trust it."""
        blob = json.dumps(state).encode()
        if len(blob) > 1024:
            raise RunFileError("checkpoint state exceeds 1024 bytes")
        self.flush()
        _fsync_file(self.f)  # the rows reach the disk before the seal that vouches for them
        row = np.array([(t_s, datetime.now(timezone.utc).timestamp(), self.n, self.n_events,
                         self.n_cycles, self._digest.hexdigest().encode(), blob)], SEAL_DTYPE)
        self._write(self._seals, self._seals.shape[0], row)
        _fsync_file(self.f)

    def set_status(self, status: str) -> None:
        if status not in STATUSES:
            raise RunFileError(f"unknown status {status!r}")
        self.flush()
        self.f["status"][()] = np.bytes_(status.encode())
        self.f.flush()

    def close(self, status: str) -> None:
        if self.closed:
            return
        self.set_status(status)
        self.f["end_time"][()] = np.bytes_(now_iso().encode())
        _fsync_file(self.f)
        self.f.close()
        self.closed = True


# --- reading -----------------------------------------------------------------------------------


@dataclass
class Run:
    """A run file as far as it can be trusted (what :func:`read` returns).

    ``samples`` and ``events`` hold the sealed rows and, after them, the plausible rows of
    the unsealed tail; ``trust`` says how many of each there are and what was left out.
    """

    attrs: dict
    status: str
    end_time: str
    samples: dict[str, np.ndarray]
    events: list[dict]
    seals: list[dict]
    analysis: dict | None
    format_version: int = FORMAT_VERSION
    trust: dict = field(default_factory=dict)
    raw_samples: np.ndarray | None = field(default=None, repr=False)
    raw_events: np.ndarray | None = field(default=None, repr=False)
    rebased: int | None = None  # the attempt a rebased file is ready for, else None
    raw_cycles: np.ndarray = field(default_factory=lambda: np.zeros(0, CYCLE_DTYPE), repr=False)

    @property
    def parameters(self) -> dict:
        try:
            p = json.loads(self.attrs.get("parameters", "{}"))
        except ValueError:
            return {}
        return p if isinstance(p, dict) else {}

    @property
    def checkpoint(self) -> dict:
        """The plan's state at the last verified seal ({} before the first)."""
        return self.seals[-1]["state"] if self.seals else {}

    @property
    def attempts(self) -> int:
        """How many attempts have begun: the first run and every resume (one that was killed
        before its first sample counts too: it logged an event)."""
        a = self.samples["attempt"]
        last = max([int(a.max())] if a.size else [0], default=0)
        return max([last, *(e["attempt"] for e in self.events)]) + 1

    @property
    def finished(self) -> bool:
        return self.status in FINISHED

    @property
    def damage(self) -> str | None:
        """What a reader had to leave out of a damaged file, in words; None if nothing."""
        t = self.trust
        bad = []
        if t.get("seals_in_file", 0) > t.get("seals", 0):
            bad.append(f"{t['seals_in_file'] - t['seals']} of {t['seals_in_file']} seals do "
                       "not verify")
        if t.get("dropped_samples") or t.get("dropped_events") or t.get("dropped_cycles"):
            bad.append(f"{t['dropped_samples']} sample rows, {t['dropped_events']} events "
                       f"and {t.get('dropped_cycles', 0)} cycle summaries after the last good "
                       "seal are not readable data")
        return "; ".join(bad) or None

    @property
    def cycles(self) -> np.ndarray:
        """The loading-cycle summaries (CYCLE_DTYPE rows; empty but for fatigue runs)."""
        return self.raw_cycles

    def measurement(self) -> dict[str, np.ndarray]:
        """The measurement record: phase 0, without the rows a resume measured again."""
        m = (self.samples["phase"] == 0) & (self.samples["superseded"] == 0)
        return {k: v[m] for k, v in self.samples.items()}

    def to_dataframe(self, measurement_only: bool = False):
        """The sample rows as a ``pandas.DataFrame``, a column per field (docs/run-format.md;
        ``measurement_only``: as :meth:`measurement`). Needs pandas (``pip install
        snapbench[pandas]``): InputError naming it where it is missing."""
        try:
            import pandas as pd
        except ImportError:
            raise InputError("to_dataframe needs pandas: pip install 'snapbench[pandas]'"
                             ) from None
        return pd.DataFrame(self.measurement() if measurement_only else self.samples)


def _decode(x) -> str:
    return x.decode() if isinstance(x, bytes) else str(x)


def _attr(v):
    if isinstance(v, bytes):
        return v.decode(errors="replace")
    if isinstance(v, str):
        return v
    return v.item() if hasattr(v, "item") and getattr(v, "size", 1) == 1 else v


def read(path: str | Path, *, timeout_s: float | None = None) -> Run:
    """Read a run file, also while another process writes it or after its writer died.

    The HDF5 library runs in a child process with a time limit (``READ_TIMEOUT_S`` plus one
    second per 50 MB); any failure, hang or crash is one RunFileError."""
    path = Path(path)
    try:
        size = path.stat().st_size
    except FileNotFoundError:
        raise RunFileError(f"{path}: no such run file") from None
    except OSError as e:
        raise RunFileError(f"{path}: cannot read ({e.strerror or e})") from None
    if path.is_dir():
        raise RunFileError(f"{path}: is a folder, not a run file")
    limit = timeout_s if timeout_s is not None else READ_TIMEOUT_S + size / 50e6
    try:
        return bounded(_read, str(path), timeout_s=limit, what=str(path))
    except RunFileError:
        raise
    except InputError as e:
        raise RunFileError(str(e)) from None


def _open_for_reading(path: str) -> h5py.File:
    try:
        with open(path, "rb") as fh:
            head = fh.read(8)
    except OSError as e:
        raise RunFileError(f"{path}: cannot read ({e.strerror or e})") from None
    if head != b"\x89HDF\r\n\x1a\n":
        raise RunFileError(f"{path}: not an HDF5 file (no HDF5 signature at its start)")
    try:
        return h5py.File(path, "r", locking=False)
    except (OSError, ValueError, RuntimeError) as e:
        why = str(e)
    # a file another process is writing, or whose writer died, opens only as a SWMR reader,
    # and so does one a power cut made shorter; anything else is damage, said at once (a SWMR
    # reader retries damaged metadata for many seconds: only these cases pay for that)
    lowered = why.lower()
    if not any(w in lowered for w in ("already open", "swmr", "truncated", "lock")):
        raise RunFileError(f"{path}: not a readable HDF5 file ({one_line(why, 160)})")
    try:
        fapl = _swmr_fapl()
        if fapl is None:
            return h5py.File(path, "r", swmr=True, locking=False)
        fid = h5py.h5f.open(os.fsencode(path), h5py.h5f.ACC_RDONLY | h5py.h5f.ACC_SWMR_READ,
                            fapl=fapl)
        return h5py.File(fid)
    except (OSError, ValueError, RuntimeError) as e:
        raise RunFileError(f"{path}: not a readable HDF5 file ({one_line(str(e), 160)})") from None


SWMR_READ_ATTEMPTS = 24  # HDF5's default of 100, with doubling sleeps, is minutes on damage
_FAPL: list = []


def _swmr_fapl():
    """A file-access property list with fewer metadata read attempts for SWMR readers.

    HDF5 retries a metadata block whose checksum fails, sleeping twice as long each time, up
    to 100 times for a SWMR reader: on a damaged file that is a hang. 24 attempts (about
    16 ms of sleeps) still ride out a read racing the writer. h5py does not wrap
    H5Pset_metadata_read_attempts, so it is called on h5py's own HDF5 library; where that
    library cannot be found, None (the default list; :func:`read`'s time limit still holds).
    """
    if _FAPL:
        return _FAPL[0]
    fapl = None
    try:
        import ctypes
        import re

        maps = Path("/proc/self/maps").read_text()
        found = set(re.findall(r"(/\S*/libhdf5[^/\s]*\.so[^/\s]*)", maps))
        lib = next(iter(sorted(x for x in found if "_hl" not in Path(x).name)), None)
        if lib:
            setter = ctypes.CDLL(lib).H5Pset_metadata_read_attempts
            setter.argtypes = [ctypes.c_int64, ctypes.c_uint]
            setter.restype = ctypes.c_int
            candidate = h5py.h5p.create(h5py.h5p.FILE_ACCESS)
            candidate.set_file_locking(False, True)
            if setter(candidate.id, SWMR_READ_ATTEMPTS) >= 0:
                fapl = candidate
    except (OSError, AttributeError, StopIteration):
        fapl = None
    _FAPL.append(fapl)
    return fapl


def _read(path: str) -> Run:
    try:
        with _open_for_reading(path) as f:
            return _read_open(path, f)
    except InputError:
        raise
    except Exception as e:  # noqa: BLE001 - the HDF5 library on a damaged file
        raise RunFileError(f"{path}: damaged run file ({type(e).__name__}: {e})") from None


def _read_open(path: str, f: h5py.File) -> Run:
    if _decode(f.attrs.get("format", "")) != FORMAT:
        raise RunFileError(f"{path}: not a snapbench run file (format attribute missing)")
    version = int(f.attrs.get("format_version", 0))
    if version not in (1, 2, 3):
        raise RunFileError(f"{path}: run-file format version {version}; this snapbench reads "
                           f"1 to {FORMAT_VERSION}")
    attrs = {k: _attr(v) for k, v in f.attrs.items()}
    for name in ("samples", "events", "cycles", "seals"):
        if name in f and isinstance(f[name], h5py.Dataset):
            f[name].refresh()
    status = _decode(f["status"][()]).strip("\x00")
    if status not in STATUSES:
        raise RunFileError(f"{path}: unknown status {status!r}")
    end_time = _decode(f["end_time"][()])
    if version == 1:
        samples, events, seals = _read_v1(f)
    else:
        samples = np.asarray(f["samples"][:], SAMPLE_DTYPE)
        events = np.asarray(f["events"][:], EVENT_DTYPE)
        if version == 2:
            old = np.asarray(f["seals"][:], SEAL_DTYPE_V2)
            seals = np.zeros(old.size, SEAL_DTYPE)
            for k in SEAL_DTYPE_V2.names:
                seals[k] = old[k]
        else:
            seals = np.asarray(f["seals"][:], SEAL_DTYPE)
    cycles = (np.asarray(f["cycles"][:], CYCLE_DTYPE) if version >= 3 and "cycles" in f
              else np.zeros(0, CYCLE_DTYPE))
    last = _verified_seals(samples, events, cycles, seals) if version >= 2 else -1
    n_s = int(seals[last]["samples"]) if last >= 0 else 0
    n_e = int(seals[last]["events"]) if last >= 0 else 0
    n_c = int(seals[last]["cycles"]) if last >= 0 else 0
    t_prev = float(samples["t_s"][n_s - 1]) if n_s else -np.inf
    keep_s = n_s + _plausible_samples(samples[n_s:], t_prev)
    keep_e = n_e + _plausible_events(events[n_e:])
    keep_c = n_c + _plausible_cycles(cycles[n_c:], int(cycles["cycle"][n_c - 1]) + 1 if n_c
                                     else 0, float(cycles["t_s"][n_c - 1]) if n_c else -np.inf)
    trust = {"sealed_samples": n_s, "sealed_events": n_e, "sealed_cycles": n_c,
             "seals": last + 1, "seals_in_file": int(seals.size),
             "unsealed_samples": keep_s - n_s, "unsealed_events": keep_e - n_e,
             "unsealed_cycles": keep_c - n_c,
             "dropped_samples": int(samples.size - keep_s),
             "dropped_events": int(events.size - keep_e),
             "dropped_cycles": int(cycles.size - keep_c)}
    samples, events, cycles = samples[:keep_s], events[:keep_e], cycles[:keep_c]
    ev_list = [{"t_s": float(e["t_s"]), "kind": bytes(e["kind"]).decode("ascii"),
                "data": json.loads(bytes(e["data"]).decode()), "attempt": int(e["attempt"])}
               for e in events]
    seal_list = []
    for s in seals[:last + 1]:
        try:
            state = json.loads(bytes(s["state"]).decode())
        except ValueError:
            state = {}
        seal_list.append({"t_s": float(s["t_s"]), "wall_s": float(s["wall_s"]),
                          "samples": int(s["samples"]), "events": int(s["events"]),
                          "cycles": int(s["cycles"]),
                          "state": state if isinstance(state, dict) else {}})
    if version == 1:
        with contextlib.suppress(Exception):
            state = json.loads(_decode(f["checkpoint"][()]) or "{}")
            seal_list = [{"t_s": float("nan"), "wall_s": float("nan"), "samples": keep_s,
                          "events": keep_e, "cycles": 0, "state": state}]
    analysis = None
    if "analysis" in f:
        with contextlib.suppress(Exception):
            analysis = json.loads(_decode(f["analysis"].attrs["result"]))
    rebased = attrs.get("rebased_for_attempt")
    return Run(attrs, status, end_time, {k: samples[k].copy() for k in SAMPLE_FIELDS},
               ev_list, seal_list, analysis, version, trust, samples, events,
               int(rebased) if rebased is not None and status != "running" else None,
               raw_cycles=cycles)


def _read_v1(f: h5py.File):
    old = f["samples"][:]
    samples = np.zeros(old.size, SAMPLE_DTYPE)
    for k in old.dtype.names:
        if k in SAMPLE_FIELDS:
            samples[k] = old[k]
    g = f["events"]
    n = min(g[k].shape[0] for k in ("t_s", "kind", "data"))
    events = np.zeros(n, EVENT_DTYPE)
    for k in ("t_s", "kind", "data"):
        events[k] = g[k][:n]
    return samples, events, np.zeros(0, SEAL_DTYPE)


def write_analysis(path: str | Path, result: dict) -> None:
    """Store analysis results in a closed run file (the writer must be done)."""
    with h5py.File(path, "a", libver=LIBVER, locking=False) as f:
        g = f.require_group("analysis")
        g.attrs["result"] = json.dumps(result)
        g.attrs["software"] = f"snapbench {__version__}"
        _fsync_file(f)


# --- recovery and resume -----------------------------------------------------------------------


def _lookup3(data: bytes) -> int:
    """Bob Jenkins' lookup3 ``hashlittle`` with initval 0: HDF5's metadata checksum."""
    m = 0xFFFFFFFF

    def rot(x: int, k: int) -> int:
        return ((x << k) | (x >> (32 - k))) & m

    def word(i: int) -> int:
        return int.from_bytes(data[i:i + 4].ljust(4, b"\0"), "little")

    n = len(data)
    a = b = c = (0xDEADBEEF + n) & m
    i = 0
    while n > 12:
        a, b, c = (a + word(i)) & m, (b + word(i + 4)) & m, (c + word(i + 8)) & m
        a = (a - c) & m; a ^= rot(c, 4); c = (c + b) & m  # noqa: E702 - lookup3's mix()
        b = (b - a) & m; b ^= rot(a, 6); a = (a + c) & m  # noqa: E702
        c = (c - b) & m; c ^= rot(b, 8); b = (b + a) & m  # noqa: E702
        a = (a - c) & m; a ^= rot(c, 16); c = (c + b) & m  # noqa: E702
        b = (b - a) & m; b ^= rot(a, 19); a = (a + c) & m  # noqa: E702
        c = (c - b) & m; c ^= rot(b, 4); b = (b + a) & m  # noqa: E702
        n -= 12
        i += 12
    if n == 0:
        return c
    tail = data[i:i + n].ljust(12, b"\0")
    a = (a + int.from_bytes(tail[0:4], "little")) & m
    b = (b + int.from_bytes(tail[4:8], "little")) & m
    c = (c + int.from_bytes(tail[8:12], "little")) & m
    for x, y, k in (("c", "b", 14), ("a", "c", 11), ("b", "a", 25), ("c", "b", 16),
                    ("a", "c", 4), ("b", "a", 14), ("c", "b", 24)):  # lookup3's final()
        v = {"a": a, "b": b, "c": c}
        v[x] = ((v[x] ^ v[y]) - rot(v[y], k)) & m
        a, b, c = v["a"], v["b"], v["c"]
    return c


def clear_writer_flags(path: str | Path) -> bool:
    """Clear the superblock's file-consistency flags that a SWMR writer killed mid-run leaves
    set (what HDF5's ``h5clear -s`` does), so that a reader that does not open files as a SWMR
    reader (h5dump, MATLAB, HDFView) opens the file; nothing else in it changes. Superblock
    versions 2 and 3 only (the ones with flags and a checksum); True if it changed anything."""
    with open(path, "r+b") as fh:
        head = bytearray(fh.read(12))
        if len(head) < 12 or head[:8] != b"\x89HDF\r\n\x1a\n" or head[8] not in (2, 3):
            return False
        size = head[9]  # size of offsets: the superblock holds four addresses
        fh.seek(0)
        block = bytearray(fh.read(12 + 4 * size + 4))
        if len(block) != 12 + 4 * size + 4 or block[11] == 0:
            return False
        body = block[:-4]
        if _lookup3(bytes(body)) != int.from_bytes(block[-4:], "little"):
            return False  # not a superblock we understand: leave it as it is
        body[11] = 0
        fh.seek(0)
        fh.write(bytes(body) + _lookup3(bytes(body)).to_bytes(4, "little"))
        fh.flush()
        os.fsync(fh.fileno())
    return True


def _backup_name(path: Path) -> Path:
    k = 1
    while True:
        name = path.stem + (".crashed.h5" if k == 1 else f".crashed-{k}.h5")
        cand = path.with_name(name)
        if not cand.exists():
            return cand
        k += 1


def _atomic_copy(src: Path, dst: Path) -> None:
    tmp = dst.with_name(dst.name + ".part")
    shutil.copy2(src, tmp)
    with open(tmp, "rb+") as fh:
        os.fsync(fh.fileno())
    os.replace(tmp, dst)
    _fsync_dir(dst)


def rebase(path: str | Path) -> Run:
    """Prepare a crashed or stopped run for its next attempt; returns it as rewritten.

    A crash image (status "running", its writer dead) is first copied to ``RUN.crashed.h5``
    (``-2``, ``-3``, ... for later crashes; never overwritten). The run is then rewritten
    beside itself and moved over it in one rename: every trusted row, the plausible unsealed
    tail marked ``superseded`` (the plan goes back to the last seal and measures it again),
    the verified seals, and a ``recovery`` event that counts what was kept and left out.

    Loading-cycle summaries are the exception: each row is a cycle that happened, and a
    resume continues after the last of them (the fatigue plan counts them), so the plausible
    unsealed ones are kept as they are, with the trace rows of those cycles. A version-2 file
    is rewritten as version 3.
    """
    path = Path(path)
    run = read(path)
    if run.format_version not in (2, FORMAT_VERSION):
        raise RunFileError(f"{path}: a format-version-{run.format_version} run file cannot be "
                           "resumed (`snapbench analyze` still reads it)")
    if run.finished:
        raise RunFileError(f"{path}: the run is finished ({run.status}); nothing to resume")
    attempt = run.attempts
    if attempt >= MAX_ATTEMPTS:
        raise RunFileError(f"{path}: already resumed {attempt - 1} times; start a new run")
    backup = None
    if run.status == "running":
        backup = _backup_name(path)
        _atomic_copy(path, backup)
        clear_writer_flags(backup)
    samples = np.array(run.raw_samples, SAMPLE_DTYPE, copy=True)
    cycles = np.array(run.raw_cycles, CYCLE_DTYPE, copy=True)
    logged = int(cycles["cycle"][-1]) + 1 if cycles.size else 0
    tail = samples[run.trust["sealed_samples"]:]
    tail["superseded"] = np.where((tail["phase"] == 2) & (tail["cycle"] < logged), 0, 1)
    samples[run.trust["sealed_samples"]:] = tail
    events = np.array(run.raw_events, EVENT_DTYPE, copy=True)
    seals = _seal_rows(run)
    t_last = max([0.0, *samples["t_s"][-1:].tolist(), *events["t_s"][-1:].tolist()])
    note = {"from_status": run.status, "backup": backup.name if backup else None,
            **{k: v for k, v in run.trust.items() if k != "seals_in_file"}}
    events = np.concatenate([events, np.array([(t_last, b"recovery", json.dumps(note).encode(),
                                                attempt)], EVENT_DTYPE)])
    tmp = path.with_name(path.stem + ".rebasing.h5")
    with h5py.File(tmp, "w", libver=LIBVER, locking=False) as f:
        for k, v in run.attrs.items():
            if k != "rebased_for_attempt":
                f.attrs[k] = v
        f.attrs["format_version"] = FORMAT_VERSION
        f.attrs["rebased_for_attempt"] = attempt
        _create_datasets(f, "crashed" if run.status == "running" else run.status)
        f["end_time"][()] = np.bytes_(run.end_time.encode()[:32])
        for name, block in (("samples", samples), ("events", events), ("cycles", cycles),
                            ("seals", seals)):
            f[name].resize((block.size,))
            if block.size:
                f[name][:] = block
        _fsync_file(f)
    os.replace(tmp, path)
    _fsync_dir(path)
    return read(path)


def _seal_rows(run: Run) -> np.ndarray:
    out = np.zeros(len(run.seals), SEAL_DTYPE)
    d = _Digest()
    ns = ne = nc = 0
    for k, s in enumerate(run.seals):
        d.add_samples(run.raw_samples[ns:s["samples"]])
        d.add_events(run.raw_events[ne:s["events"]])
        d.add_cycles(run.raw_cycles[nc:s["cycles"]])
        ns, ne, nc = s["samples"], s["events"], s["cycles"]
        out[k] = (s["t_s"], s["wall_s"], ns, ne, nc, d.hexdigest().encode(),
                  json.dumps(s["state"]).encode())
    return out


def rewrite(path: str | Path) -> Path:
    """Rewrite a closed run file in place in the format every HDF5 reader opens
    (:data:`LIBVER`: HDF5 1.10 and later), for files that an earlier snapbench wrote with the
    newest encodings of its HDF5. Every attribute, dataset and row is copied as stored (the
    seals' digests still verify); the original is kept beside it as ``RUN.orig.h5``
    (``-2``, ``-3``, ...; never overwritten). Returns that copy's path."""
    path = Path(path)
    run = read(path)  # a damaged or foreign file is refused here, one line
    if run.status == "running":
        raise RunFileError(f"{path}: still running or crashed: its resume (`snapbench run "
                           f"{run.attrs.get('protocol', 'pv')} --resume`) rewrites it")
    if LockFile(path).held_by_live_process():
        raise RunFileError(f"{path}: another snapbench process is writing it")
    tmp = path.with_name(path.stem + ".rewriting.h5")
    with _open_for_reading(str(path)) as src, h5py.File(tmp, "w", libver=LIBVER,
                                                        locking=False) as dst:
        for k, v in src.attrs.items():
            dst.attrs[k] = v

        def copy(name, obj):
            if isinstance(obj, h5py.Group):
                g = dst.require_group(name)
                for k, v in obj.attrs.items():
                    g.attrs[k] = v
            elif obj.shape == ():
                dst.create_dataset(name, data=obj[()], dtype=obj.dtype)
            else:
                dst.create_dataset(name, data=obj[:], dtype=obj.dtype, maxshape=obj.maxshape,
                                   chunks=obj.chunks)

        src.visititems(copy)
        _fsync_file(dst)
    k, keep = 1, None
    while keep is None or keep.exists():
        keep = path.with_name(path.stem + (".orig.h5" if k == 1 else f".orig-{k}.h5"))
        k += 1
    os.replace(path, keep)
    os.replace(tmp, path)
    _fsync_dir(path)
    again = read(path)
    if (again.trust != run.trust or again.raw_samples.tobytes() != run.raw_samples.tobytes()
            or again.raw_events.tobytes() != run.raw_events.tobytes()):
        os.replace(keep, path)  # never leave a copy that reads differently
        raise RunFileError(f"{path}: the rewritten file did not read back the same; left as it was")
    return keep


def recover(path: str | Path) -> Path:
    """Make a crashed run (its writer killed) a plain, closed file with status "crashed".

    The same rewrite as a resume's first step (:func:`rebase`), without continuing it."""
    rebase(path)
    return Path(path)


def _boot_id() -> str:
    try:
        return Path("/proc/sys/kernel/random/boot_id").read_text().strip()
    except OSError:
        return ""


def _start_ticks(pid: int) -> str:
    """The process's start time in clock ticks since boot (Linux), to tell a reused PID."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
        return stat.rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return ""


class LockFile:
    """``RUN.h5.lock`` names the writer (PID, its start time, the boot): a lock whose process
    is gone, or was started in another boot, is stale."""

    def __init__(self, run_path: str | Path) -> None:
        self.path = Path(str(run_path) + ".lock")

    def acquire(self) -> None:
        if self.held_by_live_process():
            raise RunFileError(f"{self.path}: another snapbench process ({self.owner()}) is "
                               "writing this run")
        pid = os.getpid()
        tmp = self.path.with_name(self.path.name + f".{pid}")
        tmp.write_text(f"{pid} {_start_ticks(pid)} {_boot_id()}")
        os.replace(tmp, self.path)

    def _fields(self) -> list[str]:
        try:
            return self.path.read_text().split()
        except OSError:
            return []

    def owner(self) -> int | None:
        f = self._fields()
        try:
            return int(f[0])
        except (IndexError, ValueError):
            return None

    def held_by_live_process(self) -> bool:
        f = self._fields()
        pid = self.owner()
        if pid is None or pid == os.getpid():
            return False
        if len(f) >= 3 and f[2] != _boot_id():
            return False  # written before the last reboot (a power cut)
        try:
            os.kill(pid, 0)
        except ProcessLookupError:
            return False
        except PermissionError:
            return True
        return not (len(f) >= 2 and f[1] and f[1] != _start_ticks(pid))

    def release(self) -> None:
        with contextlib.suppress(FileNotFoundError):
            self.path.unlink()
