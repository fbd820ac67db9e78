"""What a C3D file's 512-byte header and its parameter section claim: the fields the reader uses,
where the data section starts, and every frame count the file states (they may disagree).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

from imubio.errors import C3DError
from imubio.files.c3d.codecs import PROCESSOR_NAMES, Codec
from imubio.files.c3d.parameters import Params, parse_parameters


def c3d_failure(path: Path, what: str) -> C3DError:
    """The error for a file that cannot be read: its path, then what is wrong."""
    return C3DError(f"{path}: {what}")


@dataclass
class Header:
    """The fields of the 512-byte header the reader uses."""

    raw: bytes
    param_block: int
    processor: int
    section_blocks: int  # byte 3 of the parameter section
    point_count: int
    analog_count: int  # analog words per frame
    first: int
    last: int
    scale: float
    data_block: int
    apf: int  # analog samples per frame
    rate: float


def read_header(fh, path: Path, size: int) -> Header:
    """The fields of the 512-byte header (refusing a file too short, or not C3D by its magic byte)."""
    raw = fh.read(512)
    if len(raw) < 512:
        raise c3d_failure(path, f"file is {size} bytes, shorter than the 512-byte C3D header")
    param_block, magic = raw[0], raw[1]
    if magic != 0x50:
        raise c3d_failure(path, f"second byte is {magic}, not 80 (0x50): not a C3D file")
    if param_block < 1:
        raise c3d_failure(path, "header points to parameter block 0 (must be ≥ 1)")
    fh.seek((param_block - 1) * 512)
    phead = fh.read(4)
    if len(phead) < 4:
        raise c3d_failure(path, f"parameter section (block {param_block}) lies beyond the end of the file")
    processor = phead[3]
    if processor not in PROCESSOR_NAMES:
        raise c3d_failure(path, f"processor type byte is {processor}, expected 84 (Intel), 85 (DEC) "
                          "or 86 (SGI/MIPS)")
    codec = Codec(processor)
    e = codec.endian
    point_count, analog_count, first, last, _gap = struct.unpack_from(e + "5H", raw, 2)
    data_block, apf = struct.unpack_from(e + "2H", raw, 16)
    return Header(raw=raw, param_block=param_block, processor=processor, section_blocks=phead[2],
                   point_count=point_count, analog_count=analog_count, first=first, last=last,
                   scale=float(codec.floats(raw[12:16])[0]), data_block=data_block, apf=apf,
                   rate=float(codec.floats(raw[20:24])[0]))


def read_parameter_section(fh, head: Header, codec: Codec, size: int, notes: list[str]) -> Params:
    """The parameter section, read up to the data section when it runs past its block count.

    Files from several systems declare fewer blocks (byte 3 of the section)
    than their parameters fill; the parameters then run on up to the data
    section's first block, which ezc3d and ``c3d`` read as parameters too.
    """
    to_data = head.data_block - head.param_block if head.data_block > head.param_block else 0
    declared = head.section_blocks
    n_blocks = max(declared, to_data)
    if n_blocks == 0:
        raise C3DError("parameter section has 0 blocks and the header gives no data block "
                       "to bound it")
    start = (head.param_block - 1) * 512
    fh.seek(start)
    section = fh.read(min(n_blocks * 512, max(0, size - start)))
    return parse_parameters(section, codec, notes,
                            declared_bytes=declared * 512 if declared else None)


def data_offset(params: Params, head: Header, notes: list[str], path: Path) -> int:
    """Byte offset of the data section (header block, else POINT:DATA_START)."""
    data_block = head.data_block
    ds = params.ints("POINT:DATA_START", unsigned=True)
    if data_block == 0 and ds is not None and ds.size:
        data_block = int(ds[0])
    elif ds is not None and ds.size and int(ds[0]) != data_block:
        notes.append(f"header data block {data_block} differs from POINT:DATA_START {int(ds[0])}; "
                     "the header is used")
    if data_block <= head.param_block:
        raise c3d_failure(path, f"data section (block {data_block}) starts before the end of the "
                          f"parameter section (block {head.param_block})")
    return (data_block - 1) * 512


def frame_claims(params: Params, head: Header, notes: list[str]) -> tuple[int, list[int]]:
    """First frame number and every frame count the header and parameters claim."""

    def words32(w):
        if w is None or w.size == 0:
            return None
        return int(w[0]) + (int(w[1]) * 65536 if w.size > 1 else 0)

    t_start = words32(params.ints("TRIAL:ACTUAL_START_FIELD", unsigned=True))
    t_end = words32(params.ints("TRIAL:ACTUAL_END_FIELD", unsigned=True))
    first_frame = head.first
    if first_frame in (0, 65535) and t_start:
        first_frame = t_start
    if first_frame < 1:
        notes.append("first frame is 0; taken as 1")
        first_frame = 1
    claims: list[int] = []
    if head.last >= head.first:
        claims.append(head.last - head.first + 1)
    if t_start is not None and t_end is not None and t_end >= t_start:
        claims.append(t_end - t_start + 1)
    for key in ("POINT:FRAMES", "POINT:LONG_FRAMES"):
        v = params.number(key, unsigned=True)
        if v is not None and v >= 0:
            claims.append(int(min(v, 2**62)))
    return first_frame, claims
