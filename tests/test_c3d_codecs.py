"""Tests of imubio.files.c3d.codecs: DEC (VAX) floats against the c3d package's converter."""

from __future__ import annotations

import c3d
import numpy as np

from imubio.files.c3d.codecs import (
    PROCESSOR_DEC,
    PROCESSOR_INTEL,
    PROCESSOR_MIPS,
    Codec,
    dec_to_float64,
    float_to_dec_bytes,
)


def test_dec_floats_match_c3d_package_converter():
    rng = np.random.default_rng(0)
    values = (rng.normal(size=1000) * 10.0 ** rng.integers(-20, 20, size=1000)).astype(np.float32)
    words = np.frombuffer(float_to_dec_bytes(values.astype(np.float64)), "<u4")
    ref = np.array([c3d.c3d.DEC_to_IEEE(int(w)) for w in words])  # the c3d package's bit shuffle
    np.testing.assert_array_equal(dec_to_float64(words), ref)
    np.testing.assert_array_equal(dec_to_float64(words), values.astype(np.float64))


def test_dec_zero_and_reserved_operand():
    # exponent 0: zero when the sign is clear, the reserved operand (-> NaN) when set
    zero, reserved = 0x0000_0000, 0x0000_8000  # sign bit is bit 15 of the first word
    out = dec_to_float64(np.array([zero, reserved], dtype=np.uint32))
    assert out[0] == 0.0 and np.isnan(out[1])


def test_codecs_byte_order_of_each_processor():
    data = np.array([1.5, -2.0])
    for proc, dtype in [(PROCESSOR_INTEL, "<f4"), (PROCESSOR_MIPS, ">f4")]:
        codec = Codec(proc)
        assert codec.float_bytes(data) == data.astype(dtype).tobytes()
        np.testing.assert_array_equal(codec.floats(codec.float_bytes(data)), data)
    dec = Codec(PROCESSOR_DEC)
    np.testing.assert_array_equal(dec.floats(dec.float_bytes(data)), data)
    assert Codec(PROCESSOR_MIPS).ints(b"\x01\x00", 2).tolist() == [256]
    assert Codec(PROCESSOR_DEC).ints(b"\x01\x00", 2).tolist() == [1]
