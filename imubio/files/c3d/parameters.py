"""The parameter section of a C3D file: ``{GROUP: {NAME: Param}}`` with typed getters.

The section starts with a 4-byte header (byte 3: the section's length in
512-byte blocks, byte 4: the processor type), then group and parameter records,
each pointing to the next by a byte offset; an offset of 0 ends the section.
The parser is tolerant where real files are irregular: duplicated groups and
parameters (the last one wins, with a note), and a section that runs on past
the block count it declares (see :func:`parse_parameters`).
"""

from __future__ import annotations

import struct
from dataclasses import dataclass

import numpy as np

from imubio.errors import C3DError
from imubio.files.c3d.codecs import Codec


@dataclass
class Param:
    """One raw C3D parameter: element size (-1 = char), dimensions, bytes."""

    bpe: int
    dims: tuple[int, ...]
    data: bytes
    desc: str = ""


def decode_text(raw: bytes) -> str:
    """Bytes of a C3D string to text (UTF-8, else Latin-1), NULs as blanks, stripped.

    Examples
    --------
    >>> decode_text(b"mm\\x00 "), decode_text("Hüfte".encode("latin-1"))
    ('mm', 'Hüfte')
    """
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return text.replace("\x00", " ").strip()


class Params:
    """The parameter section: ``{GROUP: {NAME: Param}}`` with typed getters."""

    def __init__(self, codec: Codec):
        self.codec = codec
        self.groups: dict[str, dict[str, Param]] = {}

    def get(self, key: str) -> Param | None:
        group, name = key.split(":")
        return self.groups.get(group, {}).get(name)

    def numbers(self, key: str, unsigned: bool = False) -> np.ndarray | None:
        """All elements as float64 (float or integer storage), None if absent."""
        p = self.get(key)
        if p is None:
            return None
        if p.bpe == 4:
            return self.codec.floats(p.data)
        if p.bpe in (1, 2):
            return self.codec.ints(p.data, p.bpe, unsigned).astype(np.float64)
        if p.bpe == -1:
            try:
                return np.array([float(decode_text(p.data))])
            except ValueError:
                return None
        return None

    def number(self, key: str, unsigned: bool = False) -> float | None:
        vals = self.numbers(key, unsigned)
        if vals is None or vals.size == 0 or not np.isfinite(vals[0]):
            return None
        return float(vals[0])

    def ints(self, key: str, unsigned: bool = False) -> np.ndarray | None:
        """Elements of a 1- or 2-byte integer parameter (floats are rounded)."""
        p = self.get(key)
        if p is None:
            return None
        if p.bpe in (1, 2):
            return self.codec.ints(p.data, p.bpe, unsigned)
        vals = self.numbers(key, unsigned)
        if vals is None:
            return None
        with np.errstate(invalid="ignore"):
            return np.clip(np.nan_to_num(vals), -2**62, 2**62).round().astype(np.int64)

    def strings(self, key: str) -> list[str] | None:
        """A character parameter as its strings (dims: width, count...), None if absent."""
        p = self.get(key)
        if p is None or p.bpe != -1:
            return None
        if len(p.dims) <= 1:
            return [decode_text(p.data)] if p.data else []
        width = p.dims[0]
        count = int(np.prod(p.dims[1:]))
        if width == 0:
            return [""] * count
        return [decode_text(p.data[i * width:(i + 1) * width]) for i in range(count)]

    def string(self, key: str) -> str | None:
        vals = self.strings(key)
        if vals is None:
            return None
        return " ".join(v for v in vals if v)

    def labels(self, group: str, name: str) -> list[str]:
        """LABELS, then LABELS2, LABELS3, ... concatenated (files with > 255 labels)."""
        out = list(self.strings(f"{group}:{name}") or [])
        k = 2
        while self.get(f"{group}:{name}{k}") is not None:
            out += self.strings(f"{group}:{name}{k}") or []
            k += 1
        return out


