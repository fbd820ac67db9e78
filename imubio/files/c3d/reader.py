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

import os
import struct
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imubio.errors import C3DError, C3DWarning
from imubio.files.c3d.codecs import Codec, dec_to_float64
from imubio.files.c3d.header import c3d_failure, data_offset, frame_claims, read_header, read_parameter_section
from imubio.files.c3d.layout import FrameLayout, frame_count, frame_layout
from imubio.files.c3d.parameters import Params, decode_text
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
            raise c3d_failure(path, msg) from None
        raise
    except _DAMAGE as err:
        raise c3d_failure(path, f"cannot be read as C3D ({type(err).__name__}: {err})") from err


def _read_unguarded(path: Path) -> tuple[Trial, Meta]:
    if not path.is_file():
        raise c3d_failure(path, "no such file")
    size = path.stat().st_size
    notes: list[str] = []
    with open(path, "rb") as fh:
        head = read_header(fh, path, size)
        codec = Codec(head.processor)
        params = read_parameter_section(fh, head, codec, size, notes)
        data_start = data_offset(params, head, notes, path)
        avail_bytes = max(0, size - data_start)
        first_frame, claims = frame_claims(params, head, notes)
        layout = frame_layout(params, head, claims, avail_bytes, notes, path)
        n_frames, claimed = frame_count(layout, claims, avail_bytes, notes, path)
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


def _read_frames(fh, data_start: int, n_frames: int, layout: FrameLayout, codec: Codec,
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
        raise c3d_failure(path, f"data section ended after {raw.size} of {count} words")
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
        raise c3d_failure(path, f"POINT:UNITS gives {len(given)} units that differ "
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
    raise c3d_failure(path, f"POINT:UNITS is {units!r}; expected one of mm, cm, m, in — "
                      "convert the file to a length unit")


def _points(frames: np.ndarray, layout: FrameLayout, params: Params, notes: list[str],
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


def _analogs(frames: np.ndarray, layout: FrameLayout, params: Params,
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
