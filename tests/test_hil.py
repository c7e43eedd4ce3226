"""Hardware in the loop, emulated: snapbench's firmware (ConfigurableFirmata 3.4.0 and the
host-loss watchdog, built with avr-gcc) on an ATmega328P in simavr, its UART on a pty, driven
through the real drivers and compared byte for byte with the simulated board.

The emulated chip may run slower than real time; every time limit here is scaled by its
measured speed. Moves stay short. Skipped, with what to install, where the AVR toolchain,
simavr or the ConfigurableFirmata sources are missing.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest
import serial

import emulated_uno
from snapbench.instruments import firmata_codec as fc
from snapbench.instruments.base import FirmataLink, InstrumentError
from snapbench.instruments.clock import RealClock
from snapbench.instruments.config import KeysConfig, PumpConfig, ValveConfig
from snapbench.instruments.keys import KeyContacts
from snapbench.instruments.pump import SyringePump
from snapbench.instruments.valve import ProportionalValve

REASON = emulated_uno.skip_reason()
pytestmark = [pytest.mark.skipif(REASON is not None, reason=REASON or ""),
              pytest.mark.xdist_group("emulated-uno"),  # serially, on one worker
              pytest.mark.hil]
CLI = [sys.executable, "-m", "snapbench.cli"]
FULL_MV = 5000  # the valve's actual-value output at full scale, into A0 (feedback_full_scale 1)


@pytest.fixture
def uno():
    with emulated_uno.emulated_uno() as board:
        yield board


def slow(board, seconds: float) -> float:
    """A time limit for ``seconds`` of chip time, in wall seconds at the chip's speed."""
    return seconds / min(1.0, max(0.05, board.speed()))


def link_to(board, **kw) -> FirmataLink:
    return FirmataLink(board.port, setup_wait_s=0.3, **kw)


def test_the_real_firmware_identifies_itself_through_the_driver(uno):
    link = link_to(uno)
    try:
        assert link.firmware == "snapbench" and link.board.firmata_version == (2, 8)
        assert link.has_watchdog
    finally:
        link.close()


def test_pump_moves_stop_and_absolute_moves_count_every_pulse(uno):
    """Each move makes exactly the pulses asked for, on the right direction level; the
    position is the firmware's; a stop mid-move reports where the pulses ended; an absolute
    move lands on its target from wherever the plunger is."""
    link = link_to(uno)
    try:
        cfg = PumpConfig(start_fill_ul=20_000.0, move_timeout_margin_s=slow(uno, 2.0))
        pump = SyringePump(link, cfg, RealClock())
        uno.pulses()
        pump.move(12 * pump.ul_per_step, 60.0)  # +12 steps at 28.8 steps/s
        pump.move(-7 * pump.ul_per_step, 60.0)
        got = uno.pulses()
        assert [d for _, d in got] == [1] * 12 + [0] * 7
        assert pump.position == 5
        pump.move_to(-3 * pump.ul_per_step, 60.0)  # absolute: 8 steps back
        assert pump.position == -3 and [d for _, d in uno.pulses()] == [0] * 8
        pump.start(200 * pump.ul_per_step, 30.0)  # 14.4 steps/s: 14 s to the end
        time.sleep(slow(uno, 0.6))
        pump.stop()
        moved = uno.pulses()
        assert 3 <= len(moved) < 200 and all(d == 1 for _, d in moved)
        assert pump.position == -3 + len(moved)  # the firmware's count is where the pulses ended
    finally:
        link.close()


def test_constant_speed_and_acceleration_make_the_steps_asked(uno):
    """With the host's acceleration 0 (the firmware's 'as fast as possible') the pulses come at
    the set speed from the first; with an acceleration set they ramp up and down; either
    way, exactly the steps asked."""
    link = link_to(uno)
    try:
        pump = SyringePump(link, PumpConfig(start_fill_ul=20_000.0,
                                            move_timeout_margin_s=slow(uno, 3.0)), RealClock())
        uno.pulses()
        pump.move(20 * pump.ul_per_step, 80.0)  # 38.4 steps/s
        t = [p for p, _ in uno.pulses()]
        gaps = [b - a for a, b in zip(t, t[1:])]
        assert len(t) == 20
        assert max(gaps) / min(gaps) < 1.05
        assert sum(gaps) / len(gaps) == pytest.approx(1e6 / 38.4, rel=0.02)
        link.sysex("pump", fc.ACCELSTEPPER, fc.stepper_acceleration(0, 40.0))
        pump.move(30 * pump.ul_per_step, 80.0)  # a triangle: ~1.7 s instead of 0.8 s
        t = [p for p, _ in uno.pulses()]
        gaps = [b - a for a, b in zip(t, t[1:])]
        assert len(t) == 30
        assert gaps[0] > 1.5 * min(gaps) and gaps[-1] > 1.5 * min(gaps)  # up, then down
    finally:
        link.close()


