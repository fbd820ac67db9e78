"""C3D files, IMU CSV tables and the :class:`Trial` record.

Every array is time-first. Marker positions are in metres in the lab frame G
of the optical system, shape ``(N, M, 3)``; a missing marker sample is NaN.
Analog channels are in the physical units the file states (volts for the
suite's own files), shape ``(N_a, C)``.

Reading. The 512-byte header and the parameter section are parsed here with a
tolerant parser that follows the C3D specification (Motion Lab Systems, "The
C3D File Format User Guide") and the behaviour of the ``c3d`` and ``ezc3d``
packages, which the tests use as independent readers. ``c3d.Reader`` itself is
not used to parse: it asserts header/parameter consistency and rejects scalar
ANALOG:SCALE and duplicated parameters, all of which occur in files from real
labs (``c3d`` 0.6.0 raises AssertionError on the Optotrak sample of the test
suite). The data section is then read in one vectorised call, about two
orders of magnitude faster than iterating frames (see ``benchmarks/bench_c3d.py``).

Writing. :func:`write_c3d` builds the file with ``c3d.Writer`` (Intel, float
storage) and sets ANALOG:SCALE (1), ANALOG:OFFSET (0), ANALOG:GEN_SCALE (1),
UNITS, LABELS and DESCRIPTIONS explicitly (left to itself the Writer writes
empty SCALE/OFFSET, on which ezc3d fails), so both ``ezc3d`` and ``c3d`` read
the file back with the same values. The bytes depend only on the trial (no
timestamps), so a dataset regenerates byte for byte. The few trials
``c3d.Writer`` 0.6.0 cannot write (no frames; rates whose float32 ratio is not
exact) are encoded by :func:`_encode_c3d`, which also makes the processor
formats and malformed variants the tests need.
"""

from __future__ import annotations

import math
import os
import struct
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable, Sequence

import numpy as np

from imubio.errors import C3DError, C3DWarning, CSVError, LabelError

__all__ = ["Trial", "read_c3d", "write_c3d", "read_imu_csv", "inspect_report"]

PROCESSOR_INTEL = 84
PROCESSOR_DEC = 85
PROCESSOR_MIPS = 86
_PROCESSOR_NAMES = {
    PROCESSOR_INTEL: "Intel (PC)",
    PROCESSOR_DEC: "DEC (VAX)",
    PROCESSOR_MIPS: "SGI/MIPS (big-endian)",
}

#: metres per unit of POINT:UNITS (lower-case, stripped)
_UNIT_TO_M = {
    "mm": 1e-3,
    "millimeters": 1e-3,
    "millimetres": 1e-3,
    "cm": 1e-2,
    "dm": 1e-1,
    "m": 1.0,
    "meters": 1.0,
    "metres": 1.0,
    "in": 0.0254,
    "inch": 0.0254,
    "inches": 0.0254,
    "ft": 0.3048,
}

_MAX_LABELS = 255  # one LABELS parameter holds at most 255 strings (dimension byte)


# --------------------------------------------------------------------------- Trial


@dataclass(repr=False, eq=False)
class Trial:
    """One recording: marker trajectories and analog channels of a C3D file.

    Parameters
    ----------
    points : ndarray, shape (N, M, 3)
        Marker positions in the lab frame G [m]; NaN where a marker is not seen.
    point_labels : list of str, length M
        Marker labels (stripped).
    point_rate : float
        Marker sampling rate [Hz].
    analogs : ndarray, shape (N_a, C)
        Analog samples in the physical units of ``analog_units`` (after the
        file's offset, scale and general scale).
    analog_labels : list of str, length C
        Analog channel labels (stripped).
    analog_units : list of str, length C
        Unit of each analog channel as the file states it (``"V"``, ``"N"``, ...).
    analog_rate : float
        Analog sampling rate [Hz], an integer multiple of ``point_rate`` when
        there are analog channels.
    first_frame : int, default 1
        Number of the first frame, 1-based as in C3D.
    events : list of (str, float), optional
        Event label and time [s], on the same time base as :attr:`point_time`.
    manufacturer : str, optional
        The system that wrote the file (MANUFACTURER group), "" when unknown.
    source : str, optional
        Path the trial was read from, "" when built in memory.

    Notes
    -----
    A trial may have zero markers (M = 0, analog-only) or zero analog channels
    (C = 0). With analog channels, ``N_a = N * analog_rate / point_rate``.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> trial = Trial(points=rng.normal(size=(4, 2, 3)), point_labels=["A", "B"],
    ...               point_rate=100.0, analogs=np.zeros((20, 1)), analog_labels=["EMG"],
    ...               analog_units=["V"], analog_rate=500.0)
    >>> trial.marker("B").shape, trial.analog_time[:3]
    ((4, 3), array([0.   , 0.002, 0.004]))
    """

    points: np.ndarray
    point_labels: list[str]
    point_rate: float
    analogs: np.ndarray
    analog_labels: list[str]
    analog_units: list[str]
    analog_rate: float
    first_frame: int = 1
    events: list[tuple[str, float]] = field(default_factory=list)
    manufacturer: str = ""
    source: str = ""

    def __post_init__(self) -> None:
        self.points = np.asarray(self.points, dtype=np.float64)
        self.analogs = np.asarray(self.analogs, dtype=np.float64)
        if self.points.ndim != 3 or self.points.shape[2] != 3:
            raise C3DError(
                f"Trial: points has shape {self.points.shape}, expected (N, M, 3) "
                "(time, marker, xyz in metres)"
            )
        if self.analogs.ndim != 2:
            raise C3DError(
                f"Trial: analogs has shape {self.analogs.shape}, expected (N_a, C) "
                "(time, channel)"
            )
        self.point_labels = [str(s).strip() for s in self.point_labels]
        self.analog_labels = [str(s).strip() for s in self.analog_labels]
        self.analog_units = [str(s).strip() for s in self.analog_units]
        if len(self.point_labels) != self.points.shape[1]:
            raise LabelError(
                f"Trial: {len(self.point_labels)} point labels for "
                f"{self.points.shape[1]} markers; give one label per marker"
            )
        n_ch = self.analogs.shape[1]
        if len(self.analog_labels) != n_ch or len(self.analog_units) != n_ch:
            raise LabelError(
                f"Trial: {len(self.analog_labels)} analog labels and "
                f"{len(self.analog_units)} units for {n_ch} channels; give one of each per channel"
            )
        self.point_rate = float(self.point_rate)
        self.analog_rate = float(self.analog_rate)
        self.first_frame = int(self.first_frame)
        self.events = [(str(lab), float(t)) for lab, t in self.events]

    def __repr__(self) -> str:
        return (
            f"Trial({self.points.shape[0]} frames, {len(self.point_labels)} markers at "
            f"{self.point_rate:g} Hz, {len(self.analog_labels)} analog channels at "
            f"{self.analog_rate:g} Hz, source={self.source!r})"
        )

    @property
    def n_frames(self) -> int:
        """Number of marker frames N."""
        return int(self.points.shape[0])

    @property
    def point_time(self) -> np.ndarray:
        """Time of each marker frame [s], shape (N,), from ``(first_frame - 1) / point_rate``."""
        return (self.first_frame - 1 + np.arange(self.points.shape[0])) / self.point_rate

    @property
    def analog_time(self) -> np.ndarray:
        """Time of each analog sample [s], shape (N_a,), from ``(first_frame - 1) / point_rate``."""
        t0 = (self.first_frame - 1) / self.point_rate
        if self.analogs.shape[0] == 0:
            return np.zeros(0)
        return t0 + np.arange(self.analogs.shape[0]) / self.analog_rate

    def _index(self, label: str, labels: list[str], kind: str) -> int:
        try:
            return labels.index(label)
        except ValueError:
            pass
        where = self.source or "this trial"
        have = ", ".join(labels) if labels else "none"
        hint = [s for s in labels if s.lower() == str(label).strip().lower()]
        extra = f" (did you mean {hint[0]!r}? labels are case-sensitive)" if hint else ""
        raise LabelError(
            f"{kind} {label!r} not in {where}{extra}; it has {len(labels)} {kind}s: {have}"
        ) from None

    def marker(self, label: str) -> np.ndarray:
        """Trajectory of one marker.

        Parameters
        ----------
        label : str
            Marker label, exactly as in :attr:`point_labels`.

        Returns
        -------
        ndarray, shape (N, 3)
            Position in G [m]; NaN where the marker is not seen.

        Raises
        ------
        LabelError
            The trial has no such marker; the message lists those it has.
        """
        return self.points[:, self._index(label, self.point_labels, "marker"), :]

    def markers(self, labels: Sequence[str]) -> np.ndarray:
        """Trajectories of several markers, shape (N, K, 3) [m], in the order asked."""
        idx = [self._index(lab, self.point_labels, "marker") for lab in labels]
        return self.points[:, idx, :]

    def analog(self, label: str) -> np.ndarray:
        """One analog channel, shape (N_a,), in its unit (see :attr:`analog_units`).

        Raises
        ------
        LabelError
            The trial has no such channel; the message lists those it has.
        """
        return self.analogs[:, self._index(label, self.analog_labels, "analog channel")]

    def analogs_of(self, labels: Sequence[str]) -> np.ndarray:
        """Several analog channels, shape (N_a, K), in the order asked."""
        idx = [self._index(lab, self.analog_labels, "analog channel") for lab in labels]
        return self.analogs[:, idx]


