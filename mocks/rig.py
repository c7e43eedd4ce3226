"""The simulated rig: physics behind a simulated Arduino (pty) and a simulated DAQmx layer.

``SimRig(config, actuators=...)`` builds the paper's bench: a syringe pump (stepper on the
Arduino) pushing water into one actuator through a stopcock, a Keller transducer on an NI 9215,
a Festo valve on a pressure line feeding several actuators, and piano keys pressed when an
actuator's apex passes its stroke threshold. The real drivers connect to ``rig.serial_port``
and ``rig.daqmx`` exactly as to hardware.

Faults (:class:`Faults`, or ``--sim-fault`` items parsed by :func:`parse_faults`): a serial
disconnect at time t, a DAQ read timeout from time t, sensor saturation, a stuck valve, a leak
and an actuator burst.
"""

from __future__ import annotations

import bisect
import re
import threading
from dataclasses import dataclass, replace

import numpy as np

from ..errors import InputError, read_number
from ..instruments.clock import RealClock, VirtualClock
from ..instruments.config import RigConfig, builtin_sim

from .arduino import SimArduino, StepperState
from .daqmx import SimDaqmx
from .physics import ActuatorModel, LineHistory, PhysicsError, air_compliance_volume, synthetic_curve


@dataclass
class Faults:
    """Scripted hardware faults (times in the rig clock, s; a run's clock starts at 0 and a
    resume's goes on from the last row, so a fault whose time has passed does not fire again).

    ``valve_stuck_kpa``: where the stuck valve holds the line (None: where it was).
    """

    disconnect_at: float | None = None
    daq_timeout_at: float | None = None
    saturate_at: float | None = None
    valve_stuck_at: float | None = None
    valve_stuck_kpa: float | None = None
    leak_ul_s_per_kpa: float = 0.0
    leak_at: float = 0.0
    burst_kpa: float | None = None


# --sim-fault NAME -> (time field or None, value field or None, value unit, what it does)
FAULTS = {
    "disconnect": ("disconnect_at", None, None, "the USB cable is pulled (the board loses power)"),
    "daq-timeout": ("daq_timeout_at", None, None, "the DAQ stops delivering samples"),
    "saturate": ("saturate_at", None, None, "the transducer's input saturates"),
    "valve-stuck": ("valve_stuck_at", "valve_stuck_kpa", "kpa",
                    "the valve ignores commands and holds VALUE kPa (default: where it is)"),
    "leak": ("leak_at", "leak_ul_s_per_kpa", "ul/s/kpa",
             "the circuit leaks VALUE µL/s per kPa of pressure"),
    "burst": (None, "burst_kpa", "kpa", "the actuator bursts above VALUE kPa"),
}
_TIME_UNITS = {"": 1.0, "s": 1.0, "min": 60.0, "h": 3600.0}


