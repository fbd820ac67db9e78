"""Reading C3D files into a :class:`~imubio.files.c3d.trial.Trial`.

The 512-byte header and the parameter section are parsed here with a tolerant
parser that follows the C3D specification (Motion Lab Systems, "The C3D File
Format User Guide") and the behaviour of the ``c3d`` and ``ezc3d`` packages,
which the tests use as independent readers. ``c3d.Reader`` itself is not used
to parse: it asserts header/parameter consistency and rejects scalar
ANALOG:SCALE and duplicated parameters, all of which occur in files from real
labs. The data section is then read in one vectorised call, more than ten
times faster than iterating frames (see ``benchmarks/bench_c3d.py``).

Where the header and the parameters disagree on the layout of a frame, the
reader takes the layout the file's size supports and refuses the file
(:class:`~imubio.errors.C3DError`) when neither does: a wrong frame stride
would return plausible-looking garbage.
"""

from __future__ import annotations

import math
import os
import struct
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imubio.errors import C3DError, C3DWarning
from imubio.files.c3d.codecs import PROCESSOR_NAMES, Codec, dec_to_float64
from imubio.files.c3d.parameters import Params, decode_text, parse_parameters
from imubio.files.c3d.trial import Trial

__all__ = ["read_c3d"]

#: metres per unit of POINT:UNITS (lower-case, stripped)
UNIT_TO_M = {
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

#: what a damaged file can make the parser raise (anything else is a bug and propagates)
_DAMAGE = (struct.error, ValueError, IndexError, OverflowError)


@dataclass
class Meta:
    """What :func:`~imubio.files.c3d.inspect.inspect_report` reports besides the Trial."""

    processor: int
    is_float: bool
    point_scale: float
    units: str
    frames_claimed: int
    notes: list[str]
    file_size: int


@dataclass
class _Header:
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


@dataclass
class _Layout:
    """What one frame of the data section holds."""

    n_points: int
    is_float: bool
    scale: float
    point_rate: float
    n_analog: int
    apf: int
    analog_words: int
    analog_rate: float

    @property
    def word(self) -> int:
        return 4 if self.is_float else 2

    @property
    def words_per_frame(self) -> int:
        return 4 * self.n_points + self.analog_words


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
        ``points`` (N, M, 3) [m], converted from POINT:UNITS (mm, cm, m, in;
        one string, or one per point if they agree); NaN where the file marks
        a sample invalid (negative residual word) or stores a non-finite
        coordinate. ``analogs`` (N_a, C) in physical units,
        ``(raw - ANALOG:OFFSET) * ANALOG:SCALE * ANALOG:GEN_SCALE`` (a scalar or
        short ANALOG:SCALE applies to every / pads with 1). Events from the
        EVENT group (times [s]; header events when the group is absent).

    Raises
    ------
    C3DError
        The file is missing, is not C3D, or is damaged beyond recovery (for
        instance header and parameters describe two frame layouts and the
        file's size fits neither); the message names the file and the defect.

    Warns
    -----
    C3DWarning
        A recoverable defect: the data section is shorter than the header
        claims (the frames that are there are read), parameters disagree with
        the header (the layout the file's size supports is read), the parameter
        section runs past the length it declares, a parameter is duplicated,
        POINT:UNITS is missing.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> from imubio.files.c3d.writer import write_c3d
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
    trial, meta = read_with_meta(Path(path))
    for note in meta.notes:
        warnings.warn(C3DWarning(f"{path}: {note}"), stacklevel=2)
    return trial


def read_with_meta(path: Path) -> tuple[Trial, Meta]:
    """The trial and what inspect reports; every failure a :class:`C3DError` naming ``path``."""
    try:
        return _read_unguarded(path)
    except C3DError as err:
        msg = str(err)
        if not msg.startswith(str(path)):
            raise _fail(path, msg) from None
        raise
    except _DAMAGE as err:
        raise _fail(path, f"cannot be read as C3D ({type(err).__name__}: {err})") from err


def _fail(path: Path, what: str) -> C3DError:
    return C3DError(f"{path}: {what}")


def _read_unguarded(path: Path) -> tuple[Trial, Meta]:
    if not path.is_file():
        raise _fail(path, "no such file")
    size = path.stat().st_size
    notes: list[str] = []
    with open(path, "rb") as fh:
        head = _read_header(fh, path, size)
        codec = Codec(head.processor)
        params = _read_parameter_section(fh, head, codec, size, notes)
        data_start = _data_start(params, head, notes, path)
        avail_bytes = max(0, size - data_start)
        first_frame, claims = _frame_claims(params, head, notes)
        layout = _layout(params, head, claims, avail_bytes, notes, path)
        n_frames, claimed = _frame_count(layout, claims, avail_bytes, notes, path)
        frames = _read_frames(fh, data_start, n_frames, layout, codec, path)

    xyz, point_labels, units = _points(frames, layout, params, notes, path)
    analogs, analog_labels, analog_units = _analogs(frames, layout, params, notes)
    manufacturer = " ".join(
        s for s in (params.string(f"MANUFACTURER:{k}") for k in ("COMPANY", "SOFTWARE", "VERSION_LABEL"))
        if s
    )
    trial = Trial(
        points=xyz, point_labels=point_labels, point_rate=float(layout.point_rate),
        analogs=analogs, analog_labels=analog_labels, analog_units=analog_units,
        analog_rate=float(layout.analog_rate), first_frame=int(first_frame),
        events=_events(params, head.raw, codec), manufacturer=manufacturer, source=str(path),
    )
    meta = Meta(processor=head.processor, is_float=layout.is_float, point_scale=float(layout.scale),
                units=units, frames_claimed=int(claimed), notes=notes, file_size=size)
    return trial, meta


# ------------------------------------------------------------ header, parameters


def _read_header(fh, path: Path, size: int) -> _Header:
    raw = fh.read(512)
    if len(raw) < 512:
        raise _fail(path, f"file is {size} bytes, shorter than the 512-byte C3D header")
    param_block, magic = raw[0], raw[1]
    if magic != 0x50:
        raise _fail(path, f"second byte is {magic}, not 80 (0x50): not a C3D file")
    if param_block < 1:
        raise _fail(path, "header points to parameter block 0 (must be ≥ 1)")
    fh.seek((param_block - 1) * 512)
    phead = fh.read(4)
    if len(phead) < 4:
        raise _fail(path, f"parameter section (block {param_block}) lies beyond the end of the file")
    processor = phead[3]
    if processor not in PROCESSOR_NAMES:
        raise _fail(path, f"processor type byte is {processor}, expected 84 (Intel), 85 (DEC) "
                          "or 86 (SGI/MIPS)")
    codec = Codec(processor)
    e = codec.endian
    point_count, analog_count, first, last, _gap = struct.unpack_from(e + "5H", raw, 2)
    data_block, apf = struct.unpack_from(e + "2H", raw, 16)
    return _Header(raw=raw, param_block=param_block, processor=processor, section_blocks=phead[2],
                   point_count=point_count, analog_count=analog_count, first=first, last=last,
                   scale=float(codec.floats(raw[12:16])[0]), data_block=data_block, apf=apf,
                   rate=float(codec.floats(raw[20:24])[0]))


def _read_parameter_section(fh, head: _Header, codec: Codec, size: int, notes: list[str]) -> Params:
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


def _data_start(params: Params, head: _Header, notes: list[str], path: Path) -> int:
    """Byte offset of the data section (header block, else POINT:DATA_START)."""
    data_block = head.data_block
    ds = params.ints("POINT:DATA_START", unsigned=True)
    if data_block == 0 and ds is not None and ds.size:
        data_block = int(ds[0])
    elif ds is not None and ds.size and int(ds[0]) != data_block:
        notes.append(f"header data block {data_block} differs from POINT:DATA_START {int(ds[0])}; "
                     "the header is used")
    if data_block <= head.param_block:
        raise _fail(path, f"data section (block {data_block}) starts before the end of the "
                          f"parameter section (block {head.param_block})")
    return (data_block - 1) * 512


def _frame_claims(params: Params, head: _Header, notes: list[str]) -> tuple[int, list[int]]:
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


# ------------------------------------------------------------------------ layout


def _layout(params: Params, head: _Header, claims: list[int], avail_bytes: int,
            notes: list[str], path: Path) -> _Layout:
    """Points, storage, rates and analog samples per frame, from header and parameters."""
    p_used = params.ints("POINT:USED", unsigned=True)
    n_points = int(p_used[0]) if p_used is not None and p_used.size else head.point_count
    if p_used is not None and p_used.size and n_points != head.point_count:
        notes.append(f"header says {head.point_count} points, POINT:USED {n_points}; POINT:USED is used")

    scale = params.number("POINT:SCALE")
    if scale is None or scale == 0:
        scale = head.scale
    if not math.isfinite(scale):
        raise _fail(path, f"POINT:SCALE is {scale}; expected a finite number (negative = float storage)")
    is_float = scale < 0
    if not is_float and scale == 0 and n_points > 0:
        raise _fail(path, "POINT:SCALE and the header scale are both 0: integer coordinates "
                          "cannot be scaled")

    point_rate = params.number("POINT:RATE")
    if point_rate is None or point_rate <= 0:
        point_rate = head.rate
    if not (math.isfinite(point_rate) and point_rate > 0):
        raise _fail(path, f"point rate is {point_rate} Hz (POINT:RATE and header); expected a "
                          "positive rate")
    layout = _Layout(n_points=n_points, is_float=is_float, scale=scale, point_rate=point_rate,
                     n_analog=0, apf=0, analog_words=0, analog_rate=0.0)
    _analog_layout(layout, params, head, claims, avail_bytes, notes, path)
    return layout


def _fits(frame_bytes: int, claims: list[int], avail_bytes: int) -> bool:
    """Whether some claimed frame count fills the data section with frames of this
    size, to within the padding of its last 512-byte block."""
    return any(0 <= avail_bytes - c * frame_bytes < 512 for c in claims if c > 0)


def _analog_layout(layout: _Layout, params: Params, head: _Header, claims: list[int],
                   avail_bytes: int, notes: list[str], path: Path) -> None:
    """Fill in the analog channels, samples per frame and analog rate of ``layout``.

    Two sources give the samples per frame: ANALOG:RATE / POINT:RATE, and the
    header's analog words per frame / ANALOG:USED. When they disagree, the one
    whose frame size the data section's length supports is taken.
    """
    point_rate = layout.point_rate
    a_used = params.ints("ANALOG:USED", unsigned=True)
    if a_used is not None and a_used.size:
        n_analog = int(a_used[0])
    else:
        n_analog = head.analog_count // head.apf if head.apf else 0
    a_rate_param = params.number("ANALOG:RATE")
    apf_rate = None
    if a_rate_param is not None and a_rate_param > 0:
        ratio = a_rate_param / point_rate
        if abs(ratio - round(ratio)) < 1e-3 * max(1.0, ratio) and round(ratio) >= 1:
            apf_rate = int(round(ratio))

    if n_analog == 0:
        apf = apf_rate or head.apf
        if head.analog_count:
            notes.append(f"header has {head.analog_count} analog words per frame but ANALOG:USED "
                         "is 0; they are skipped")
        layout.apf, layout.analog_words = apf, head.analog_count
        layout.analog_rate = float(a_rate_param) if a_rate_param else float(apf * point_rate)
        return

    apf_head = head.analog_count // n_analog if head.analog_count % n_analog == 0 else None
    if apf_head == 0:
        apf_head = None
    rate_text = f"ANALOG:RATE {a_rate_param:g} Hz / POINT:RATE {point_rate:g} Hz" \
        if a_rate_param is not None else "ANALOG:RATE (absent)"
    head_text = f"the header's {head.analog_count} analog words per frame / ANALOG:USED {n_analog}"
    if apf_rate is None and apf_head is None:
        raise _fail(
            path,
            f"{head.analog_count} analog words per frame do not divide into ANALOG:USED = {n_analog} "
            f"channels and ANALOG:RATE ({a_rate_param}) is not an integer multiple of "
            f"POINT:RATE ({point_rate:g} Hz); the analog layout cannot be recovered",
        )
    if apf_rate is None:
        apf = apf_head
        notes.append(
            f"ANALOG:RATE ({a_rate_param} Hz) is not {apf} x POINT:RATE ({point_rate:g} Hz) "
            f"as the header's {head.analog_count} analog words per frame imply; "
            f"analog rate taken as {apf * point_rate:g} Hz"
        )
    elif apf_head is None or apf_head == apf_rate:
        apf = apf_rate
        if head.analog_count != n_analog * apf:
            notes.append(
                f"header says {head.analog_count} analog words per frame, which is not a multiple "
                f"of ANALOG:USED = {n_analog}; using ANALOG:RATE/POINT:RATE = {apf} samples per frame"
            )
    else:
        apf = _choose_by_size(layout, n_analog, apf_rate, apf_head, rate_text, head_text,
                              claims, avail_bytes, notes, path)
    layout.n_analog, layout.apf, layout.analog_words = n_analog, apf, n_analog * apf
    layout.analog_rate = apf * point_rate


def _choose_by_size(layout: _Layout, n_analog: int, apf_rate: int, apf_head: int, rate_text: str,
                    head_text: str, claims: list[int], avail_bytes: int, notes: list[str],
                    path: Path) -> int:
    """Samples per frame when parameters say ``apf_rate`` and the header ``apf_head``."""
    bytes_of = {apf: (4 * layout.n_points + n_analog * apf) * layout.word
                for apf in (apf_rate, apf_head)}
    fit = {apf: _fits(fb, claims, avail_bytes) for apf, fb in bytes_of.items()}
    exact = [apf for apf in (apf_rate, apf_head) if fit[apf]]
    frames = max(claims) if claims else 0
    sizes = (f"{frames} frames x {bytes_of[apf_rate]} bytes = {frames * bytes_of[apf_rate]}, "
             f"or x {bytes_of[apf_head]} bytes = {frames * bytes_of[apf_head]}")
    if len(exact) == 1:
        apf = exact[0]
        source = rate_text if apf == apf_rate else head_text
        other = apf_head if apf == apf_rate else apf_rate
        notes.append(
            f"analog samples per frame: {rate_text} gives {apf_rate}, {head_text} gives "
            f"{apf_head}; the data section ({avail_bytes} bytes) holds the layout of {source}, "
            f"so {apf} samples per frame are read, not {other}"
        )
        return apf
    # a shorter layout "fitting" a truncated or padded file is no evidence: only exact fits count
    why = "fit both" if len(exact) == 2 else "fit neither"
    raise _fail(
        path,
        f"analog samples per frame are ambiguous: {rate_text} gives {apf_rate}, {head_text} gives "
        f"{apf_head}, and the data section's {avail_bytes} bytes {why} ({sizes}); the file cannot "
        "be read without guessing the frame stride — re-export it, or repair the header's analog "
        "words per frame or ANALOG:RATE",
    )


def _frame_count(layout: _Layout, claims: list[int], avail_bytes: int, notes: list[str],
                 path: Path) -> tuple[int, int]:
    """(frames to read, frames claimed): the largest claim the data section holds."""
    frame_bytes = layout.words_per_frame * layout.word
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
    return n_frames, claimed


def _read_frames(fh, data_start: int, n_frames: int, layout: _Layout, codec: Codec,
                 path: Path) -> np.ndarray:
    """The data section as (N, words per frame): raw words (int16 or float32, DEC as float64)."""
    fh.seek(data_start)
    wpf = layout.words_per_frame
    count = n_frames * wpf
    if layout.is_float:
        dtype = np.dtype("<u4") if codec.is_dec else np.dtype(codec.endian + "f4")
    else:
        dtype = np.dtype(codec.endian + "i2")
    raw = np.fromfile(fh, dtype=dtype, count=count) if count else np.zeros(0, dtype)
    if raw.size < count:
        raise _fail(path, f"data section ended after {raw.size} of {count} words")
    frames = raw.reshape(n_frames, wpf)
    if layout.is_float and codec.is_dec:
        frames = dec_to_float64(frames)
    return frames


# ------------------------------------------------------------------ points, analogs


def _point_unit(params: Params, n_points: int, notes: list[str], path: Path) -> tuple[str, float]:
    """POINT:UNITS and metres per unit; one string, or one per point that all agree."""
    given = [v for v in (params.strings("POINT:UNITS") or []) if v]
    distinct = list(dict.fromkeys(given))
    if not distinct:
        if n_points:
            notes.append("POINT:UNITS is missing; millimetres assumed (the C3D default)")
        units = "mm"
    elif len(distinct) == 1:
        units = distinct[0]
    else:
        raise _fail(path, f"POINT:UNITS gives {len(given)} units that differ "
                          f"({', '.join(repr(u) for u in distinct[:6])}); one length unit for every "
                          "point is expected — convert the file to one unit")
    key = units.lower().strip()
    if key in UNIT_TO_M:
        return units, UNIT_TO_M[key]
    # a unit's name cut short by a fixed-width field ('mete' for 'meters', c3d.org sample15):
    # read when at least 4 letters name one unit only
    long_names = [n for n in UNIT_TO_M if len(n) > 3 and n.startswith(key)] if len(key) >= 4 else []
    if long_names and len({UNIT_TO_M[n] for n in long_names}) == 1:
        notes.append(f"POINT:UNITS is {units!r}, read as {long_names[0]} (a truncated "
                     f"{long_names[0]!r})")
        return long_names[0], UNIT_TO_M[long_names[0]]
    raise _fail(path, f"POINT:UNITS is {units!r}; expected one of mm, cm, m, in — "
                      "convert the file to a length unit")


def _points(frames: np.ndarray, layout: _Layout, params: Params, notes: list[str],
            path: Path) -> tuple[np.ndarray, list[str], str]:
    """Marker positions (N, M, 3) [m] with invalid samples NaN, labels, POINT:UNITS."""
    n_frames, n_points = frames.shape[0], layout.n_points
    units, unit_m = _point_unit(params, n_points, notes, path)
    pts = frames[:, :4 * n_points].reshape(n_frames, n_points, 4)
    resid = pts[:, :, 3]
    with np.errstate(invalid="ignore", over="ignore"):
        if layout.is_float:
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
            xyz = np.multiply(pts[:, :, :3], float(np.float32(layout.scale)) * unit_m, dtype=np.float64)
            xyz[invalid] = np.nan

    labels = params.labels("POINT", "LABELS")[:n_points]
    if len(labels) < n_points:
        if params.get("POINT:LABELS") is not None:
            notes.append(f"POINT:LABELS has {len(labels)} labels for {n_points} points; "
                         "the rest are named POINTnn")
        labels += [f"POINT{i + 1:02d}" for i in range(len(labels), n_points)]
    return xyz, labels, units


def _analogs(frames: np.ndarray, layout: _Layout, params: Params,
             notes: list[str]) -> tuple[np.ndarray, list[str], list[str]]:
    """Analog samples (N * apf, C) in physical units, their labels and units."""
    n_frames, n_analog, apf = frames.shape[0], layout.n_analog, layout.apf
    start = 4 * layout.n_points
    unsigned = (params.string("ANALOG:FORMAT") or "").upper().startswith("UNSIGNED")
    if n_analog:
        an_raw = frames[:, start:start + layout.analog_words].reshape(n_frames * apf, n_analog)
    else:  # no channels: keep the sample count the analog rate implies, (N * apf, 0)
        per = layout.analog_rate / layout.point_rate
        n_a = n_frames * int(round(per)) if abs(per - round(per)) < 1e-3 else 0
        an_raw = np.zeros((n_a, 0))
    if not layout.is_float and unsigned:
        an_raw = an_raw.view(np.uint16) if an_raw.dtype.itemsize == 2 else an_raw
    gen = params.number("ANALOG:GEN_SCALE")
    gen = 1.0 if gen is None else gen
    scales = _per_channel(params.numbers("ANALOG:SCALE"), n_analog, 1.0, "ANALOG:SCALE", notes)
    stored = params.get("ANALOG:OFFSET")
    if stored is not None and stored.bpe == 4 and n_analog:
        # The specification makes OFFSET 16-bit integers (signed, or unsigned with
        # ANALOG:FORMAT UNSIGNED); some exporters store floats. The number stored is the
        # zero the exporter meant: it is subtracted as it is, not rounded (docs/c3d.md).
        notes.append("ANALOG:OFFSET is stored as floating point, where the C3D specification has "
                     "16-bit integers; its values are subtracted as stored")
        raw_offsets = params.numbers("ANALOG:OFFSET")
    else:
        raw_offsets = params.ints("ANALOG:OFFSET", unsigned=unsigned)
    offsets = _per_channel(raw_offsets, n_analog, 0.0, "ANALOG:OFFSET", notes)
    analogs = (an_raw.astype(np.float64) - offsets) * (scales * gen)

    labels = params.labels("ANALOG", "LABELS")[:n_analog]
    if len(labels) < n_analog:
        labels += [f"ANALOG{i + 1:02d}" for i in range(len(labels), n_analog)]
    units = (params.labels("ANALOG", "UNITS") or [])[:n_analog]
    units += [""] * (n_analog - len(units))
    return analogs, labels, units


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


def _events(params: Params, head: bytes, codec: Codec) -> list[tuple[str, float]]:
    """EVENT group (CONTEXTS + LABELS, TIMES as minutes, seconds); header events otherwise."""
    labels = params.strings("EVENT:LABELS")
    times = params.numbers("EVENT:TIMES")
    if labels is not None and times is not None:
        used = params.number("EVENT:USED")
        contexts = params.strings("EVENT:CONTEXTS") or []
        p = params.get("EVENT:TIMES")
        if p is not None and len(p.dims) >= 2 and p.dims[0] == 2:
            times = times[:times.size // 2 * 2].reshape(-1, 2)
            secs = times[:, 0] * 60.0 + times[:, 1]
        else:
            secs = times
        n = min(len(labels), len(secs))
        if used is not None:
            n = min(n, max(0, int(used)))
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
            out.append((decode_text(head[396 + 4 * i:400 + 4 * i]), float(secs[i])))
    return sorted(out, key=lambda ev: ev[1])