def parse_parameters(section: bytes, codec: Codec, notes: list[str],  # noqa: C901 (each defect of a record named)
                     declared_bytes: int | None = None) -> Params:
    """Walk the parameter records of ``section`` (which starts with its 4-byte header).

    Parameters
    ----------
    section : bytes
        The parameter section as far as it can reach: up to the data
        section's first block, or the declared block count if that is longer.
    codec : Codec
        Byte order of the file.
    notes : list of str
        Recoverable defects are appended here.
    declared_bytes : int, optional
        Length the section's header declares (blocks × 512). Records that run
        past it are read (ezc3d and ``c3d`` do the same) and noted once.

    Returns
    -------
    Params

    Raises
    ------
    C3DError
        A record is cut short or malformed (the message names the parameter).

    Examples
    --------
    >>> group = b"\\x05\\xffPOINT\\x03\\x00\\x00"  # name, id -1, offset 3, no description
    >>> rate = b"\\x04\\x01RATE\\x00\\x00\\x04\\x00" + b"\\x00\\x00\\xc8\\x42\\x00"  # last: float 100
    >>> params = parse_parameters(b"\\x01\\x50\\x01\\x54" + group + rate, Codec(84), [])
    >>> params.number("POINT:RATE")
    100.0
    """
    params = Params(codec)
    group_names: dict[int, str] = {}
    records: list[tuple[int, str, Param]] = []
    end = len(section)
    pos = 4
    reached = 0
    seen_groups: dict[str, int] = {}
    while pos + 2 <= end:
        n_chars = struct.unpack_from("b", section, pos)[0]
        gid = struct.unpack_from("b", section, pos + 1)[0]
        if n_chars == 0 or gid == 0:
            break
        n_chars = abs(n_chars)
        name_end = pos + 2 + n_chars
        if name_end + 2 > end:
            break
        name = decode_text(section[pos + 2:name_end]).upper()
        offset = struct.unpack_from(codec.endian + "h", section, name_end)[0]
        body_start = name_end + 2
        if offset == 0:
            nxt = end
        elif offset < 2:
            raise C3DError(f"parameter {name!r}: offset to next record is {offset}, expected ≥ 2")
        else:
            nxt = min(name_end + offset, end)
        body = section[body_start:nxt]
        if gid < 0:
            if name in seen_groups and seen_groups[name] != -gid:
                notes.append(f"group {name} is defined twice (ids {seen_groups[name]} and {-gid}); "
                             "their parameters are merged")
            seen_groups[name] = -gid
            group_names[-gid] = name
            reached = max(reached, body_start + 1 + (body[0] if body else 0))
        else:
            if len(body) < 2:
                raise C3DError(f"parameter {name!r} is cut short ({len(body)} bytes of description)")
            bpe = struct.unpack_from("b", body, 0)[0]
            ndim = body[1]
            dims = tuple(body[2:2 + ndim])
            if len(dims) != ndim:
                raise C3DError(f"parameter {name!r} is cut short in its dimensions")
            if bpe not in (-1, 1, 2, 4, 8):
                raise C3DError(f"parameter {name!r} has element size {bpe}, expected -1, 1, 2 or 4")
            nbytes = int(np.prod(dims, dtype=np.int64)) * abs(bpe) if ndim else abs(bpe)
            data = body[2 + ndim:2 + ndim + nbytes]
            if len(data) < nbytes:
                raise C3DError(
                    f"parameter {name!r} declares {nbytes} bytes of data but only {len(data)} are "
                    "stored before the data section"
                )
            rest = body[2 + ndim + nbytes:]
            desc = decode_text(rest[1:1 + rest[0]]) if rest else ""
            reached = max(reached, body_start + 2 + ndim + nbytes)
            records.append((gid, name, Param(bpe, dims, bytes(data), desc)))
        if nxt <= pos:
            break
        pos = nxt
    if declared_bytes is not None and reached > declared_bytes:
        notes.append(f"the parameter section runs to byte {reached}, past the {declared_bytes} bytes "
                     f"({declared_bytes // 512} block(s)) its header declares; its parameters "
                     "were read up to the data section")
    for gid, name, p in records:
        gname = group_names.get(gid, f"GROUP{gid}")
        group = params.groups.setdefault(gname, {})
        if name in group:
            notes.append(f"parameter {gname}:{name} appears twice; the last one is used")
        group[name] = p
    for gname in group_names.values():
        params.groups.setdefault(gname, {})
    return params
