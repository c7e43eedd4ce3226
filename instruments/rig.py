"""The bench as one object: connect every instrument of a rig config, keep it safe on faults.

Transports are chosen by the caller (the composition root): the Arduino's serial port and the
``nidaqmx`` module on hardware, or the simulated rig's pty and DAQmx layer. Nothing here knows
which; the simulated rig is selected in :func:`open_rig`.
"""

from __future__ import annotations

import contextlib
from dataclasses import dataclass, field

from .base import FirmataLink, InstrumentError
from .clock import Clock, RealClock
from .config import RigConfig
from .keys import KeyContacts
from .pump import SyringePump
from .transducer import PressureTransducer
from .valve import ProportionalValve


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
    faults: list[InstrumentError] = field(default_factory=list)

    def safe(self) -> None:
        """Pump stopped, valve vented. Safe to call at any time, also on a dead link."""
        with contextlib.suppress(Exception):
            self.pump.stop()
        with contextlib.suppress(Exception):
            self.valve.vent()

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
    """Open the Arduino link and every driver; on any failure close what was opened."""
    link = FirmataLink(serial_port, baud=config.arduino.baud,
                       setup_wait_s=config.arduino.setup_wait_s)
    try:
        pump = SyringePump(link, config.pump, clock)
        valve = ProportionalValve(config.valve, clock, link=link, daqmx=daqmx)
        keys = KeyContacts(link, config.keys, clock)
        transducer = PressureTransducer(daqmx, config.transducer, clock)
    except BaseException:
        link.close()
        raise
    return Rig(config, clock, link, pump, transducer, valve, keys, sim=sim)


def open_rig(config: RigConfig, *, sim_options: dict | None = None) -> Rig:
    """Connect to the configured bench: hardware, or the simulated rig when port = "sim"."""
    if config.simulated:
        from snapbench.mocks.rig import SimRig

        sim = SimRig(config, **(sim_options or {}))
        cfg = config
        if config.arduino.setup_wait_s > 0.5:
            # the simulated board boots at once; keep pyfirmata2's post-open wait short
            from dataclasses import replace

            cfg = replace(config, arduino=replace(config.arduino, setup_wait_s=0.2))
        rig = connect(cfg, sim.clock, serial_port=sim.serial_port, daqmx=sim.daqmx, sim=sim)
        return rig
    import nidaqmx
    import nidaqmx.stream_readers

    class _Backend:
        Task = nidaqmx.Task
        AnalogSingleChannelReader = nidaqmx.stream_readers.AnalogSingleChannelReader
        constants = nidaqmx.constants
        errors = nidaqmx.errors

    return connect(config, RealClock(), serial_port=config.arduino.port, daqmx=_Backend)


def check(config: RigConfig, *, sim_options: dict | None = None) -> list[tuple[str, bool, str]]:
    """Connect every instrument and read each once: (instrument, ok, message) rows."""
    rows: list[tuple[str, bool, str]] = []
    try:
        rig = open_rig(config, sim_options=sim_options)
    except InstrumentError as e:
        return [(e.instrument, False, f"{e.what}; check {e.check}")]
    except Exception as e:  # noqa: BLE001 - a check reports, it does not crash
        return [("rig", False, f"{type(e).__name__}: {e}")]
    with rig:
        fw = rig.link.firmware
        rows.append(("arduino", bool(fw), f"firmware {fw or 'none reported'} on "
                     f"{rig.link.port} at {config.arduino.baud} baud" if fw else
                     "no firmware report: flash ConfigurableFirmata and check arduino.baud"))
        try:
            rig.pump.link.sysex("pump", 0x62, [0x06, config.pump.device])
            rig.clock.sleep(0.05)
            rows.append(("pump", True, f"AccelStepper device {config.pump.device}, "
                         f"{rig.pump.ul_per_step:.3f} µL/step, fill {rig.pump.fill_ul:.0f} µL"))
        except InstrumentError as e:
            rows.append(("pump", False, f"{e.what}; check {e.check}"))
        try:
            r = rig.transducer.read_now(0.1)
            rows.append(("transducer", True, f"{r.mean_kpa:+.3f} kPa ± {r.std_kpa:.3f} "
                         f"({r.count} samples on {config.transducer.channel})"))
        except InstrumentError as e:
            rows.append(("transducer", False, f"{e.what}; check {e.check}"))
        try:
            rig.valve.vent()
            rows.append(("valve", True, f"vented via {config.valve.output} "
                         f"(full scale {config.valve.full_scale_kpa:g} kPa)"))
        except InstrumentError as e:
            rows.append(("valve", False, f"{e.what}; check {e.check}"))
        pressed = rig.keys.pressed()
        rows.append(("keys", True, f"{len(pressed)} contacts, pressed: "
                     f"{[k for k, v in pressed.items() if v] or 'none'}"))
    return rows
