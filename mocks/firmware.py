"""The board's half of Firmata, written from the firmware, not from the drivers' codec.

The simulated Arduino must not share the code it checks: :mod:`snapbench.instruments.
firmata_codec` encodes what the host sends, and this module decodes it the way the firmware
does, so an encoding bug on the host shows up as a wrong move on the board instead of cancelling
out. Sources, as the firmware has them:

* **FirmataParser.cpp** (``parse``): inside a sysex every byte up to ``F7`` is data, a command
  byte included; the buffer holds ``MAX_DATA_BYTES`` (64) and drops the rest; a data byte with
  no command waiting is ignored; a command byte that is not known leaves a pending multi-byte
  command waiting; two-byte values arrive LSB first.
* **AccelStepperFirmata.cpp** (``handleSysex``): step counts are sign and magnitude
  (``decode32BitSignedInteger``: 28 bits of magnitude, the sign in bit 3 of the fifth byte);
  speeds are the feature's custom float, computed in single precision (``decodeCustomFloat``);
  the config handler reads the pin-invert byte one past a message that has none
  (``Frame.stale``, the byte the previous message left there). Where the firmware decodes a
  message that is too short from stale bytes, the simulated board refuses it with a
  STRING_DATA note instead (docs/instruments.md, where the simulated board differs).
* **ConfigurableFirmata 3.4.0** as an Uno runs it (:data:`UNO`): protocol 2.8, the pins'
  capabilities in the order the sketch adds its features, the analog mapping.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

MAX_DATA_BYTES = 64  # FirmataConstants.h: the parser's buffer for one message
MAX_ACCELSTEPPERS = 10  # AccelStepperFirmata.h
PROTOCOL_VERSION = (2, 8)  # ConfigurableFirmata.h, FIRMATA_PROTOCOL_*_VERSION
FIRMWARE_VERSION = (3, 4)  # FIRMATA_FIRMWARE_*_VERSION
BOOT_NOTE = "Booting device. Stand by..."
OVERFLOW_NOTE = "Discarding input message, out of buffer"

# command bytes (Firmata protocol 2.x)
DIGITAL = 0x90
ANALOG = 0xE0
REPORT_ANALOG = 0xC0
REPORT_DIGITAL = 0xD0
SET_PIN_MODE = 0xF4
SET_DIGITAL_PIN_VALUE = 0xF5
REPORT_VERSION = 0xF9
SYSTEM_RESET = 0xFF
START_SYSEX = 0xF0
END_SYSEX = 0xF7
# sysex commands
STRING_DATA = 0x71
REPORT_FIRMWARE = 0x79
SAMPLING_INTERVAL = 0x7A
SAMPLING_INTERVAL_QUERY = 0x7C
ANALOG_MAPPING_QUERY, ANALOG_MAPPING_RESPONSE = 0x69, 0x6A
CAPABILITY_QUERY, CAPABILITY_RESPONSE = 0x6B, 0x6C
PIN_STATE_QUERY, PIN_STATE_RESPONSE = 0x6D, 0x6E
EXTENDED_ANALOG = 0x6F
SYSTEM_VARIABLE = 0x66
WATCHDOG = 0x01  # snapbench's sketch: its HostWatchdog feature
WATCHDOG_NOTE = "watchdog: host silent: steppers stopped, PWM 0"
ACCELSTEPPER = 0x62
# AccelStepperFirmata subcommands
STEP_CONFIG, STEP_ZERO, STEP_STEP, STEP_TO, STEP_ENABLE, STEP_STOP, STEP_REPORT = range(7)
STEP_ACCEL, STEP_SPEED, STEP_DONE = 0x08, 0x09, 0x0A
# pin modes (ConfigurableFirmata.h)
INPUT, OUTPUT, ANALOG_MODE, PWM, STEPPER, PULLUP, IGNORE = 0x00, 0x01, 0x02, 0x03, 0x08, 0x0B, 0x7F
OVERFLOW = -1  # Frame.kind of a sysex the parser gave up on (the board says so)


@dataclass(frozen=True)
class Board:
    """A board's pins as Boards.h describes them (TOTAL_PINS, IS_PIN_DIGITAL, ...)."""

    total_pins: int
    digital: frozenset
    analog: dict  # pin -> analog channel
    pwm: frozenset

    def capabilities(self, pin: int) -> list[int]:
        """(mode, resolution) pairs of one pin, in the order snapbench's sketch adds its
        features: DigitalInput, DigitalOutput, AnalogInput, AnalogOutput, Reporting,
        AccelStepper, HostWatchdog (FirmataExt asks each in turn)."""
        out = []
        if pin in self.digital:
            out += [INPUT, 1, PULLUP, 1, OUTPUT, 1]
        if pin in self.analog:
            out += [ANALOG_MODE, 10]
        if pin in self.pwm:
            out += [PWM, 8]
        if pin in self.digital:
            out += [STEPPER, 21]
        return out