def test_the_config_is_padded_against_the_firmwares_over_read(uno):
    """AccelStepperFirmata reads the pin-invert byte one past a config that has none; after a
    set-speed whose last byte has bit 1 set, an unpadded config would invert the direction
    pin and a +10 move would run backwards."""
    link = link_to(uno)
    try:
        stale = fc.stepper_speed(0, 7.123456)
        assert stale[-1] >> 1 & 1  # the byte the over-read would find
        link.sysex("pump", fc.ACCELSTEPPER, stale)
        pump = SyringePump(link, PumpConfig(start_fill_ul=20_000.0,
                                            move_timeout_margin_s=slow(uno, 2.0)), RealClock())
        uno.pulses()
        pump.move(10 * pump.ul_per_step, 60.0)
        assert [d for _, d in uno.pulses()] == [1] * 10
    finally:
        link.close()


def test_a_late_move_report_says_what_the_board_reported(uno):
    """An acceleration left set by another program makes the move outlast the host's
    expectation: the error names the position the board reported on the way, not a power
    or firmware problem that is not there."""
    link = link_to(uno)
    try:
        pump = SyringePump(link, PumpConfig(start_fill_ul=20_000.0, move_timeout_margin_s=0.2),
                           RealClock())
        link.sysex("pump", fc.ACCELSTEPPER, fc.stepper_acceleration(0, 10.0))
        with pytest.raises(InstrumentError) as e:
            pump.move(20 * pump.ul_per_step, 50.0)  # 24 steps/s, but 10 steps/s² to get there
        msg = str(e.value)
        assert "no move-complete report within 0.2 s" in msg
        assert "still moving" in msg and "acceleration" in msg
        seen = int(msg.split("reports position ")[1].split()[0])
        assert 0 < seen < 20
        assert "AccelStepper enabled" not in msg
    finally:
        link.close()


def test_valve_pwm_setpoints_feedback_and_venting(uno):
    """kPa becomes Timer1's compare value on pin 9; A0 (the valve's actual-value output,
    following the duty here) reads it back; venting turns the PWM off."""
    link = link_to(uno)
    try:
        uno.follow(0, 9, FULL_MV)
        valve = ProportionalValve(ValveConfig(output="pwm", pin=9, feedback_pin=0), RealClock(),
                                  link=link)
        for kpa in (12.5, 37.0, 60.0):
            valve.set_kpa(kpa)
            time.sleep(slow(uno, 0.05))
            reg = uno.pwm(9)
            assert reg["com"] == 1 and reg["ocr"] == round(kpa / 200 * 255)
            assert valve.actual_kpa() == pytest.approx(kpa, abs=200 / 1023 + 200 / 255)
        with pytest.raises(ValueError):
            valve.set_kpa(60.5)  # the ceiling, on the real board too
        assert uno.pwm(9)["ocr"] == round(60 / 200 * 255)
        valve.vent()
        time.sleep(slow(uno, 0.05))
        assert uno.pwm(9)["duty"] == 0.0 and valve.actual_kpa() == 0.0
    finally:
        link.close()


def test_key_contacts_see_a_press_and_a_release(uno):
    link = link_to(uno)
    try:
        clock = RealClock()
        keys = KeyContacts(link, KeysConfig(), clock)
        assert not any(keys.pressed().values())
        uno.pin(7, 1)  # B4
        time.sleep(slow(uno, 0.1))
        uno.pin(7, 0)
        time.sleep(slow(uno, 0.1))
        events = keys.poll()
        assert [(e.note, e.kind) for e in events] == [("B4", "press"), ("B4", "release")]
        assert 0.05 < events[1].t - events[0].t < slow(uno, 0.1) + 0.1
    finally:
        link.close()


def test_contacts_against_the_pull_ups_read_pressed_when_closed(uno):
    """keys.pullup: the board's pull-ups hold an open contact high and a closed one pulls its
    pin to GND; the driver reads the closed one as pressed."""
    link = link_to(uno)
    try:
        keys = KeyContacts(link, KeysConfig(pullup=True), RealClock())
        assert not any(keys.pressed().values())  # every pin floats high: nothing pressed
        uno.pin(8, 0)  # C5's contact closes
        time.sleep(slow(uno, 0.1))
        assert [k for k, v in keys.pressed().items() if v] == ["C5"]
        uno.pin(8, 1)  # open again: the pull-up's level (simavr keeps a pin's last level)
        time.sleep(slow(uno, 0.1))
        assert not any(keys.pressed().values())
    finally:
        link.close()


