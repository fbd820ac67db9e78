"""IMU files as vendors' software writes them: Xsens MT Manager, Movella DOT, APDM, Delsys, Shimmer.

``[imu] source = "<vendor>"`` names one of :data:`VENDORS`; :func:`read_vendor` then finds
what that layout holds without a ``[imu.layout]``: the preamble and comment lines, the
delimiter, the row of names (and a row of units under it), the rate in the header, the
clock (a counter that wraps, microseconds since power-on, milliseconds since the epoch, a
time column per signal) and each vendor's units. It returns the accelerometer and gyro in
SI on the file's own clock (:class:`VendorRecording`); :mod:`imubio.chains.clocks` brings that
clock onto the optical one.

What each layout is, and where it was read from, is in ``docs/vendor_files.md``. A file
that does not fit its vendor's layout gets a :class:`~imubio.errors.CSVError` (text) or
:class:`~imubio.errors.TableError` (HDF5) naming the line or dataset and what to write in
the study; a channel the study names that the file lacks is a
:class:`~imubio.errors.LabelError` listing those it has.
"""

from __future__ import annotations

import csv
import io
import re
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imubio.errors import CSVError, DegenerateGeometryWarning, LabelError, TableError
from imubio.units import STANDARD_GRAVITY as G

__all__ = ["Vendor", "VENDORS", "VendorRecording", "read_vendor", "match_vendor"]

#: A channel's unit, as imubio names it, and the factor to SI.
_TO_SI = {"m/s^2": 1.0, "g": G, "rad/s": 1.0, "deg/s": np.pi / 180}
#: How vendors write those units (after lower-casing and dropping spaces).
_SPELLINGS = {"m/s^2": "m/s^2", "m/(s^2)": "m/s^2", "m/s2": "m/s^2", "m/s²": "m/s^2", "g": "g",
              "rad/s": "rad/s", "deg/s": "deg/s", "degs": "deg/s", "dps": "deg/s", "°/s": "deg/s"}
#: Dropped packets up to this many in a row are filled by linear interpolation (with a
#: warning); a longer gap stays NaN and the chain refuses it, naming the time.
MAX_FILLED_PACKETS = 3
#: A rate from the header and one from the counter or time column may differ by this much
#: (relative): vendors round the nominal rate (60 Hz for 60.0006 Hz), a wrong rate is off by %.
RATE_AGREEMENT = 2e-3


@dataclass(frozen=True)
class Vendor:
    """One vendor's layout: what names its channels and its clock, and in which units.

    ``accel`` / ``gyro``: the three channel names (x, y, z), matched case-insensitively
    against the end of each column's name with its non-alphanumerics dropped (Shimmer's
    ``Shimmer_8A3E_Accel_LN_X_CAL``, Delsys' ``Thigh (3): ACC.X 3 (G)``).
    ``clock``: ``(column, unit [s], wrap)`` candidates tried in order, or ``"per_signal"``
    (Delsys: a time column before every signal). ``rate_pattern``: the header line giving the
    rate. ``comment``: a prefix of comment lines anywhere.
    """

    name: str
    label: str
    accel: tuple[str, str, str]
    gyro: tuple[str, str, str]
    accel_units: str
    gyro_units: str
    kind: str = "table"
    clock: tuple = ()
    rate_pattern: str | None = None
    comment: str | None = None
    source: str = ""


