"""Sans-I/O codec of what the host sends to AccelStepperFirmata, and of the board's replies.

The drivers send these bodies through pyfirmata2's ``send_sysex``. The simulated board does
not use this module: it decodes with its own code, written from the firmware
(:mod:`snapbench.mocks.firmware`), so the two check each other; byte vectors pin both.

AccelStepperFirmata (ConfigurableFirmata, sysex 0x62) pitfalls, as the firmware has them:

* positions and step counts are **sign and magnitude**, not two's complement: 7-bit groups of
  the magnitude, sign flag 0x08 in the fifth byte. The firmware's decoder drops magnitude bits
  28..31, so only |n| < 2^28 survives; :func:`encode_signed` refuses larger values.
* speed and acceleration use the feature's own float: a 23-bit significand, a base-10 exponent
  biased by 11 in bits 23-26 and the sign in bit 27, in four 7-bit bytes.
"""

from __future__ import annotations

import math

from ..errors import InputError

# Firmata command bytes
DIGITAL_MESSAGE = 0x90
ANALOG_MESSAGE = 0xE0
REPORT_ANALOG = 0xC0
REPORT_DIGITAL = 0xD0
SET_PIN_MODE = 0xF4
REPORT_VERSION = 0xF9
SYSTEM_RESET = 0xFF
START_SYSEX = 0xF0
END_SYSEX = 0xF7
REPORT_FIRMWARE = 0x79
STRING_DATA = 0x71
SAMPLING_INTERVAL = 0x7A
CAPABILITY_QUERY = 0x6B

# snapbench's firmware (instruments/firmware/snapbench): its name in the firmware report, and
# its host-loss watchdog on the user-defined sysex 0x01, whose trip note starts WATCHDOG_NOTE
FIRMWARE_NAME = "snapbench"
WATCHDOG = 0x01
WATCHDOG_NOTE = "watchdog:"
WATCHDOG_MAX_MS = (1 << 14) - 1

ACCELSTEPPER = 0x62
STEPPER_CONFIG = 0x00
STEPPER_ZERO = 0x01
STEPPER_STEP = 0x02
STEPPER_TO = 0x03
STEPPER_ENABLE = 0x04
STEPPER_STOP = 0x05
STEPPER_REPORT_POSITION = 0x06
STEPPER_SET_ACCELERATION = 0x08
STEPPER_SET_SPEED = 0x09
STEPPER_MOVE_COMPLETE = 0x0A

# interface byte: wire count in the upper 3 bits, step size 1/2^k in bits 1-3, enable pin bit 0
INTERFACE_DRIVER = 0b001 << 4
STEP_WHOLE = 0b000 << 1
STEP_HALF = 0b001 << 1

MAX_MAGNITUDE = (1 << 28) - 1
MAX_SIGNIFICAND = (1 << 23) - 1


class CodecError(InputError):
    pass


def encode_signed(value: int) -> list[int]:
    """Sign-and-magnitude 32-bit integer as AccelStepperFirmata sends it (5 bytes)."""
    value = int(value)
    mag = abs(value)
    if mag > MAX_MAGNITUDE:
        raise CodecError(
            f"step count {value} exceeds the 28-bit magnitude AccelStepperFirmata can carry "
            f"(|n| <= {MAX_MAGNITUDE})"
        )
    out = [mag & 0x7F, (mag >> 7) & 0x7F, (mag >> 14) & 0x7F, (mag >> 21) & 0x7F, 0]
    if value < 0:
        out[4] |= 0x08
    return out


def decode_signed(data) -> int:
    """Inverse of :func:`encode_signed`, as the firmware decodes (bits 28+ are dropped)."""
    if len(data) != 5 or any(not 0 <= b < 0x80 for b in data):
        raise CodecError(f"expected five 7-bit bytes, got {list(data)}")
    mag = data[0] | data[1] << 7 | data[2] << 14 | data[3] << 21
    return -mag if data[4] & 0x08 else mag