def _rig_file(tmp_path: Path, port: str, daq: str) -> Path:
    rig = tmp_path / "uno.toml"
    rig.write_text(textwrap.dedent(f"""\
        name = "emulated-uno"
        [arduino]
        port = "{port}"
        setup_wait_s = 0.3
        [valve]
        output = "pwm"
        pin = 9
        feedback_pin = 0
        [daq]
        backend = "{daq}"
        """))
    return rig


@pytest.fixture(scope="module")
def served_daq():
    """The simulated DAQ of `sim serve` (this rig has no NI 9215 of its own)."""
    proc = subprocess.Popen(CLI + ["sim", "serve", "--pty"], stdout=subprocess.PIPE,
                            stderr=subprocess.DEVNULL, text=True)
    try:
        proc.stdout.readline()
        yield proc.stdout.readline().split()[1]
    finally:
        proc.terminate()
        proc.wait(10)


def test_rig_check_names_the_key_held_on_the_emulated_uno(uno, tmp_path, served_daq):
    """`rig check` reads the contacts only once the board's first report is in and debounced:
    G4 held at connect is named; then, G4 let go and D5 held, D5 is."""
    rig = _rig_file(tmp_path, uno.port, served_daq)
    uno.follow(0, 9, FULL_MV)
    for held, name in ((5, "G4"), (10, "D5")):
        for pin in (5, 10):
            uno.pin(pin, 1 if pin == held else 0)
        p = subprocess.run(CLI + ["rig", "check", "--rig", str(rig)], capture_output=True,
                           text=True, timeout=120)
        rows = {line.split()[0]: line for line in p.stdout.splitlines()}
        assert p.returncode == 0, p.stdout + p.stderr
        assert f"pressed: ['{name}']" in rows["keys"], rows["keys"]
        assert "firmware snapbench 3.4" in rows["arduino"]
        assert "watchdog 2 s" in rows["arduino"]
        assert " SIM " in rows["transducer"]  # the served DAQ is simulated, and says so


HOST = textwrap.dedent("""\
    import sys, time
    from snapbench.instruments.base import FirmataLink
    from snapbench.instruments import firmata_codec as fc
    from snapbench.instruments.clock import RealClock
    from snapbench.instruments.config import PumpConfig, ValveConfig
    from snapbench.instruments.pump import SyringePump
    from snapbench.instruments.valve import ProportionalValve
    link = FirmataLink(sys.argv[1], setup_wait_s=0.3, watchdog_s=float(sys.argv[2]))
    pump = SyringePump(link, PumpConfig(start_fill_ul=20000.0), RealClock())
    valve = ProportionalValve(ValveConfig(output="pwm", pin=9), RealClock(), link=link)
    valve.set_kpa(40.0)
    pump.start(2000 * pump.ul_per_step, 30.0)
    print("moving", flush=True)
    time.sleep(600)
    """)


def test_the_watchdog_stops_the_pump_and_vents_when_the_host_dies(uno, tmp_path):
    """A host that lives keeps the board fed through an idle spell longer than the timeout;
    a host killed with SIGKILL mid-move leaves a board that stops stepping and turns the
    valve's PWM off within the watchdog's time."""
    script = tmp_path / "host.py"
    script.write_text(HOST)
    watchdog_s = 0.5
    host = subprocess.Popen([sys.executable, str(script), uno.port, str(watchdog_s)],
                            stdout=subprocess.PIPE, text=True)
    try:
        assert host.stdout.readline().strip() == "moving"
        time.sleep(slow(uno, 3 * watchdog_s))  # alive: the keepalive holds the watchdog off
        assert uno.pwm(9)["com"] == 1 and uno.stat()["fwd"] > 0
        before = uno.stat()["fwd"]
        time.sleep(slow(uno, 0.3))
        assert uno.stat()["fwd"] > before  # still stepping
        host.send_signal(signal.SIGKILL)
        host.wait(10)
        killed = uno.stat()
        deadline = time.monotonic() + slow(uno, watchdog_s + 0.3)
        while uno.pwm(9)["duty"] != 0.0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert uno.pwm(9)["duty"] == 0.0, "the valve was not vented in time"
        stopped = uno.stat()
        assert stopped["t"] - killed["t"] <= watchdog_s + 0.3  # chip time
        time.sleep(slow(uno, 0.3))
        assert uno.stat()["fwd"] == stopped["fwd"]  # and the pump stays still
    finally:
        host.kill()
        host.wait()


