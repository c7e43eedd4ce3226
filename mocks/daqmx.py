"""A simulated NI-DAQmx task layer: exactly the subset the transducer driver calls.

Stands in for the ``nidaqmx`` module behind the driver's backend object: ``Task``,
``AnalogSingleChannelReader``, ``constants`` and ``errors`` (the real nidaqmx error classes and
codes, so the driver's error handling is the one it runs on hardware). Samples come from the
simulated rig's physics at the sample clock's times; reading blocks in the rig's clock until
the requested samples exist, as a hardware buffer does.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
from nidaqmx import constants, errors

READ_TIMEOUT = -200284  # "Some or all of the samples requested have not yet been acquired"
BUFFER_OVERWRITTEN = -200279


class _Channels:
    def __init__(self, task: "Task") -> None:
        self._task = task

    def add_ai_voltage_chan(self, physical_channel, name_to_assign_to_channel="",
                            terminal_config=constants.TerminalConfiguration.DEFAULT,
                            min_val=-5.0, max_val=5.0, units=constants.VoltageUnits.VOLTS,
                            custom_scale_name=""):
        self._task._check_channel(physical_channel)
        self._task._channel = physical_channel
        self._task._range = (float(min_val), float(max_val))
        return SimpleNamespace(physical_channel=physical_channel)


class _AoChannels:
    def __init__(self, task: "Task") -> None:
        self._task = task

    def add_ao_voltage_chan(self, physical_channel, name_to_assign_to_channel="", min_val=-10.0,
                            max_val=10.0, units=constants.VoltageUnits.VOLTS, custom_scale_name=""):
        self._task._check_channel(physical_channel)
        self._task._ao = physical_channel
        self._task._range = (float(min_val), float(max_val))
        return SimpleNamespace(physical_channel=physical_channel)


class _Timing:
    def __init__(self, task: "Task") -> None:
        self._task = task

    def cfg_samp_clk_timing(self, rate, source="", active_edge=constants.Edge.RISING,
                            sample_mode=constants.AcquisitionType.FINITE, samps_per_chan=1000):
        if not rate > 0 or int(samps_per_chan) < 2:
            raise errors.DaqError("Invalid sample clock rate or number of samples.", -200077,
                                  self._task.name)
        self._task._rate = float(rate)
        self._task._buffer = int(samps_per_chan)
        self._task._finite = sample_mode == constants.AcquisitionType.FINITE
        self._task._timed = True


class Task:
    """One analog-input task on the simulated NI 9215."""

    def __init__(self, rig, new_task_name: str = "") -> None:
        self._rig = rig
        self.name = new_task_name or "sim-task"
        self.ai_channels = _Channels(self)
        self.ao_channels = _AoChannels(self)
        self._ao = None
        self.timing = _Timing(self)
        self.in_stream = SimpleNamespace(task=self)
        self._channel = None
        self._range = (-5.0, 5.0)
        self._rate = 1000.0
        self._buffer = 1000
        self._t0 = None
        self._k = 0
        self._closed = False
        self._timed = False
        self._finite = True
        self._wave: np.ndarray | None = None  # a timed output's buffer (V)
        self._t_end: float | None = None

    def _check_channel(self, channel: str) -> None:
        if channel not in self._rig.daq_channels:
            raise errors.DaqError(
                f"Physical channel {channel!r} specified does not exist on this device.",
                -200170, self.name)

    def start(self) -> None:
        if self._ao is not None:
            if self._wave is None:
                raise errors.DaqError("No data in the output buffer to generate.", -200462,
                                      self.name)
            # a finite generation regenerates its buffer until samps_per_chan are out
            n = self._buffer if self._finite else 1 << 40
            self._t0 = self._rig.clock.now()
            self._t_end = self._rig.on_ao_wave(self._ao, self._t0, 1.0 / self._rate, self._wave,
                                               n)
            return
        if self._channel is None:
            raise errors.DaqError("No channels in the task.", -200478, self.name)
        self._t0 = self._rig.clock.now()
        self._k = 0

    def write(self, data, auto_start=True, timeout=10.0):
        """Analog output: one value at once (on-demand), or the buffer of a timed task."""
        if self._ao is None:
            raise errors.DaqError("No output channels in the task.", -200478, self.name)
        lo, hi = self._range
        arr = np.atleast_1d(np.asarray(data, float))
        if arr.size == 0 or not np.all((arr >= lo) & (arr <= hi)):
            raise errors.DaqError(f"Requested value is outside [{lo}, {hi}] V.", -200077,
                                  self.name)
        if self._timed:
            if self._t0 is not None:
                raise errors.DaqError("The buffer cannot be written while the task runs.",
                                      -200547, self.name)
            self._wave = arr.copy()
            if auto_start is True:
                self.start()
            return arr.size
        self._rig.on_ao(self._ao, float(arr[-1]))
        return 1

    def is_task_done(self) -> bool:
        return self._t_end is None or self._rig.clock.now() >= self._t_end

    def wait_until_done(self, timeout=10.0) -> None:
        """Block (in the rig's clock) until a finite generation has put out every sample."""
        if self._t_end is None:
            return
        clock = self._rig.clock
        if self._t_end - clock.now() > timeout:
            clock.sleep(timeout)
            raise errors.DaqError("Wait Until Done did not indicate all samples were "
                                  "generated in the time given.", -200560, self.name)
        clock.wait_until(self._t_end)

    def stop(self) -> None:
        if self._ao is not None and self._t0 is not None and not self.is_task_done():
            self._rig.on_ao_stop(self._ao, self._rig.clock.now())  # the output holds its value
        self._t0 = None
        self._t_end = None

    def close(self) -> None:
        self.stop()
        self._closed = True

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()

    def _read(self, data: np.ndarray, n: int, timeout: float) -> int:
        if self._t0 is None:
            raise errors.DaqError("The task is not running.", -200983, self.name)
        rig = self._rig
        times = self._t0 + (self._k + np.arange(n)) / self._rate
        last = float(times[-1])
        fault = rig.faults.daq_timeout_at
        if fault is not None and last >= fault:
            # the device stops delivering: wait out the timeout, then report what DAQmx does
            rig.clock.wait_until(max(rig.clock.now(), fault) + timeout)
            raise errors.DaqReadError(
                "Some or all of the samples requested have not yet been acquired.",
                READ_TIMEOUT, 0, self.name)
        now = rig.clock.now()
        if now - float(times[0]) > self._buffer / self._rate:
            raise errors.DaqReadError(
                "The application is not able to keep up with the hardware acquisition.",
                BUFFER_OVERWRITTEN, 0, self.name)
        rig.clock.wait_until(last)
        volts = rig.transducer_volts(times)
        lo, hi = self._range
        data[:n] = np.clip(volts, lo, hi)
        self._k += n
        return n


class AnalogSingleChannelReader:
    def __init__(self, in_stream) -> None:
        self._task = in_stream.task

    def read_many_sample(self, data, number_of_samples_per_channel=-1, timeout=10.0):
        n = int(number_of_samples_per_channel)
        if n <= 0 or n > data.size:
            raise errors.DaqError("Requested more samples than the buffer holds.", -200229,
                                  self._task.name)
        return self._task._read(data, n, float(timeout))


class SimDaqmx:
    """Backend object with the attributes the transducer driver takes from ``nidaqmx``."""

    constants = constants
    errors = errors

    def __init__(self, rig) -> None:
        self._rig = rig

    def Task(self, new_task_name: str = "") -> Task:  # noqa: N802 - mirrors nidaqmx.Task
        return Task(self._rig, new_task_name)

    AnalogSingleChannelReader = AnalogSingleChannelReader