def parse_faults(specs) -> Faults:
    """``["leak=0.05", "disconnect@300s", "valve-stuck=20kPa@60"]`` -> Faults.

    Each item is ``NAME[=VALUE][@TIME]``: TIME in the run's clock (s, min or h; default 0,
    the start), VALUE in the fault's unit (kPa, µL/s/kPa). PhysicsError names a bad item.
    """
    f = Faults()
    known = ", ".join(FAULTS)
    for spec in specs:
        m = re.fullmatch(r"\s*([a-z-]+)\s*(?:=\s*([-+0-9.eE]+)\s*([a-zA-Zµ/]*))?\s*"
                         r"(?:@\s*([-+0-9.eE]+)\s*([a-z]*))?\s*", str(spec))
        if not m or m.group(1) not in FAULTS:
            raise PhysicsError(f"bad --sim-fault {spec!r}: expected NAME[=VALUE][@TIME] with NAME "
                               f"one of {known} (e.g. leak=0.05, disconnect@300s)")
        name, value, unit, when, tunit = m.groups()
        t_field, v_field, v_unit, _ = FAULTS[name]
        tunit = tunit or ""
        if tunit not in _TIME_UNITS:
            raise PhysicsError(f"bad --sim-fault {spec!r}: time units are s, min or h")
        try:
            t = (read_number(when, f"bad --sim-fault {spec!r}") * _TIME_UNITS[tunit]
                 if when is not None else 0.0)
            v = read_number(value, f"bad --sim-fault {spec!r}") if value is not None else None
        except InputError as e:
            raise PhysicsError(str(e)) from None
        if not (t == t and 0 <= t < 1e9) or (v is not None and not (v == v and abs(v) < 1e9)):
            raise PhysicsError(f"bad --sim-fault {spec!r}: the time must be >= 0 s and the "
                               "value a finite number")
        if unit and (v_unit is None or unit.lower().replace("µ", "u") != v_unit):
            raise PhysicsError(f"bad --sim-fault {spec!r}: {name} takes "
                               + (f"a value in {v_unit}" if v_unit else "no value"))
        if v is not None and v_field is None:
            raise PhysicsError(f"bad --sim-fault {spec!r}: {name} takes no value")
        if when is not None and t_field is None:
            raise PhysicsError(f"bad --sim-fault {spec!r}: {name} takes no time")
        if v_field is not None and v is None and name != "valve-stuck":
            raise PhysicsError(f"bad --sim-fault {spec!r}: {name} needs a value, e.g. "
                               f"{name}={'0.05' if name == 'leak' else '20kPa'}")
        if v is not None and (v <= 0 if name in ("leak", "burst") else v < 0):
            raise PhysicsError(f"bad --sim-fault {spec!r}: the value must be positive")
        if t_field is not None:
            setattr(f, t_field, t)
        if v_field is not None:
            setattr(f, v_field, v)
    return f


@dataclass
class Noise:
    """Transducer and DAQ imperfections (defaults: the paper's rig)."""

    white_kpa: float = 0.05
    mains_kpa: float = 0.5
    mains_hz: float = 50.0
    mains_phase: float = 0.3
    drift_kpa_per_h: float = 0.05
    offset_kpa: float = 0.8  # before zero calibration
    quantise: bool = True
    seed: int = 1


def parse_actuator_spec(spec: str) -> dict:
    """``"pmax=13.29kPa pmin=4.28kPa [vup=520uL vdown=300uL folds=2 ...]"`` -> kwargs (kPa, µL).

    Besides the curve's keys: ``viscous`` (kPa·s/µL: the rate dependence, inflation reads
    higher by viscous x flow), ``drift`` (fractional change of the pressures per cycle, fatigue),
    ``mullins`` (initial softening fraction) and the viscoelastic shift of cyclic loading:
    ``visco`` (kPa at p_max, saturated), ``viscocycles`` (loading cycles to get 63 % of it)
    and ``viscorec`` (its recovery time at rest, s); see :func:`actuator_from_spec`."""
    units = {"kpa": 1.0, "pa": 1e-3, "bar": 100.0, "mbar": 0.1, "ul": 1.0, "ml": 1000.0,
             "": 1.0, "mm": 1.0, "n": 1.0, "s": 1.0, "min": 60.0, "h": 3600.0}
    keys = {"pmax": "p_max", "pmin": "p_min", "vpmax": "v_pmax", "vpmin": "v_pmin",
            "vup": "v_up", "vdown": "v_down", "vend": "v_end", "stroke": "stroke_mm",
            "folds": "folds", "viscous": "viscous_kpa_s_per_ul", "drift": "drift_per_cycle",
            "mullins": "mullins", "visco": "visco_kpa_max", "viscocycles": "visco_cycles",
            "viscorec": "visco_recovery_s", "relax": "relax", "relax_tau": "relax_tau_s"}
    out: dict = {}
    for tok in spec.replace(",", " ").split():
        m = re.fullmatch(r"([a-zA-Z_]+)=([-+0-9.eE]+)([a-zA-Z]*)", tok)
        if not m or m.group(1).lower() not in keys:
            raise PhysicsError(
                f"bad actuator spec item {tok!r}: expected key=value with a unit, keys "
                f"{', '.join(keys)} (e.g. \"pmax=13.29kPa pmin=4.28kPa\")")
        key, unit = m.group(1).lower(), m.group(3).lower()
        try:
            val = read_number(m.group(2), f"actuator spec item {tok!r}", example="pmax=13.29kPa")
        except InputError as e:
            raise PhysicsError(str(e)) from None
        if unit not in units:
            raise PhysicsError(f"bad unit {m.group(3)!r} in {tok!r}: use kPa, Pa, bar, uL or mL")
        if key == "folds" and not (val == int(val) and 0 <= val <= 16):
            raise PhysicsError(f"actuator spec item {tok!r}: folds is a whole number 0-16")
        out[keys[key]] = int(val) if key == "folds" else val * units[unit]
    if "p_max" not in out or "p_min" not in out:
        raise PhysicsError(f"actuator spec {spec!r} needs at least pmax= and pmin=")
    for k in MODEL_KEYS:
        if k in out and not (out[k] == out[k] and abs(out[k]) < 1e6):
            raise PhysicsError(f"actuator spec {spec!r}: {k} must be a finite number")
    if out.get("mullins", 0) < 0 or out.get("viscous_kpa_s_per_ul", 0) < 0 \
            or out.get("visco_kpa_max", 0) < 0:
        raise PhysicsError(f"actuator spec {spec!r}: viscous, mullins and visco must be >= 0")
    if out.get("visco_cycles", 1) <= 0 or out.get("visco_recovery_s", 1) <= 0:
        raise PhysicsError(f"actuator spec {spec!r}: viscocycles and viscorec must be > 0")
    if not 0 <= out.get("relax", 0) < 1 or out.get("relax_tau_s", 1) <= 0:
        raise PhysicsError(f"actuator spec {spec!r}: relax is a fraction in [0, 1) and "
                           "relax_tau a time > 0")
    return out


