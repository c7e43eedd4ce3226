"""The bench as one object: connect every instrument of a rig config, keep it safe on faults.

Transports are chosen by the caller (the composition root): the Arduino's serial port and the
``nidaqmx`` module on hardware, or the simulated rig's pty and DAQmx layer. Nothing here knows
which; the simulated rig is selected in :func:`open_rig`.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field
from typing import NamedTuple


from . import firmata_codec as fc
from .base import FirmataLink, InstrumentError
from .clock import Clock, RealClock
from .config import RigConfig
from .keys import KeyContacts
from .stopcock import MotorStopcock
from .pump import SyringePump
from .transducer import PressureTransducer
from .valve import ProportionalValve


@dataclass(frozen=True)
class StepSample:
    """One pump step: time (s), cumulative volume (µL), pressure mean/std (kPa), sample count,
    direction (+1 dispensing, -1 drawing)."""

    t_s: float
    volume_ul: float
    p_kpa: float
    p_std_kpa: float
    count: int
    direction: int


@dataclass
class Rig:
    config: RigConfig
    clock: Clock
    link: FirmataLink
    pump: SyringePump
    transducer: PressureTransducer
    valve: ProportionalValve
    keys: KeyContacts
    sim: object | None = None  # the SimRig behind a simulated bench
    stopcock: MotorStopcock | None = None  # a motorised stopcock, if the config names one
    faults: list[InstrumentError] = field(default_factory=list)
    volume_origin_ul: float = 0.0  # pump position (as dispensed µL) where actuator volume is 0

    def mark_volume_zero(self) -> None:
        """The actuator volume is zero now (the circuit was just closed to the actuator)."""
        self.volume_origin_ul = self.pump.dispensed_ul

    def safe(self) -> dict:
        """Pump stopped, valve vented. Safe to call at any time, also on a dead link.

        Returns what could be confirmed: ``pump`` "stopped" or "unknown" (no link to ask),
        ``valve_kpa`` the valve's own reading after venting (None without feedback or link).
        """
        with contextlib.suppress(Exception):
            self.pump.stop()
        with contextlib.suppress(Exception):
            self.valve.vent()
        # a board whose watchdog tripped has stopped the stepper itself
        stopped = (self.link.alive() and not self.pump.moving) or self.link.tripped is not None
        state = {"pump": "stopped" if stopped else "unknown", "valve_kpa": None}
        with contextlib.suppress(Exception):
            if self.link.alive():
                self.clock.sleep(0.2)  # the line takes a moment to empty
                kpa = self.valve.actual_kpa()
                state["valve_kpa"] = None if kpa is None else round(kpa, 2)
        return state

    @contextlib.contextmanager
    def guarded(self):
        """Run a block of instrument work; on any error leave the rig safe, then re-raise."""
        try:
            yield self
        except BaseException as e:
            if isinstance(e, InstrumentError):
                self.faults.append(e)
            self.safe()
            raise

    def stroke(self, volume_ul: float, rate_ul_s: float, sink=None, *,
               p_ceiling_kpa: float | None = None, mains_reject: bool = True) -> list[StepSample]:
        """One stroke of the syringe pump with the mean pressure over every step.

        ``sink(sample)`` receives each :class:`StepSample` as soon as it is measured (so a
        fault later loses nothing already read). Raises InstrumentError, after making the rig
        safe, on overpressure above ``p_ceiling_kpa`` or when the pressure collapses to near
        zero while inflating (an actuator burst or a disconnected tube).
        """
        out: list[StepSample] = []
        with self.guarded():
            v0 = self.pump.dispensed_ul - self.volume_origin_ul
            move = self.pump.start(volume_ul, rate_ul_s)
            # each step's pressure is averaged over the dwell that follows it, at its volume
            starts = move.step_times()
            period = 1.0 / move.steps_per_s
            vols = move.volumes_ul(v0)
            peak = 0.0
            low_run = 0
            for t, v in zip(starts, vols):
                self.link.ensure("pump", f"during a stroke, at {v:.0f} µL")
                r = self.transducer.average(t, t + period, mains_reject=mains_reject)
                s = StepSample(float(t), float(v), r.mean_kpa, r.std_kpa, r.count,
                               1 if move.steps > 0 else -1)
                out.append(s)
                if sink is not None:
                    sink(s)
                if p_ceiling_kpa is not None and r.mean_kpa > p_ceiling_kpa:
                    raise InstrumentError(
                        "rig", f"overpressure {r.mean_kpa:.1f} kPa > ceiling {p_ceiling_kpa:g} kPa "
                        f"at {v:.0f} µL", "the actuator and the stroke volume; pump stopped")
                peak = max(peak, r.mean_kpa)
                if move.steps > 0 and peak > 2.0 and r.mean_kpa < 0.1 * peak:
                    low_run += 1
                    if low_run >= 5:
                        raise InstrumentError(
                            "actuator", f"pressure collapsed from {peak:.1f} to "
                            f"{r.mean_kpa:.2f} kPa while inflating at {v:.0f} µL (burst?)",
                            "the actuator membrane and the tube connections")
                else:
                    low_run = 0
            self.pump.wait()
        return out

    def cyclic_load(self, period_kpa, rate_hz: float, periods: int, on_block, *,
                    log_rate_hz: float, block_periods: int = 10) -> None:
        """Play ``periods`` periods of a loading waveform (kPa per sample at ``rate_hz``) on
        the valve, timed by the DAQ output, while the transducer streams at ``log_rate_hz``.

        ``on_block(first, n, t0, t, p, p_std, count)`` gets every ``block_periods`` periods:
        the index of the block's first period (counting from 0 in this call), how many, the
        clock time period 0 began (s), and the mean time, mean and standard deviation of every
        mains period of the block's samples (s, kPa, kPa: ``PressureTransducer.read_means``),
        ``count`` samples each. It may raise to stop the loading; the rig is then left
        safe (valve vented). The stream goes back to its configured rate afterwards.
        """
        tc = self.config.transducer
        period_s = len(period_kpa) / rate_hz
        with self.guarded():
            self.transducer.set_rate(log_rate_hz, buffer_s=max(10.0, 2 * block_periods * period_s))
            try:
                count = self.transducer.per_period
                t0 = self.clock.now()
                t_end = self.valve.play(period_kpa, rate_hz, periods)
                done = 0
                while done < periods:
                    k = min(block_periods, periods - done)
                    self.link.ensure("arduino", "during the loading")
                    t, p, s = self.transducer.read_means(
                        t0 + (done + k) * period_s - 0.5 * self.transducer.dt)
                    on_block(done, k, t0, t, p, s, count)
                    done += k
                self.valve.wait_played(timeout_s=max(10.0, t_end - self.clock.now() + 10.0))
            finally:
                self.transducer.set_rate(tc.sample_rate_hz)

    def verify_vented(self, settle_s: float = 0.5) -> float | None:
        """The valve must read vented (below ``valve.vent_limit_kpa``); if it does not, it is
        told again and given ``settle_s``. Returns its reading (kPa), None without feedback;
        InstrumentError for a valve that stays pressurised."""
        kpa = self.valve.actual_kpa()
        limit = self.config.valve.vent_limit_kpa
        if kpa is None or kpa <= limit:
            return kpa
        self.valve.vent()
        self.clock.sleep(settle_s)
        kpa = self.valve.actual_kpa()
        if kpa > limit:
            raise InstrumentError(
                "valve", f"reads {kpa:.1f} kPa {settle_s:g} s after being told to vent (stuck?)",
                "the valve's power and exhaust; shut the compressed-air supply by hand")
        return kpa

    def leak_test(self, hold_s: float = 10.0, max_drop_kpa: float = 0.3) -> float:
        """Hold the volume and watch the pressure: a drop beyond ``max_drop_kpa`` is a leak."""
        with self.guarded():
            p0 = self.transducer.read_now(0.2).mean_kpa
            self.clock.sleep(hold_s)
            p1 = self.transducer.read_now(0.2).mean_kpa
            if p0 - p1 > max_drop_kpa:
                raise InstrumentError(
                    "circuit", f"pressure fell {p0 - p1:.2f} kPa in {hold_s:g} s at constant "
                    "volume (leak)", "the clamping assembly, the stopcock and the tube fittings")
            return p0 - p1

    def close(self) -> None:
        self.safe()
        self.transducer.close()
        self.link.close()
        if self.sim is not None:
            self.sim.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()


def connect(config: RigConfig, clock: Clock, *, serial_port: str, daqmx, sim=None) -> Rig:
    """Open every driver; on any failure close what was opened.

    The DAQ comes first: a machine without NI's driver is told so at once, not after the
    Arduino's reset wait."""
    transducer = PressureTransducer(daqmx, config.transducer, clock)
    try:
        link = FirmataLink(serial_port, baud=config.arduino.baud,
                           setup_wait_s=config.arduino.setup_wait_s,
                           watchdog_s=config.arduino.watchdog_s)
    except BaseException:
        transducer.close()
        raise
    try:
        pump = SyringePump(link, config.pump, clock)
        valve = ProportionalValve(config.valve, clock, link=link, daqmx=daqmx)
        keys = KeyContacts(link, config.keys, clock)
        stopcock = (MotorStopcock(link, config.stopcock, clock)
                    if config.stopcock.motor_pin is not None else None)
    except BaseException:
        transducer.close()
        link.close()
        raise
    return Rig(config, clock, link, pump, transducer, valve, keys, sim=sim, stopcock=stopcock)


