"""Processor formats of C3D files: byte order and float format of each.

A C3D file says in byte 4 of its parameter section which processor wrote it:
84 Intel (PC, little-endian IEEE), 85 DEC (VAX F-float, little-endian 16-bit
words) or 86 SGI/MIPS (big-endian IEEE). Integers are two's complement in the
file's byte order; DEC integers are little-endian.
"""

from __future__ import annotations

import numpy as np

PROCESSOR_INTEL = 84
PROCESSOR_DEC = 85
PROCESSOR_MIPS = 86
PROCESSOR_NAMES = {
    PROCESSOR_INTEL: "Intel (PC)",
    PROCESSOR_DEC: "DEC (VAX)",
    PROCESSOR_MIPS: "SGI/MIPS (big-endian)",
}


def dec_to_float64(words: np.ndarray) -> np.ndarray:
    """DEC (VAX F-float) 32-bit words, read little-endian, to float64.

    A VAX F-float is stored as two little-endian 16-bit words, the high word
    (sign, 8-bit exponent, top 7 fraction bits) first; its value is
    ``0.1f × 2^(e-128)`` = ``1.f × 2^(e-129)``, i.e. the IEEE single with the
    words swapped, divided by 4. Exponent 0 is zero (or a reserved operand,
    returned as NaN); exponent 255 is a finite number, beyond the IEEE single range.

    Parameters
    ----------
    words : ndarray of uint32, any shape
        The raw 32-bit words, as read little-endian.

    Returns
    -------
    ndarray of float64, same shape

    Examples
    --------
    >>> import numpy as np
    >>> dec_to_float64(np.frombuffer(float_to_dec_bytes(np.array([1.5, -0.25])), "<u4"))
    array([ 1.5 , -0.25])
    """
    u = np.asarray(words, dtype=np.uint32)
    swapped = (u << np.uint32(16)) | (u >> np.uint32(16))
    out = swapped.view(np.float32).astype(np.float64) * 0.25
    exp = (swapped >> np.uint32(23)) & np.uint32(0xFF)
    special = (exp == 0) | (exp == 255)
    if special.any():
        s = swapped[special]
        sign = (s >> np.uint32(31)).astype(bool)
        e = ((s >> np.uint32(23)) & np.uint32(0xFF)).astype(np.int64)
        frac = (s & np.uint32(0x7FFFFF)) | np.uint32(0x800000)
        val = np.ldexp(frac.astype(np.float64), (e - 129 - 23).astype(np.int32))
        val = np.where(sign, -val, val)
        val = np.where(e == 0, np.where(sign, np.nan, 0.0), val)
        out[special] = val
    return out


def float_to_dec_bytes(values: np.ndarray) -> bytes:
    """Float values to DEC F-float bytes (inverse of :func:`dec_to_float64`)."""
    with np.errstate(over="ignore", invalid="ignore"):
        ieee = (np.asarray(values, dtype=np.float64) * 4.0).astype("<f4")
    u = ieee.view("<u4")
    swapped = (u << np.uint32(16)) | (u >> np.uint32(16))
    return swapped.astype("<u4").tobytes()


class Codec:
    """Byte order and float format of one processor type.

    Parameters
    ----------
    processor : {84, 85, 86}
        Intel, DEC or SGI/MIPS.

    Examples
    --------
    >>> Codec(PROCESSOR_MIPS).floats(b"\\x3f\\x80\\x00\\x00")
    array([1.])
    """

    def __init__(self, processor: int):
        self.processor = processor
        self.endian = ">" if processor == PROCESSOR_MIPS else "<"
        self.is_dec = processor == PROCESSOR_DEC

    def floats(self, data: bytes) -> np.ndarray:
        n = len(data) // 4
        if self.is_dec:
            return dec_to_float64(np.frombuffer(data, dtype="<u4", count=n))
        return np.frombuffer(data, dtype=self.endian + "f4", count=n).astype(np.float64)

    def float_bytes(self, values) -> bytes:
        if self.is_dec:
            return float_to_dec_bytes(values)
        return np.asarray(values, dtype=self.endian + "f4").tobytes()

    def ints(self, data: bytes, size: int, unsigned: bool = False) -> np.ndarray:
        kind = "u" if unsigned else "i"
        n = len(data) // size
        dt = np.dtype(f"{self.endian}{kind}{size}") if size > 1 else np.dtype(f"{kind}1")
        return np.frombuffer(data, dtype=dt, count=n).astype(np.int64)

    def int_bytes(self, values, size: int = 2, unsigned: bool = False) -> bytes:
        kind = "u" if unsigned else "i"
        return np.asarray(values, dtype=f"{self.endian}{kind}{size}").tobytes()
