"""Marker trajectories kept as text: OpenSim's TRC format and marker CSV tables.

Both are read into the same :class:`~imubio.files.c3d.Trial` the C3D reader gives: points
time-first, shape ``(N, M, 3)``, in metres, in the frame the file is written in; a
marker not seen is NaN. Frames missing from the file (a jump in the time or index
column) become NaN rows, so ``trial.point_time`` is uniform. The frame's first number
comes from the time column, ``first_frame = round(t0 * rate) + 1``, as in C3D.

- **TRC** (Motion Analysis' "track row column" text, OpenSim's marker format): line 1
  ``PathFileType 4 (X/Y/Z) name``; line 2 the keys ``DataRate CameraRate NumFrames
  NumMarkers Units OrigDataRate OrigDataStartFrame OrigNumFrames`` and line 3 their
  values; line 4 ``Frame#``, ``Time`` and one label per marker; line 5 ``X1 Y1 Z1 X2
  ...``; then one tab-separated row a frame, an empty cell a marker not seen. Units
  ``mm``, ``cm`` or ``m``.
- **Marker CSV**: one column per coordinate, its name the marker and the axis
  (``l_toe_x``, ``L_TOE.x``, or two header rows ``L_TOE`` over ``x`` as gaitmap writes
  them, which :class:`~imubio.files.tables.TableLayout` joins to ``L_TOE/x``); time from a
  time column or from an index column and a rate, as the layout says.

Errors are :class:`~imubio.errors.TRCError` and :class:`~imubio.errors.CSVError`; each
names the file and the line.
"""

from __future__ import annotations

import os
import re
import warnings
from pathlib import Path

import numpy as np

from imubio.errors import CSVError, DataQualityWarning, TRCError
from imubio.files.c3d import Trial
from imubio.files.tables import TableLayout, TextTable

#: No optical system samples slower than this [Hz]; a marker table's time that implies a slower
#: one is in milliseconds (120 Hz in ms steps by 8.33, which as seconds is 0.12 Hz).
MIN_MARKER_RATE_HZ = 5.0

__all__ = ["MARKER_UNITS", "read_trc", "write_trc", "read_marker_csv", "TRC_KEYS"]

#: Length units a marker file may be in, and metres per unit.
MARKER_UNITS = {"m": 1.0, "cm": 0.01, "mm": 1e-3}
#: The keys of a TRC file's second line, in the order OpenSim requires them.
TRC_KEYS = ("DataRate", "CameraRate", "NumFrames", "NumMarkers", "Units", "OrigDataRate",
            "OrigDataStartFrame", "OrigNumFrames")
#: A coordinate column's name: the marker, a separator, the axis (``L_TOE/x``, ``l_toe_x``).
_COORDINATE = re.compile(r"^(?P<marker>.+?)[/_.\s:](?P<axis>[xyzXYZ])$")


def _unit_factor(unit: str, where: str) -> float:
    factor = MARKER_UNITS.get(str(unit).strip().lower())
    if factor is None:
        raise TRCError(f"{where}: units {unit!r} are not a length unit the suite knows; "
                       f"expected one of {', '.join(MARKER_UNITS)}")
    return factor


def _on_frames(time: np.ndarray, rate: float, values: np.ndarray, path: Path, line_of,
               error=TRCError) -> tuple[np.ndarray, int]:
    """Put rows sampled at ``time`` on the uniform frame grid of ``rate`` (missing frames NaN).

    Returns the points, shape (n_frames, M, 3), and the 1-based number of the first frame.
    """
    x = np.asarray(time, float) * rate
    rel = x - x[0]
    k = np.round(rel).astype(np.int64)
    off = np.abs(rel - k)
    if off.max() > 0.25:
        row = int(np.argmax(off > 0.25))
        raise error(f"{path}: line {line_of(row)}: time {time[row]:.6g} s is not on the frame grid of "
                    f"{rate:g} Hz that starts at {time[0]:.6g} s (off by {off[row]:.2f} frames); "
                    "the rate or the time column is wrong")
    if np.any(np.diff(k) <= 0):
        row = int(np.flatnonzero(np.diff(k) <= 0)[0]) + 1
        raise error(f"{path}: line {line_of(row)}: time {time[row]:.6g} s does not come after the "
                    f"previous row's {time[row - 1]:.6g} s; sort the rows or fix the time column")
    if len(k) > 2 and np.median(np.diff(k)) >= 2:   # dropped frames are a few, not every other one
        step = float(np.median(np.diff(time)))
        raise error(f"{path}: the time column steps by {step:.6g} s ({1 / step:.6g} Hz) but the rate is "
                    f"{rate:g} Hz, which would leave {int(np.median(np.diff(k))) - 1} of every "
                    f"{int(np.median(np.diff(k)))} frames empty; correct the rate (a TRC's DataRate, line 3) "
                    "or the time column")
    start = float(np.round(x[0]))
    if abs(x[0] - start) > 0.01:
        warnings.warn(f"{path}: the first frame's time {time[0]:.6g} s is not a whole number of frames "
                      f"at {rate:g} Hz; its time is taken as {start / rate:.6g} s (a shift of "
                      f"{(start - x[0]) / rate * 1e3:.3g} ms, which the IMU-to-markers lag absorbs)",
                      DataQualityWarning, stacklevel=3)
    out = np.full((int(k[-1]) + 1,) + values.shape[1:], np.nan)
    out[k] = values
    return out, int(start) + 1