def _transports(config: RigConfig, sim_options: dict | None, clock_start_s: float):
    """(config, clock, serial port, DAQmx backend, SimRig or None) of the configured bench."""
    if config.simulated:
        from ..mocks.rig import SimRig

        sim = SimRig(config, clock_start_s=clock_start_s, **(sim_options or {}))
        cfg = config
        if config.arduino.setup_wait_s > 0.5:
            # the simulated board boots at once; keep pyfirmata2's post-open wait short
            from dataclasses import replace

            cfg = replace(config, arduino=replace(config.arduino, setup_wait_s=0.2))
        return cfg, sim.clock, sim.serial_port, sim.daqmx, sim
    if config.daq.backend.startswith("sim:"):
        from ..mocks.daq_remote import RemoteDaqmx

        return (config, RealClock(clock_start_s), config.arduino.port,
                RemoteDaqmx(config.daq.backend[4:]), None)
    try:
        import nidaqmx
        import nidaqmx.stream_readers
    except ImportError as e:  # the package itself is a dependency; its own imports may fail
        raise InstrumentError("transducer", f"the nidaqmx package cannot be imported ({e})",
                              "the snapbench installation (pip install nidaqmx)") from None

    class _Backend:
        Task = nidaqmx.Task
        AnalogSingleChannelReader = nidaqmx.stream_readers.AnalogSingleChannelReader
        constants = nidaqmx.constants
        errors = nidaqmx.errors

    return config, RealClock(clock_start_s), config.arduino.port, _Backend, None


