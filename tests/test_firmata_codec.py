"""Byte-exact Firmata / AccelStepperFirmata vectors."""

import pytest
from hypothesis import given
from hypothesis import strategies as st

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
    assert fc.stepper_config(0, 2, 3) == [0x00, 0, 0b0010010, 2, 3, 0]  # the invert byte: none
    assert fc.stepper_config(1, 2, 3, half_step=False, enable_pin=8) == [0x00, 1, 0b0010001, 2, 3, 8, 0]
    assert fc.stepper_step(0, -960) == [0x02, 0, 64, 7, 0, 0, 8]
    assert fc.stepper_to(2, 300) == [0x03, 2, 44, 2, 0, 0, 0]
    assert fc.stepper_speed(0, 24.0) == [0x09, 0, 24, 0, 0, 44]
    assert fc.sysex(fc.ACCELSTEPPER, fc.stepper_stop(0)) == bytes([0xF0, 0x62, 0x05, 0x00, 0xF7])


@given(st.floats(min_value=1e-3, max_value=8e4, allow_nan=False))
def test_custom_float_round_trip_property(x):
    assert fc.decode_float(fc.encode_float(x)) == pytest.approx(x, rel=10 / 2**23, abs=1e-11)