VENDORS: dict[str, Vendor] = {v.name: v for v in (
    Vendor("xsens_mt", "Xsens MT Manager export (.txt, one file per sensor)",
           ("Acc_X", "Acc_Y", "Acc_Z"), ("Gyr_X", "Gyr_Y", "Gyr_Z"), "m/s^2", "rad/s",
           clock=(("SampleTimeFine", 1e-4, 2.0 ** 32), ("PacketCounter", None, 2.0 ** 16)),
           rate_pattern=r"update\s*rate\s*[:=]?\s*([0-9.]+)\s*hz", comment="//",
           source="opensim-core XsensDataReader and its test files (MT Manager 4.x and 2020)"),
    Vendor("xsens_dot", "Movella DOT export (.csv)",
           ("Acc_X", "Acc_Y", "Acc_Z"), ("Gyr_X", "Gyr_Y", "Gyr_Z"), "m/s^2", "deg/s",
           clock=(("SampleTimeFine", 1e-6, 2.0 ** 32), ("PacketCounter", None, 2.0 ** 16)),
           rate_pattern=r"output\s*rate\s*[:=]?\s*,?\s*([0-9.]+)\s*hz",
           source="Movella DOT app and SDK exports (e.g. Allwillcome/XsensDot2Mtw4OpenSense)"),
    Vendor("apdm", "APDM Opal HDF5 (.h5, version 5: /Sensors/<id>/...)",
           ("Accelerometer",) * 3, ("Gyroscope",) * 3, "m/s^2", "rad/s", kind="hdf5",
           source="opensim-core APDMDataReader; scikit-digital-health io/apdm.py"),
    Vendor("delsys", "Delsys Trigno CSV export (a time column before every signal)",
           ("ACC X", "ACC Y", "ACC Z"), ("GYRO X", "GYRO Y", "GYRO Z"), "g", "deg/s",
           clock="per_signal", source="Trigno Discover / EMGworks CSV exports"),
    Vendor("shimmer", "Shimmer Consensys CSV (names, format and units rows)",
           ("Accel_LN_X_CAL", "Accel_LN_Y_CAL", "Accel_LN_Z_CAL"), ("Gyro_X_CAL", "Gyro_Y_CAL", "Gyro_Z_CAL"),
           "m/s^2", "deg/s", clock=(("Timestamp_Unix_CAL", 1e-3, None), ("Timestamp_CAL", 1e-3, None)),
           source="Shimmer Consensys CSV exports"),
)}


@dataclass(frozen=True)
class VendorRecording:
    """One sensor's samples from a vendor's file, in SI, on the file's own clock.

    Attributes
    ----------
    time : ndarray, shape (N,) — the file's clock [s] (unwrapped; epoch clocks as they are)
    fs : float — sampling rate [Hz]
    accel : ndarray, shape (N, 3) — specific force [m/s²], axes x, y, z of the sensor
    gyro : ndarray, shape (N, 3) — angular velocity [rad/s]
    columns : tuple of str — the file's columns read, accel then gyro
    clock : str — what the time came from (``"SampleTimeFine (100 µs ticks, unwrapped)"``)
    header_rate_hz : float or None — the rate the header states
    orientation : ndarray, shape (N, 4), or None — the vendor's own quaternion, w x y z
    dropped : int — packets missing from the counter (filled or NaN)
    """

    time: np.ndarray
    fs: float
    accel: np.ndarray
    gyro: np.ndarray
    columns: tuple[str, ...]
    clock: str
    header_rate_hz: float | None = None
    orientation: np.ndarray | None = None
    dropped: int = 0
    #: the sync (trigger) column asked for, on the same rows, as logged; None if none was asked
    sync: np.ndarray | None = None


def _key(name: str) -> str:
    return re.sub(r"[^0-9a-z]", "", name.lower())


def _unit(text: str) -> str | None:
    """A unit as a vendor writes it (``G``, ``m/(s^2)``, ``deg/s``) as imubio names it, or None."""
    return _SPELLINGS.get(text.strip().lower().replace(" ", ""))


def _unit_of(name: str) -> str | None:
    """A unit written in a column name's last parentheses: ``ACC X (G)`` → ``"g"``."""
    m = re.search(r"\(([^()]*)\)\s*$", name)
    return _unit(m.group(1)) if m else None


def _stem(name: str) -> str:
    """A column's name without its unit in parentheses and a channel number after it, as a key:
    Delsys' ``Thigh (3): ACC.X 3 (G)`` → ``thigh3accx``."""
    return _key(re.sub(r"\s+\d+\s*$", "", re.sub(r"\([^()]*\)\s*$", "", name).rstrip()))


def _find(names: list[str], wanted: str, path: Path, device: str | None, vendor: Vendor) -> int:
    """Index of the one column whose name ends with ``wanted`` (and names ``device``)."""
    key = _key(wanted)
    hits = [k for k, n in enumerate(names) if _stem(n).endswith(key)]
    if device is not None:
        hits = [k for k in hits if device.lower() in names[k].lower()]
    if len(hits) == 1:
        return hits[0]
    if not hits:
        near = [n for n in names if key[:3] in _key(n)]
        raise LabelError(f"{path}: no column named like {wanted!r}"
                         + (f" for device {device!r}" if device else "")
                         + f" ({vendor.label}); it has {', '.join(names)}"
                         + (f". Name the channels with imu.accel_channels / imu.gyro_channels "
                            f"(columns like {', '.join(near[:6])})" if near else
                            f". Is it a {vendor.label}? imu.source names the vendor"))
    shown = ", ".join(names[k] for k in hits)
    raise LabelError(f"{path}: {len(hits)} columns match {wanted!r} ({shown}): the file holds several "
                     "sensors; set imu.device to the one this sensor is (a text in its columns' names)")


