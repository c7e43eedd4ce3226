"""Byte-exact Firmata / AccelStepperFirmata vectors."""

import pytest

from snapbench.instruments import firmata_codec as fc


@pytest.mark.parametrize("value,encoded", [
    (0, [0, 0, 0, 0, 0]),
    (5786, [26, 45, 0, 0, 0]),                       # ConfigurableFirmata's own unit test
    (-5786, [26, 45, 0, 0, 8]),                      # sign and magnitude, not two's complement
    (-1, [1, 0, 0, 0, 8]),
    (fc.MAX_MAGNITUDE, [127, 127, 127, 127, 0]),     # largest 28-bit magnitude
    (-fc.MAX_MAGNITUDE, [127, 127, 127, 127, 8]),
])
def test_signed_vectors(value, encoded):
    assert fc.encode_signed(value) == encoded
    assert fc.decode_signed(encoded) == value


def test_28_bit_limit_refused():
    with pytest.raises(fc.CodecError, match="28-bit"):
        fc.encode_signed(1 << 28)
    with pytest.raises(fc.CodecError):
        fc.encode_signed(-(1 << 28))


def test_decoder_drops_bits_above_27_like_the_firmware():
    assert fc.decode_signed([0, 0, 0, 0, 0x07]) == 0


@pytest.mark.parametrize("data,value", [
    ([110, 92, 44, 32], 732.782),        # ConfigurableFirmata test vector
    ([110, 92, 44, 96], -732.782),
    ([1, 0, 0, 0x34], 100.0),            # firmata protocol doc, example 2
])
def test_custom_float_decode(data, value):
    assert fc.decode_float(data) == pytest.approx(value, rel=1e-9)


@pytest.mark.parametrize("value", [0.0, 100.0, 24.0, 43.2, 0.000277777, 12345.6, -732.782, 83886.07])
def test_custom_float_round_trip(value):
    assert fc.decode_float(fc.encode_float(value)) == pytest.approx(value, rel=1e-6, abs=1e-12)


def test_custom_float_known_encoding():
    assert fc.encode_float(100.0) == [1, 0, 0, 0x34]
    assert fc.encode_float(732.782) == [110, 92, 44, 32]


def test_stepper_message_bodies():
    assert fc.stepper_config(0, 2, 3) == [0x00, 0, 0b0010010, 2, 3]
    assert fc.stepper_config(1, 2, 3, half_step=False, enable_pin=8) == [0x00, 1, 0b0010001, 2, 3, 8]
    assert fc.stepper_step(0, -960) == [0x02, 0, 64, 7, 0, 0, 8]
    assert fc.stepper_to(2, 300) == [0x03, 2, 44, 2, 0, 0, 0]
    assert fc.stepper_speed(0, 24.0) == [0x09, 0, 24, 0, 0, 44]
    assert fc.sysex(fc.ACCELSTEPPER, fc.stepper_stop(0)) == bytes([0xF0, 0x62, 0x05, 0x00, 0xF7])
    reply = fc.stepper_position_reply(fc.STEPPER_MOVE_COMPLETE, 0, -672)
    assert reply == [0x0A, 0, 32, 5, 0, 0, 8]


def test_parser_splits_a_byte_stream():
    p = fc.FirmataParser()
    stream = (bytes([0xF9]) + bytes([0xF0, 0x79, 0xF7]) + bytes([0xF4, 9, 3]) + bytes([0xE9, 0x7F, 0x01])
              + bytes([0xD0, 1]) + bytes([0x91, 0x05, 0x00]) + fc.sysex(0x62, fc.stepper_step(0, 5)))
    msgs = []
    for i in range(0, len(stream), 3):  # arbitrary chunking
        msgs += p.feed(stream[i:i + 3])
    kinds = [(m.kind, m.channel, m.data) for m in msgs]
    assert kinds == [
        (0xF9, 0, ()),
        (0xF0, 0x79, ()),
        (0xF4, 0, (9, 3)),
        (0xE0, 9, (0x7F, 0x01)),
        (0xD0, 0, (1,)),
        (0x90, 1, (0x05, 0x00)),
        (0xF0, 0x62, (0x02, 0, 5, 0, 0, 0, 0)),
    ]


def test_board_frames():
    assert fc.report_version(2, 7) == bytes([0xF9, 2, 7])
    assert fc.report_firmware("AB", 3, 2) == bytes([0xF0, 0x79, 3, 2, 65, 0, 66, 0, 0xF7])
    assert fc.digital_message(1, 0b10000001) == bytes([0x91, 0x01, 0x01])


from hypothesis import given, strategies as st  # noqa: E402


@given(st.lists(st.integers(-fc.MAX_MAGNITUDE, fc.MAX_MAGNITUDE), min_size=1, max_size=20),
       st.integers(1, 7))
def test_parser_is_chunking_invariant(steps, chunk):
    stream = b"".join(fc.sysex(fc.ACCELSTEPPER, fc.stepper_step(0, n)) + bytes([0xE9, 5, 1])
                      for n in steps)
    p = fc.FirmataParser()
    msgs = []
    for i in range(0, len(stream), chunk):
        msgs += p.feed(stream[i:i + chunk])
    got = [fc.decode_signed(list(m.data[2:7])) for m in msgs if m.kind == fc.START_SYSEX]
    assert got == steps
    assert sum(m.kind == fc.ANALOG_MESSAGE for m in msgs) == len(steps)


@given(st.floats(1e-6, 80_000, allow_nan=False))
def test_custom_float_round_trip_property(x):
    # the format's resolution: the encoder keeps the significand in [2^23 / 10, 2^23), so
    # truncation costs at most 10 / 2^23 = 1.2e-6 relative, and the exponent stops at -11
    assert fc.decode_float(fc.encode_float(x)) == pytest.approx(x, rel=10 / 2**23, abs=1e-11)
