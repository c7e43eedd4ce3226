"""A simulated Arduino Uno running snapbench's sketch on ConfigurableFirmata 3.4.0, on a pty.

The host opens the pty's slave end with pyserial, so the unmodified pyfirmata2 (or firmata.js,
or any Firmata client) talks to it exactly as to a board on /dev/ttyACM0. The board:

* notices each client opening the port, and like an Arduino that the opening resets (DTR),
  starts afresh, boots for ``BOOT_S`` and then greets: protocol version, firmware report, the
  boot note; a client closing the port is noticed too, so ``sim serve`` greets every client;
* parses the host's bytes with its own parser (:mod:`.firmware`, written from
  FirmataParser.cpp and AccelStepperFirmata.cpp, not from the drivers' codec);
* answers what the sketch answers, byte for byte (tests/test_hil.py compares them with the
  real firmware on an emulated Uno): versions, firmware, capability, analog mapping, pin
  state, sampling interval and system-variable queries; keeps Firmata's pin modes and
  states, honours REPORT_DIGITAL / REPORT_ANALOG (each sends the port or pin at once, then on
  change or every sampling interval) and the sampling interval;
* runs AccelStepper devices at constant speed in the rig's clock (virtual or real) and sends
  ``MOVE_COMPLETE`` with the sign-and-magnitude position when the move's duration has passed;
  a new config re-creates a device (position 0, 1 step/s until a speed is set);
* has the sketch's host-loss watchdog, in wall time as the chip's millis() is (in virtual
  time it never trips: time passes only while the host advances it, so the host cannot go
  quiet while the rig goes on);
* forwards PWM and digital writes to the rig (the valve, a motorised stopcock) and reports key
  contacts and analog inputs from the rig.

Where it deliberately differs from the firmware (a stepper message too short, which the
firmware decodes from stale bytes, is refused with a note), docs/instruments.md says so.

All motion is evaluated lazily from the clock, so virtual time costs nothing while idle.
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
import termios
import threading
import time
import tty
from dataclasses import dataclass, field
from typing import Callable

from . import firmware as fw

FIRMWARE_NAME = "snapbench"  # the name snapbench's sketch reports


@dataclass
class StepperState:
    """One AccelStepper device: constant-speed moves (acceleration is accepted but ignored,
    as the pump runs at constant flow). A new device runs at 1 step/s, the firmware's
    default maximum speed."""

    step_pin: int = 0
    dir_pin: int = 0
    half_step: bool = True
    speed: float = 1.0  # steps/s
    acceleration: float = 0.0
    position: int = 0  # at t0
    target: int = 0
    t0: float = 0.0
    moving: bool = False
    enabled: bool = True
    invert_dir: bool = False  # the config's pin-invert byte inverted the direction pin

    def position_at(self, t: float) -> int:
        if not self.moving or self.speed <= 0:
            return self.position
        n = int((t - self.t0) * self.speed + 1e-9)
        span = self.target - self.position
        n = min(n, abs(span))
        return self.position + (n if span >= 0 else -n)

    def end_time(self) -> float:
        if self.speed <= 0:
            return float("inf")
        return self.t0 + abs(self.target - self.position) / self.speed


def _reset_modes() -> dict[int, int]:
    """The sketch's systemResetCallback: analog pins ANALOG, the other digital pins OUTPUT
    (pins 0 and 1, the UART, keep mode 0)."""
    return {pin: fw.ANALOG_MODE if pin in fw.UNO.analog else fw.OUTPUT
            for pin in fw.UNO.digital}


@dataclass
class BoardState:
    pin_modes: dict[int, int] = field(default_factory=_reset_modes)
    pin_states: dict[int, int] = field(default_factory=dict)  # Firmata's pinState
    digital_out: dict[int, int] = field(default_factory=dict)
    pwm: dict[int, float] = field(default_factory=dict)
    reported_ports: set[int] = field(default_factory=set)
    reported_analog: set[int] = field(default_factory=set)  # analog channels
    sampling_ms: int = 19
    steppers: dict[int, StepperState] = field(default_factory=dict)
    watchdog_ms: int = 0  # armed timeout (0: off)
    heard_at: float = 0.0  # wall time of the host's last byte


class SimArduino:
    """The board. ``rig`` supplies the clock and physics hooks (see mocks.rig.SimRig).

    Hooks the rig may provide: ``on_pwm(pin, duty)``, ``on_stepper_move(device, stepper)``,
    ``on_digital(pin, level)``, ``key_inputs(t) -> dict[pin, bool]`` (the level on each input
    pin something drives), ``analog_inputs(t) -> dict[channel, int]``, ``clock``.
    """

    BOOT_S = 0.05  # from the port opening (the reset) to the greeting, in real time

    def __init__(self, rig, *, baud: int = 57600) -> None:
        self.rig = rig
        self.clock = rig.clock
        self.baud = baud
        self.state = BoardState()
        self.parser = fw.Parser()
        self.master, slave = os.openpty()
        tty.setraw(slave)
        self.port = os.ttyname(slave)
        # the board holds no slave end itself: reading the master then fails with EIO exactly
        # while no client has the port open. Every client's pyserial sets the line speed when
        # it opens the port, so the board keeps an impossible speed (B50) set in between: a
        # speed that changed means a new client, however quickly it followed the last one
        os.close(slave)
        # non-blocking: a client can open the port between a select that saw EIO and the read,
        # and a blocking read would then wait for its first byte with the board's lock held
        os.set_blocking(self.master, False)
        self._arm()
        self._lock = threading.RLock()
        self._client = False
        self._greet_at: float | None = None
        self._closed = False
        self._pending: list[tuple[float, Callable[[], None]]] = []
        self._last_ports: dict[int, int] = {}
        self._last_analog = float("-inf")
        self._thread = threading.Thread(target=self._serve, name="sim-arduino", daemon=True)
        self.log: list[fw.Frame] = []  # every host frame, for tests
        self.ignored: list[str] = []  # the notes of frames the firmware refused
        self.clients = 0
        if getattr(self.clock, "virtual", False):
            # take in the host's bytes before virtual time moves on, then act on due events
            self.clock.add_pre_listener(lambda t: self._drain())
            self.clock.add_listener(self._on_time)
        self._thread.start()

    # --- transport -----------------------------------------------------------------------

    def write(self, data: bytes) -> None:
        with self._lock:
            if self._closed or not self._client:
                return
            try:
                os.write(self.master, data)
            except OSError:
                pass  # a client that does not read: the bytes are lost, as on a serial line

    def disconnect(self) -> None:
        """Simulate the USB cable being pulled: the host's port errors from now on.

        A USB-powered Uno loses power with it: the stepper stops where it is and every PWM
        output falls to 0 V, which vents the valve.
        """
        with self._lock:
            if self._closed:
                return
            self._closed = True
            self._power_off()
            # the host's port must read as hung up before simulated time goes on: the kernel
            # tells the slave end a little later in real time, and virtual time can run many
            # samples in that while. A second slave fd, opened now, sees the same hangup.
            try:
                witness = os.open(self.port, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
            except OSError:
                witness = None
            try:
                os.close(self.master)
            except OSError:
                pass
            if witness is not None:
                poller = select.poll()
                poller.register(witness, select.POLLHUP)
                with contextlib.suppress(OSError):
                    poller.poll(1000)
                os.close(witness)

    close = disconnect

    def _power_off(self) -> None:
        now = self.clock.now()
        for dev, s in self.state.steppers.items():
            if s.moving:
                s.position = s.target = s.position_at(now)
                s.moving = False
                if hasattr(self.rig, "on_stepper_move"):
                    self.rig.on_stepper_move(dev, s)
        for pin in list(self.state.pwm):
            self.state.pwm[pin] = 0.0
            if hasattr(self.rig, "on_pwm"):
                self.rig.on_pwm(pin, 0.0)

    def _arm(self) -> None:
        try:
            a = termios.tcgetattr(self.master)
            a[4] = a[5] = termios.B50
            termios.tcsetattr(self.master, termios.TCSANOW, a)
        except (termios.error, OSError):
            pass

    def _opened_anew(self) -> bool:
        try:
            return termios.tcgetattr(self.master)[4] != termios.B50
        except (termios.error, OSError):
            return False

    def _reset(self) -> None:
        """What opening the port does to an Uno: DTR resets it, it boots, then greets."""
        self._power_off()
        self.state = BoardState()
        self.parser = fw.Parser()
        self._pending = []
        self._last_ports = {}
        self._greet_at = time.monotonic() + self.BOOT_S
        self.clients += 1
        self._arm()

    def _drain(self, wait_s: float = 0.0) -> bool:
        """Read and handle every byte the host has sent so far; False once closed."""
        with self._lock:
            if self._closed:
                return False
            while True:
                try:
                    ready, _, _ = select.select([self.master], [], [], wait_s)
                except (OSError, ValueError):
                    return False
                if not ready:
                    if not self._client or self._opened_anew():  # somebody opened the port
                        self._client = True
                        self._reset()
                    break
                try:
                    data = os.read(self.master, 4096)
                except BlockingIOError:
                    data = b""  # a client is there and has sent nothing yet
                except OSError as e:
                    if e.errno != errno.EIO:
                        return False
                    self._client = False  # nobody has the port open (any more)
                    self._greet_at = None
                    break
                if not self._client or self._opened_anew():
                    self._client = True
                    self._reset()
                if not data:
                    break
                self.state.heard_at = time.monotonic()
                self._handle(data)
                wait_s = 0.0
            if self._greet_at is not None and time.monotonic() >= self._greet_at:
                self._greet_at = None
                self.write(fw.version_report() + fw.firmware_report(FIRMWARE_NAME)
                           + fw.string_data(fw.BOOT_NOTE))
            self._watch()
            return True

    def _serve(self) -> None:
        while not self._closed:
            try:  # wait outside the lock: the clock's pre-listener drains too
                select.select([self.master], [], [], 0.002)
            except (OSError, ValueError):
                return
            if not self._drain():
                return
            if not self._client:
                time.sleep(0.005)  # EIO returns at once: do not spin while nobody listens
            elif not getattr(self.clock, "virtual", False):
                self._on_time(self.clock.now())

    # --- time ----------------------------------------------------------------------------

    def _on_time(self, t: float) -> None:
        with self._lock:
            due = [item for item in self._pending if item[0] <= t]
            self._pending = [item for item in self._pending if item[0] > t]
        for _, fn in sorted(due, key=lambda item: item[0]):
            fn()
        self._report_inputs(t)

    def _schedule(self, t: float, fn: Callable[[], None]) -> None:
        with self._lock:
            self._pending.append((t, fn))
        if self.clock.now() >= t:
            self._on_time(self.clock.now())

    def _report_inputs(self, t: float) -> None:
        st = self.state
        if st.reported_analog and t - self._last_analog >= st.sampling_ms / 1000.0:
            # analog pins are reported every sampling interval, as StandardFirmata does
            self._last_analog = t
            values = self.rig.analog_inputs(t) if hasattr(self.rig, "analog_inputs") else {}
            for pin in sorted(st.reported_analog):
                self.write(fw.analog_report(pin, int(values.get(pin, 0)) & 0x3FF))
        if not st.reported_ports:
            return
        levels = self.rig.key_inputs(t) if hasattr(self.rig, "key_inputs") else {}
        for port in sorted(st.reported_ports):
            mask = 0
            for bit in range(8):
                pin = port * 8 + bit
                mode = st.pin_modes.get(pin)
                # a pin nothing drives reads high with its pull-up on, low without
                if mode in (fw.INPUT, fw.PULLUP) and levels.get(pin, mode == fw.PULLUP):
                    mask |= 1 << bit
            if self._last_ports.get(port) != mask:
                self._last_ports[port] = mask
                self.write(fw.digital_report(port, mask))

    # --- protocol ------------------------------------------------------------------------

    def _handle(self, data: bytes) -> None:
        for frame in self.parser.feed(data):
            self.log.append(frame)
            self._dispatch(frame)

    def _set_mode(self, pin: int, mode: int) -> None:
        """Firmata.setPinMode and the features' handlePinMode, as the sketch has them."""
        st = self.state
        if pin >= fw.UNO.total_pins or st.pin_modes.get(pin) == fw.IGNORE:
            return
        was = st.pin_modes.get(pin)
        st.pin_states[pin] = 0
        st.pin_modes[pin] = mode
        if pin in fw.UNO.analog:
            channel = fw.UNO.analog[pin]
            if mode == fw.ANALOG_MODE:
                self._report_analog(channel, True)
            else:
                st.reported_analog.discard(channel)
        if mode == fw.PULLUP and pin in fw.UNO.digital:
            st.pin_states[pin] = 1
        if (mode == fw.PWM and pin in fw.UNO.pwm) or (was == fw.PWM and mode != fw.PWM):
            self._pwm(pin, 0)  # setupPwmPin writes 0; any other mode drives the pin low

    def _pwm(self, pin: int, value: int) -> None:
        duty = min(value, 255) / 255.0  # analogWrite's 8 bits
        self.state.pwm[pin] = duty
        if hasattr(self.rig, "on_pwm"):
            self.rig.on_pwm(pin, duty)

    def _report_analog(self, channel: int, on: bool) -> None:
        st = self.state
        if channel >= len(fw.UNO.analog):
            return
        if not on:
            st.reported_analog.discard(channel)
            return
        st.reported_analog.add(channel)
        values = self.rig.analog_inputs(self.clock.now()) if hasattr(self.rig, "analog_inputs") else {}
        self.write(fw.analog_report(channel, int(values.get(channel, 0)) & 0x3FF))

    def _dispatch(self, f: fw.Frame) -> None:
        st = self.state
        k = f.kind
        if k == fw.REPORT_VERSION:
            self.write(fw.version_report())
        elif k == fw.SYSTEM_RESET:
            self._power_off()
            self.state = BoardState(heard_at=st.heard_at)
        elif k == fw.OVERFLOW:
            self.write(fw.string_data(fw.OVERFLOW_NOTE))
        elif k == fw.SET_PIN_MODE:
            self._set_mode(*f.data)
        elif k == fw.SET_DIGITAL_PIN_VALUE:
            pin, level = f.data
            if pin in fw.UNO.digital and st.pin_modes.get(pin) == fw.OUTPUT:
                self._digital(pin, 1 if level else 0)
        elif k == fw.DIGITAL:
            mask = f.data[0]
            for bit in range(8):
                pin, level = f.channel * 8 + bit, (mask >> bit) & 1
                mode = st.pin_modes.get(pin)
                if pin not in fw.UNO.digital or mode not in (fw.OUTPUT, fw.INPUT):
                    continue
                if mode == fw.OUTPUT:
                    self._digital(pin, level)
                else:
                    st.pin_states[pin] = level  # an input written 1: the legacy pull-up
        elif k == fw.ANALOG:
            self._analog_write(f.channel, f.data[0])
        elif k == fw.REPORT_DIGITAL:
            if f.data[0]:
                st.reported_ports.add(f.channel)
                self._last_ports.pop(f.channel, None)
                self._report_inputs(self.clock.now())
            else:
                st.reported_ports.discard(f.channel)
        elif k == fw.REPORT_ANALOG:
            self._report_analog(f.channel, f.data[0] == 1)
        elif k == fw.START_SYSEX:
            self._sysex(f.channel, f.data, f.stale)

    def _digital(self, pin: int, level: int) -> None:
        st = self.state
        changed = st.digital_out.get(pin) != level
        st.digital_out[pin] = level
        st.pin_states[pin] = level
        if changed and hasattr(self.rig, "on_digital"):
            self.rig.on_digital(pin, level)

    def _analog_write(self, pin: int, value: int) -> None:
        """EXTENDED_ANALOG (an ANALOG message is repacked as one): PWM pins take it."""
        if self.state.pin_modes.get(pin) == fw.PWM and pin in fw.UNO.pwm:
            self._pwm(pin, value)

    def _sysex(self, cmd: int, body: tuple[int, ...], stale: int = 0) -> None:
        st = self.state
        if cmd == fw.REPORT_FIRMWARE:
            self.write(fw.firmware_report(FIRMWARE_NAME))
        elif cmd == fw.CAPABILITY_QUERY:
            self.write(fw.capability_response(fw.UNO, st.pin_modes))
        elif cmd == fw.ANALOG_MAPPING_QUERY:
            self.write(fw.analog_mapping_response(fw.UNO))
        elif cmd == fw.PIN_STATE_QUERY:
            if body and body[0] < fw.UNO.total_pins:
                pin = body[0]
                self.write(fw.pin_state_response(pin, st.pin_modes.get(pin, 0),
                                                 st.pin_states.get(pin, 0)))
        elif cmd == fw.SAMPLING_INTERVAL:
            if len(body) > 1:
                st.sampling_ms = max(1, body[0] | body[1] << 7)
        elif cmd == fw.SAMPLING_INTERVAL_QUERY:
            self.write(fw.sampling_interval_report(st.sampling_ms))
        elif cmd == fw.EXTENDED_ANALOG:
            if len(body) > 1:
                value = body[1] | (body[2] << 7 if len(body) > 2 else 0) | (
                    body[3] << 14 if len(body) > 3 else 0)
                self._analog_write(body[0], value)
        elif cmd == fw.SYSTEM_VARIABLE:
            self._system_variable(body)
        elif cmd == fw.WATCHDOG:
            if len(body) >= 2:
                st.watchdog_ms = body[0] | body[1] << 7
                st.heard_at = time.monotonic()
        elif cmd == fw.ACCELSTEPPER:
            note = self._stepper(body, stale)
            if note:
                self.ignored.append(note)
                self.write(fw.string_data(note))
        # any other sysex: the firmware's "Unhandled sysex" note is longer than sendStringf's
        # 32-character limit on an AVR, so it sends nothing

    def _system_variable(self, b: tuple[int, ...]) -> None:
        """FirmataExt's basic system variables: 0 (available: 1), 1 and 2 (buffer sizes)."""
        if len(b) < 11:
            return
        write, data_type = b[0], b[1]
        var = b[3] | b[4] << 7
        pin = b[5]
        known = {0: 1, 1: fw.MAX_DATA_BYTES, 2: fw.MAX_DATA_BYTES}
        if var in known:
            data_type, status, value = 1, 0, known[var]  # Int, NoError
        else:
            status, value = 4, b[6] | b[7] << 7 | b[8] << 14 | b[9] << 21 | b[10] << 28  # Unknown
        value &= 0xFFFFFFFF
        packed = [value >> (7 * i) & 0x7F for i in range(5)]
        self.write(bytes([fw.START_SYSEX, fw.SYSTEM_VARIABLE, write, data_type, status,
                          var & 0x7F, var >> 7 & 0x7F, pin, *packed, fw.END_SYSEX]))

    def _watch(self) -> None:
        """The sketch's HostWatchdog: armed and the host silent for longer than its timeout,
        every stepper stops (each reports its position), every PWM output goes to 0, a note
        says so, and it disarms."""
        st = self.state
        if getattr(self.clock, "virtual", False):
            return  # in virtual time the host is the clock: nothing passes while it is gone
        if not st.watchdog_ms or (time.monotonic() - st.heard_at) * 1000 <= st.watchdog_ms:
            return
        st.watchdog_ms = 0
        for dev in range(fw.MAX_ACCELSTEPPERS):
            self._stepper((fw.STEP_STOP, dev))
        for pin, mode in st.pin_modes.items():
            if mode == fw.PWM:
                self._pwm(pin, 0)
                st.pin_states[pin] = 0
        self.write(fw.string_data(fw.WATCHDOG_NOTE))

    def _stepper(self, b: tuple[int, ...], stale: int = 0) -> str | None:
        """AccelStepperFirmata::handleSysex; returns the note of a refused message."""
        if len(b) < 2:
            return "ACCELSTEPPER_DATA: message too short"
        sub, dev = b[0], b[1]
        argc = len(b)
        st = self.state
        steppers = st.steppers
        now = self.clock.now()
        if sub == fw.STEP_CONFIG:
            if dev >= fw.MAX_ACCELSTEPPERS or argc < 5:
                return "ACCELSTEPPER_CONFIG: invalid message"
            iface = b[2]
            wires, step_type = (iface & 0x70) >> 4, (iface & 0x0E) >> 1
            if not (wires in (1, 2) or (wires in (3, 4) and step_type in (0, 1))):
                return "ACCELSTEPPER_CONFIG: unsupported interface"
            need = 5 + (wires >= 3) + (wires >= 4) + (iface & 0x01)
            if argc not in (need, need + 1):
                return "ACCELSTEPPER_CONFIG: invalid length"
            pins = [b[3], b[4], *b[5:need]]
            if any(st.pin_modes.get(p) == fw.IGNORE for p in pins):
                return None
            # the pin-invert byte is read one past a message without it: the byte the
            # previous message left in the buffer (the host pads its config with a 0)
            invert = b[need] if argc > need else stale
            for p in pins[:2 + (wires >= 3) + (wires >= 4)]:
                st.pin_modes[p] = fw.STEPPER
                st.pin_states[p] = 0
            old = steppers.get(dev)
            if old is not None and old.moving:
                old.position = old.target = old.position_at(now)
                old.moving = False
            # a config always makes a new device: position 0, the default speed
            steppers[dev] = StepperState(step_pin=b[3], dir_pin=b[4], half_step=step_type == 1,
                                         invert_dir=bool(invert >> 1 & 1) and wires == 1)
            return None
        if sub in (fw.STEP_ZERO, fw.STEP_STOP, fw.STEP_REPORT):
            expected = 2
        elif sub in (fw.STEP_STEP, fw.STEP_TO):
            expected = 7
        elif sub == fw.STEP_ENABLE:
            expected = 3
        elif sub in (fw.STEP_ACCEL, fw.STEP_SPEED):
            expected = 6
        else:
            return None  # a subcommand this firmware does not have: ignored silently
        if dev >= fw.MAX_ACCELSTEPPERS or argc < expected:
            return ("ACCELSTEPPER_ENABLE: invalid message" if sub == fw.STEP_ENABLE
                    else "ACCELSTEPPER_DATA: invalid message")
        s = steppers.get(dev)
        if s is None:
            return None  # the firmware ignores unconfigured devices
        if sub == fw.STEP_ZERO:
            s.position = s.target = 0
            s.moving = False
        elif sub in (fw.STEP_STEP, fw.STEP_TO):
            n = fw.decode_steps(b[2:7])
            s.position = s.position_at(now)
            s.target = s.position + n if sub == fw.STEP_STEP else n
            s.t0 = now
            s.moving = True
            if hasattr(self.rig, "on_stepper_move"):
                self.rig.on_stepper_move(dev, s)
            token = (s.t0, s.target)
            self._schedule(s.end_time(), lambda: self._complete(dev, token))
        elif sub == fw.STEP_STOP:
            s.position = s.target = s.position_at(now)
            s.moving = False
            if hasattr(self.rig, "on_stepper_move"):
                self.rig.on_stepper_move(dev, s)
            self.write(fw.position_report(fw.STEP_DONE, dev, s.position))
        elif sub == fw.STEP_REPORT:
            self.write(fw.position_report(fw.STEP_REPORT, dev, s.position_at(now)))
        elif sub == fw.STEP_SPEED:
            s.position = s.position_at(now)
            s.t0 = now
            s.speed = abs(fw.decode_speed(b[2:6]))
            if s.moving:  # the move goes on at the new speed: its end moves
                token = (s.t0, s.target)
                self._schedule(s.end_time(), lambda: self._complete(dev, token))
        elif sub == fw.STEP_ACCEL:
            s.acceleration = fw.decode_speed(b[2:6])
        elif sub == fw.STEP_ENABLE:
            s.enabled = bool(b[2])
        return None

    def _complete(self, dev: int, token: tuple[float, int]) -> None:
        s = self.state.steppers.get(dev)
        if s is None or not s.moving or (s.t0, s.target) != token:
            return  # superseded by a newer move or a stop
        s.position = s.target
        s.moving = False
        if hasattr(self.rig, "on_stepper_move"):
            self.rig.on_stepper_move(dev, s)
        self.write(fw.position_report(fw.STEP_DONE, dev, s.position))