def open_rig(config: RigConfig, *, sim_options: dict | None = None,
             clock_start_s: float = 0.0) -> Rig:
    """Connect to the configured bench: hardware, or the simulated rig when port = "sim".

    ``clock_start_s``: the rig clock's reading now (a resume continues its run's clock)."""
    cfg, clock, port, daqmx, sim = _transports(config, sim_options, clock_start_s)
    try:
        return connect(cfg, clock, serial_port=port, daqmx=daqmx, sim=sim)
    except BaseException:
        if sim is not None:
            sim.close()
        raise


class Row(NamedTuple):
    """One instrument of `rig check`: its name, whether it answered as it should, what it
    said, and whether it is a simulation (the built-in rig, or a simulated DAQ)."""

    name: str
    ok: bool
    message: str
    simulated: bool = False


def _row(name: str, e: InstrumentError) -> Row:
    return Row(name, False, f"{e.what}; check {e.check}")


def _firmware_text(link: FirmataLink, cfg: RigConfig, simulated: bool) -> str:
    major, minor = getattr(link.board, "firmware_version", None) or ("?", "?")
    where = ("the simulated board" if simulated else
             f"{link.port} at {cfg.arduino.baud} baud"
             + (" (a pseudo-terminal, not a USB board)" if link.port.startswith("/dev/pts/")
                else ""))
    if link.watchdog_s:
        guard = f"host-loss watchdog {link.watchdog_s:g} s"
    elif link.has_watchdog:
        guard = "host-loss watchdog off (arduino.watchdog_s = 0)"
    else:
        guard = ("no host-loss watchdog: flash snapbench's firmware (docs/instruments.md) so "
                 "that a crashed computer leaves the pump still and the valve vented")
    return f"firmware {link.firmware} {major}.{minor} on {where}, {guard}"