UNO = Board(total_pins=20, digital=frozenset(range(2, 20)),
            analog={14 + k: k for k in range(6)}, pwm=frozenset({3, 5, 6, 9, 10, 11}))


@dataclass(frozen=True)
class Frame:
    """One complete message from the host.

    ``kind``: the command (channel stripped); ``channel``: the pin or port of a channel
    command, the sysex command of START_SYSEX; ``data``: the decoded value(s) of a channel
    command, the raw bytes of a sysex body; ``stale``: the byte of the parser's buffer just
    past a sysex body, which a handler that reads one byte too many gets.
    """

    kind: int
    channel: int
    data: tuple[int, ...]
    stale: int = field(default=0, compare=False)


class Parser:
    """FirmataParser::parse, one byte at a time; ``feed`` returns the frames completed.

    A sysex longer than the buffer ends the sysex at its 65th byte with an :data:`OVERFLOW`
    frame (the firmware says "Discarding input message" and parses on from there);
    ``overflows`` counts them. SYSTEM_RESET acts wherever it comes, inside a sysex too, and
    clears the buffer."""

    def __init__(self) -> None:
        self.buffer = [0] * MAX_DATA_BYTES
        self.wait = 0
        self.execute = 0
        self.channel = 0
        self.in_sysex = False
        self.nread = 0
        self.overflows = 0

    def feed(self, data: bytes) -> list[Frame]:
        out: list[Frame] = []
        for b in data:
            frame = self._byte(b)
            if frame is not None:
                out.append(frame)
        return out

    def _byte(self, b: int) -> Frame | None:
        if b == SYSTEM_RESET:
            self.in_sysex, self.nread, self.wait, self.execute = False, 0, 0, 0
            self.buffer = [0] * MAX_DATA_BYTES
            return Frame(SYSTEM_RESET, 0, ())
        if self.in_sysex:
            if b == END_SYSEX:
                self.in_sysex = False
                return self._sysex()
            if self.nread == MAX_DATA_BYTES:
                self.in_sysex, self.nread, self.wait = False, 0, 0
                self.overflows += 1
                return Frame(OVERFLOW, 0, ())
            self.buffer[self.nread] = b
            self.nread += 1
            return None
        if self.wait > 0 and b < 0x80:
            self.wait -= 1
            self.buffer[self.wait] = b  # the first data byte lands at the end: LSB first
            if self.wait == 0 and self.execute:
                cmd, self.execute = self.execute, 0
                hi, lo = self.buffer[0], self.buffer[1]
                if cmd in (ANALOG, DIGITAL):
                    return Frame(cmd, self.channel, ((hi << 7) + lo,))
                if cmd in (SET_PIN_MODE, SET_DIGITAL_PIN_VALUE):
                    return Frame(cmd, 0, (lo, hi))  # (pin, mode or value)
                return Frame(cmd, self.channel, (hi,))  # REPORT_ANALOG / REPORT_DIGITAL
            return None
        if b < 0x80:
            return None  # a data byte nobody waits for
        if b < 0xF0:
            command, self.channel = b & 0xF0, b & 0x0F
        else:
            command = b
        if command in (ANALOG, DIGITAL, SET_PIN_MODE, SET_DIGITAL_PIN_VALUE):
            self.wait, self.execute = 2, command
        elif command in (REPORT_ANALOG, REPORT_DIGITAL):
            self.wait, self.execute = 1, command
        elif command == START_SYSEX:
            self.in_sysex, self.nread = True, 0
        elif command == REPORT_VERSION:
            return Frame(command, 0, ())
        return None

    def _sysex(self) -> Frame | None:
        if self.nread == 0:
            return None  # F0 F7: processSysexMessage returns at once
        stale = self.buffer[self.nread] if self.nread < MAX_DATA_BYTES else 0
        return Frame(START_SYSEX, self.buffer[0], tuple(self.buffer[1:self.nread]), stale)