# ------------------------------------------------------------------ binary helpers


def _dec_to_float64(words: np.ndarray) -> np.ndarray:
    """DEC (VAX F-float) 32-bit words, read little-endian, to float64.

    A VAX F-float is stored as two little-endian 16-bit words, the high word
    (sign, 8-bit exponent, top 7 fraction bits) first; its value is
    ``0.1f × 2^(e-128)`` = ``1.f × 2^(e-129)``, i.e. the IEEE single with the
    words swapped, divided by 4. Exponent 0 is zero (or a reserved operand,
    returned as NaN); exponent 255 is a finite number, beyond the IEEE single range.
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


def _float_to_dec_bytes(values: np.ndarray) -> bytes:
    """float values to DEC F-float bytes (inverse of :func:`_dec_to_float64`)."""
    with np.errstate(over="ignore", invalid="ignore"):
        ieee = (np.asarray(values, dtype=np.float64) * 4.0).astype("<f4")
    u = ieee.view("<u4")
    swapped = (u << np.uint32(16)) | (u >> np.uint32(16))
    return swapped.astype("<u4").tobytes()


class _Codec:
    """Byte order and float format of one processor type."""

    def __init__(self, processor: int):
        self.processor = processor
        self.endian = ">" if processor == PROCESSOR_MIPS else "<"
        self.is_dec = processor == PROCESSOR_DEC

    def floats(self, data: bytes) -> np.ndarray:
        n = len(data) // 4
        if self.is_dec:
            return _dec_to_float64(np.frombuffer(data, dtype="<u4", count=n))
        return np.frombuffer(data, dtype=self.endian + "f4", count=n).astype(np.float64)

    def float_bytes(self, values) -> bytes:
        if self.is_dec:
            return _float_to_dec_bytes(values)
        return np.asarray(values, dtype=self.endian + "f4").tobytes()

    def ints(self, data: bytes, size: int, unsigned: bool = False) -> np.ndarray:
        kind = "u" if unsigned else "i"
        n = len(data) // size
        dt = np.dtype(f"{self.endian}{kind}{size}") if size > 1 else np.dtype(f"{kind}1")
        return np.frombuffer(data, dtype=dt, count=n).astype(np.int64)

    def int_bytes(self, values, size: int = 2, unsigned: bool = False) -> bytes:
        kind = "u" if unsigned else "i"
        return np.asarray(values, dtype=f"{self.endian}{kind}{size}").tobytes()


@dataclass
class _Param:
    """One raw C3D parameter: element size (-1 = char), dimensions, bytes."""

    bpe: int
    dims: tuple[int, ...]
    data: bytes
    desc: str = ""


def _decode_text(raw: bytes) -> str:
    try:
        text = raw.decode("utf-8")
    except UnicodeDecodeError:
        text = raw.decode("latin-1")
    return text.replace("\x00", " ").strip()


class _Params:
    """The parameter section: ``{GROUP: {NAME: _Param}}`` with typed getters."""

    def __init__(self, codec: _Codec):
        self.codec = codec
        self.groups: dict[str, dict[str, _Param]] = {}

    def get(self, key: str) -> _Param | None:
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
                return np.array([float(_decode_text(p.data))])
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
        return None if vals is None else np.nan_to_num(vals).round().astype(np.int64)

    def strings(self, key: str) -> list[str] | None:
        p = self.get(key)
        if p is None or p.bpe != -1:
            return None
        if len(p.dims) <= 1:
            return [_decode_text(p.data)] if p.data else []
        width = p.dims[0]
        count = int(np.prod(p.dims[1:]))
        if width == 0:
            return [""] * count
        return [_decode_text(p.data[i * width:(i + 1) * width]) for i in range(count)]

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


def _parse_parameters(section: bytes, codec: _Codec, notes: list[str]) -> _Params:
    """Walk the parameter records (section starts with its 4-byte header)."""
    params = _Params(codec)
    group_names: dict[int, str] = {}
    records: list[tuple[int, str, _Param]] = []
    end = len(section)
    pos = 4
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
        name = _decode_text(section[pos + 2:name_end]).upper()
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
                    f"parameter {name!r} declares {nbytes} bytes of data but only {len(data)} are stored"
                )
            rest = body[2 + ndim + nbytes:]
            desc = _decode_text(rest[1:1 + rest[0]]) if rest else ""
            records.append((gid, name, _Param(bpe, dims, bytes(data), desc)))
        if nxt <= pos:
            break
        pos = nxt
    for gid, name, p in records:
        gname = group_names.get(gid, f"GROUP{gid}")
        group = params.groups.setdefault(gname, {})
        if name in group:
            notes.append(f"parameter {gname}:{name} appears twice; the last one is used")
        group[name] = p
    for gname in group_names.values():
        params.groups.setdefault(gname, {})
    return params


# ----------------------------------------------------------------------- reading


@dataclass
class _Meta:
    """What inspect reports besides the Trial."""

    processor: int
    is_float: bool
    point_scale: float
    units: str
    frames_claimed: int
    notes: list[str]
    file_size: int


def _fail(path: Path, what: str) -> C3DError:
    return C3DError(f"{path}: {what}")


def read_c3d(path: str | os.PathLike) -> Trial:
    """Read a C3D file into a :class:`Trial` (markers in metres, gaps as NaN).

    Parameters
    ----------
    path : str or path-like
        The ``.c3d`` file: Intel (PC), DEC (VAX) or SGI/MIPS processor format,
        integer or float storage.

    Returns
    -------
    Trial
        ``points`` (N, M, 3) [m], converted from POINT:UNITS (mm, cm, m, in);
        NaN where the file marks a sample invalid (negative residual word) or
        stores a non-finite coordinate. ``analogs`` (N_a, C) in physical units,
        ``(raw - ANALOG:OFFSET) * ANALOG:SCALE * ANALOG:GEN_SCALE`` (a scalar or
        short ANALOG:SCALE applies to every / pads with 1). Events from the
        EVENT group (times [s]; header events when the group is absent).

    Raises
    ------
    C3DError
        The file is missing, is not C3D, or is damaged beyond recovery; the
        message names the file and the defect.

    Warns
    -----
    C3DWarning
        A recoverable defect: the data section is shorter than the header
        claims (the frames that are there are read), parameters disagree with
        the header, a parameter is duplicated, POINT:UNITS is missing.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> rng = np.random.default_rng(1)
    >>> pts = rng.normal(size=(10, 2, 3)); pts[3, 0] = np.nan
    >>> trial = Trial(pts, ["RTH1", "RTH2"], 100.0, rng.normal(size=(50, 1)),
    ...               ["IMU_AX"], ["V"], 500.0)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     _ = write_c3d(Path(tmp) / "t.c3d", trial, units="m")
    ...     back = read_c3d(Path(tmp) / "t.c3d")
    >>> back.points.shape, bool(np.isnan(back.marker("RTH1")[3]).all())
    ((10, 2, 3), True)
    >>> bool(np.allclose(back.points, pts, atol=1e-6, equal_nan=True))
    True
    """
    trial, meta = _read(Path(path))
    for note in meta.notes:
        warnings.warn(C3DWarning(f"{path}: {note}"), stacklevel=2)
    return trial


def _read(path: Path) -> tuple[Trial, _Meta]:
    try:
        return _read_unguarded(path)
    except C3DError as err:
        msg = str(err)
        if not msg.startswith(str(path)):
            raise _fail(path, msg) from None
        raise
    except (AssertionError, struct.error, ValueError, IndexError, KeyError, TypeError,
            UnicodeDecodeError, OverflowError, ZeroDivisionError, MemoryError) as err:
        raise _fail(path, f"cannot be read as C3D ({type(err).__name__}: {err})") from err


def _read_unguarded(path: Path) -> tuple[Trial, _Meta]:
    if not path.is_file():
        raise _fail(path, "no such file")
    size = path.stat().st_size
    notes: list[str] = []
    with open(path, "rb") as fh:
        head = fh.read(512)
        if len(head) < 512:
            raise _fail(path, f"file is {size} bytes, shorter than the 512-byte C3D header")
        param_block, magic = head[0], head[1]
        if magic != 0x50:
            raise _fail(path, f"second byte is {magic}, not 80 (0x50): not a C3D file")
        if param_block < 1:
            raise _fail(path, "header points to parameter block 0 (must be ≥ 1)")
        fh.seek((param_block - 1) * 512)
        phead = fh.read(4)
        if len(phead) < 4:
            raise _fail(path, f"parameter section (block {param_block}) lies beyond the end of the file")
        n_blocks, processor = phead[2], phead[3]
        if processor not in _PROCESSOR_NAMES:
            raise _fail(path, f"processor type byte is {processor}, expected 84 (Intel), 85 (DEC) or 86 (SGI/MIPS)")
        codec = _Codec(processor)
        e = codec.endian
        (point_count, analog_count, h_first, h_last, _gap) = struct.unpack_from(e + "5H", head, 2)
        h_scale = float(codec.floats(head[12:16])[0])
        h_data_block, h_apf = struct.unpack_from(e + "2H", head, 16)
        h_rate = float(codec.floats(head[20:24])[0])

        h_section_blocks = h_data_block - param_block if h_data_block > param_block else 0
        if n_blocks == 0:
            n_blocks = h_section_blocks
        if n_blocks == 0:
            raise _fail(path, "parameter section has 0 blocks")
        fh.seek((param_block - 1) * 512)
        section = fh.read(n_blocks * 512)
        params = _parse_parameters(section, codec, notes)

        # ---- layout
        p_used = params.ints("POINT:USED", unsigned=True)
        n_points = int(p_used[0]) if p_used is not None and p_used.size else point_count
        if p_used is not None and p_used.size and n_points != point_count:
            notes.append(f"header says {point_count} points, POINT:USED {n_points}; POINT:USED is used")

        scale = params.number("POINT:SCALE")
        if scale is None or scale == 0:
            scale = h_scale
        if not math.isfinite(scale):
            raise _fail(path, f"POINT:SCALE is {scale}; expected a finite number (negative = float storage)")
        is_float = scale < 0
        if not is_float and scale == 0 and n_points > 0:
            raise _fail(path, "POINT:SCALE and the header scale are both 0: integer coordinates cannot be scaled")
        word = 4 if is_float else 2

        point_rate = params.number("POINT:RATE")
        if point_rate is None or point_rate <= 0:
            point_rate = h_rate
        if not (math.isfinite(point_rate) and point_rate > 0):
            raise _fail(path, f"point rate is {point_rate} Hz (POINT:RATE and header); expected a positive rate")

        a_used = params.ints("ANALOG:USED", unsigned=True)
        if a_used is not None and a_used.size:
            n_analog = int(a_used[0])
        else:
            n_analog = analog_count // h_apf if h_apf else 0
        a_rate_param = params.number("ANALOG:RATE")
        apf_rate = None
        if a_rate_param is not None and a_rate_param > 0:
            ratio = a_rate_param / point_rate
            if abs(ratio - round(ratio)) < 1e-3 * max(1.0, ratio) and round(ratio) >= 1:
                apf_rate = int(round(ratio))
        if n_analog > 0:
            if apf_rate is not None and analog_count == n_analog * apf_rate:
                apf = apf_rate
            elif analog_count > 0 and analog_count % n_analog == 0:
                apf = analog_count // n_analog
                notes.append(
                    f"ANALOG:RATE ({a_rate_param} Hz) is not {apf} x POINT:RATE ({point_rate:g} Hz) "
                    f"as the header's {analog_count} analog words per frame imply; "
                    f"analog rate taken as {apf * point_rate:g} Hz"
                )
            elif apf_rate is not None:
                apf = apf_rate
                notes.append(
                    f"header says {analog_count} analog words per frame, which is not a multiple of "
                    f"ANALOG:USED = {n_analog}; using ANALOG:RATE/POINT:RATE = {apf_rate} samples per frame"
                )
            else:
                raise _fail(
                    path,
                    f"{analog_count} analog words per frame do not divide into ANALOG:USED = {n_analog} "
                    f"channels and ANALOG:RATE ({a_rate_param}) is not an integer multiple of "
                    f"POINT:RATE ({point_rate:g} Hz); the analog layout cannot be recovered",
                )
            analog_words = n_analog * apf
            analog_rate = apf * point_rate
        else:
            apf = apf_rate or h_apf
            analog_words = analog_count
            if analog_count:
                notes.append(f"header has {analog_count} analog words per frame but ANALOG:USED is 0; "
                             "they are skipped")
            analog_rate = float(a_rate_param) if a_rate_param else float(apf * point_rate)
        words_per_frame = 4 * n_points + analog_words
        frame_bytes = words_per_frame * word

        # ---- where the data starts, how many frames
        data_block = h_data_block
        ds = params.ints("POINT:DATA_START", unsigned=True)
        if data_block == 0 and ds is not None and ds.size:
            data_block = int(ds[0])
        elif ds is not None and ds.size and int(ds[0]) != data_block:
            notes.append(f"header data block {data_block} differs from POINT:DATA_START {int(ds[0])}; "
                         "the header is used")
        if data_block <= param_block:
            raise _fail(path, f"data section (block {data_block}) starts before the end of the "
                              f"parameter section (block {param_block})")
        data_start = (data_block - 1) * 512
        avail_bytes = max(0, size - data_start)

        first_frame = h_first
        trial_start = params.ints("TRIAL:ACTUAL_START_FIELD", unsigned=True)
        trial_end = params.ints("TRIAL:ACTUAL_END_FIELD", unsigned=True)

        def words32(w):
            if w is None or w.size == 0:
                return None
            return int(w[0]) + (int(w[1]) * 65536 if w.size > 1 else 0)

        t_start, t_end = words32(trial_start), words32(trial_end)
        if (first_frame in (0, 65535)) and t_start:
            first_frame = t_start
        if first_frame < 1:
            notes.append("first frame is 0; taken as 1")
            first_frame = 1
        claims: list[int] = []
        if h_last >= h_first:
            claims.append(h_last - h_first + 1)
        if t_start is not None and t_end is not None and t_end >= t_start:
            claims.append(t_end - t_start + 1)
        for key in ("POINT:FRAMES", "POINT:LONG_FRAMES"):
            p = params.get(key)
            if p is not None:
                v = params.number(key, unsigned=True)
                if v is not None and v >= 0:
                    claims.append(int(v))
        if frame_bytes == 0:
            n_frames = max(claims) if claims else 0
            avail = n_frames
        else:
            avail = avail_bytes // frame_bytes
            fitting = [c for c in claims if c <= avail]
            n_frames = max(fitting) if fitting else avail
        claimed = max(claims) if claims else n_frames
        if claimed > n_frames:
            if n_frames == 0:
                raise _fail(path, f"header claims {claimed} frames but the data section holds no "
                                  f"complete frame ({avail_bytes} bytes, {frame_bytes} per frame)")
            notes.append(f"header/parameters claim {claimed} frames but the data section holds "
                         f"{n_frames}; the {n_frames} stored frames are read")

        # ---- data section, one read
        fh.seek(data_start)
        count = n_frames * words_per_frame
        if is_float:
            dtype = np.dtype("<u4") if codec.is_dec else np.dtype(e + "f4")
        else:
            dtype = np.dtype(e + "i2")
        raw = np.fromfile(fh, dtype=dtype, count=count) if count else np.zeros(0, dtype)
        if raw.size < count:
            raise _fail(path, f"data section ended after {raw.size} of {count} words")

    frames = raw.reshape(n_frames, words_per_frame)
    if is_float and codec.is_dec:
        frames = _dec_to_float64(frames)

    # ---- points
    units = params.string("POINT:UNITS")
    if n_points and not units:
        notes.append("POINT:UNITS is missing; millimetres assumed (the C3D default)")
        units = "mm"
    units = (units or "mm").strip()
    try:
        unit_m = _UNIT_TO_M[units.lower()]
    except KeyError:
        raise _fail(path, f"POINT:UNITS is {units!r}; expected one of mm, cm, m, in — "
                          "convert the file to a length unit") from None
    pts = frames[:, :4 * n_points].reshape(n_frames, n_points, 4)
    resid = pts[:, :, 3]
    with np.errstate(invalid="ignore", over="ignore"):
        if is_float:
            invalid = ~(resid >= 0)  # negative (or NaN) residual word: invalid sample
            coords = pts[:, :, :3]
            if not coords.flags.writeable:
                coords = coords.copy()
            coords[invalid] = np.nan  # cheaper in the float32 words than after widening
            xyz = np.multiply(coords, unit_m, dtype=np.float64)
            # a stored non-finite coordinate invalidates the whole sample (as c3d
            # and ezc3d do); the float64 sum has no overflow on float32 values
            total = xyz[:, :, 0] + xyz[:, :, 1]
            total += xyz[:, :, 2]
            bad = ~np.isfinite(total)
            if bad.any():
                xyz[bad] = np.nan
        else:
            invalid = resid < 0
            xyz = np.multiply(pts[:, :, :3], float(np.float32(scale)) * unit_m, dtype=np.float64)
            xyz[invalid] = np.nan

    point_labels = params.labels("POINT", "LABELS")[:n_points]
    if len(point_labels) < n_points:
        if params.get("POINT:LABELS") is not None:
            notes.append(f"POINT:LABELS has {len(point_labels)} labels for {n_points} points; "
                         "the rest are named POINTnn")
        point_labels += [f"POINT{i + 1:02d}" for i in range(len(point_labels), n_points)]

    # ---- analogs
    unsigned = (params.string("ANALOG:FORMAT") or "").upper().startswith("UNSIGNED")
    if n_analog:
        an_raw = frames[:, 4 * n_points:4 * n_points + analog_words].reshape(n_frames * apf, n_analog)
    else:  # no channels: keep the sample count the analog rate implies, (N * apf, 0)
        per = analog_rate / point_rate
        n_a = n_frames * int(round(per)) if abs(per - round(per)) < 1e-3 else 0
        an_raw = np.zeros((n_a, 0))
    if not is_float and unsigned:
        an_raw = an_raw.view(np.uint16) if an_raw.dtype.itemsize == 2 else an_raw
    gen = params.number("ANALOG:GEN_SCALE")
    gen = 1.0 if gen is None else gen
    scales = _per_channel(params.numbers("ANALOG:SCALE"), n_analog, 1.0, "ANALOG:SCALE", notes)
    offsets = _per_channel(params.ints("ANALOG:OFFSET", unsigned=unsigned), n_analog, 0.0,
                           "ANALOG:OFFSET", notes)
    analogs = (an_raw.astype(np.float64) - offsets) * (scales * gen)

    analog_labels = params.labels("ANALOG", "LABELS")[:n_analog]
    if len(analog_labels) < n_analog:
        analog_labels += [f"ANALOG{i + 1:02d}" for i in range(len(analog_labels), n_analog)]
    analog_units = (params.labels("ANALOG", "UNITS") or [])[:n_analog]
    analog_units += [""] * (n_analog - len(analog_units))

    # ---- events, manufacturer
    events = _events(params, head, codec)
    manufacturer = " ".join(
        s for s in (params.string(f"MANUFACTURER:{k}") for k in ("COMPANY", "SOFTWARE", "VERSION_LABEL"))
        if s
    )

    trial = Trial(
        points=xyz, point_labels=point_labels, point_rate=float(point_rate),
        analogs=analogs, analog_labels=analog_labels, analog_units=analog_units,
        analog_rate=float(analog_rate), first_frame=int(first_frame), events=events,
        manufacturer=manufacturer, source=str(path),
    )
    meta = _Meta(processor=processor, is_float=is_float, point_scale=float(scale), units=units,
                 frames_claimed=int(claimed), notes=notes, file_size=size)
    return trial, meta


def _per_channel(values: np.ndarray | None, n: int, default: float, name: str,
                 notes: list[str]) -> np.ndarray:
    """Per-channel factor from a parameter that may be absent, scalar or short."""
    out = np.full(n, default, dtype=np.float64)
    if values is None or n == 0:
        return out
    values = np.asarray(values, dtype=np.float64).ravel()
    if values.size == 1 and n > 1:
        out[:] = values[0]
    elif values.size >= n:
        out[:] = values[:n]
    else:
        out[:values.size] = values
        if values.size:
            notes.append(f"{name} has {values.size} values for {n} channels; the rest are {default:g}")
    bad = ~np.isfinite(out)
    if bad.any():
        raise C3DError(f"{name} has non-finite values for channels {np.flatnonzero(bad).tolist()}")
    return out


def _events(params: _Params, head: bytes, codec: _Codec) -> list[tuple[str, float]]:
    """EVENT group (CONTEXTS + LABELS, TIMES as minutes, seconds); header events otherwise."""
    labels = params.strings("EVENT:LABELS")
    times = params.numbers("EVENT:TIMES")
    if labels is not None and times is not None:
        used = params.number("EVENT:USED")
        contexts = params.strings("EVENT:CONTEXTS") or []
        p = params.get("EVENT:TIMES")
        if p is not None and len(p.dims) >= 2 and p.dims[0] == 2:
            times = times.reshape(-1, 2)
            secs = times[:, 0] * 60.0 + times[:, 1]
        else:
            secs = times
        n = min(len(labels), len(secs))
        if used is not None:
            n = min(n, int(used))
        out = []
        for i in range(n):
            ctx = contexts[i] if i < len(contexts) else ""
            out.append(((f"{ctx} {labels[i]}").strip(), float(secs[i])))
        return sorted(out, key=lambda ev: ev[1])
    # header events (up to 18): times at 304, display flags at 376, labels at 396
    count = struct.unpack_from(codec.endian + "H", head, 300)[0]
    count = min(count, 18)
    if count == 0:
        return []
    secs = codec.floats(head[304:304 + 4 * count])
    out = []
    for i in range(count):
        if head[376 + i] and np.isfinite(secs[i]):
            out.append((_decode_text(head[396 + 4 * i:400 + 4 * i]), float(secs[i])))
    return sorted(out, key=lambda ev: ev[1])


# ----------------------------------------------------------------------- writing


class _ParamWriter:
    """Builds the parameter section: groups in order, each with its parameters."""

    def __init__(self, codec: _Codec):
        self.codec = codec
        self.groups: list[tuple[str, str, list[tuple[str, _Param]]]] = []

    def group(self, name: str, desc: str) -> list[tuple[str, _Param]]:
        items: list[tuple[str, _Param]] = []
        self.groups.append((name, desc, items))
        return items

    def floats(self, values, scalar: bool = False, desc: str = "") -> _Param:
        vals = np.atleast_1d(np.asarray(values, dtype=np.float64))
        dims = () if scalar else (vals.size,)
        return _Param(4, dims, self.codec.float_bytes(vals), desc)

    def floats2(self, values, desc: str = "") -> _Param:
        vals = np.asarray(values, dtype=np.float64)  # shape (k, rows) in C order = dims (rows, k)
        return _Param(4, (vals.shape[1], vals.shape[0]), self.codec.float_bytes(vals.ravel()), desc)

    def ints(self, values, scalar: bool = False, desc: str = "", unsigned: bool = False) -> _Param:
        vals = np.atleast_1d(np.asarray(values, dtype=np.int64))
        lo, hi = (0, 65535) if unsigned else (-32768, 32767)
        if vals.size and (vals.min() < lo or vals.max() > hi):
            raise C3DError(f"parameter value {vals.tolist()} does not fit a 16-bit integer")
        dims = () if scalar else (vals.size,)
        return _Param(2, dims, self.codec.int_bytes(vals, 2, unsigned), desc)

    @staticmethod
    def strings(values: Sequence[str], desc: str = "") -> _Param:
        enc = [v.encode("utf-8") for v in values]
        width = max([len(b) for b in enc] + [1])
        if width > 255:
            raise C3DError(f"a label or unit is {width} bytes long; C3D allows at most 255")
        data = b"".join(b.ljust(width, b" ") for b in enc)
        return _Param(-1, (width, len(enc)), data, desc)

    @staticmethod
    def string(value: str, desc: str = "") -> _Param:
        b = value.encode("utf-8")
        return _Param(-1, (len(b),), b, desc)

    def to_bytes(self, processor: int) -> bytes:
        e = self.codec.endian
        records: list[bytes] = []
        for gid, (gname, gdesc, items) in enumerate(self.groups, start=1):
            name = gname.encode()
            desc = gdesc.encode()
            body = struct.pack("B", len(desc)) + desc
            records.append(struct.pack("bb", len(name), -gid) + name + struct.pack(e + "h", 2 + len(body)) + body)
            for pname, p in items:
                name = pname.encode()
                desc = p.desc.encode()
                body = (struct.pack("bB", p.bpe, len(p.dims)) + bytes(p.dims) + p.data
                        + struct.pack("B", len(desc)) + desc)
                records.append(struct.pack("bb", len(name), gid) + name
                               + struct.pack(e + "h", 2 + len(body)) + body)
        # the last record's offset is 0: "end of the parameter section"
        last = bytearray(records[-1])
        n = last[0]
        struct.pack_into(e + "h", last, 2 + n, 0)
        records[-1] = bytes(last)
        payload = b"".join(records)
        n_blocks = -(-(4 + len(payload)) // 512)
        section = bytes([1, 0x50, n_blocks, processor]) + payload
        return section.ljust(512 * n_blocks, b"\x00")


def _check_writable(trial: Trial, units: str) -> tuple[int, int, int, int]:
    """Validate ``trial`` for writing; (frames, points, analog channels, analog samples per frame)."""
    if units not in ("mm", "m"):
        raise C3DError(f"units={units!r}; write_c3d writes POINT:UNITS 'mm' or 'm'")
    n_frames, n_points = trial.points.shape[:2]
    n_samples, n_analog = trial.analogs.shape
    if not (math.isfinite(trial.point_rate) and trial.point_rate > 0):
        raise C3DError(f"point_rate is {trial.point_rate} Hz; expected a positive rate")
    if n_analog == 0 and trial.analog_rate <= 0:
        apf = 0
    else:
        ratio = trial.analog_rate / trial.point_rate
        apf = int(round(ratio))
        if apf < 1 or abs(ratio - apf) > 1e-9 * ratio:
            raise C3DError(
                f"analog_rate {trial.analog_rate:g} Hz is not an integer multiple of point_rate "
                f"{trial.point_rate:g} Hz; C3D stores a whole number of analog samples per frame — "
                "resample the analog channels to a multiple of the point rate"
            )
    if n_analog > 0 and n_points == 0 and n_frames == 0 and n_samples:
        raise C3DError("points has 0 frames but analogs has samples; give points shape "
                       "(N_a / samples_per_frame, 0, 3) for an analog-only trial")
    if n_analog > 0 and n_samples != n_frames * apf:
        raise C3DError(
            f"analogs has {n_samples} samples, expected {n_frames} frames x {apf} samples per frame "
            f"= {n_frames * apf} (analog_rate / point_rate = {apf})"
        )
    if n_points > _MAX_LABELS or n_analog > _MAX_LABELS:
        raise C3DError(f"{n_points} markers / {n_analog} channels; write_c3d supports at most "
                       f"{_MAX_LABELS} of each")
    if trial.first_frame < 1:
        raise C3DError(f"first_frame is {trial.first_frame}; C3D frames are numbered from 1")
    return n_frames, n_points, n_analog, apf


def _encode_c3d(
    trial: Trial,
    *,
    units: str = "mm",
    processor: int = PROCESSOR_INTEL,
    integer_scale: float | None = None,
    analog_scale: np.ndarray | None = None,
    analog_offset: np.ndarray | None = None,
    analog_unsigned: bool = False,
    params_hook: Callable[[_ParamWriter], None] | None = None,
) -> bytes:
    """The bytes of a C3D file holding ``trial``.

    The defaults (Intel, float storage, ANALOG:SCALE 1, OFFSET 0) give the
    file :func:`write_c3d` writes with ``c3d.Writer``, with the same data
    section; ``write_c3d`` uses this encoder only for trials the Writer cannot
    write (see :func:`_writer_supports`). The other options produce the DEC/SGI processor formats,
    integer storage (``integer_scale`` = POINT:SCALE, with ``analog_scale`` /
    ``analog_offset`` giving the ADC coding, ``analog_unsigned`` for
    ANALOG:FORMAT UNSIGNED) and edited parameters
    (``params_hook``), which the tests use to build the variants met in the wild.
    """
    n_frames, n_points, n_analog, apf = _check_writable(trial, units)
    codec = _Codec(processor)
    e = codec.endian
    is_float = integer_scale is None
    unit_per_m = 1000.0 if units == "mm" else 1.0
    point_scale = -1.0 if is_float else float(integer_scale)
    a_scale = np.ones(n_analog) if analog_scale is None else np.broadcast_to(analog_scale, (n_analog,))
    a_offset = np.zeros(n_analog, int) if analog_offset is None else np.broadcast_to(analog_offset, (n_analog,))

    first = trial.first_frame
    last = first + n_frames - 1
    w = _ParamWriter(codec)
    g = w.group("POINT", "3-D point parameters")
    g += [
        ("USED", w.ints(n_points, True, "Number of points")),
        ("FRAMES", w.ints(min(n_frames, 65535), True, "Number of frames", True)),
        ("DATA_START", w.ints(0, True, "First data block")),
        ("SCALE", w.floats(point_scale, True, "Point scale (negative: float storage)")),
        ("RATE", w.floats(trial.point_rate, True, "Point rate [Hz]")),
        ("UNITS", w.string(units, "Point units")),
        ("LABELS", w.strings(trial.point_labels, "Point labels")),
        ("DESCRIPTIONS", w.strings([""] * n_points, "Point descriptions")),
    ]
    if n_frames > 65535:
        g.append(("LONG_FRAMES", w.floats(n_frames, True, "Number of frames")))
    g = w.group("ANALOG", "Analog parameters")
    g += [
        ("USED", w.ints(n_analog, True, "Number of analog channels")),
        ("RATE", w.floats(apf * trial.point_rate, True, "Analog rate [Hz]")),
        ("GEN_SCALE", w.floats(1.0, True, "General analog scale")),
        ("SCALE", w.floats(a_scale, False, "Analog channel scales")),
        ("OFFSET", w.ints(a_offset, False, "Analog channel offsets", analog_unsigned)),
        ("UNITS", w.strings(trial.analog_units, "Analog units")),
        ("LABELS", w.strings(trial.analog_labels, "Analog labels")),
        ("DESCRIPTIONS", w.strings([""] * n_analog, "Analog descriptions")),
    ]
    if not is_float:
        g.append(("FORMAT", w.string("UNSIGNED" if analog_unsigned else "SIGNED", "Analog integer format")))
    g = w.group("TRIAL", "Trial parameters")
    g += [
        ("ACTUAL_START_FIELD", w.ints([first % 65536, first // 65536], False, "First frame", True)),
        ("ACTUAL_END_FIELD", w.ints([last % 65536, last // 65536], False, "Last frame", True)),
    ]
    if trial.events:
        labels = [lab for lab, _ in trial.events]
        times = np.array([[0.0, t] for _, t in trial.events])
        g = w.group("EVENT", "Events")
        g += [
            ("USED", w.ints(len(labels), True, "Number of events")),
            ("CONTEXTS", w.strings([""] * len(labels), "Event contexts")),
            ("LABELS", w.strings(labels, "Event labels")),
            ("DESCRIPTIONS", w.strings([""] * len(labels), "Event descriptions")),
            ("TIMES", w.floats2(times, "Event times (minutes, seconds)")),
        ]
    if trial.manufacturer:
        g = w.group("MANUFACTURER", "Manufacturer")
        g.append(("COMPANY", w.string(trial.manufacturer, "Company or system")))
    if params_hook is not None:
        params_hook(w)

    section = w.to_bytes(processor)
    data_block = 2 + len(section) // 512
    # patch DATA_START now that the section size is known
    for gname, _, items in w.groups:
        for i, (pname, p) in enumerate(items):
            if gname == "POINT" and pname == "DATA_START":
                items[i] = (pname, w.ints(data_block, True, p.desc, True))
    section = w.to_bytes(processor)

    head = bytearray(512)
    head[0], head[1] = 2, 0x50
    struct.pack_into(e + "5H", head, 2, n_points, n_analog * apf, min(first, 65535),
                     min(last, 65535), 0)
    head[12:16] = codec.float_bytes([point_scale])
    struct.pack_into(e + "2H", head, 16, data_block, apf)
    head[20:24] = codec.float_bytes([trial.point_rate])

    # data section
    pts = trial.points * unit_per_m
    invalid = ~np.isfinite(pts).all(axis=2)
    wpf = 4 * n_points + n_analog * apf
    frame = np.zeros((n_frames, wpf), dtype=np.float64)
    p4 = frame[:, :4 * n_points].reshape(n_frames, n_points, 4)
    if is_float:
        p4[:, :, :3] = np.where(invalid[..., None], 0.0, pts)
    else:
        coded = np.where(invalid[..., None], 0.0, np.round(pts / point_scale))
        if np.abs(coded).max(initial=0) > 32767:
            raise C3DError(f"integer_scale {point_scale} cannot code these coordinates in 16 bits")
        p4[:, :, :3] = coded
    p4[:, :, 3] = np.where(invalid, -1.0, 0.0)
    if n_analog:
        an = trial.analogs / a_scale + a_offset
        if not is_float:
            an = np.round(an)
            lo, hi = (0, 65535) if analog_unsigned else (-32768, 32767)
            if an.size and (an.min() < lo or an.max() > hi):
                raise C3DError(f"analog_scale/offset cannot code these analog values in 16 bits")
        frame[:, 4 * n_points:] = an.reshape(n_frames, apf * n_analog)
    if is_float:
        data = codec.float_bytes(frame.ravel())
    else:  # 16-bit words; unsigned analog codes share the bit patterns of int16
        data = codec.int_bytes(frame.ravel().astype(np.int64) & 0xFFFF, 2, unsigned=True)
    if n_frames < 65535:
        data = data.ljust(-(-len(data) // 512) * 512, b"\x00")
    # else: no padding; ezc3d 1.7 counts frames to the end of the file when
    # the frame count reaches the 16-bit range (65535 included), and would
    # read padding as frames
    return bytes(head) + section + data


def _set_strings(group, name: str, desc: str, values: Sequence[str]) -> None:
    """A string-array parameter (dims: width, count) on a ``c3d.Writer`` group.

    Padded to the widest value in UTF-8 bytes. ``c3d.Writer.set_point_labels``
    is not used: it pads by characters (wrong dims for non-ASCII labels) and
    raises ValueError on an empty list (zero markers or channels).
    """
    enc = [v.encode("utf-8") for v in values]
    width = max([len(b) for b in enc] + [1])
    if width > 255:
        raise C3DError(f"a label or unit is {width} bytes long; C3D allows at most 255")
    text = "".join(v + " " * (width - len(b)) for v, b in zip(values, enc))
    group.set_str(name, desc, text, width, len(values))


def _writer_supports(trial: Trial, n_frames: int, apf: int) -> bool:
    """Whether ``c3d.Writer`` (0.6.0) can write this trial.

    It cannot write a file without frames (RuntimeError "Attempted to write
    empty file"), and it asserts that the float32 ANALOG:RATE divided by the
    float32 POINT:RATE is exactly the samples per frame, which fails for rates
    such as 59.94 Hz x 5 (AssertionError "inconsistent analog rate").
    """
    if n_frames == 0:
        return False
    f_point = float(np.float32(trial.point_rate))
    return float(np.float32(apf * f_point)) / f_point == apf


def _encode_with_c3d_writer(trial: Trial, units: str = "mm") -> bytes:
    """The bytes of a C3D file holding ``trial``, written by ``c3d.Writer``.

    Intel, float storage (POINT:SCALE -1), ANALOG:SCALE 1, OFFSET 0,
    GEN_SCALE 1 set explicitly (left to itself the Writer writes empty
    SCALE/OFFSET, which ezc3d cannot read). The first frame is given to the
    Writer pre-compensated for its misreading of TRIAL:ACTUAL_START_FIELD
    (wrong by one per 65535 frames otherwise). Two corrections are applied
    to the Writer's output: it reuses one buffer for every frame's points, so an
    invalid point would carry the previous frame's coordinates (here set to
    0), and it pads the data section to a 512-byte block also when the frame
    count reaches the 16-bit range (>= 65535), where ezc3d counts frames to
    the end of the file (here the padding is cut, as :func:`_encode_c3d` does).
    Trials it cannot write (see :func:`_writer_supports`) go to
    :func:`_encode_c3d`.
    """
    import c3d
    from io import BytesIO

    n_frames, n_points, n_analog, apf = _check_writable(trial, units)
    if not _writer_supports(trial, n_frames, apf):
        return _encode_c3d(trial, units=units)
    unit_per_m = 1000.0 if units == "mm" else 1.0

    w = c3d.Writer(point_rate=trial.point_rate,
                   analog_rate=apf * float(np.float32(trial.point_rate)),
                   point_scale=-1.0, point_units=units, gen_scale=1.0)
    _set_strings(w.point_group, "LABELS", "Point labels", trial.point_labels)
    _set_strings(w.point_group, "DESCRIPTIONS", "Point descriptions", [""] * n_points)
    w.set_analog_general_scale(1.0)
    w.set_analog_scales(np.ones(n_analog))
    w.set_analog_offsets(np.zeros(n_analog, dtype=int))
    _set_strings(w.analog_group, "UNITS", "Analog units", trial.analog_units)
    _set_strings(w.analog_group, "LABELS", "Analog labels", trial.analog_labels)
    _set_strings(w.analog_group, "DESCRIPTIONS", "Analog descriptions", [""] * n_analog)
    # Writer.write() re-reads the first frame from TRIAL:ACTUAL_START_FIELD as
    # word0 + 65535 * word1 (c3d 0.6.0; the words are the low and high halves, so
    # 65536) and stores it again: give it words that decode to first_frame that way
    first = trial.first_frame
    w.set_start_frame(first)
    w.trial_group.set("ACTUAL_START_FIELD", "Actual start frame", 2, None,
                      struct.pack("<2H", first % 65535, first // 65535), 2)
    if trial.events:
        labels = [lab for lab, _ in trial.events]
        times = np.array([[0.0, t] for _, t in trial.events], dtype="<f4")  # (minutes, seconds)
        g = w.add_group(w.numeric_key_next, "EVENT", "Events")
        g.add("USED", "Number of events", 2, "<h", len(labels))
        _set_strings(g, "CONTEXTS", "Event contexts", [""] * len(labels))
        _set_strings(g, "LABELS", "Event labels", labels)
        _set_strings(g, "DESCRIPTIONS", "Event descriptions", [""] * len(labels))
        g.add("TIMES", "Event times (minutes, seconds)", 4, None, times.tobytes(), 2, len(labels))
    if trial.manufacturer:
        g = w.add_group(w.numeric_key_next, "MANUFACTURER", "Manufacturer")
        g.add_str("COMPANY", "Company or system", trial.manufacturer,
                  len(trial.manufacturer.encode("utf-8")))

    # frames: points (M, 5) = x, y, z, residual, cameras; analog (C, samples per frame)
    pts = trial.points * unit_per_m
    invalid = ~np.isfinite(pts).all(axis=2)
    p5 = np.zeros((n_frames, n_points, 5))
    p5[..., :3] = np.where(invalid[..., None], 0.0, pts)
    p5[..., 3] = np.where(invalid, -1.0, 0.0)
    if n_analog:
        an = trial.analogs.reshape(n_frames, apf, n_analog).transpose(0, 2, 1)
    else:
        an = np.zeros((n_frames, 0, apf))
    # an (N, 2) object array: add_frames calls np.array(frames, dtype=object), which
    # would merge a list of (points, analog) pairs into one numeric array (and reject
    # it) whenever the point and analog blocks have the same shape
    frames = np.empty((n_frames, 2), dtype=object)
    for k in range(n_frames):
        frames[k, 0] = p5[k]
        frames[k, 1] = an[k]
    w.add_frames(frames)

    buf = BytesIO()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # "No point/analog data found in file."
        w.write(buf)
    blob = bytearray(buf.getvalue())

    start = 512 * (struct.unpack_from("<H", blob, 16)[0] - 1)
    wpf = 4 * n_points + n_analog * apf
    words = np.frombuffer(blob, dtype="<f4", count=n_frames * wpf, offset=start).reshape(n_frames, wpf)
    rows, cols = np.nonzero(invalid)
    for j in range(3):
        words[rows, 4 * cols + j] = 0.0
    del words  # release the view before resizing the buffer
    if n_frames >= 65535:
        del blob[start + 4 * n_frames * wpf:]
    return bytes(blob)


def write_c3d(path: str | os.PathLike, trial: Trial, *, units: str = "mm",
              overwrite: bool = False) -> Path:
    """Write a :class:`Trial` as a C3D file (Intel, float storage).

    Parameters
    ----------
    path : str or path-like
        Destination ``.c3d``; its folder must exist.
    trial : Trial
        Points (N, M, 3) [m] with NaN gaps, analogs (N_a, C) in physical units.
        ``analog_rate`` must be an integer multiple of ``point_rate``.
    units : {"mm", "m"}, default "mm"
        POINT:UNITS of the file; coordinates are stored as float32 in that unit.
    overwrite : bool, default False
        Replace an existing file; otherwise an existing file is an error.

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    C3DError
        The file exists and ``overwrite`` is False, the rates do not divide,
        the analog sample count does not match the frames, or a label is too long.

    Notes
    -----
    NaN marker samples are stored as invalid (residual word -1, coordinates 0)
    and read back as NaN. ANALOG:SCALE = 1, OFFSET = 0, GEN_SCALE = 1, so the
    stored float32 is the physical value. The file is built by ``c3d.Writer``
    (see :func:`_encode_with_c3d_writer` for the quirks worked around). Read back, values equal the
    trial's within float32 precision (relative 6e-8, plus the mm→m rounding).
    No timestamps: the same trial gives the same bytes.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> rng = np.random.default_rng(2)
    >>> trial = Trial(rng.normal(size=(5, 1, 3)), ["M1"], 50.0, np.zeros((0, 0)), [], [], 0.0)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = write_c3d(Path(tmp) / "a.c3d", trial)
    ...     try:
    ...         write_c3d(p, trial)
    ...     except Exception as err:
    ...         print(type(err).__name__)
    C3DError
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise C3DError(f"{path}: file exists; pass overwrite=True to replace it")
    if not path.parent.is_dir():
        raise C3DError(f"{path}: folder {path.parent} does not exist")
    blob = _encode_with_c3d_writer(trial, units=units)
    tmp = path.with_name(path.name + ".part")
    tmp.write_bytes(blob)
    os.replace(tmp, path)
    return path