MODEL_KEYS = ("viscous_kpa_s_per_ul", "drift_per_cycle", "mullins", "visco_kpa_max",
              "visco_cycles", "visco_recovery_s", "relax", "relax_tau_s")


def actuator_from_spec(spec: str) -> tuple[ActuatorModel, dict]:
    """An actuator spec -> (the simulated actuator, its parsed keys for the run file)."""
    kw = parse_actuator_spec(spec)
    return actuator_from_keys(kw), kw


def actuator_from_keys(kw: dict) -> ActuatorModel:
    """The simulated actuator of a spec's parsed keys (as a run file stores them, so a resume
    continues with the same actuator); PhysicsError for keys that make none."""
    if not isinstance(kw, dict):
        raise PhysicsError("the run file's simulated actuator is not a table of keys")
    model = {k: kw[k] for k in MODEL_KEYS if k in kw}
    curve = {k: v for k, v in kw.items() if k not in MODEL_KEYS}
    try:
        return ActuatorModel(synthetic_curve(**curve), **model)
    except TypeError as e:
        raise PhysicsError(f"the run file's simulated actuator: {e}") from None


class SimRig:
    """Physics + simulated transports. Use ``virtual=True`` (default) for virtual time."""

    def __init__(
        self,
        config: RigConfig | None = None,
        *,
        actuator: ActuatorModel | None = None,
        line_actuators: dict[str, ActuatorModel] | None = None,
        noise: Noise | None = None,
        faults: Faults | None = None,
        air_ul: float = 0.0,
        virtual: bool = True,
        clock_start_s: float = 0.0,
        history_ul=None,
        history_t_s=None,
        history_p_kpa=None,
        loading_history=(),
        held_ul: float = 0.0,
    ) -> None:
        """``clock_start_s``: where the rig clock starts (a resume continues its run's clock);
        ``history_ul``: the volume history the actuator has already been through (a resumed
        run's record), replayed so that it is the same, conditioned object, and with
        ``history_t_s`` and ``history_p_kpa`` (the record's times and pressures) its
        stress relaxation's state at ``clock_start_s``;
        ``loading_history``: its stretches of cyclic loading through the valve as
        (t_start, t_end, cycles), likewise; ``held_ul``: the volume the actuator holds as the
        rig starts (a run resumed in a hold at constant volume: the pump kept its place)."""
        self.config = config or builtin_sim()
        self.clock = (VirtualClock(clock_start_s) if virtual else RealClock(clock_start_s))
        self.noise = noise or Noise()
        self.faults = replace(faults) if faults else Faults()
        for name in ("disconnect_at", "daq_timeout_at", "saturate_at", "valve_stuck_at"):
            t = getattr(self.faults, name)
            if t is not None and t < clock_start_s:
                setattr(self.faults, name, None)  # it happened before this attempt
        self.actuator = actuator or ActuatorModel(synthetic_curve(13.29, 4.28))
        if self.faults.burst_kpa is not None:
            self.actuator.burst_kpa = self.faults.burst_kpa
        if history_ul is not None and len(history_ul):
            h = np.asarray(history_ul, float)
            self.actuator.condition(h[np.isfinite(h)])
        for t_a, t_b, n in loading_history:
            self.actuator.relax_to(t_a)
            self.actuator.cycles += int(n)
            self.actuator.loaded(int(n))
            self.actuator.rest_from(t_b)
        self.actuator.rest_from(clock_start_s)
        self.actuator.relax_to(clock_start_s)
        if history_t_s is not None and history_p_kpa is not None:
            self.actuator.replay_relaxation(history_t_s, history_p_kpa, clock_start_s)
        self.line_actuators = line_actuators or {}
        self.air_ul = air_ul
        self.line = LineHistory(max_kpa=self.config.valve.full_scale_kpa, t0=clock_start_s)
        self._main_t = clock_start_s  # the pump actuator's state under the line is known to here
        self.stopcock = "pump"  # "pump": syringe to actuator; "reservoir"; "valve"
        # the simulated chassis: an NI 9215 in slot 1 (transducer on ai0), an AO module in slot 2;
        # a rig config naming any other channel fails as it would on the bench
        self.daq_channels = {f"cDAQ1Mod1/ai{i}" for i in range(4)} | {"cDAQ1Mod2/ao0",
                                                                       "cDAQ1Mod2/ao1"}
        self.daqmx = SimDaqmx(self)
        self._rng = np.random.default_rng(self.noise.seed)
        self._lock = threading.RLock()
        self._stepper = StepperState()
        # the plunger's history as (from time s, state): a DAQ read that advances the clock
        # past the end of a move still computes its earlier samples with the move running
        self._motion: list[tuple[float, StepperState]] = [(float("-inf"), StepperState())]
        self._offset = 0  # physical plunger position minus the firmware's counter (steps)
        self._ul_per_step = self.config.pump.ul_per_step
        self._pump_zero = 0  # syringe position (steps) when the actuator circuit was closed
        self._vol_base = float(held_ul)  # actuator volume at that moment (µL)
        self._lost_ul = 0.0  # leaked volume
        self._last_t = self.clock.now()
        self._last_v = float(held_ul)
        self._last_p = 0.0
        self._line_t = self.clock.now()
        self._contacts: dict[str, bool] = {k: False for k in self.line_actuators}
        self.arduino = SimArduino(self, baud=self.config.arduino.baud)
        self.serial_port = self.arduino.port
        if self.faults.disconnect_at is not None and getattr(self.clock, "virtual", False):
            self.clock.add_listener(self._check_disconnect)

    # --- hooks from the simulated Arduino ---------------------------------------------------

    def on_stepper_move(self, device: int, s: StepperState) -> None:
        if device != self.config.pump.device:
            return
        with self._lock:
            raw = StepperState(**vars(s))
            if raw.invert_dir:  # the plunger runs against the firmware's count
                raw.position, raw.target = -raw.position, -raw.target
            now = self.clock.now()
            # a move counts from its start; a completion from its scheduled end (the board
            # may act on it a little later in the clock); a stop from now
            since = raw.t0 if raw.moving else min(now, self._stepper.end_time())
            # the firmware's counter can jump without the plunger moving (a zero command, a
            # reset when a new client opens the port): the physical position carries on
            before = self._stepper.position_at(since)
            if raw.moving and raw.position != before:
                self._offset += before - raw.position
            self._stepper = raw
            snap = StepperState(**{**vars(raw), "position": raw.position + self._offset,
                                   "target": raw.target + self._offset})
            while len(self._motion) > 1 and self._motion[-1][0] > since:
                self._motion.pop()  # superseded before it began
            self._motion.append((since, snap))
            if len(self._motion) > 64:  # the DAQ never asks further back than its buffer
                del self._motion[1:-32]

    def on_pwm(self, pin: int, duty: float) -> None:
        v = self.config.valve
        if v.output == "pwm" and pin == v.pin:
            self._set_valve(duty)

    def _set_valve(self, fraction: float) -> None:
        """Valve reference as a fraction of full scale."""
        now = self.clock.now()
        self._advance_line(now)
        self._line_pressure(np.array([now]))  # a valve due to stick has stuck: it ignores this
        self.line.set(now, fraction * self.config.valve.full_scale_kpa)

    def on_ao_wave(self, channel: str, t0: float, dt: float, volts: np.ndarray,
                   samples: int) -> float:
        """A hardware-timed analog output starts at ``t0``; returns when it ends."""
        v = self.config.valve
        if v.output != "daq" or channel != v.channel:
            return t0 + samples * dt
        self._advance_line(t0)
        self._line_pressure(np.array([t0]))  # a valve stuck before now stays stuck
        return self.line.wave(t0, dt, np.asarray(volts) / 10.0 * v.full_scale_kpa, samples)

    def on_ao_stop(self, channel: str, t: float) -> None:
        v = self.config.valve
        if v.output == "daq" and channel == v.channel:
            self._advance_line(t)
            self.line.cancel(t)

    def line_kpa(self) -> float:
        """The supply line's pressure now (kPa)."""
        return float(self._line_pressure(np.array([self.clock.now()]))[0])

    def _line_pressure(self, t: np.ndarray) -> np.ndarray:
        """Line pressure at ascending times ``t``, with a valve that sticks on schedule."""
        at = self.faults.valve_stuck_at
        if at is not None and self.line.stuck_since is None and t[-1] >= at:
            self.line.stick(at, self.faults.valve_stuck_kpa)
        return self.line.pressure_at(t)

    def on_digital(self, pin: int, level: int) -> None:
        """A digital output changed: the motorised stopcock, if it is on that pin."""
        sc = self.config.stopcock
        if sc.motor_pin is not None and pin == sc.motor_pin:
            self.set_stopcock("valve" if level == sc.loading_level else "pump")

    def on_ao(self, channel: str, volts: float) -> None:
        v = self.config.valve
        if v.output == "daq" and channel == v.channel:
            self._set_valve(volts / 10.0)

    def analog_inputs(self, t: float) -> dict[int, int]:
        """10-bit readings of the Arduino's analog pins: the valve's actual-pressure output on
        ``valve.feedback_pin`` (nothing else is wired: 0)."""
        v = self.config.valve
        if v.feedback_pin is None:
            return {}
        self._advance_line(t)
        p = float(self._line_pressure(np.array([t]))[0])
        frac = p / v.full_scale_kpa * v.feedback_full_scale
        return {v.feedback_pin: int(round(min(max(frac, 0.0), 1.0) * 1023))}

    def key_inputs(self, t: float) -> dict[int, bool]:
        """The level on each key pin: a closed contact pulls it to 5 V, or to GND when the
        keys are wired against the board's pull-ups (``keys.pullup``)."""
        self._advance_line(t)
        pins = self.config.keys.pins
        up = self.config.keys.pullup
        return {pins[name]: on != up for name, on in self._contacts.items() if name in pins}

    def _check_disconnect(self, t: float) -> None:
        if self.faults.disconnect_at is not None and t >= self.faults.disconnect_at:
            self.arduino.disconnect()

    # --- operator actions -------------------------------------------------------------------

    def set_stopcock(self, where: str) -> None:
        """Turn the stopcock: "pump" connects syringe and actuator, "reservoir" the syringe to
        the water reservoir, "valve" the actuator to the pneumatic loading line."""
        if where not in ("pump", "reservoir", "valve"):
            raise ValueError(f"stopcock position {where!r}: expected pump, reservoir or valve")
        now = self.clock.now()
        with self._lock:
            if self.stopcock == "valve":
                self._advance_main(now)
                self.actuator.rest_from(now)
            self._vol_base = self._actuator_volume(np.array([now]))[0]
            self._pump_zero = float(self.syringe_position(np.array([now]))[0])
            if where == "valve" and self.stopcock != "valve":
                self._main_t = now
                self.actuator.relax_to(now)
            self.stopcock = where

    def set_load(self, f_y_n: float) -> None:
        """Put a force F_y (N) on the actuator's apex (the lever of S3.3: eq. 8)."""
        with self._lock:
            self.actuator.load_n = float(f_y_n)

    @staticmethod
    def apex_of(actuator: ActuatorModel) -> dict:
        """A simulated actuator's apex height along its unloaded branches, as a model of it
        (the shell model for a real one) gives it: what the S5.3 first-order model needs."""
        c = actuator.curve
        out = {"source": "the simulated actuator's own curve"}
        for name, k in (("inflation", 0), ("deflation", c.n_branches - 1)):
            v, _, y = c.branch_arrays(k)
            out[name] = {"volume_ul": [float(x) for x in v], "y_mm": [float(x) for x in y]}
        return out

    # --- physics ----------------------------------------------------------------------------

    def _segments(self, t: np.ndarray):
        """(state, slice of t) for each stretch of the motion history that ascending times
        ``t`` fall in: usually one, a move's start or end makes two."""
        starts = [m[0] for m in self._motion]
        lo = bisect.bisect_right(starts, float(t[0])) - 1
        hi = bisect.bisect_right(starts, float(t[-1])) - 1
        if lo == hi:
            return [(self._motion[lo][1], slice(None))]
        cuts = np.searchsorted(t, starts[lo + 1:hi + 1], side="left")
        bounds = [0, *cuts.tolist(), t.size]
        return [(self._motion[k][1], slice(bounds[i], bounds[i + 1]))
                for i, k in enumerate(range(lo, hi + 1))]

    def syringe_position(self, t: np.ndarray) -> np.ndarray:
        """Plunger position (steps) at ascending times ``t``, from the motion history."""
        out = np.empty(t.shape)
        for s, sl in self._segments(t):
            if not s.moving or s.speed <= 0:
                out[sl] = s.position
                continue
            n = np.floor((t[sl] - s.t0) * s.speed + 1e-9).clip(0, abs(s.target - s.position))
            out[sl] = s.position + np.sign(s.target - s.position) * n
        return out

    def _flow(self, t: np.ndarray) -> np.ndarray:
        """Mean flow into the actuator (µL/s): the stepper's rate while it runs. The material
        feels the plunger's mean speed, not the 2 µL jumps of single steps."""
        out = np.zeros(t.shape)
        if self.stopcock != "pump":
            return out
        for s, sl in self._segments(t):
            if s.moving and s.speed > 0:
                ts = t[sl]
                rate = np.sign(s.target - s.position) * s.speed * self._ul_per_step
                out[sl] = np.where((ts >= s.t0) & (ts < s.end_time()), rate, 0.0)
        return out

    def _actuator_volume(self, t: np.ndarray) -> np.ndarray:
        if self.stopcock != "pump":
            return np.full(t.shape, self._vol_base)
        disp = (self.syringe_position(t) - self._pump_zero) * self._ul_per_step
        return self._vol_base + disp - self._lost_ul

    def true_pressure(self, t: np.ndarray) -> np.ndarray:
        """Pressure at the transducer (kPa) at ascending times ``t`` (advances the physics)."""
        with self._lock:
            if self.stopcock == "valve":
                p = self._line_pressure(t)
                self._advance_main(float(t[-1]))
                self._last_t = float(t[-1])
                # a burst actuator vents the line through the hole faster than the valve fills it
                return p * 0.05 if self.actuator.burst else p
            if self.stopcock == "reservoir":
                self._last_t = float(t[-1])
                return np.zeros(t.size)
            self.actuator.relax_to(float(t[-1]))
            dt = np.diff(np.concatenate([[self._last_t], t]))
            v = self._actuator_volume(t)
            if self.faults.leak_ul_s_per_kpa > 0 and t[-1] >= self.faults.leak_at:
                # volume lost through the leak up to each sample, at the recent pressure
                rate = np.where(t >= self.faults.leak_at, self.faults.leak_ul_s_per_kpa, 0.0)
                lost = np.cumsum(rate * max(self._last_p, 0.0) * dt)
                v = v - lost
                self._lost_ul += float(lost[-1])
            dvdt = self._flow(t)
            # trapped air takes part of the displaced volume: fixed point on p
            p = np.full(t.size, self._last_p)
            snapshot = (self.actuator.branch, self.actuator.cycles, self.actuator.burst)
            for _ in range(4 if self.air_ul > 0 else 1):
                self.actuator.branch, self.actuator.cycles, self.actuator.burst = snapshot
                va = v - air_compliance_volume(p, self.air_ul)
                p, _ = self.actuator.respond_volume(va, dvdt)
            p = self.actuator.relaxed(t, p)
            self._last_t, self._last_v, self._last_p = float(t[-1]), float(v[-1]), float(p[-1])
            return p

    MAIN_DT_S = 0.01  # the pump actuator follows the line on this grid (every snap is caught)

    def _advance_main(self, t: float) -> None:
        """The actuator on the valve's line (stopcock "valve") follows the line pressure up to
        ``t``: its snaps count as cycles, and as loading for the viscoelastic shift."""
        if t <= self._main_t:
            return
        t0 = self._main_t
        while t0 < t:
            t1 = min(t, t0 + 2e5 * self.MAIN_DT_S)
            grid = np.arange(t0 + self.MAIN_DT_S, t1 + 1e-12, self.MAIN_DT_S)
            if grid.size == 0 or grid[-1] < t1:
                grid = np.append(grid, t1)
            before = self.actuator.cycles
            self.actuator.respond_pressure(self._line_pressure(grid))
            self.actuator.loaded(self.actuator.cycles - before)
            t0 = t1
        self._main_t = t

    def _advance_line(self, t: float) -> None:
        """The actuators on the line (the piano) and their key contacts, up to ``t``."""
        if t <= self._line_t:
            return
        if not self.line_actuators:
            self._line_t = t
            return
        grid = np.arange(self._line_t + 1e-3, t + 1e-12, 1e-3)
        if grid.size == 0 or grid[-1] < t:
            grid = np.append(grid, t)
        p = self._line_pressure(grid)
        self._line_t = float(grid[-1])
        for name, act in self.line_actuators.items():
            ext = act.respond_pressure(p)
            self._contacts[name] = bool(ext[-1])

    def transducer_volts(self, t: np.ndarray) -> np.ndarray:
        """What the NI 9215 sees: gain, offset, drift, mains pickup, noise, 16-bit counts."""
        tc = self.config.transducer
        n = self.noise
        p = self.true_pressure(t)
        p = p + n.offset_kpa + n.drift_kpa_per_h * t / 3600.0
        p = p + n.mains_kpa * np.sin(2 * np.pi * n.mains_hz * t + n.mains_phase)
        if n.white_kpa:
            p = p + self._rng.normal(0.0, n.white_kpa, t.size)
        volts = p / tc.gain_kpa_per_v + tc.offset_v
        sat = self.faults.saturate_at
        if sat is not None:
            volts = np.where(t >= sat, tc.range_v * 1.04, volts)
        if n.quantise:
            lsb = 2 * tc.range_v / 65536
            volts = np.round(volts / lsb) * lsb
        return volts

    def noise_free_pressure(self, t: np.ndarray) -> np.ndarray:
        """The truth a perfect sensor would read (for benchmarks): no state is advanced."""
        with self._lock:
            saved = (self.actuator.branch, self.actuator.cycles, self._last_t, self._last_v,
                     self._last_p, self._lost_ul, self.actuator.relax_q, self.actuator.relax_t)
            p = self.true_pressure(t)
            (self.actuator.branch, self.actuator.cycles, self._last_t, self._last_v,
             self._last_p, self._lost_ul, self.actuator.relax_q, self.actuator.relax_t) = saved
            return p

    def close(self) -> None:
        self.arduino.close()