# --- the simulated board against the real firmware, byte for byte ------------------------------


def split_messages(data: bytes) -> list[bytes]:
    """Firmata messages from the board: sysex F0..F7, version F9 + 2, digital and analog
    channel messages + 2 bytes."""
    out, i = [], 0
    while i < len(data):
        b = data[i]
        if b == 0xF0:
            j = data.find(b"\xf7", i)
            j = len(data) - 1 if j < 0 else j
            out.append(data[i:j + 1])
            i = j + 1
        elif b == 0xF9 or 0x90 <= b <= 0x9F or 0xE0 <= b <= 0xEF:
            out.append(data[i:i + 3])
            i += 3
        else:
            out.append(data[i:i + 1])
            i += 1
    return out


def _u(*b) -> bytes:
    return bytes(b)


S = fc.sysex
ACC = fc.ACCELSTEPPER
# (what, bytes in, how long to listen in chip seconds, compare: "exact"; "set:GROUP": the
# messages of a stream, as one set over the steps of its group (a report sent as the stream
# is stopped may land in either step); "timed": a stepper report without its position, which
# depends on when the board acted)
SCRIPT = [
    ("protocol version", _u(0xF9), 0.15, "exact"),
    ("firmware report", _u(0xF0, 0x79, 0xF7), 0.15, "exact"),
    ("capability query", _u(0xF0, 0x6B, 0xF7), 0.3, "exact"),
    ("analog mapping query", _u(0xF0, 0x69, 0xF7), 0.15, "exact"),
    *[(f"pin state {p}", _u(0xF0, 0x6D, p, 0xF7), 0.15, "exact") for p in (0, 2, 9, 14, 19, 20)],
    ("sampling interval query", _u(0xF0, 0x7C, 0xF7), 0.15, "exact"),
    ("sampling interval", _u(0xF0, 0x7A, 20, 0, 0xF7) + _u(0xF0, 0x7C, 0xF7), 0.15, "exact"),
    ("system variable 1", _u(0xF0, 0x66, 0, 0, 0, 1, 0, 0, 0, 0, 0, 0, 0, 0xF7), 0.15, "exact"),
    ("system variable unknown", _u(0xF0, 0x66, 0, 1, 0, 9, 0, 3, 5, 0, 0, 0, 0, 0xF7), 0.15,
     "exact"),
    ("unknown sysex", _u(0xF0, 0x0F, 1, 2, 0xF7), 0.15, "exact"),
    ("key pin input", _u(0xF4, 5, 0) + _u(0xF0, 0x6D, 5, 0xF7), 0.15, "exact"),
    ("report port 0", _u(0xD0, 1), 0.15, "exact"),
    ("pull-up pin 6", _u(0xF4, 6, 0x0B) + _u(0xF0, 0x6D, 6, 0xF7), 0.2, "set:port"),
    ("port 0 off", _u(0xD0, 0), 0.15, "set:port"),
    ("pwm pin 9", _u(0xF4, 9, 3) + _u(0xE9, 0x40, 1) + _u(0xF0, 0x6D, 9, 0xF7), 0.15, "exact"),
    ("extended analog", _u(0xF0, 0x6F, 9, 0x10, 0, 0xF7) + _u(0xF0, 0x6D, 9, 0xF7), 0.15,
     "exact"),
    ("digital out pin 12", _u(0xF4, 12, 1) + _u(0x91, 0x10, 0) + _u(0xF0, 0x6D, 12, 0xF7), 0.15,
     "exact"),
    ("set pin value", _u(0xF5, 12, 0) + _u(0xF0, 0x6D, 12, 0xF7), 0.15, "exact"),
    ("analog mode A0", _u(0xF4, 14, 2), 0.2, "set:a0"),
    ("analog A0 off", _u(0xC0, 0), 0.15, "set:a0"),
    ("analog A0 on", _u(0xC0, 1), 0.1, "set:a0-again"),
    ("analog A0 off again", _u(0xC0, 0), 0.15, "set:a0-again"),
    ("stepper config", S(ACC, fc.stepper_config(0, 2, 3)) + _u(0xF0, 0x6D, 2, 0xF7), 0.15,
     "exact"),
    ("stepper step", S(ACC, fc.stepper_speed(0, 100.0)) + S(ACC, fc.stepper_step(0, 10)), 0.4,
     "exact"),
    ("stepper report", S(ACC, fc.stepper_report_position(0)), 0.15, "exact"),
    ("stepper to", S(ACC, fc.stepper_to(0, -5)), 0.4, "exact"),
    ("stepper zero", S(ACC, fc.stepper_zero(0)) + S(ACC, fc.stepper_report_position(0)), 0.15,
     "exact"),
    ("stepper accel, enable", S(ACC, fc.stepper_acceleration(0, 0.0))
     + S(ACC, fc.stepper_enable(0, True)), 0.15, "exact"),
    ("stepper stop", S(ACC, fc.stepper_stop(0)), 0.15, "exact"),
    ("stepper re-config", S(ACC, fc.stepper_step(0, 5)) + S(ACC, fc.stepper_config(0, 2, 3))
     + S(ACC, fc.stepper_report_position(0)), 0.3, "exact"),
    ("default speed", S(ACC, fc.stepper_step(0, 1)), 1.4, "exact"),
    ("watchdog", S(fc.WATCHDOG, fc.watchdog_arm(0.3)) + S(ACC, fc.stepper_speed(0, 5.0))
     + S(ACC, fc.stepper_step(0, 100)), 0.8, "timed"),
    ("system reset", _u(0xFF) + _u(0xF0, 0x6D, 2, 0xF7) + _u(0xF0, 0x6D, 14, 0xF7), 0.15,
     "exact"),
]