def encode_float(value: float) -> list[int]:
    """AccelStepperFirmata custom float (4 bytes): significand * 10^(exponent - 11)."""
    if not math.isfinite(value):
        raise CodecError(f"cannot encode {value} as an AccelStepperFirmata float")
    sign = 1 if value < 0 else 0
    v = abs(float(value))
    if v == 0:
        sig, exp = 0, 0
    else:
        exp = math.floor(math.log10(v))
        sig = v / 10.0**exp
        # shift the decimal right while it is not an integer and precision remains
        while (abs(sig - round(sig)) > 1e-9 * max(1.0, sig) and sig * 10 <= MAX_SIGNIFICAND
               and exp > -11):  # the exponent field cannot go below -11
            sig *= 10
            exp -= 1
        while sig > MAX_SIGNIFICAND:
            sig /= 10
            exp += 1
        sig = int(round(sig)) if abs(sig - round(sig)) <= 1e-9 * max(1.0, sig) else int(sig)
    biased = exp + 11
    if not 0 <= biased <= 15:
        raise CodecError(f"{value} is outside the AccelStepperFirmata float range")
    return [sig & 0x7F, (sig >> 7) & 0x7F, (sig >> 14) & 0x7F,
            ((sig >> 21) & 0x03) | (biased & 0x0F) << 2 | sign << 6]


def decode_float(data) -> float:
    if len(data) != 4 or any(not 0 <= b < 0x80 for b in data):
        raise CodecError(f"expected four 7-bit bytes, got {list(data)}")
    sig = data[0] | data[1] << 7 | data[2] << 14 | (data[3] & 0x03) << 21
    exp = ((data[3] >> 2) & 0x0F) - 11
    v = sig * 10.0**exp
    return -v if (data[3] >> 6) & 1 else v


# --- host -> board message bodies (the data of send_sysex(ACCELSTEPPER, data)) --------------


def stepper_config(device: int, step_pin: int, dir_pin: int, *, half_step: bool = True,
                   enable_pin: int | None = None) -> list[int]:
    """The config body, ending in the pin-invert byte (0: no pin inverted).

    The byte is optional in the protocol, but AccelStepperFirmata reads it whether or not it
    was sent (``if (argc >= index)``, one past the message): without it, a byte the previous
    long message left in the firmware's buffer would invert the direction pin."""
    iface = INTERFACE_DRIVER | (STEP_HALF if half_step else STEP_WHOLE)
    body = [STEPPER_CONFIG, device, iface | (1 if enable_pin is not None else 0), step_pin, dir_pin]
    if enable_pin is not None:
        body.append(enable_pin)
    return body + [0]


def stepper_step(device: int, steps: int) -> list[int]:
    return [STEPPER_STEP, device, *encode_signed(steps)]


def stepper_to(device: int, position: int) -> list[int]:
    return [STEPPER_TO, device, *encode_signed(position)]


def stepper_zero(device: int) -> list[int]:
    return [STEPPER_ZERO, device]


def stepper_enable(device: int, on: bool) -> list[int]:
    return [STEPPER_ENABLE, device, 1 if on else 0]


def stepper_stop(device: int) -> list[int]:
    return [STEPPER_STOP, device]


def stepper_report_position(device: int) -> list[int]:
    return [STEPPER_REPORT_POSITION, device]


def stepper_speed(device: int, steps_per_s: float) -> list[int]:
    return [STEPPER_SET_SPEED, device, *encode_float(steps_per_s)]


def stepper_acceleration(device: int, steps_per_s2: float) -> list[int]:
    return [STEPPER_SET_ACCELERATION, device, *encode_float(steps_per_s2)]


def watchdog_arm(timeout_s: float) -> list[int]:
    """Body of snapbench's watchdog message: the timeout in ms as two 7-bit bytes (0 disarms)."""
    ms = int(round(timeout_s * 1000))
    if not 0 <= ms <= WATCHDOG_MAX_MS:
        raise CodecError(f"watchdog timeout {timeout_s} s outside 0-{WATCHDOG_MAX_MS / 1000:g} s")
    return [ms & 0x7F, ms >> 7 & 0x7F]


def decode_string(data) -> str:
    """A STRING_DATA body (each character as two 7-bit bytes, LSB first) as text."""
    chars = [(data[i] | data[i + 1] << 7) & 0xFF for i in range(0, len(data) - 1, 2)]
    return bytes(chars).decode("latin-1").rstrip("\0")


def sysex(cmd: int, body: list[int]) -> bytes:
    return bytes([START_SYSEX, cmd, *body, END_SYSEX])
