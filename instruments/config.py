"""Rig configuration: one TOML file maps every instrument to its port, pins, channels and
calibration. The built-in ``sim`` configuration (the paper's rig, simulated) is the default
when no file is given; a file must name its Arduino's port (``"sim"`` for the simulated rig).

Errors name the key, the bad value and the expected form, e.g.
``rig config: pump.step_pin = -1: expected an integer pin number 0-127``.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import asdict, dataclass, field
from pathlib import Path

from ..errors import InputError, read_text, untrusted


class ConfigError(InputError):
    pass


@dataclass(frozen=True)
class ArduinoConfig:
    port: str = "sim"  # a serial device such as /dev/ttyACM0, or "sim"
    baud: int = 57600
    setup_wait_s: float = 5.0  # pyfirmata2 waits this long after opening (board reset)
    # snapbench's firmware stops the pump and vents the valve after this long without a word
    # from this computer (a crash, a hang); 0: not armed
    watchdog_s: float = 2.0


@dataclass(frozen=True)
class PumpConfig:
    """Syringe pump: stepper on AccelStepperFirmata device ``device``.

    The volume per step follows from the syringe and the stage: bore area = volume / scale
    length; one step moves the plunger lead / (steps_per_rev * microsteps).
    Defaults: Hamilton 1050 TLL (50 mL over 60 mm), Misumi LX-2001C (1 mm lead), QSH-4218
    (200 steps/rev) in half-step mode: 2.083 µL per half-step (the paper's 2.1 µL).
    """

    device: int = 0
    step_pin: int = 2
    dir_pin: int = 3
    enable_pin: int | None = None
    syringe_volume_ml: float = 50.0
    syringe_scale_mm: float = 60.0
    lead_mm: float = 1.0
    steps_per_rev: int = 200
    microsteps: int = 2
    max_rate_ul_s: float = 90.0
    start_fill_ul: float = 0.0  # syringe content at connect time
    move_timeout_margin_s: float = 2.0

    @property
    def ul_per_step(self) -> float:
        area_mm2 = self.syringe_volume_ml * 1000.0 / self.syringe_scale_mm
        return area_mm2 * self.lead_mm / (self.steps_per_rev * self.microsteps)

    @property
    def capacity_ul(self) -> float:
        return self.syringe_volume_ml * 1000.0


@dataclass(frozen=True)
class TransducerConfig:
    """Keller PR-21S on an NI 9215 channel. kPa = gain_kpa_per_v * (V - offset_v)."""

    channel: str = "cDAQ1Mod1/ai0"
    gain_kpa_per_v: float = 50.0  # 0-5 bar over 0-10 V: 15.26 Pa per 16-bit count
    offset_v: float = 0.0
    sample_rate_hz: float = 10_000.0
    mains_hz: float = 50.0
    range_v: float = 10.0
    read_timeout_s: float = 2.0


@dataclass(frozen=True)
class ValveConfig:
    """Festo VEAB proportional pressure regulator; setpoint by Arduino PWM or a DAQ output."""

    output: str = "pwm"  # "pwm" or "daq"
    pin: int = 9
    channel: str = "cDAQ1Mod2/ao0"
    full_scale_kpa: float = 200.0  # setpoint at 100 % duty / full-scale volts
    max_kpa: float = 60.0  # software ceiling
    slew_kpa_s: float | None = None
    # the valve's actual-pressure output on an Arduino analog input (A<n>), read to check that
    # it vents when told; None: not wired, the check is skipped. feedback_full_scale is the
    # reading (0-1 of the 5 V input) at full_scale_kpa: 1.0 for a 10 V output through a 2:1
    # divider
    feedback_pin: int | None = None
    feedback_full_scale: float = 1.0
    vent_limit_kpa: float = 2.0  # what "vented" means for that check


@dataclass(frozen=True)
class KeysConfig:
    """Piano-key contacts on Arduino digital inputs: note name -> pin."""

    pins: dict = field(default_factory=lambda: {"D4": 4, "G4": 5, "A4": 6, "B4": 7, "C5": 8,
                                                "D5": 10})
    debounce_ms: float = 5.0
    pullup: bool = False


@dataclass(frozen=True)
class DaqConfig:
    """Where the DAQ is: ``"nidaqmx"`` (NI's driver, the hardware) or ``"sim:SOCKET"``, the
    simulated NI 9215 that ``snapbench sim serve --pty`` serves to other processes."""

    backend: str = "nidaqmx"


@dataclass(frozen=True)
class LeverConfig:
    """The lever of the external-load test (S3.3): a weight on one arm presses the peg on the
    other arm against the actuator's apex, so F_y = m g weight_arm / peg_arm.

    ``weight_arm_mm``, ``peg_arm_mm``: distances from the fulcrum (the paper: 120 mm each);
    ``g_m_s2``: the local gravity.
    """

    weight_arm_mm: float = 120.0
    peg_arm_mm: float = 120.0
    g_m_s2: float = 9.81

    def force_n(self, mass_g: float) -> float:
        """F_y (N) on the apex for a weight of ``mass_g`` grams."""
        return mass_g * 1e-3 * self.g_m_s2 * self.weight_arm_mm / self.peg_arm_mm


@dataclass(frozen=True)
class StopcockConfig:
    """The T-bore stopcock between the actuator's loading branch (the valve) and its
    measurement branch (the syringe pump) of a fatigue campaign (S3.4, Fig. S5 (7)).

    ``motor_pin``: an Arduino digital output driving a motorised valve in its place (None:
    the operator turns it at a prompt); ``loading_level``: the output level (0 or 1) that
    selects the loading branch; ``turn_s``: how long the valve takes to turn.
    """

    motor_pin: int | None = None
    loading_level: int = 1
    turn_s: float = 2.0


@dataclass(frozen=True)
class SimConfig:
    """The simulated rig's own settings (used only where ``arduino.port = "sim"``).

    ``actuator``: the actuator on the pump circuit, as ``--sim-actuator`` takes it;
    ``faults``: ``--sim-fault`` items (e.g. ``["leak=0.05", "disconnect@300s"]``) that every
    run on this rig rehearses; ``air_ul``: air trapped in the circuit (µL); ``seed``: noise.
    """

    actuator: str = "pmax=13.29kPa pmin=4.28kPa"
    faults: list = field(default_factory=list)
    air_ul: float = 0.0
    seed: int = 1


@dataclass(frozen=True)
class RigConfig:
    name: str = "sim"
    arduino: ArduinoConfig = ArduinoConfig()
    pump: PumpConfig = PumpConfig()
    transducer: TransducerConfig = TransducerConfig()
    valve: ValveConfig = ValveConfig()
    keys: KeysConfig = KeysConfig()
    daq: DaqConfig = DaqConfig()
    lever: LeverConfig = LeverConfig()
    stopcock: StopcockConfig = StopcockConfig()
    sim: SimConfig = SimConfig()
    source: str = "built-in sim"

    @property
    def simulated(self) -> bool:
        return self.arduino.port == "sim"

    def simulated_instruments(self) -> list[str]:
        """The instruments of this rig that are simulations: all of the built-in rig; the
        transducer (and a valve on the DAQ) behind a simulated DAQ (``daq.backend = "sim:"``)."""
        if self.simulated:
            return ["arduino", "pump", "transducer", "valve", "keys"]
        if self.daq.backend.startswith("sim:"):
            return ["transducer", *(["valve"] if self.valve.output == "daq" else [])]
        return []

    def snapshot(self) -> dict:
        """Every setting, for run files."""
        d = asdict(self)
        d["pump"]["ul_per_step"] = self.pump.ul_per_step
        return d


_SECTIONS = {
    "arduino": ArduinoConfig,
    "pump": PumpConfig,
    "transducer": TransducerConfig,
    "valve": ValveConfig,
    "keys": KeysConfig,
    "daq": DaqConfig,
    "lever": LeverConfig,
    "stopcock": StopcockConfig,
    "sim": SimConfig,
}


def _fail(key: str, value, expected: str):
    raise ConfigError(f"rig config: {key} = {value!r}: expected {expected}")


def _check(cfg: RigConfig) -> None:
    a, p, t, v, k = cfg.arduino, cfg.pump, cfg.transducer, cfg.valve, cfg.keys
    if not isinstance(a.port, str) or not a.port:
        _fail("arduino.port", a.port, 'a serial device path such as "/dev/ttyACM0", or "sim"')
    if a.baud not in (9600, 19200, 38400, 57600, 115200):
        _fail("arduino.baud", a.baud, "one of 9600, 19200, 38400, 57600, 115200")
    if not (isinstance(a.watchdog_s, (int, float)) and not isinstance(a.watchdog_s, bool)
            and (a.watchdog_s == 0 or 0.1 <= a.watchdog_s <= 16.0)):
        _fail("arduino.watchdog_s", a.watchdog_s, "0 (off) or 0.1-16 s")

    def pin(key, val, optional=False):
        if optional and val is None:
            return
        if not isinstance(val, int) or isinstance(val, bool) or not 0 <= val <= 127:
            _fail(key, val, "an integer pin number 0-127")

    def positive(key, val):
        if not isinstance(val, (int, float)) or isinstance(val, bool) or not math.isfinite(val) \
                or val <= 0:
            _fail(key, val, "a positive number")

    pin("pump.step_pin", p.step_pin)
    pin("pump.dir_pin", p.dir_pin)
    pin("pump.enable_pin", p.enable_pin, optional=True)
    if not isinstance(p.device, int) or not 0 <= p.device <= 9:
        _fail("pump.device", p.device, "an AccelStepperFirmata device number 0-9")
    for name in ("syringe_volume_ml", "syringe_scale_mm", "lead_mm", "max_rate_ul_s",
                 "move_timeout_margin_s"):
        positive(f"pump.{name}", getattr(p, name))
    if not isinstance(p.steps_per_rev, int) or p.steps_per_rev <= 0:
        _fail("pump.steps_per_rev", p.steps_per_rev, "a positive integer")
    if p.microsteps not in (1, 2, 4, 8, 16, 32):
        _fail("pump.microsteps", p.microsteps, "1, 2, 4, 8, 16 or 32 (2 = half-step)")
    if not 0 <= p.start_fill_ul <= p.capacity_ul:
        _fail("pump.start_fill_ul", p.start_fill_ul, f"0 to the capacity {p.capacity_ul:g} µL")
    if not isinstance(t.channel, str) or "/" not in t.channel:
        _fail("transducer.channel", t.channel, 'a DAQmx physical channel such as "cDAQ1Mod1/ai0"')
    for name in ("gain_kpa_per_v", "sample_rate_hz", "range_v", "read_timeout_s"):
        positive(f"transducer.{name}", getattr(t, name))
    if t.mains_hz not in (50, 60, 50.0, 60.0):
        _fail("transducer.mains_hz", t.mains_hz, "50 or 60")
    if t.sample_rate_hz > 100_000:
        _fail("transducer.sample_rate_hz", t.sample_rate_hz, "at most 100000 (NI 9215 limit)")
    if v.output not in ("pwm", "daq"):
        _fail("valve.output", v.output, '"pwm" (Arduino) or "daq" (analog output)')
    pin("valve.pin", v.pin)
    positive("valve.full_scale_kpa", v.full_scale_kpa)
    positive("valve.max_kpa", v.max_kpa)
    if v.max_kpa > v.full_scale_kpa:
        _fail("valve.max_kpa", v.max_kpa, f"at most valve.full_scale_kpa ({v.full_scale_kpa})")
    if v.slew_kpa_s is not None:
        positive("valve.slew_kpa_s", v.slew_kpa_s)
    if v.feedback_pin is not None and (not isinstance(v.feedback_pin, int)
                                       or isinstance(v.feedback_pin, bool)
                                       or not 0 <= v.feedback_pin <= 15):
        _fail("valve.feedback_pin", v.feedback_pin, "an analog input number 0-15 (A0 = 0)")
    positive("valve.feedback_full_scale", v.feedback_full_scale)
    positive("valve.vent_limit_kpa", v.vent_limit_kpa)
    if not isinstance(k.pins, dict):
        _fail("keys.pins", k.pins, 'a table of note = pin, e.g. { D4 = 4, G4 = 5 }')
    for note, pn in k.pins.items():
        pin(f"keys.pins.{note}", pn)
    used = [p.step_pin, p.dir_pin] + ([v.pin] if v.output == "pwm" else []) + list(k.pins.values())
    if len(set(used)) != len(used):
        _fail("keys.pins", k.pins, "pins not shared with pump.step_pin, pump.dir_pin or valve.pin")
    positive("keys.debounce_ms", k.debounce_ms)
    b = cfg.daq.backend
    if not (b == "nidaqmx" or (b.startswith("sim:") and len(b) > 4)):
        _fail("daq.backend", b, '"nidaqmx", or "sim:SOCKET" as `snapbench sim serve` prints it')
    lv = cfg.lever
    positive("lever.weight_arm_mm", lv.weight_arm_mm)
    positive("lever.peg_arm_mm", lv.peg_arm_mm)
    positive("lever.g_m_s2", lv.g_m_s2)
    sc = cfg.stopcock
    pin("stopcock.motor_pin", sc.motor_pin, optional=True)
    used = {p.step_pin, p.dir_pin, v.pin, *k.pins.values()}
    if sc.motor_pin is not None and sc.motor_pin in used:
        _fail("stopcock.motor_pin", sc.motor_pin, "a pin not used by the pump, valve or keys")
    if sc.loading_level not in (0, 1):
        _fail("stopcock.loading_level", sc.loading_level, "0 or 1")
    positive("stopcock.turn_s", sc.turn_s)
    sim = cfg.sim
    if not all(isinstance(x, str) for x in sim.faults):
        _fail("sim.faults", sim.faults, 'a list of strings such as ["leak=0.05"]')
    if not (math.isfinite(sim.air_ul) and sim.air_ul >= 0):
        _fail("sim.air_ul", sim.air_ul, "a volume >= 0 (µL)")


_TYPES = {"int": (int,), "float": (int, float), "str": (str,), "bool": (bool,), "dict": (dict,),
          "list": (list,)}


def _typecheck(key: str, value, annotation: str) -> None:
    """A TOML value against a field's annotation (``"float"``, ``"int | None"``, ...)."""
    names = [a.strip() for a in str(annotation).split("|")]
    if "None" in names and value is None:
        return
    for name in names:
        kinds = _TYPES.get(name)
        if kinds and isinstance(value, kinds) and (name == "bool" or not isinstance(value, bool)):
            return
    want = {"int": "an integer", "float": "a number", "str": "a string", "bool": "true or false",
            "dict": "a table", "list": "a list"}
    _fail(key, value, " or ".join(want.get(n, n) for n in names if n != "None"))


def builtin_sim() -> RigConfig:
    """The paper's rig, simulated; its valve's reference comes from the AO module (cDAQ1Mod2,
    hardware-timed for the fatigue loading) and its feedback is wired to A0."""
    cfg = RigConfig(valve=ValveConfig(output="daq", feedback_pin=0))
    _check(cfg)
    return cfg


def load(path: str | Path | None) -> RigConfig:
    """Read a rig TOML file; ``None`` or ``"sim"`` gives the built-in simulated rig."""
    if path is None or str(path) == "sim":
        return builtin_sim()
    return _load_file(Path(path))


@untrusted("rig config")
def _load_file(path: Path) -> RigConfig:
    try:
        raw = tomllib.loads(read_text(path, "rig config (TOML)", limit=1 << 20))
    except InputError as e:
        raise ConfigError(f"rig config {e}") from None
    except tomllib.TOMLDecodeError as e:
        raise ConfigError(f"rig config {path}: not valid TOML: {e}") from None
    arduino = raw.get("arduino")
    if not (isinstance(arduino, dict) and "port" in arduino):
        # the dataclass default is the simulated rig: a file that forgot its port would run a
        # whole simulation while the operator believes the bench is measuring
        raise ConfigError(f"rig config {path}: no [arduino] port: name the board's serial port "
                          '(e.g. port = "/dev/ttyACM0"), or port = "sim" for the simulated rig')
    sections = {}
    for key, value in raw.items():
        if key == "name":
            continue
        if key not in _SECTIONS:
            _fail(key, "...", f"one of the sections {', '.join(sorted(_SECTIONS))}")
        if not isinstance(value, dict):
            _fail(key, value, "a [section] table")
        cls = _SECTIONS[key]
        known = cls.__dataclass_fields__
        for k in value:
            if k not in known:
                _fail(f"{key}.{k}", value[k], f"one of the keys {', '.join(known)}")
        for k, v in value.items():
            _typecheck(f"{key}.{k}", v, known[k].type)
        sections[key] = cls(**value)
    cfg = RigConfig(name=str(raw.get("name", path.stem)), source=str(path), **sections)
    _check(cfg)
    return cfg
