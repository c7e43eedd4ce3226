"""Keller piezoresistive transducer on an NI 9215 channel, read through nidaqmx.

The task samples continuously; the driver keeps the stream with its sample times and answers
"mean pressure over this step" with mains rejection: the average is taken over a whole number of
mains periods (as many as fit in the step, at least one, centred on the step), which nulls the
mains frequency and all its harmonics. A plain mean over a 23 ms step at 50 Hz leaves 15 % of a
period unbalanced; this does not.

``daqmx`` is the ``nidaqmx`` module on the bench, or the simulated layer of ``mocks.daqmx``;
the driver calls the same subset of it either way.
"""

from __future__ import annotations

from collections import deque
from dataclasses import dataclass

import numpy as np

from ..errors import one_line
from .base import InstrumentError
from .clock import Clock
from .config import TransducerConfig


LOG_RATE_HZ = 250.0  # a pressure log: five samples a 50 Hz period, still exact mains rejection
NO_DRIVER = ("NI-DAQmx from ni.com (the nidaqmx package needs it), or use the simulated rig: "
             "--rig sim")


def _first_line(e: Exception) -> str:
    """DAQmx messages run over many lines (task name, channel, status code): the first."""
    return one_line(str(e).strip().splitlines()[0] if str(e).strip() else type(e).__name__, 200)


def _daq_missing(daqmx) -> tuple[type, ...]:
    """The exception nidaqmx raises where NI's driver is absent: it is not a DaqError."""
    missing = getattr(daqmx.errors, "DaqNotFoundError", None)
    return (missing,) if isinstance(missing, type) else ()


@dataclass(frozen=True)
class Reading:
    """Mean and standard deviation (kPa) of ``count`` samples over [t_start, t_end] (s)."""

    mean_kpa: float
    std_kpa: float
    count: int
    t_start: float
    t_end: float


def boxcar_weights(t: np.ndarray, a: float, b: float, dt: float) -> np.ndarray:
    """Weights of a continuous boxcar over [a, b] for samples at times t (period dt):
    each sample stands for [t - dt/2, t + dt/2], so partial end samples get fractional weight."""
    lo = np.clip(t - dt / 2, a, b)
    hi = np.clip(t + dt / 2, a, b)
    return np.maximum(hi - lo, 0.0)


