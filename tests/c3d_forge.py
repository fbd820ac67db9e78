"""The tests' own C3D encoder: file variants met in the wild, forged from a Trial.

:func:`forge_c3d` writes the processor formats (Intel, DEC, SGI/MIPS), integer
storage with ADC coding, and, through ``params_hook``, edited parameter
sections; :func:`replace_param` and :func:`drop_param` are the edits. The
library writes with ``c3d.Writer`` (:mod:`imubio.files.c3d.writer`); this encoder
is independent of it, so a reader test does not read back its own writer.
"""

from __future__ import annotations

import struct
import warnings
from collections.abc import Callable, Sequence

import c3d
import ezc3d
import numpy as np

from imubio.errors import C3DError, C3DWarning
from imubio.files.c3d.codecs import PROCESSOR_INTEL, Codec
from imubio.files.c3d.parameters import Param
from imubio.files.c3d.reader import read_c3d
from imubio.files.c3d.trial import Trial


class ParamWriter:
    """Builds the parameter section: groups in order, each with its parameters."""

    def __init__(self, codec: Codec):
        self.codec = codec
        self.groups: list[tuple[str, str, list[tuple[str, Param]]]] = []

    def group(self, name: str, desc: str) -> list[tuple[str, Param]]:
        items: list[tuple[str, Param]] = []
        self.groups.append((name, desc, items))
        return items

    def floats(self, values, scalar: bool = False, desc: str = "") -> Param:
        vals = np.atleast_1d(np.asarray(values, dtype=np.float64))
        dims = () if scalar else (vals.size,)
        return Param(4, dims, self.codec.float_bytes(vals), desc)

    def floats2(self, values, desc: str = "") -> Param:
        vals = np.asarray(values, dtype=np.float64)  # shape (k, rows) in C order = dims (rows, k)
        return Param(4, (vals.shape[1], vals.shape[0]), self.codec.float_bytes(vals.ravel()), desc)

    def ints(self, values, scalar: bool = False, desc: str = "", unsigned: bool = False) -> Param:
        vals = np.atleast_1d(np.asarray(values, dtype=np.int64))
        lo, hi = (0, 65535) if unsigned else (-32768, 32767)
        if vals.size and (vals.min() < lo or vals.max() > hi):
            raise C3DError(f"parameter value {vals.tolist()} does not fit a 16-bit integer")
        dims = () if scalar else (vals.size,)
        return Param(2, dims, self.codec.int_bytes(vals, 2, unsigned), desc)

    @staticmethod
    def strings(values: Sequence[str], desc: str = "") -> Param:
        enc = [v.encode("utf-8") for v in values]
        width = max([len(b) for b in enc] + [1])
        if width > 255:
            raise C3DError(f"a label or unit is {width} bytes long; C3D allows at most 255")
        data = b"".join(b.ljust(width, b" ") for b in enc)
        return Param(-1, (width, len(enc)), data, desc)

    @staticmethod
    def string(value: str, desc: str = "") -> Param:
        b = value.encode("utf-8")
        return Param(-1, (len(b),), b, desc)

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