# --------------------------------------------------------------------------------- TRC
def _cells(line: str) -> list[str]:
    """A TRC line's cells: tab-separated (white space when the line has no tab)."""
    line = line.rstrip("\r\n")
    cells = line.split("\t") if "\t" in line else line.split()
    return [c.strip() for c in cells]


def read_trc(path: str | os.PathLike) -> Trial:  # noqa: C901 (the header's optional fields checked in file order)
    """Read a TRC marker file (OpenSim's and Motion Analysis' text format) into a Trial.

    Parameters
    ----------
    path : str or path-like
        The ``.trc`` file.

    Returns
    -------
    Trial
        ``points`` (N, M, 3) in metres, in the file's own frame (converted from its
        Units); NaN where a cell is empty or a frame is missing; ``point_rate`` the
        file's DataRate; ``first_frame`` from the first row's time.

    Raises
    ------
    TRCError
        The file is missing; a header line is not what TRC puts there (line 1 not
        ``PathFileType``, keys or values missing, unknown units); the number of marker
        labels or coordinate columns differs from NumMarkers; a data row has more or
        fewer cells than ``2 + 3 * NumMarkers``, a cell is not a number, or the time does
        not step by 1 / DataRate. The message names the file and the line.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = Path(tmp) / "two.trc"
    ...     _ = p.write_text("PathFileType\\t4\\t(X/Y/Z)\\ttwo.trc\\n" + "\\t".join(TRC_KEYS) + "\\n"
    ...                      "100\\t100\\t3\\t1\\tmm\\t100\\t1\\t3\\nFrame#\\tTime\\tRTH1\\n\\t\\tX1\\tY1\\tZ1\\n\\n"
    ...                      "1\\t0.00\\t10\\t20\\t30\\n2\\t0.01\\t\\t\\t\\n3\\t0.02\\t11\\t21\\t31\\n")
    ...     trial = read_trc(p)
    >>> trial.point_labels, trial.marker("RTH1")[:, 0].tolist()
    (['RTH1'], [0.01, nan, 0.011])
    """
    path = Path(path)
    if not path.is_file():
        raise TRCError(f"{path}: no such TRC file")
    try:
        lines = path.read_text(encoding="utf-8-sig").splitlines()
    except UnicodeDecodeError as err:
        raise TRCError(f"{path}: is not a text file ({err}); a TRC file is tab-separated text") from None
    if len(lines) < 5:
        raise TRCError(f"{path}: has {len(lines)} line(s); a TRC file has 5 header lines "
                       "(PathFileType, the keys, their values, the marker labels, X1 Y1 Z1 ...) and data")
    first = lines[0].split()
    if not first or first[0] != "PathFileType":
        raise TRCError(f"{path}: line 1 is {lines[0][:60]!r}; a TRC file starts with "
                       "'PathFileType 4 (X/Y/Z) <name>' (is this a TRC file?)")
    keys = [c for c in _cells(lines[1]) if c]
    values = [c for c in _cells(lines[2]) if c]
    if len(keys) != len(values):
        raise TRCError(f"{path}: line 2 has {len(keys)} keys ({' '.join(keys)}) but line 3 has "
                       f"{len(values)} values; each key needs its value")
    header = dict(zip(keys, values, strict=True))
    missing = [k for k in ("DataRate", "NumMarkers", "Units") if k not in header]
    if missing:
        raise TRCError(f"{path}: line 2 lacks {', '.join(missing)}; it has {' '.join(keys)} (a TRC "
                       f"header names {' '.join(TRC_KEYS)})")
    try:
        rate = float(header["DataRate"])
        n_markers = int(header["NumMarkers"])
    except ValueError:
        raise TRCError(f"{path}: line 3: DataRate {header['DataRate']!r} and NumMarkers "
                       f"{header['NumMarkers']!r} must be numbers") from None
    if not (np.isfinite(rate) and rate > 0) or n_markers < 0:
        raise TRCError(f"{path}: line 3: DataRate {rate:g} Hz and NumMarkers {n_markers}; "
                       "expected a positive rate and a marker count ≥ 0")
    to_m = _unit_factor(header["Units"], f"{path}: line 3")
    labels_row = [c for c in _cells(lines[3]) if c]
    if labels_row[:2] != ["Frame#", "Time"]:
        raise TRCError(f"{path}: line 4 starts {' '.join(labels_row[:2])!r}; a TRC file's line 4 "
                       "is 'Frame#', 'Time', then one label per marker")
    labels = labels_row[2:]
    if len(labels) != n_markers:
        raise TRCError(f"{path}: line 3 says NumMarkers {n_markers} but line 4 names {len(labels)} "
                       f"marker(s) ({', '.join(labels) or 'none'}); correct NumMarkers or the labels")
    if len(set(labels)) != len(labels):
        twice = sorted({s for s in labels if labels.count(s) > 1})
        raise TRCError(f"{path}: line 4 names the marker(s) {twice} more than once; labels must be unique")
    coords = [c for c in _cells(lines[4]) if c]
    if len(coords) != 3 * n_markers:
        raise TRCError(f"{path}: line 5 has {len(coords)} coordinate labels (X1 Y1 Z1 ...) for "
                       f"{n_markers} marker(s); expected {3 * n_markers}")
    width = 2 + 3 * n_markers
    rows, line_numbers = [], []
    started = False
    for number, line in enumerate(lines[5:], start=6):
        cells = _cells(line)
        if not any(cells):
            if started:  # an empty line ends the data (as in OpenSim); nothing may follow
                rest = next((n for n, s in enumerate(lines[number:], start=number + 1) if s.strip()), None)
                if rest is not None:
                    raise TRCError(f"{path}: line {number} is empty but data follow on line {rest}; "
                                   "remove the empty line (it ends the data for OpenSim)")
                break
            continue
        started = True
        if len(cells) == width + 1 and cells[-1] == "":
            cells = cells[:-1]  # a trailing tab, as OpenSim writes every row
        if len(cells) != width:
            raise TRCError(f"{path}: line {number} has {len(cells)} cells; a row of {n_markers} "
                           f"marker(s) has {width} (Frame#, Time, X Y Z per marker; an empty cell "
                           "for a marker not seen)")
        try:
            rows.append([float(c) if c else np.nan for c in cells])
        except ValueError:
            bad = next(c for c in cells if c and not _is_float(c))
            raise TRCError(f"{path}: line {number}: {bad!r} is not a number") from None
        line_numbers.append(number)
    if not rows:
        raise TRCError(f"{path}: no data rows after the 5 header lines")
    data = np.asarray(rows)
    time = data[:, 1]
    if not np.isfinite(time).all():
        row = int(np.flatnonzero(~np.isfinite(time))[0])
        raise TRCError(f"{path}: line {line_numbers[row]}: the Time cell is empty; every row needs its time")
    xyz = data[:, 2:].reshape(len(data), n_markers, 3) * to_m
    # A marker with one coordinate empty is not seen at all (as OpenSim reads it).
    xyz[np.isnan(xyz).any(axis=2)] = np.nan
    points, first_frame = _on_frames(time, rate, xyz, path, lambda r: line_numbers[r])
    _frames_as_said(path, header, len(rows), line_numbers[-1])
    return Trial.from_points(points, labels, rate, first_frame=first_frame, source=str(path))