class PressureTransducer:
    NAME = "transducer"

    def __init__(self, daqmx, cfg: TransducerConfig, clock: Clock, *, history_s: float = 5.0) -> None:
        self.cfg = cfg
        self.clock = clock
        self.daqmx = daqmx
        self.offset_v = cfg.offset_v
        self.dt = 1.0 / cfg.sample_rate_hz
        self.rate_hz = cfg.sample_rate_hz
        self._t: deque[np.ndarray] = deque()
        self._v: deque[np.ndarray] = deque()
        self._history_s = history_s
        self._k = 0
        self.record: list[tuple[np.ndarray, np.ndarray]] | None = None
        try:
            self.task = daqmx.Task()
            self.task.ai_channels.add_ai_voltage_chan(
                cfg.channel, min_val=-cfg.range_v, max_val=cfg.range_v)
            self.task.timing.cfg_samp_clk_timing(
                cfg.sample_rate_hz, sample_mode=daqmx.constants.AcquisitionType.CONTINUOUS,
                samps_per_chan=int(cfg.sample_rate_hz * 10))  # 10 s of buffer
            self.reader = daqmx.AnalogSingleChannelReader(self.task.in_stream)
            self.task.start()
        except _daq_missing(daqmx) as e:
            raise InstrumentError(self.NAME, f"the NI-DAQmx driver is not installed on this "
                                  f"machine ({type(e).__name__})", NO_DRIVER) from None
        except daqmx.errors.DaqError as e:
            raise InstrumentError(self.NAME, f"cannot start the DAQ task on {cfg.channel} "
                                  f"(DAQmx {e.error_code}: {_first_line(e)})",
                                  "the channel name in the rig config and that the NI 9215 "
                                  "is seated in its chassis") from None
        self.t0 = clock.now()
        self.buffer_s = 10.0
        self._buf = np.empty(int(cfg.sample_rate_hz))
        self._carry = (np.empty(0), np.empty(0))

    # --- stream ------------------------------------------------------------------------------

    @property
    def t_acquired(self) -> float:
        """Time of the last sample read (s)."""
        return self.t0 + (self._k - 1) * self.dt

    def kpa(self, volts: np.ndarray) -> np.ndarray:
        return self.cfg.gain_kpa_per_v * (volts - self.offset_v)

    def _read(self, n: int) -> None:
        errors = self.daqmx.errors
        try:
            got = self.reader.read_many_sample(self._buf, n, timeout=self.cfg.read_timeout_s)
        except errors.DaqReadError as e:
            if e.error_code == -200279:
                raise InstrumentError(
                    self.NAME, "the DAQ buffer overflowed: samples were lost (DAQmx -200279)",
                    "that nothing blocks the acquisition loop; samples read so far are kept"
                ) from None
            raise InstrumentError(
                self.NAME, f"DAQ read timed out (DAQmx {e.error_code})",
                "the NI 9215 and its USB/Ethernet chassis connection; samples read so far are "
                "kept") from None
        except errors.DaqError as e:
            raise InstrumentError(self.NAME, f"DAQ error {e.error_code}", "the NI 9215") from None
        t = self.t0 + (self._k + np.arange(got)) * self.dt
        v = self._buf[:got].copy()
        self._k += got
        self._check_range(t, v)
        self._append(t, v)
        return t, v

    def _check_range(self, t: np.ndarray, v: np.ndarray) -> None:
        limit = self.cfg.range_v * 0.999
        if np.any(np.abs(v) >= limit):
            k = int(np.argmax(np.abs(v) >= limit))
            self._append(t[:k], v[:k])
            raise InstrumentError(
                self.NAME, f"sensor saturated at {self.kpa(v[k:k+1])[0]:.1f} kPa "
                f"(±{self.cfg.range_v:g} V input range)",
                "for overpressure or a wiring fault; the transducer's range must exceed the test "
                "pressure")

    def _append(self, t: np.ndarray, v: np.ndarray) -> None:
        if t.size == 0:
            return
        self._t.append(t)
        self._v.append(v)
        if self.record is not None:
            self.record.append((t, self.kpa(v)))
        while len(self._t) > 1 and self._t[0][-1] < t[-1] - self._history_s:
            self._t.popleft()
            self._v.popleft()

    def skip_to(self, t: float) -> None:
        """Nobody needs samples before ``t``: after a long idle spell restart the stream there
        instead of letting the hardware buffer overflow."""
        if t - self.t_acquired > 0.5 * self.buffer_s:
            self.task.stop()
            self.task.start()
            self.t0 = self.clock.now()
            self._k = 0

    def set_rate(self, hz: float, buffer_s: float = 10.0) -> None:
        """Restart the stream at ``hz`` samples/s: a loading log needs far fewer samples
        than a PV step's average, and nobody should pay for the ones it does not need."""
        c = self.daqmx.constants
        try:
            self.task.stop()
            self.task.timing.cfg_samp_clk_timing(
                hz, sample_mode=c.AcquisitionType.CONTINUOUS,
                samps_per_chan=max(2, int(hz * buffer_s)))
            self.task.start()
        except self.daqmx.errors.DaqError as e:
            raise InstrumentError(self.NAME, f"cannot set the sample rate to {hz:g} Hz "
                                  f"(DAQmx {e.error_code})", "transducer.sample_rate_hz") from None
        self.dt = 1.0 / hz
        self.rate_hz = hz
        self.buffer_s = buffer_s
        self.t0 = self.clock.now()
        self._k = 0
        self._t.clear()
        self._v.clear()
        self._buf = np.empty(max(int(hz), 16))
        self._carry = (np.empty(0), np.empty(0))

    def read_span(self, t_end: float, chunk: int = 1 << 16) -> tuple[np.ndarray, np.ndarray]:
        """Every sample from the first unread one up to ``t_end`` as (times s, kPa), read in
        DAQ calls of up to ``chunk`` samples (blocks in the rig clock)."""
        n = int(np.floor((t_end - self.t0) / self.dt + 1e-9)) + 1 - self._k
        ts, ps = [], []
        if n > 0 and self._buf.size < min(n, chunk):
            self._buf = np.empty(min(n, chunk))
        while n > 0:
            k = min(n, self._buf.size)
            t, v = self._read(k)
            ts.append(t)
            ps.append(self.kpa(v))
            n -= k
        if not ts:
            return np.empty(0), np.empty(0)
        return np.concatenate(ts), np.concatenate(ps)

    @property
    def per_period(self) -> int:
        """Samples in one mains period at the present rate; ValueError unless a whole number
        (only then does a plain mean over a period reject the mains exactly)."""
        n = self.rate_hz / self.cfg.mains_hz
        if abs(n - round(n)) > 1e-9 or round(n) < 1:
            raise ValueError(f"sample rate {self.rate_hz:g} Hz is not a whole multiple of the "
                             f"mains frequency {self.cfg.mains_hz:g} Hz")
        return int(round(n))

    def read_means(self, t_end: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The stream up to ``t_end`` as mains-period means: (mean time s, mean kPa, standard
        deviation kPa), :attr:`per_period` samples each; the samples of a period not yet
        complete wait for the next call (a new rate starts afresh)."""
        g = self.per_period
        t, p = self.read_span(t_end)
        t = np.concatenate([self._carry[0], t])
        p = np.concatenate([self._carry[1], p])
        m = (t.size // g) * g
        self._carry = (t[m:], p[m:])
        pg = p[:m].reshape(-1, g)
        return t[:m].reshape(-1, g).mean(axis=1), pg.mean(axis=1), pg.std(axis=1)

    READ_AHEAD_S = 0.1  # read at least this much per DAQ call: 100 ms latency, 10 calls/s

    def acquire_until(self, t: float) -> None:
        """Read the stream until it covers time ``t`` (blocks in the rig clock)."""
        need = int(np.ceil((t - self.t_acquired) / self.dt))
        if need > 0:
            need = max(need, int(self.READ_AHEAD_S / self.dt))
        while need > 0:
            n = min(need, self._buf.size)
            self._read(n)
            need -= n

    def samples(self, a: float, b: float) -> tuple[np.ndarray, np.ndarray]:
        """(times, kPa) of the buffered samples within [a - dt, b + dt]."""
        ts, vs = [], []
        for t, v in zip(reversed(self._t), reversed(self._v)):
            if t[0] > b + self.dt:
                continue
            ts.append(t)
            vs.append(v)
            if t[0] <= a - self.dt:
                break
        if not ts:
            return np.empty(0), np.empty(0)
        t = np.concatenate(ts[::-1])
        v = np.concatenate(vs[::-1])
        m = (t >= a - self.dt) & (t <= b + self.dt)
        return t[m], self.kpa(v[m])

    # --- measurements ------------------------------------------------------------------------

    def window(self, t_start: float, t_end: float) -> tuple[float, float]:
        """The averaging window for a step: whole mains periods centred on the step."""
        period = 1.0 / self.cfg.mains_hz
        periods = max(1, int((t_end - t_start) / period + 1e-9))
        mid = 0.5 * (t_start + t_end)
        half = 0.5 * periods * period
        return mid - half, mid + half

    def average(self, t_start: float, t_end: float, *, mains_reject: bool = True) -> Reading:
        """Pressure over one step [t_start, t_end] (s)."""
        a, b = self.window(t_start, t_end) if mains_reject else (t_start, t_end)
        self.skip_to(a)
        self.acquire_until(b + self.dt)
        t, p = self.samples(a, b)
        w = boxcar_weights(t, a, b, self.dt)
        m = w > 0
        if not m.any():
            raise InstrumentError(self.NAME, f"no samples between {a:.4f} and {b:.4f} s",
                                  "the sample rate (transducer.sample_rate_hz)")
        w, p = w[m], p[m]
        mean = float(np.sum(w * p) / np.sum(w))
        std = float(np.sqrt(np.sum(w * (p - mean) ** 2) / np.sum(w)))
        return Reading(mean, std, int(m.sum()), a, b)

    def read_now(self, duration_s: float | None = None) -> Reading:
        """Mean over the next ``duration_s`` (default one mains period)."""
        duration = duration_s or 1.0 / self.cfg.mains_hz
        self.skip_to(self.clock.now())
        start = max(self.clock.now(), self.t_acquired + self.dt)
        return self.average(start, start + duration)

    def zero(self, duration_s: float = 1.0) -> float:
        """Zero-offset calibration (S3.2 step 6): the present reading becomes 0 kPa.

        Returns the new offset in volts.
        """
        r = self.read_now(duration_s)
        self.offset_v += r.mean_kpa / self.cfg.gain_kpa_per_v
        return self.offset_v

    def close(self) -> None:
        try:
            self.task.stop()
            self.task.close()
        except Exception:  # noqa: BLE001 - closing must never mask the original fault
            pass
