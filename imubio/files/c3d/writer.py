"""Writing a :class:`~imubio.files.c3d.trial.Trial` as a C3D file.

:func:`write_c3d` builds the file with ``c3d.Writer`` (Intel, float storage)
and sets ANALOG:SCALE (1), ANALOG:OFFSET (0), ANALOG:GEN_SCALE (1), UNITS,
LABELS and DESCRIPTIONS explicitly (left to itself the Writer writes empty
SCALE/OFFSET, on which ezc3d fails), so both ``ezc3d`` and ``c3d`` read the
file back with the same values. The bytes depend only on the trial (no
timestamps), so a dataset regenerates byte for byte. Other processor formats,
integer storage and damaged variants are made by the tests' own encoder
(``tests/c3d_forge.py``), not here.
"""

from __future__ import annotations

import math
import os
import struct
import warnings
from collections.abc import Sequence
from io import BytesIO
from pathlib import Path

import numpy as np

from imubio.errors import C3DError
from imubio.files.c3d.trial import Trial

__all__ = ["write_c3d", "encode_c3d"]

MAX_LABELS = 255  # one LABELS parameter holds at most 255 strings (dimension byte)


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
    if n_points > MAX_LABELS or n_analog > MAX_LABELS:
        raise C3DError(f"{n_points} markers / {n_analog} channels; write_c3d supports at most "
                       f"{MAX_LABELS} of each")
    if n_frames == 0:
        raise C3DError("the trial has no frames; a C3D file holds at least one frame")
    if trial.first_frame < 1:
        raise C3DError(f"first_frame is {trial.first_frame}; C3D frames are numbered from 1")
    return n_frames, n_points, n_analog, apf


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
    text = "".join(v + " " * (width - len(b)) for v, b in zip(values, enc, strict=True))
    group.set_str(name, desc, text, width, len(values))


def encode_c3d(trial: Trial, units: str = "mm") -> bytes:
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
    the end of the file (here the padding is cut).
    Rates whose float32 ratio is not exactly the samples per frame (59.94 Hz
    x 5) fail the Writer's consistency assertion; for those alone the check is
    skipped, and ANALOG:RATE is the float32 at or just above apf x POINT:RATE
    (ezc3d truncates the ratio; read_c3d and ``c3d`` round it).
    """

    import c3d  # the c3d package only when writing

    n_frames, n_points, n_analog, apf = _check_writable(trial, units)
    unit_per_m = 1000.0 if units == "mm" else 1.0

    # ANALOG:RATE as float32, rounded up where needed: ezc3d truncates the float32 ratio
    # ANALOG:RATE / POINT:RATE to samples per frame, so it must not fall below apf
    f_point = float(np.float32(trial.point_rate))
    a32 = np.float32(apf * f_point)
    if float(a32) / f_point < apf:
        a32 = np.nextafter(a32, np.float32(np.inf))
    w = c3d.Writer(point_rate=trial.point_rate,
                   analog_rate=apf * f_point,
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

    if float(a32) / f_point != apf:  # its setter refuses such a rate: set the parameter itself
        w.analog_group.set("RATE", "Analog samples per second", 4, "<f", a32)
        w._check_metadata = lambda: None  # its only failing check is the float32 rate ratio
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
        The file exists and ``overwrite`` is False, the trial has no frames,
        the rates do not divide, the analog sample count does not match the
        frames, or a label is too long.

    Notes
    -----
    NaN marker samples are stored as invalid (residual word -1, coordinates 0)
    and read back as NaN. ANALOG:SCALE = 1, OFFSET = 0, GEN_SCALE = 1, so the
    stored float32 is the physical value. The file is built by ``c3d.Writer``
    (see :func:`encode_c3d` for the quirks worked around). Read back, values equal the
    trial's within float32 precision (relative 6e-8, plus the mm→m rounding).
    No timestamps: the same trial gives the same bytes.

    Examples
    --------
    >>> import tempfile, numpy as np
    >>> from pathlib import Path
    >>> rng = np.random.default_rng(2)
    >>> trial = Trial.from_points(rng.normal(size=(5, 1, 3)), ["M1"], 50.0)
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
    blob = encode_c3d(trial, units=units)
    tmp = path.with_name(path.name + ".part")
    tmp.write_bytes(blob)
    os.replace(tmp, path)
    return path