# ------------------------------------------------------------------------ IMU CSV


def read_imu_csv(path: str | os.PathLike, time_column: str,
                 channels: Sequence[str]) -> tuple[np.ndarray, np.ndarray]:
    """Read an IMU log kept apart from the optical system (CSV, header row).

    Parameters
    ----------
    path : str or path-like
        CSV file with a header row of column names.
    time_column : str
        Name of the time column [s]; must be finite and strictly increasing.
    channels : sequence of str, length K
        Columns to return, in this order (volts or SI, as logged).

    Returns
    -------
    t : ndarray, shape (N,)
        Sample times [s].
    values : ndarray, shape (N, K)
        The channels; empty cells are NaN.

    Raises
    ------
    CSVError
        Missing or unreadable file, non-numeric cells, time not increasing.
    LabelError
        A column asked for is not in the file (the message lists those it has).

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = Path(tmp) / "imu.csv"
    ...     _ = p.write_text("time_s,ax,gx\\n0.0,2.5,2.4\\n0.002,2.6,2.41\\n")
    ...     t, v = read_imu_csv(p, "time_s", ["gx", "ax"])
    >>> t.tolist(), v.tolist()
    ([0.0, 0.002], [[2.4, 2.5], [2.41, 2.6]])
    """
    import pandas as pd

    path = Path(path)
    if not path.is_file():
        raise CSVError(f"{path}: no such file")
    try:
        df = pd.read_csv(path, skipinitialspace=True)
    except (ValueError, UnicodeDecodeError, pd.errors.ParserError) as err:
        raise CSVError(f"{path}: cannot be read as CSV ({err})") from None
    df.columns = [str(c).strip() for c in df.columns]
    have = list(df.columns)
    for name in [time_column, *channels]:
        if name not in have:
            raise LabelError(f"column {name!r} not in {path}; it has {', '.join(have)}")
    if len(df) == 0:
        raise CSVError(f"{path}: no data rows")

    def numeric(col: str) -> np.ndarray:
        vals = pd.to_numeric(df[col], errors="coerce")
        bad = vals.isna() & df[col].notna()
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0]) + 2
            raise CSVError(f"{path}: column {col!r} has a non-numeric value {df[col].iloc[row - 2]!r} "
                           f"on line {row}")
        return vals.to_numpy(dtype=np.float64)

    t = numeric(time_column)
    if not np.isfinite(t).all():
        raise CSVError(f"{path}: time column {time_column!r} has empty or non-finite values")
    if t.size > 1 and not (np.diff(t) > 0).all():
        k = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise CSVError(f"{path}: time column {time_column!r} is not strictly increasing "
                       f"(line {k + 3}: {t[k + 1]} after {t[k]})")
    values = np.column_stack([numeric(c) for c in channels]) if channels else np.zeros((t.size, 0))
    return t, values