def _frames_as_said(path, header: dict, n_rows: int, last_line: int) -> None:
    """Refuse a TRC with fewer data rows than its NumFrames: the file was cut short."""
    if "NumFrames" not in header:
        return
    try:
        said = int(header["NumFrames"])
    except ValueError:
        raise TRCError(f"{path}: line 3: NumFrames {header['NumFrames']!r} must be a whole number") from None
    if n_rows < said:
        raise TRCError(f"{path}: line 3 says NumFrames {said}, but the data end after {n_rows} rows (line "
                       f"{last_line}): the file is cut short (an interrupted copy or export); export it "
                       "again, or set NumFrames to the rows it has")


def _is_float(text: str) -> bool:
    try:
        float(text)
    except ValueError:
        return False
    return True


def write_trc(path: str | os.PathLike, trial: Trial, *, R_O_G: np.ndarray | None = None,
              units: str = "mm", comment: str = "", overwrite: bool = False) -> Path:
    """Write a trial's markers as a TRC file that OpenSim's ``TRCFileAdapter`` reads.

    Parameters
    ----------
    path : str or path-like
        Destination ``.trc``; its folder must exist.
    trial : Trial
        Points (N, M, 3) in the lab frame G [m], NaN where not seen.
    R_O_G : ndarray, shape (3, 3), optional
        Rotation taking G coordinates into the file's frame O (``p_O = R_O_G @ p_G``),
        e.g. OpenSim's y-up ground; identity by default.
    units : {"mm", "cm", "m"}, default "mm"
        The file's Units (OpenSim's tools expect mm unless told otherwise).
    comment : str, optional
        Text put on line 1 after the file name (TRC has no comment lines; OpenSim keeps
        line 1 as the file's "header" and ignores what follows ``PathFileType``).
    overwrite : bool, default False
        Replace an existing file; otherwise an existing file is an error.

    Returns
    -------
    Path
        The path written.

    Raises
    ------
    TRCError
        The file exists and ``overwrite`` is False, the trial has no frames, a label
        holds a tab or is empty, or ``R_O_G`` is not a rotation.

    Notes
    -----
    Coordinates are written to 1 nm (6 decimals in mm), times to 9 significant digits of
    ``trial.point_time``; a NaN sample is an empty cell. Frame# counts from
    ``trial.first_frame``.
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise TRCError(f"{path}: exists; refusing to overwrite it (pass overwrite=True, or "
                       "write elsewhere)")
    scale = 1.0 / _unit_factor(units, f"write_trc({path.name})")
    if trial.n_frames == 0:
        raise TRCError(f"{path}: the trial has no frames; nothing to write")
    for label in trial.point_labels:
        if not label or any(ch in label for ch in "\t\r\n "):
            raise TRCError(f"{path}: marker label {label!r} is empty or holds white space, which TRC "
                           "cannot hold (cells are tab-separated); rename the marker")
    R = np.eye(3) if R_O_G is None else np.asarray(R_O_G, float)
    if R.shape != (3, 3) or not np.allclose(R @ R.T, np.eye(3), atol=1e-9) or np.linalg.det(R) < 0:
        raise TRCError(f"{path}: R_O_G is not a rotation matrix (shape {R.shape}, orthonormal, det +1)")
    n, m = trial.n_frames, len(trial.point_labels)
    p_O = np.einsum("ij,nmj->nmi", R, trial.points) * scale
    rate = f"{trial.point_rate:.10g}"
    lines = [f"PathFileType\t4\t(X/Y/Z)\t{path.name}" + (f"\t{comment}" if comment else ""),
             "\t".join(TRC_KEYS),
             "\t".join([rate, rate, str(n), str(m), units, rate, str(trial.first_frame), str(n)]),
             "\t".join(["Frame#", "Time"] + [f"{lab}\t\t" for lab in trial.point_labels]).rstrip("\t"),
             "\t".join(["", ""] + [f"{a}{k + 1}" for k in range(m) for a in "XYZ"]),
             ""]
    cells = np.char.mod("%.6f", p_O.reshape(n, 3 * m)) if m else np.zeros((n, 0), str)
    cells = np.where(np.isnan(p_O.reshape(n, 3 * m)), "", cells)
    frames = trial.first_frame + np.arange(n)
    times = np.char.mod("%.9g", trial.point_time)
    # Every row ends with a tab, as OpenSim writes them: its reader drops a last empty
    # cell, so without it a last marker not seen would make the row one cell short.
    body = ["\t".join([str(f), t, *row]) + "\t" for f, t, row in zip(frames, times, cells.tolist(), strict=True)]
    path.write_text("\n".join(lines + body) + "\n", encoding="utf-8")
    return path


# --------------------------------------------------------------------------- marker CSV
def read_marker_csv(path: str | os.PathLike, layout: TableLayout, unit: str = "mm") -> Trial:
    """Read a table of marker coordinates (one column per marker and axis) into a Trial.

    Parameters
    ----------
    path : str or path-like
        Delimited text file, one row a frame.
    layout : TableLayout
        Header rows, time column (or index column and rate), delimiter. With two header
        rows (marker over axis), a column's name is ``marker/axis``.
    unit : {"mm", "cm", "m"}, default "mm"
        Unit of the coordinates.

    Returns
    -------
    Trial
        Points (N, M, 3) [m] in the file's frame, markers in the order their columns
        first appear; NaN for an empty cell (a marker with any coordinate empty is not
        seen) and for frames missing between rows; ``point_rate`` is ``layout.rate_hz``,
        else 1 / the median step of the time column.

    Raises
    ------
    CSVError
        No coordinate columns, a marker without all of x, y and z, an axis given twice,
        a non-numeric cell, an unknown unit, or times off the frame grid (names file
        and line).

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = Path(tmp) / "mocap.csv"
    ...     _ = p.write_text(",L_TOE,L_TOE,L_TOE\\n,x,y,z\\n0,1000,0,50\\n2,1010,0,\\n")
    ...     trial = read_marker_csv(p, TableLayout(header_rows=2, time_column=None, rate_hz=100.0,
    ...                                            index_column="column1"))
    >>> trial.point_labels, trial.marker("L_TOE")[:, 0].tolist(), trial.first_frame
    (['L_TOE'], [1.0, nan, nan], 1)
    """
    path = Path(path)
    if str(unit).strip().lower() not in MARKER_UNITS:
        raise CSVError(f"{path}: position unit {unit!r} is not one the suite knows; expected one of "
                       f"{', '.join(MARKER_UNITS)}")
    to_m = MARKER_UNITS[str(unit).strip().lower()]
    table = TextTable(path, layout)
    skip = {layout.time_column, layout.index_column}
    columns: dict[str, dict[str, int]] = {}
    for k, name in enumerate(table.names):
        if name in skip:
            continue
        hit = _COORDINATE.match(name)
        if hit is None:
            continue
        axes = columns.setdefault(hit["marker"], {})
        axis = hit["axis"].lower()
        if axis in axes:
            raise CSVError(f"{path}: marker {hit['marker']!r} has two {axis} columns "
                           f"({table.names[axes[axis]]!r} and {name!r}); give each coordinate once")
        axes[axis] = k
    if not columns:
        raise CSVError(f"{path}: no marker coordinate columns; expected names such as 'l_toe_x', "
                       "or marker over x/y/z in two header rows: set header_rows = 2 under "
                       "[optical.layout] in the study (with rate_hz, and index_column for a frame counter; "
                       f"docs/other_protocols.md, 'Markers as a table'); it has {', '.join(table.names)}")
    for marker, axes in columns.items():
        lacking = [a for a in "xyz" if a not in axes]
        if lacking:
            raise CSVError(f"{path}: marker {marker!r} has no {'/'.join(lacking)} column; each marker "
                           "needs x, y and z")
    time = table.time()
    rate = layout.rate_hz
    if rate is None:
        if time.size < 2:
            raise CSVError(f"{path}: one row and no rate_hz; give the layout's rate_hz")
        rate = float(1.0 / np.median(np.diff(time)))
        if rate < MIN_MARKER_RATE_HZ and layout.time_unit == "s":
            raise CSVError(f"{path}: the time column {layout.time_column!r} steps by {1 / rate:.4g} (median), which "
                           f"in seconds is a {rate:.3g} Hz marker system; no optical system is that slow: the time "
                           "looks like milliseconds, so set time_unit = \"ms\" under [optical.layout]")
    xyz = np.stack([np.column_stack([table.numbers(table.names[axes[a]]) for a in "xyz"])
                    for axes in columns.values()], axis=1) * to_m
    xyz[np.isnan(xyz).any(axis=2)] = np.nan
    points, first_frame = _on_frames(time, rate, xyz, path, table.line, error=CSVError)
    return Trial.from_points(points, list(columns), rate, first_frame=first_frame, source=str(path))