def check(config: RigConfig, *, sim_options: dict | None = None) -> list[Row]:
    """Open every instrument and read each once: one :class:`Row` each, in the order arduino,
    pump, transducer, valve, keys. Each is tried on its own, so one that is missing does not
    hide the state of the others."""
    try:
        cfg, clock, port, daqmx, sim = _transports(config, sim_options, 0.0)
    except InstrumentError as e:
        return [_row(e.instrument, e)]
    simulated = set(config.simulated_instruments())
    rows: dict[str, Row] = {}
    opened: list = []
    try:
        try:
            transducer = PressureTransducer(daqmx, cfg.transducer, clock)
            opened.append(transducer)
            r = transducer.read_now(0.1)
            rows["transducer"] = Row("transducer", True, f"{r.mean_kpa:+.3f} kPa ± "
                                     f"{r.std_kpa:.3f} ({r.count} samples on "
                                     f"{cfg.transducer.channel})")
        except InstrumentError as e:
            rows["transducer"] = _row("transducer", e)
        try:
            link = FirmataLink(port, baud=cfg.arduino.baud, setup_wait_s=cfg.arduino.setup_wait_s,
                               watchdog_s=cfg.arduino.watchdog_s)
            opened.append(link)
        except InstrumentError as e:
            rows["arduino"] = _row("arduino", e)
            for name in ("pump", "valve", "keys"):
                rows[name] = Row(name, False, "not checked: no link to the Arduino")
            link = None
        if link is not None:
            fw = link.firmware
            rows["arduino"] = Row("arduino", bool(fw), _firmware_text(link, cfg, "arduino" in
                                                                       simulated)
                                  if fw else "no firmware report: flash snapbench's firmware "
                                  "(docs/instruments.md) and check arduino.baud")
            try:
                pump = SyringePump(link, cfg.pump, clock)
                link.sysex("pump", fc.ACCELSTEPPER, fc.stepper_report_position(cfg.pump.device))
                link.sync()
                rows["pump"] = Row("pump", True, f"AccelStepper device {cfg.pump.device}, "
                                   f"{pump.ul_per_step:.3f} µL/step, fill {pump.fill_ul:.0f} µL")
            except InstrumentError as e:
                rows["pump"] = _row("pump", e)
            try:
                valve = ProportionalValve(cfg.valve, clock, link=link, daqmx=daqmx)
                valve.vent()
                clock.sleep(0.2)
                kpa = valve.actual_kpa()
                reads = "" if kpa is None else f", reads {kpa:.1f} kPa"
                ok = kpa is None or kpa <= cfg.valve.vent_limit_kpa
                rows["valve"] = Row("valve", ok, f"vented via {cfg.valve.output} (full scale "
                                    f"{cfg.valve.full_scale_kpa:g} kPa{reads})" if ok else
                                    f"told to vent but reads {kpa:.1f} kPa; check the valve's "
                                    "power and exhaust")
            except InstrumentError as e:
                rows["valve"] = _row("valve", e)
            try:
                keys = KeyContacts(link, cfg.keys, clock)
                pressed = keys.pressed()
                rows["keys"] = Row("keys", True, f"{len(pressed)} contacts, pressed: "
                                   f"{[k for k, v in pressed.items() if v] or 'none'}")
            except InstrumentError as e:
                rows["keys"] = _row("keys", e)
    finally:
        for thing in reversed(opened):
            with contextlib.suppress(Exception):
                thing.close()
        if sim is not None:
            sim.close()
    return [rows[n]._replace(simulated=n in simulated)
            for n in ("arduino", "pump", "transducer", "valve", "keys") if n in rows]