# ------------------------------------------------------------------------ inspect


def _gap_stats(points: np.ndarray, rate: float) -> tuple[np.ndarray, np.ndarray]:
    """Gap percentage and longest gap [s] per marker, from (N, M, 3)."""
    missing = np.isnan(points).any(axis=2)  # (N, M)
    n, m = missing.shape
    if n == 0:
        return np.zeros(m), np.zeros(m)
    pct = 100.0 * missing.mean(axis=0)
    pad = np.zeros((1, m), dtype=np.int8)
    edges = np.diff(np.vstack([pad, missing.astype(np.int8), pad]), axis=0)
    longest = np.zeros(m)
    starts_r, starts_c = np.nonzero(edges == 1)
    ends_r, ends_c = np.nonzero(edges == -1)
    # nonzero is row-major; sort by column, then row, to pair starts with ends
    o1 = np.lexsort((starts_r, starts_c))
    o2 = np.lexsort((ends_r, ends_c))
    lengths = ends_r[o2] - starts_r[o1]
    np.maximum.at(longest, starts_c[o1], lengths / rate)
    return pct, longest


def inspect_report(path: str | os.PathLike) -> str:
    """What to read before trusting a C3D file (``python -m imubio inspect FILE``).

    Parameters
    ----------
    path : str or path-like
        The ``.c3d`` file.

    Returns
    -------
    str
        Deterministic text: system that wrote it, processor format and
        storage, rates, frame count and duration, every marker with its gap
        percentage and longest gap, every analog channel with unit and range,
        events, and every defect found while reading.

    Raises
    ------
    C3DError
        The file cannot be read.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> rng = np.random.default_rng(3)
    >>> pts = rng.normal(size=(100, 1, 3)); pts[10:20] = np.nan
    >>> trial = Trial(pts, ["RTC1"], 100.0, np.full((500, 1), 2.5), ["IMU_AX"], ["V"], 500.0)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     text = inspect_report(write_c3d(Path(tmp) / "x.c3d", trial))
    >>> print(text.split("Markers")[1].splitlines()[2])
      RTC1                    10.0 %       0.100 s
    """
    trial, meta = _read(Path(path))
    n = trial.n_frames
    dur = n / trial.point_rate
    lines = [
        f"File:        {path}",
        f"Size:        {meta.file_size} bytes",
        f"System:      {trial.manufacturer or 'unknown (no MANUFACTURER group)'}",
        f"Format:      {_PROCESSOR_NAMES[meta.processor]}, "
        + ("float32 storage" if meta.is_float else f"int16 storage, POINT:SCALE {meta.point_scale:g}"),
        f"Point rate:  {trial.point_rate:g} Hz, POINT:UNITS {meta.units!r} (read as metres)",
        f"Frames:      {n} (first frame {trial.first_frame}), duration {dur:.3f} s, "
        f"time {trial.point_time[0] if n else 0.0:.3f} to "
        f"{trial.point_time[-1] if n else 0.0:.3f} s",
        f"Analog:      {len(trial.analog_labels)} channels at {trial.analog_rate:g} Hz, "
        f"{trial.analogs.shape[0]} samples each",
    ]
    if meta.notes:
        lines.append("Defects:")
        lines += [f"  - {note}" for note in meta.notes]
    else:
        lines.append("Defects:     none found")
    pct, longest = _gap_stats(trial.points, trial.point_rate)
    width = max([len(s) for s in trial.point_labels] + [20])
    lines += ["", f"Markers ({len(trial.point_labels)}):",
              f"  {'label':<{width}}  {'gaps':>8}  {'longest gap':>12}"]
    for lab, p, lg in zip(trial.point_labels, pct, longest):
        lines.append(f"  {lab:<{width}}  {p:6.1f} %  {lg:10.3f} s")
    width = max([len(s) for s in trial.analog_labels] + [20])
    lines += ["", f"Analog channels ({len(trial.analog_labels)}):",
              f"  {'label':<{width}}  {'unit':<6}  {'min':>12}  {'max':>12}"]
    for k, lab in enumerate(trial.analog_labels):
        col = trial.analogs[:, k]
        lo = f"{np.nanmin(col):12.6g}" if np.isfinite(col).any() else f"{'-':>12}"
        hi = f"{np.nanmax(col):12.6g}" if np.isfinite(col).any() else f"{'-':>12}"
        lines.append(f"  {lab:<{width}}  {trial.analog_units[k]:<6}  {lo}  {hi}")
    lines += ["", f"Events ({len(trial.events)}):"]
    lines += [f"  {t:9.3f} s  {lab}" for lab, t in trial.events] or ["  none"]
    return "\n".join(lines)