def read_vendor(path: str | Path, vendor: str, *, device: str | None = None,
                accel_channels: tuple[str, ...] | None = None, gyro_channels: tuple[str, ...] | None = None,
                accel_units: str | None = None, gyro_units: str | None = None,
                rate_hz: float | None = None, sync_column: str | None = None) -> VendorRecording:
    """Read one sensor of a vendor's IMU file (see :data:`VENDORS`), in SI on the file's clock.

    Parameters
    ----------
    path : path — the file
    vendor : str — a key of :data:`VENDORS`
    device : str, optional — the sensor within a file of several (APDM's id or label, a
        Delsys sensor's name): a text its columns' names (or APDM's group) hold
    accel_channels, gyro_channels : three names each, optional — instead of the vendor's
    accel_units, gyro_units : str, optional — the channels' units where the file does not state
        them (default the vendor's); a file that states others is refused
    rate_hz : float, optional — the rate, where neither header nor clock gives it
    sync_column : str, optional — a column holding a sync pulse the optical system also
        recorded (``imu.sync_column``), returned as ``VendorRecording.sync``

    Raises
    ------
    CSVError, TableError
        The file does not fit the layout: no row of names, a counter that jumps backwards
        other than by its wrap, a header rate that disagrees with the clock, a line cut short.
    LabelError
        A channel is not in the file, or several sensors match and no ``device`` picks one.
    """
    path = Path(path)
    if vendor not in VENDORS:
        raise CSVError(f"imu.source = {vendor!r} is not a vendor imubio reads; expected one of "
                       f"{', '.join(VENDORS)} (or 'csv' with an [imu.layout])")
    spec = VENDORS[vendor]
    if not path.is_file():
        raise CSVError(f"{path}: no such file")
    if spec.kind == "hdf5":
        if sync_column is not None:
            raise TableError(f"{path}: imu.sync_column is read from text files; an APDM file's clock is "
                             "found from |ω| (leave imu.sync_column out) or given as imu.time_offset_s")
        return _read_apdm(path, spec, device, rate_hz)
    return _read_text(path, spec, device, accel_channels or spec.accel, gyro_channels or spec.gyro,
                      accel_units, gyro_units, rate_hz, sync_column)


# ----------------------------------------------------------------------------- text layouts
def _lines(path: Path) -> list[str]:
    try:
        return path.read_text(encoding="utf-8-sig").splitlines()
    except UnicodeDecodeError as err:
        raise CSVError(f"{path}: not a text file ({err}); is imu.source the right vendor?") from None


def _delimiter(line: str) -> str:
    counts = {d: line.count(d) for d in ("\t", ";", ",")}
    return max(counts, key=counts.get)


def _is_number(cell: str) -> bool:
    try:
        float(cell.replace(",", "."))
        return True
    except ValueError:
        return False


def _header(path: Path, spec: Vendor, lines: list[str], accel_first: str):
    """(index of the names line, delimiter, names, rows of names/units below it, preamble)."""
    key = _key(accel_first)
    for k, text in enumerate(lines):
        if spec.comment and text.lstrip().startswith(spec.comment):
            continue
        if key not in _key(text):
            continue
        delim = _delimiter(text)
        names = [c.strip() for c in next(csv.reader([text], delimiter=delim))]
        if not any(_stem(n).endswith(key) for n in names):
            continue
        extra = 0  # rows under the names that are not numbers: Shimmer's format and units rows
        while k + 1 + extra < len(lines):
            cells = [c.strip() for c in next(csv.reader([lines[k + 1 + extra]], delimiter=delim)) if c.strip()]
            if cells and not _is_number(cells[0]):
                extra += 1
                continue
            break
        return k, delim, names, [next(csv.reader([lines[k + 1 + j]], delimiter=delim)) for j in range(extra)], lines[:k]
    raise CSVError(f"{path}: no row of column names with {accel_first!r} in it, so it is not a {spec.label} "
                   "as imubio knows it; run `imubio inspect` on the file, and name another vendor "
                   "(imu.source) or describe it as source = \"csv\" with an [imu.layout]")