def converse(port: str, script, chip_s, restart) -> dict:
    """Send each message of ``script`` to the board on ``port`` and collect its replies for
    the listening time; then ``restart()`` the board and collect its greeting."""
    sp = serial.Serial(port, 57600, timeout=0)
    try:
        sp.write(_u(0xFF))
        time.sleep(chip_s(0.3))
        sp.read(65536)
        out = {}
        for what, data, listen_s, _ in script:
            sp.write(data)
            time.sleep(chip_s(listen_s))
            out[what] = split_messages(sp.read(65536))
        restart(sp)
        time.sleep(chip_s(0.4))
        out["greeting after a reset"] = split_messages(sp.read(65536))
        return out
    finally:
        sp.close()


class _Inputs:
    """The simulated board's rig: A0 at full scale, key pin 5 held (as the harness drives the
    emulated chip)."""

    def __init__(self):
        self.clock = RealClock()

    def analog_inputs(self, t):
        return {0: 1023}

    def key_inputs(self, t):
        return {5: True}


def _reopen(sp):
    """The simulated board resets when a client opens its port, as an Uno does on DTR."""
    sp.close()
    time.sleep(0.05)
    sp.open()


def simulated_replies() -> dict:
    from snapbench.mocks.arduino import SimArduino

    board = SimArduino(_Inputs())
    try:
        return converse(board.port, SCRIPT, lambda s: s, _reopen)
    finally:
        board.close()


def test_the_simulated_board_answers_like_the_real_firmware(uno):
    """The same bytes in, the same bytes out, message by message: versions, firmware,
    capability, analog mapping, pin state, sampling interval, system variables, the key pins,
    PWM, digital outputs, analog reporting, every AccelStepper command, the watchdog, a system
    reset and the boot greeting. Streams (analog and digital reports) compare as sets of
    messages, not by count or timing."""
    from concurrent.futures import ThreadPoolExecutor

    uno.adc(0, 5000)
    uno.pin(5, 1)
    with ThreadPoolExecutor(2) as pool:  # the two boards at once: each is mostly listening
        real = pool.submit(converse, uno.port, SCRIPT, lambda s: slow(uno, s),
                           lambda sp: uno.reset())
        sim = pool.submit(simulated_replies)
        real, sim = real.result(), sim.result()
    modes = {what: mode for what, _, _, mode in SCRIPT}
    for both in (real, sim):  # a stream's steps as one
        for what, mode in modes.items():
            if mode.startswith("set:"):
                both[mode] = both.get(mode, []) + both.pop(what)
    differ = []
    for what in real:
        a, b = real[what], sim[what]
        mode = what if what.startswith("set:") else modes.get(what, "exact")
        if mode.startswith("set:"):
            a, b = sorted(set(a)), sorted(set(b))
        elif mode == "timed":
            a, b = ([m[:4] if m[:2] == b"\xf0\x62" else m for m in x] for x in (a, b))
        if a != b:
            differ.append(f"{what}: real {[m.hex(' ') for m in a]} sim {[m.hex(' ') for m in b]}")
    assert not differ, "\n".join(differ)
    assert real["capability query"] and real["greeting after a reset"]  # not vacuous
