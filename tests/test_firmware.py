"""The simulated board's firmware half, byte by byte (FirmataParser.cpp, AccelStepperFirmata.cpp),
and checked against the drivers' codec: each side is written on its own, so an encoding bug
on the host cannot cancel out on the board."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

from snapbench.instruments import firmata_codec as fc
from snapbench.mocks import firmware as fw


def frames(data: bytes):
    return fw.Parser().feed(data)


def test_channel_commands_arrive_lsb_first():
    got = frames(bytes([0xE9, 0x7F, 0x01]) + bytes([0x91, 0x05, 0x00]) + bytes([0xF4, 9, 3])
                 + bytes([0xD0, 1]) + bytes([0xC2, 0]))
    assert got == [fw.Frame(fw.ANALOG, 9, (255,)), fw.Frame(fw.DIGITAL, 1, (5,)),
                   fw.Frame(fw.SET_PIN_MODE, 0, (9, 3)), fw.Frame(fw.REPORT_DIGITAL, 0, (1,)),
                   fw.Frame(fw.REPORT_ANALOG, 2, (0,))]


def test_sysex_keeps_command_bytes_as_data_until_f7():
    # the firmware does not end a sysex on a command byte: 0x90 is data here
    got = frames(bytes([0xF0, 0x62, 0x06, 0x90, 0xF7]))
    assert got == [fw.Frame(fw.START_SYSEX, 0x62, (0x06, 0x90))]


def test_stray_and_unknown_bytes_are_ignored_as_the_parser_does():
    assert frames(bytes([0x05, 0x7F])) == []  # data bytes nobody waits for
    # an unknown command byte leaves the pending digital message waiting for its last byte
    assert frames(bytes([0x90, 0x01, 0xF6, 0x00])) == [fw.Frame(fw.DIGITAL, 0, (1,))]
    assert frames(bytes([0xF0, 0xF7])) == []  # an empty sysex


def test_sysex_buffer_has_the_firmware_limit():
    """FirmataParser: a sysex gives up at its 65th byte (the firmware says "Discarding input
    message") and what follows is parsed as plain bytes; 64 bytes still fit."""
    p = fw.Parser()
    got = []
    for _ in range(1000):  # 1 MB with no F7 keeps 64 bytes, not a megabyte
        got += p.feed(bytes([0xF0]) + bytes(1000))
    assert len(p.buffer) == fw.MAX_DATA_BYTES
    assert [f.kind for f in got] == [fw.OVERFLOW] * 1000 and p.overflows == 1000
    assert p.feed(bytes([0xF7])) == []
    full = p.feed(bytes([0xF0, 0x62]) + bytes(range(1, 64)) + bytes([0xF7]))
    assert full == [fw.Frame(fw.START_SYSEX, 0x62, tuple(range(1, 64)), 0)]
    ok = p.feed(fc.sysex(fc.ACCELSTEPPER, fc.stepper_report_position(0)))
    assert ok == [fw.Frame(fw.START_SYSEX, 0x62, (0x06, 0))]


@given(st.lists(st.integers(-(1 << 27), 1 << 27), min_size=1, max_size=20),
       st.integers(1, 17))
def test_parser_is_chunking_invariant(steps, chunk):
    stream = b"".join(fc.sysex(fc.ACCELSTEPPER, fc.stepper_step(0, n)) + bytes([0xE9, 5, 1])
                      for n in steps)
    p = fw.Parser()
    got = []
    for i in range(0, len(stream), chunk):
        got += p.feed(stream[i:i + chunk])
    assert [fw.decode_steps(f.data[2:7]) for f in got if f.kind == fw.START_SYSEX] == steps
    assert sum(f.kind == fw.ANALOG for f in got) == len(steps)


@given(st.integers(-fc.MAX_MAGNITUDE, fc.MAX_MAGNITUDE))
def test_host_step_counts_decode_on_the_board(n):
    assert fw.decode_steps(tuple(fc.stepper_step(0, n)[2:7])) == n


@given(st.floats(min_value=0.01, max_value=5e4, allow_nan=False))
def test_host_speeds_decode_on_the_board_in_single_precision(x):
    assert fw.decode_speed(tuple(fc.stepper_speed(0, x)[2:6])) == pytest.approx(x, rel=2e-6)


def test_board_replies_decode_on_the_host():
    assert fw.position_report(fw.STEP_DONE, 0, -672) == bytes([0xF0, 0x62, 0x0A, 0, 32, 5, 0, 0,
                                                               8, 0xF7])
    body = fw.position_report(fw.STEP_REPORT, 3, 123456)[2:-1]
    assert fc.decode_signed(list(body[2:7])) == 123456
    assert fw.version_report(2, 7) == bytes([0xF9, 2, 7])
    assert fw.firmware_report("AB", 3, 2) == bytes([0xF0, 0x79, 3, 2, 65, 0, 66, 0, 0xF7])
    assert fw.digital_report(1, 0b10000001) == bytes([0x91, 0x01, 0x01])


class _Rig:
    def __init__(self):
        from snapbench.instruments.clock import VirtualClock

        self.clock = VirtualClock()


@pytest.mark.parametrize("body,note", [
    ([0x00, 0, 0b0010010], "ACCELSTEPPER_CONFIG: invalid message"),  # a short config
    ([0x02, 0, 5, 0], "ACCELSTEPPER_DATA: invalid message"),  # a short step
    ([0x04, 0], "ACCELSTEPPER_ENABLE: invalid message"),  # a short enable
    ([0x02], "ACCELSTEPPER_DATA: message too short"),
    ([0x02, 12, 1, 0, 0, 0, 0], "ACCELSTEPPER_DATA: invalid message"),  # device 12 > 9
])
def test_malformed_stepper_frames_are_ignored_and_noted(body, note):
    from snapbench.mocks.arduino import SimArduino

    board = SimArduino(_Rig())
    try:
        board._sysex(fw.ACCELSTEPPER, tuple(fc.stepper_config(0, 2, 3)))
        board._sysex(fw.ACCELSTEPPER, tuple(body))  # must not raise
        assert board.ignored[-1] == note
        assert board.state.steppers[0].position == 0 and not board.state.steppers[0].moving
        board._sysex(fw.ACCELSTEPPER, tuple(fc.stepper_step(0, 7)))  # still works after
        assert board.state.steppers[0].target == 7
    finally:
        board.close()


def test_board_survives_random_bytes():
    """300 random frames, then a sysex end and a reset: the board still takes a move."""
    from snapbench.mocks.arduino import SimArduino

    board = SimArduino(_Rig())
    try:
        rnd = __import__("random").Random(3)
        for _ in range(300):
            board._handle(bytes(rnd.randrange(256) for _ in range(rnd.randrange(1, 80))))
        board._handle(bytes([0xF7, 0xFF]) + fc.sysex(fc.ACCELSTEPPER, fc.stepper_config(0, 2, 3))
                      + fc.sysex(fc.ACCELSTEPPER, fc.stepper_step(0, -7)))
        assert board.state.steppers[0].target == -7
    finally:
        board.close()