def _header_rate(spec: Vendor, preamble: list[str]) -> float | None:
    if spec.rate_pattern is None:
        return None
    for text in preamble:
        m = re.search(spec.rate_pattern, text.strip().lstrip("/").strip(), re.IGNORECASE)
        if m:
            return float(m.group(1))
    return None


def _data(path: Path, lines: list[str], start: int, delim: str, width: int, comment: str | None):
    import pandas as pd

    body = [t for t in lines[start:] if t.strip() and not (comment and t.lstrip().startswith(comment))]
    decimal = "," if delim == ";" and any("," in t for t in body[:5]) else "."
    try:
        df = pd.read_csv(io.StringIO("\n".join(body)), sep=delim, header=None, names=range(width),
                         decimal=decimal, skipinitialspace=True)
    except pd.errors.ParserError as err:
        raise CSVError(f"{path}: a data line has more cells than the {width} names ({str(err).strip()})") from None
    return df


def _numbers(path: Path, df, col: int, name: str, first_line: int) -> np.ndarray:
    import pandas as pd

    if pd.api.types.is_numeric_dtype(df[col].dtype):  # parsed by pandas' C reader: the common case
        return df[col].to_numpy(dtype=np.float64)
    cells = df[col].astype(str).str.strip().where(df[col].notna(), "")
    vals = pd.to_numeric(cells.str.replace(",", ".", regex=False), errors="coerce")
    bad = vals.isna() & (cells != "")
    if bad.any():
        row = int(np.flatnonzero(bad.to_numpy())[0])
        raise CSVError(f"{path}: column {name!r} has {cells.iloc[row]!r} on data row {row + 1} "
                       f"(line {first_line + row}); expected a number")
    return vals.to_numpy(dtype=np.float64)


def _file_unit(path: Path, spec: Vendor, names: list[str], units_rows: list, cols: list[int],
               given: str | None, default: str, what: str) -> str:
    """The unit of a sensor's three columns: what the file states, else the study's, else the vendor's."""
    stated = {_unit_of(names[c]) for c in cols}
    stated |= {_unit(row[c]) for row in units_rows for c in cols if c < len(row)}
    stated -= {None}
    if len(stated) > 1:
        raise CSVError(f"{path}: the {what} columns state different units {sorted(stated)}")
    if stated:
        unit = stated.pop()
        if given is not None and given != unit:
            raise CSVError(f"{path}: the file gives the {what} in {unit}, but imu.{what}_units is "
                           f"{given!r}; leave imu.{what}_units out (the file says it)")
        return unit
    return given or default


def _read_text(path: Path, spec: Vendor, device, accel_names, gyro_names, accel_units, gyro_units,
               rate_hz, sync_column=None) -> VendorRecording:
    lines = _lines(path)
    k, delim, names, below, preamble = _header(path, spec, lines, accel_names[0])
    start = k + 1 + len(below)
    df = _data(path, lines, start, delim, len(names), spec.comment)
    if len(df) == 0:
        raise CSVError(f"{path}: no data rows after the names on line {k + 1}")
    cols_a = [_find(names, n, path, device, spec) for n in accel_names]
    cols_g = [_find(names, n, path, device, spec) for n in gyro_names]
    cols_s = [] if sync_column is None else [_find(names, sync_column, path, device, spec)]
    ua = _file_unit(path, spec, names, below, cols_a, accel_units, spec.accel_units, "accel")
    ug = _file_unit(path, spec, names, below, cols_g, gyro_units, spec.gyro_units, "gyro")
    comments = [t for t in lines if spec.comment and t.lstrip().startswith(spec.comment)]
    header_rate = _header_rate(spec, preamble + comments)
    first = start + 1
    if spec.clock == "per_signal":
        return _per_signal(path, df, names, cols_a, cols_g + cols_s, ua, ug, first)
    columns = [_numbers(path, df, c, names[c], first) for c in cols_a + cols_g + cols_s]
    values = np.column_stack(columns)
    last_ok = _complete_rows(path, values, first)
    values = values[:last_ok]
    time, clock, fs, index = _vendor_clock(path, spec, df.iloc[:last_ok], names, header_rate, rate_hz, first)
    values, dropped = _place_on_counter(path, values, index, time, fs)
    n = len(values)
    t = time[0] + np.arange(n) / fs if index is not None else time
    accel = values[:, :3] * _TO_SI[ua]
    gyro = values[:, 3:6] * _TO_SI[ug]
    quat = _orientation(path, df.iloc[:last_ok], names, index, n, first)
    return VendorRecording(t, fs, accel, gyro, tuple(names[c] for c in cols_a + cols_g), clock,
                           header_rate, quat, dropped, values[:, 6] if cols_s else None)


