"""Festo proportional pressure valve: a setpoint in kPa becomes an analog reference.

Through Arduino PWM (``valve.output = "pwm"``, duty = setpoint / full scale, 8 bits) or a DAQ
analog output (``"daq"``, 0-10 V). Setpoints are range-checked against the software ceiling
``valve.max_kpa``; with ``slew_kpa_s`` set, changes are ramped in 10 ms increments of the clock.
``vent()`` (0 kPa) is the safe state.

On a DAQ output the valve can also :meth:`play` a waveform timed by the output's own sample
clock: one period is written once and regenerated for as many periods as asked, so a
days-long loading signal needs no host timing at all (the paper's loading rig had an Arduino
Uno generate it; over Firmata the host would have to time every step itself).
"""

from __future__ import annotations

import math

import numpy as np

from .base import FirmataLink, InstrumentError
from .clock import Clock
from .config import ValveConfig
from .transducer import NO_DRIVER, _daq_missing


class ProportionalValve:
    NAME = "valve"
    RAMP_DT_S = 0.01

    def __init__(self, cfg: ValveConfig, clock: Clock, *, link: FirmataLink | None = None,
                 daqmx=None) -> None:
        self.cfg = cfg
        self.clock = clock
        self.setpoint_kpa = 0.0
        self._link = link
        if cfg.output == "pwm":
            if link is None:
                raise InstrumentError(self.NAME, "PWM output needs the Arduino link",
                                      "valve.output in the rig config")
            try:
                self._pin = link.board.get_pin(f"d:{cfg.pin}:p")
            except Exception as e:  # pyfirmata2 raises IOError/InvalidPinDefError
                raise InstrumentError(self.NAME, f"pin {cfg.pin} cannot do PWM ({e})",
                                      "valve.pin: on an Uno PWM pins are 3, 5, 6, 9, 10, 11") from None
            self._write = self._write_pwm
        else:
            try:
                self._task = daqmx.Task()
                self._task.ao_channels.add_ao_voltage_chan(cfg.channel, min_val=0.0,
                                                           max_val=10.0)
            except _daq_missing(daqmx) as e:
                raise InstrumentError(self.NAME, f"the NI-DAQmx driver is not installed on "
                                      f"this machine ({type(e).__name__})", NO_DRIVER) from None
            except daqmx.errors.DaqError as e:
                raise InstrumentError(self.NAME, f"cannot open the analog output {cfg.channel} "
                                      f"(DAQmx {e.error_code})",
                                      "valve.channel in the rig config and the AO module") from None
            self._write = self._write_ao
        self._daqmx = daqmx
        self._wave_task = None
        self._write(0.0)
        self._feedback: float | None = None
        if cfg.feedback_pin is not None:
            if link is None:
                raise InstrumentError(self.NAME, "the feedback input needs the Arduino link",
                                      "valve.feedback_pin in the rig config")
            try:
                pin = link.board.analog[cfg.feedback_pin]
            except IndexError:
                raise InstrumentError(self.NAME, f"the board has no analog input "
                                      f"A{cfg.feedback_pin}", "valve.feedback_pin") from None
            pin.register_callback(self._on_feedback)
            self._fb_pin = pin

    def _on_feedback(self, value: float) -> None:
        self._feedback = float(value)

    def actual_kpa(self) -> float | None:
        """The valve's own reading of its output (kPa), or None without a feedback input.

        Reporting is switched on for the reading only: a board streams an analog input every
        sampling interval while it reports, which nobody needs between checks."""
        if self.cfg.feedback_pin is None:
            return None
        self._feedback = None
        self._link.write(self.NAME, self._fb_pin.enable_reporting)
        try:
            self.clock.sleep(2 * self._link.sampling_s)  # a report falls due in that time
            self._link.sync()  # and is handled before the board's reply to this
            value = self._feedback
        finally:
            self._link.write(self.NAME, self._fb_pin.disable_reporting)
        if value is None:
            raise InstrumentError(self.NAME, f"no reading on the feedback input "
                                  f"A{self.cfg.feedback_pin}", "valve.feedback_pin and its wiring")
        return value / self.cfg.feedback_full_scale * self.cfg.full_scale_kpa

    def _write_pwm(self, kpa: float) -> None:
        duty = kpa / self.cfg.full_scale_kpa
        self._link.write(self.NAME, lambda: self._pin.write(duty))

    def _write_ao(self, kpa: float) -> None:
        self._task.write(10.0 * kpa / self.cfg.full_scale_kpa)

    def set_kpa(self, kpa: float) -> None:
        """Command the line pressure (kPa); ramps when a slew limit is configured."""
        if not math.isfinite(kpa) or not 0.0 <= kpa <= self.cfg.max_kpa:
            raise ValueError(
                f"valve: setpoint {kpa} kPa outside 0-{self.cfg.max_kpa:g} kPa (valve.max_kpa)")
        slew = self.cfg.slew_kpa_s
        if slew:
            step = slew * self.RAMP_DT_S
            while abs(kpa - self.setpoint_kpa) > step:
                self.setpoint_kpa += math.copysign(step, kpa - self.setpoint_kpa)
                self._write(self.setpoint_kpa)
                self.clock.sleep(self.RAMP_DT_S)
        self.setpoint_kpa = kpa
        self._write(kpa)

    def play(self, period_kpa, rate_hz: float, periods: int) -> float:
        """Generate ``period_kpa`` (one period, kPa per sample) ``periods`` times at
        ``rate_hz`` samples/s, timed by the DAQ output; returns the clock time it ends (s).
        The output then holds the last value. InstrumentError on a PWM-wired valve."""
        if self.cfg.output != "daq":
            raise InstrumentError(
                self.NAME, "a hardware-timed waveform needs the valve on a DAQ analog output",
                'valve.output = "daq" and valve.channel in the rig config (over Firmata the '
                "host cannot time a days-long signal)")
        u = np.asarray(period_kpa, float)
        if u.size < 2 or not np.all(np.isfinite(u)) or u.min() < 0 or u.max() > self.cfg.max_kpa:
            raise ValueError(f"valve: waveform outside 0-{self.cfg.max_kpa:g} kPa "
                             "(valve.max_kpa)")
        if not (rate_hz > 0 and isinstance(periods, int) and periods >= 1):
            raise ValueError("valve: waveform rate must be > 0 Hz and periods an integer >= 1")
        daqmx = self._daqmx
        self._stop_wave()
        # the channel belongs to one task at a time: the on-demand one steps aside
        self._task.close()
        try:
            task = daqmx.Task()
            task.ao_channels.add_ao_voltage_chan(self.cfg.channel, min_val=0.0, max_val=10.0)
            task.timing.cfg_samp_clk_timing(
                rate_hz, sample_mode=daqmx.constants.AcquisitionType.FINITE,
                samps_per_chan=int(u.size * periods))
            task.write(10.0 * u / self.cfg.full_scale_kpa, auto_start=False)
            task.start()
        except daqmx.errors.DaqError as e:
            self._reopen()
            raise InstrumentError(self.NAME, f"cannot start the waveform on {self.cfg.channel} "
                                  f"(DAQmx {e.error_code})", "the AO module") from None
        self._wave_task = task
        self.setpoint_kpa = float(u[-1])
        return self.clock.now() + u.size * periods / rate_hz

    def wait_played(self, timeout_s: float) -> None:
        """Wait (clock time) until a :meth:`play` has ended, then take the output back."""
        task = self._wave_task
        if task is None:
            return
        try:
            task.wait_until_done(timeout=timeout_s)
        except self._daqmx.errors.DaqError as e:
            raise InstrumentError(self.NAME, f"the waveform did not end in time (DAQmx "
                                  f"{e.error_code})", "the AO module and its chassis") from None
        finally:
            self._stop_wave()

    def _stop_wave(self) -> None:
        task, self._wave_task = self._wave_task, None
        if task is not None:
            try:
                task.stop()
                task.close()
            finally:
                self._reopen()

    def _reopen(self) -> None:
        self._task = self._daqmx.Task()
        self._task.ao_channels.add_ao_voltage_chan(self.cfg.channel, min_val=0.0, max_val=10.0)

    def vent(self) -> None:
        """Safe state: 0 kPa at once (no ramp), a running waveform stopped first. Never
        raises on a dead link."""
        self.setpoint_kpa = 0.0
        try:
            self._stop_wave()
        except Exception:  # noqa: BLE001 - venting goes on whatever the old task says
            pass
        try:
            self._write(0.0)
        except InstrumentError:
            pass