# --- what the firmware decodes ---------------------------------------------------------------


def decode_steps(b: tuple[int, ...]) -> int:
    """decode32BitSignedInteger: 7-bit groups of the magnitude (bits 28+ dropped), negative
    when the fifth byte, shifted right by 3, is 1."""
    magnitude = b[0] | b[1] << 7 | b[2] << 14 | b[3] << 21
    return -magnitude if b[4] >> 3 == 1 else magnitude


def decode_speed(b: tuple[int, ...]) -> float:
    """decodeCustomFloat, in the single precision the AVR computes it in."""
    significand = b[0] | b[1] << 7 | b[2] << 14 | (b[3] & 0x03) << 21
    exponent = ((b[3] >> 2) & 0x0F) - 11
    value = np.float32(significand) * np.power(np.float32(10.0), np.float32(exponent))
    return float(-value if (b[3] >> 6) & 1 else value)


# --- what the firmware sends -------------------------------------------------------------------


def _pairs(text: str) -> list[int]:
    out = []
    for ch in text.encode("ascii", "replace"):
        out += [ch & 0x7F, ch >> 7 & 0x7F]
    return out


def version_report(major: int = PROTOCOL_VERSION[0], minor: int = PROTOCOL_VERSION[1]) -> bytes:
    return bytes([REPORT_VERSION, major, minor])


def firmware_report(name: str, major: int = FIRMWARE_VERSION[0],
                    minor: int = FIRMWARE_VERSION[1]) -> bytes:
    return bytes([START_SYSEX, REPORT_FIRMWARE, major, minor, *_pairs(name), END_SYSEX])


def capability_response(board: Board, modes: dict[int, int]) -> bytes:
    """FirmataExt's CAPABILITY_RESPONSE: each pin's capabilities then 127 (a pin in IGNORE
    mode lists none)."""
    out = [START_SYSEX, CAPABILITY_RESPONSE]
    for pin in range(board.total_pins):
        if modes.get(pin) != IGNORE:
            out += board.capabilities(pin)
        out.append(127)
    return bytes(out + [END_SYSEX])


def analog_mapping_response(board: Board) -> bytes:
    return bytes([START_SYSEX, ANALOG_MAPPING_RESPONSE,
                  *(board.analog.get(pin, 127) for pin in range(board.total_pins)), END_SYSEX])


def pin_state_response(pin: int, mode: int, state: int) -> bytes:
    """FirmataExt's PIN_STATE_RESPONSE: the state in 7-bit groups, as many as it needs."""
    out = [START_SYSEX, PIN_STATE_RESPONSE, pin, mode, state & 0x7F]
    if state & 0xFF80:
        out.append(state >> 7 & 0x7F)
    if state & 0xC000:
        out.append(state >> 14 & 0x7F)
    return bytes(out + [END_SYSEX])


def sampling_interval_report(ms: int) -> bytes:
    return bytes([START_SYSEX, SAMPLING_INTERVAL, ms & 0x7F, ms >> 7 & 0x7F, END_SYSEX])


def string_data(text: str) -> bytes:
    return bytes([START_SYSEX, STRING_DATA, *_pairs(text), END_SYSEX])


def digital_report(port: int, mask: int) -> bytes:
    return bytes([DIGITAL | (port & 0x0F), mask & 0x7F, mask >> 7 & 0x7F])


def analog_report(pin: int, value: int) -> bytes:
    return bytes([ANALOG | (pin & 0x0F), value & 0x7F, value >> 7 & 0x7F])


def position_report(kind: int, device: int, position: int) -> bytes:
    """reportPosition: encode32BitSignedInteger of the position, sign flag 0x08."""
    m = abs(int(position))
    body = [m & 0x7F, m >> 7 & 0x7F, m >> 14 & 0x7F, m >> 21 & 0x7F, m >> 28 & 0x7F]
    if position < 0:
        body[4] |= 0x08
    return bytes([START_SYSEX, ACCELSTEPPER, kind, device, *body, END_SYSEX])