def _complete_rows(path: Path, values: np.ndarray, first_line: int) -> int:
    """Rows kept: all, unless the last line was cut short (a file copied while written)."""
    n = len(values)
    if n and np.isnan(values[-1]).any() and np.isfinite(values[-1]).any():
        warnings.warn(f"{path}: its last line (line {first_line + n - 1}) is cut short; it is left out",
                      DegenerateGeometryWarning, stacklevel=4)
        return n - 1
    return n


def _vendor_clock(path, spec: Vendor, df, names, header_rate, rate_hz, first):
    """(time [s], what it is, rate [Hz], packet index or None) from the vendor's clock columns."""
    for column, unit, wrap in spec.clock:
        hits = [c for c, n in enumerate(names) if _key(n).endswith(_key(column))]
        if not hits:
            continue
        raw = _numbers(path, df, hits[0], names[hits[0]], first)
        if not np.isfinite(raw).all():
            continue  # MT Manager leaves SampleTimeFine empty in some exports: the counter then
        if wrap is not None:
            _check_wraps(path, raw, wrap, names[hits[0]], first)
            raw = np.unwrap(raw, period=wrap)
        if unit is None:  # a packet counter: the rate from the header or the study
            fs = rate_hz or header_rate
            if fs is None:
                raise CSVError(f"{path}: its clock is the packet counter {names[hits[0]]!r} and neither its header "
                               "nor the study gives the rate; set imu.rate_hz (the logger's output rate [Hz])")
            index = raw - raw[0]
            return index / fs + raw[0] / fs, f"{names[hits[0]]} at {fs:g} Hz", float(fs), index
        t = raw * unit
        step = np.diff(t)
        if step.size == 0 or not (step > 0).all():
            bad = int(np.flatnonzero(step <= 0)[0]) if step.size else 0
            raise CSVError(f"{path}: its time {names[hits[0]]!r} does not increase (line {first + bad + 1}); "
                           "the file is not one recording in time order")
        fs, index = _rate_and_index(t)
        for stated, what in ((header_rate, "its header"), (rate_hz, "imu.rate_hz")):
            if stated is not None and abs(fs - stated) > RATE_AGREEMENT * stated:
                raise CSVError(f"{path}: {what} gives {stated:g} Hz but its clock {names[hits[0]]!r} steps "
                               f"at {fs:.6g} Hz; check the export (or leave imu.rate_hz out)")
        what = f"{names[hits[0]]} ({unit * 1e6:g} µs ticks" + (", unwrapped)" if wrap else ")")
        return t, what, fs, index
    found = [c[0] for c in spec.clock]
    raise CSVError(f"{path}: none of its columns is a clock of a {spec.label} ({', '.join(found)}); "
                   "export with the time or counter column")


def _rate_and_index(t: np.ndarray) -> tuple[float, np.ndarray]:
    """The rate [Hz] of a clock quantised to its ticks (83 or 84 ticks of 100 µs at 120 Hz), and
    each sample's packet index: every step counted in whole samples, the rate from their sum."""
    step = np.diff(t)
    counts = np.maximum(np.round(step * (1.0 / float(np.median(step)))), 1)
    fs = float(counts.sum() / (t[-1] - t[0]))
    return fs, np.concatenate([[0.0], np.cumsum(counts)])


def _check_wraps(path: Path, raw: np.ndarray, wrap: float, name: str, first: int) -> None:
    """A counter may fall back only by its period (a wrap); any other fall is refused."""
    step = np.diff(raw)
    back = np.flatnonzero(step < 0)
    for k in back:
        if not abs(step[k] + wrap) < 0.5 * wrap:
            raise CSVError(f"{path}: the counter {name!r} jumps back from {raw[k]:g} to {raw[k + 1]:g} on line "
                           f"{first + k + 1}, which is not a wrap at {wrap:g}: two recordings are joined, or "
                           "the file was edited; export each recording on its own")