def forge_c3d(  # noqa: C901 (one branch per defect a test forges)
    trial: Trial,
    *,
    units: str = "mm",
    processor: int = PROCESSOR_INTEL,
    integer_scale: float | None = None,
    analog_scale: np.ndarray | None = None,
    analog_offset: np.ndarray | None = None,
    analog_unsigned: bool = False,
    params_hook: Callable[[ParamWriter], None] | None = None,
) -> bytes:
    """The bytes of a C3D file holding ``trial``, encoded here (not by ``c3d.Writer``).

    The defaults (Intel, float storage, ANALOG:SCALE 1, OFFSET 0) give a file
    with the data section :func:`write_c3d` writes, and also trials it refuses
    (no frames). The other options produce the DEC/SGI processor formats,
    integer storage (``integer_scale`` = POINT:SCALE, with ``analog_scale`` /
    ``analog_offset`` giving the ADC coding, ``analog_unsigned`` for
    ANALOG:FORMAT UNSIGNED) and edited parameters
    (``params_hook``), which the tests use to build the variants met in the wild.
    """
    n_frames, n_points = trial.points.shape[:2]
    n_analog = trial.analogs.shape[1]
    apf = int(round(trial.analog_rate / trial.point_rate)) if trial.analog_rate > 0 else 0
    assert n_analog == 0 or trial.analogs.shape[0] == n_frames * apf, "forge: analog count"
    codec = Codec(processor)
    e = codec.endian
    is_float = integer_scale is None
    unit_per_m = 1000.0 if units == "mm" else 1.0
    point_scale = -1.0 if is_float else float(integer_scale)
    a_scale = np.ones(n_analog) if analog_scale is None else np.broadcast_to(analog_scale, (n_analog,))
    a_offset = np.zeros(n_analog, int) if analog_offset is None else np.broadcast_to(analog_offset, (n_analog,))

    first = trial.first_frame
    last = first + n_frames - 1
    w = ParamWriter(codec)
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
                raise C3DError("analog_scale/offset cannot code these analog values in 16 bits")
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


def replace_param(w: ParamWriter, group: str, name: str, param: Param) -> None:
    """Replace (or append) parameter ``group:name`` in a :class:`ParamWriter`."""
    for gname, _, items in w.groups:
        if gname == group:
            for i, (pname, _) in enumerate(items):
                if pname == name:
                    items[i] = (pname, param)
                    return
            items.append((name, param))


def drop_param(w: ParamWriter, group: str, name: str | None = None) -> None:
    """Remove parameter ``group:name``, or the whole group when ``name`` is None."""
    for k, (gname, _desc, items) in enumerate(w.groups):
        if gname == group:
            if name is None:
                del w.groups[k]
            else:
                items[:] = [(n, p) for n, p in items if n != name]
            return


# ----------------------------------------------------------- shared by the C3D tests

#: files store float32: a coordinate x [m] written in mm and read back differs from x by at
#: most float32 rounding of x*1000 (relative 2**-24) plus the float64 rounding of the
#: conversion, so 1e-6 m (|x| < 10 m) is a bound a wrong unit, frame or channel would
#: exceed by orders of magnitude
ATOL_M = 1e-6


def make_trial(rng, n=60, m=4, c=3, apf=5, gap=0.1, first_frame=1, point_rate=100.0):
    points = rng.uniform(-2.0, 2.0, size=(n, m, 3))
    points[rng.random((n, m)) < gap] = np.nan
    analogs = rng.uniform(0.0, 5.0, size=(n * apf, c))
    return Trial(points, [f"MARKER_{i}_LONGLABEL" for i in range(m)], point_rate, analogs,
                 [f"IMU_CH{i}" for i in range(c)], ["V"] * c, point_rate * apf,
                 first_frame=first_frame, events=[("Right Foot Strike", 0.25), ("Rise", 0.1)],
                 manufacturer="imubio test")


def ezc3d_read(path, unit_m):
    e = ezc3d.c3d(str(path))
    pts = e["data"]["points"][:3].transpose(2, 1, 0) * unit_m
    res = e["data"]["meta_points"]["residuals"][0].T
    return pts, res, e["data"]["analogs"][0].T, e


def c3d_read(path, unit_m):
    with open(path, "rb") as fh, warnings.catch_warnings():
        warnings.simplefilter("ignore")
        reader = c3d.Reader(fh)
        frames = list(reader.read_frames())
    pts = np.stack([p for _, p, _ in frames]).astype(np.float64)
    xyz = np.where(pts[:, :, 3:4] >= 0, pts[:, :, :3], np.nan) * unit_m
    if reader.analog_used:
        an = np.concatenate([a.T for _, _, a in frames])
    else:
        an = np.zeros((0, 0))
    return xyz, an, reader


def write_bytes(tmp_path, blob, name="f.c3d"):
    path = tmp_path / name
    path.write_bytes(blob)
    return path


def read_quiet(path):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", C3DWarning)
        return read_c3d(path)