def _place_on_counter(path: Path, values: np.ndarray, index, time, fs):
    """Rows on a uniform clock: dropped packets as NaN rows, short runs of them interpolated."""
    if index is None:
        return values, 0
    idx = index.astype(np.int64)
    if (np.diff(idx) < 1).any():
        k = int(np.flatnonzero(np.diff(idx) < 1)[0])
        raise CSVError(f"{path}: two samples fall on one tick of the clock (data row {k + 2}); "
                       "the rate or clock unit does not fit the file")
    n = int(idx[-1]) + 1
    full = np.full((n, values.shape[1]), np.nan)
    full[idx] = values
    dropped = n - len(idx)
    if dropped:
        missing = np.ones(n, bool)
        missing[idx] = False
        from imubio.signals import true_runs

        starts, stops = true_runs(missing)
        short = (stops - starts) <= MAX_FILLED_PACKETS
        k = np.arange(n)
        for a, b in zip(starts[short], stops[short], strict=True):
            for j in range(values.shape[1]):
                full[a:b, j] = np.interp(k[a:b], [a - 1, b], [full[a - 1, j], full[b, j]])
        longest = int((stops - starts).max())
        warnings.warn(f"{path}: {dropped} packet(s) dropped in {len(starts)} gap(s) (the longest "
                      f"{longest} packets, {longest / fs * 1e3:.3g} ms); gaps of up to {MAX_FILLED_PACKETS} "
                      "are filled linearly" + ("" if short.all() else ", longer ones stay empty and "
                                               "the chain names them"), DegenerateGeometryWarning, stacklevel=4)
    return full, dropped


def _orientation(path: Path, df, names, index, n, first) -> np.ndarray | None:
    """The vendor's quaternion (w, x, y, z), kept for the outlook notebook; None if absent."""
    want = ("quat_q0", "quat_q1", "quat_q2", "quat_q3"), ("quat_w", "quat_x", "quat_y", "quat_z")
    for group in want:
        cols = [next((c for c, nm in enumerate(names) if _key(nm) == _key(w)), None) for w in group]
        if None in cols:
            continue
        q = np.column_stack([_numbers(path, df, c, names[c], first) for c in cols])
        if index is not None:
            full = np.full((n, 4), np.nan)
            full[index.astype(np.int64)] = q
            q = full
        return q
    return None


_TIME_COLUMN = re.compile(r"^x\s*\[s\]", re.IGNORECASE)


def _per_signal(path: Path, df, names, cols_a, cols_g, ua, ug, first) -> VendorRecording:
    """Delsys: every signal has its own time column (the nearest ``X[s]`` to its left); the
    gyro is put on the first accelerometer channel's clock by linear interpolation."""
    def clock_of(c):
        left = [j for j in range(c - 1, -1, -1) if _TIME_COLUMN.match(names[j].strip())]
        if not left:
            raise CSVError(f"{path}: no time column X[s] before {names[c]!r}; a Delsys export has one "
                           "before every signal")
        return left[0]

    series = []
    for c in cols_a + cols_g:
        t = _numbers(path, df, clock_of(c), names[clock_of(c)], first)
        v = _numbers(path, df, c, names[c], first)
        ok = np.isfinite(t) & np.isfinite(v)  # a slower signal's column ends before the EMG's
        series.append((t[ok], v[ok], names[c]))
    t0 = series[0][0]
    if t0.size < 2 or not (np.diff(t0) > 0).all():
        raise CSVError(f"{path}: the time column of {series[0][2]!r} does not increase")
    fs, _ = _rate_and_index(t0)
    values = np.column_stack([np.interp(t0, t, v, left=np.nan, right=np.nan) for t, v, _ in series])
    accel = values[:, :3] * _TO_SI[ua]
    gyro = values[:, 3:6] * _TO_SI[ug]
    return VendorRecording(t0, fs, accel, gyro, tuple(s[2] for s in series[:6]),
                           f"X[s] of {series[0][2]} (the others interpolated onto it)",
                           sync=values[:, 6] if len(series) > 6 else None)


# ----------------------------------------------------------------------------- APDM HDF5
def _read_apdm(path: Path, spec: Vendor, device: str | None, rate_hz) -> VendorRecording:
    import h5py

    try:
        fh = h5py.File(path, "r")
    except OSError as err:
        raise TableError(f"{path}: not an HDF5 file ({err}); APDM's CSV export is read as source = \"csv\"") from None
    with fh:
        if "Sensors" not in fh:
            raise TableError(f"{path}: no /Sensors group, so not an APDM file of format 5 (Mobility Lab, "
                             "Moveo Explorer); it has " + ", ".join(fh.keys()))
        ids = list(fh["Sensors"].keys())
        labels = {i: _attr_text(fh["Sensors"][i].get("Configuration"), "Label 0") for i in ids}
        chosen = [i for i in ids if device is None or device.lower() in (i.lower(), (labels[i] or "").lower())]
        if len(chosen) != 1:
            listed = ", ".join(f"{i} ({labels[i]})" if labels[i] else i for i in ids)
            what = (f"no sensor {device!r}" if device is not None and not chosen
                    else f"{len(chosen)} sensors")
            raise LabelError(f"{path}: {what} among {listed}; set imu.device to one sensor's id or label")
        grp = fh["Sensors"][chosen[0]]
        parts = {}
        for name in ("Accelerometer", "Gyroscope", "Time"):
            if name not in grp:
                raise TableError(f"{path}: /Sensors/{chosen[0]} has no {name} dataset; it has {', '.join(grp.keys())}")
            parts[name] = np.asarray(grp[name][()], dtype=np.float64)
        stated = _attr_number(grp.get("Configuration"), "Sample Rate")
    t = parts["Time"] * 1e-6  # µs since the epoch
    for name in ("Accelerometer", "Gyroscope"):
        if parts[name].shape != (len(t), 3):
            raise TableError(f"{path}: /Sensors/{chosen[0]}/{name} has shape {parts[name].shape}, expected "
                             f"({len(t)}, 3) like its Time")
    step = np.diff(t)
    if step.size == 0 or not (step > 0).all():
        raise TableError(f"{path}: /Sensors/{chosen[0]}/Time does not increase")
    fs, index = _rate_and_index(t)
    for given, what in ((stated, "its Configuration's Sample Rate"), (rate_hz, "imu.rate_hz")):
        if given is not None and abs(fs - given) > RATE_AGREEMENT * given:
            raise TableError(f"{path}: {what} is {given:g} Hz but its Time steps at {fs:.6g} Hz")
    values, dropped = _place_on_counter(path, np.hstack([parts["Accelerometer"], parts["Gyroscope"]]),
                                        index, t, fs)
    n = len(values)
    label = labels[chosen[0]]
    return VendorRecording(t[0] + np.arange(n) / fs, fs, values[:, :3], values[:, 3:],
                           (f"/Sensors/{chosen[0]}/Accelerometer", f"/Sensors/{chosen[0]}/Gyroscope"),
                           f"/Sensors/{chosen[0]}/Time (µs since the epoch)" + (f", {label}" if label else ""),
                           stated, None, dropped)


def _attr_text(group, name):
    if group is None or name not in group.attrs:
        return None
    value = group.attrs[name]
    if isinstance(value, bytes):
        value = value.decode("utf-8", "replace")
    if isinstance(value, np.ndarray):
        value = value.ravel()[0]
        value = value.decode("utf-8", "replace") if isinstance(value, bytes) else value
    return str(value)


def _attr_number(group, name):
    text = _attr_text(group, name)
    try:
        return float(text) if text is not None else None
    except ValueError:
        return None


# ----------------------------------------------------------------------------- recognising a file
def match_vendor(path: str | Path) -> str | None:
    """The vendor whose layout ``path`` looks like, or None (for ``imubio inspect``)."""
    path = Path(path)
    if path.suffix.lower() in (".h5", ".hdf5"):
        try:
            import h5py

            with h5py.File(path, "r") as fh:
                return "apdm" if "Sensors" in fh else None
        except OSError:
            return None
    try:
        head = path.read_text(encoding="utf-8-sig", errors="replace").splitlines()[:60]
    except OSError:
        return None
    text = "\n".join(head)
    key = _key(text)
    if any(_TIME_COLUMN.match(c.strip()) for ln in head for c in re.split(r"[,;\t]", ln)) and "acc" in key:
        return "delsys"
    if "accellnx" in key or "timestampunix" in key:
        return "shimmer"
    if "sampletimefine" in key or "packetcounter" in key:
        if any(t.lstrip().startswith("//") for t in head) or "\t" in text:
            return "xsens_mt"
        return "xsens_dot"
    return None
