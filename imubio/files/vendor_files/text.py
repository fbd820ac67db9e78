"""Vendors' text exports (Xsens MT Manager, Movella DOT, Delsys, Shimmer): one sensor's
accelerometer and gyro in SI on the file's own clock.

The row of names is found by the vendor's first accelerometer channel, after any preamble
and comment lines; a row of units under it (Shimmer's) or a unit in a name's parentheses
(Delsys') is read and checked against the study's; the delimiter and decimal comma are the
file's. The clock is the vendor's (:mod:`~imubio.files.vendor_files.clock`), or for Delsys a
time column before every signal, the gyro put on the accelerometer's clock.
"""

from __future__ import annotations

import csv
import io
import re
import warnings
from pathlib import Path

import numpy as np

from imubio.errors import CSVError, DegenerateGeometryWarning, LabelError
from imubio.files.vendor_files.clock import RATE_AGREEMENT, check_wraps, place_on_counter, rate_and_index
from imubio.files.vendor_files.layouts import TIME_COLUMN, Vendor, VendorRecording, column_key
from imubio.units import STANDARD_GRAVITY as G

__all__ = ["read_text"]

#: A channel's unit, as imubio names it, and the factor to SI.
_TO_SI = {"m/s^2": 1.0, "g": G, "rad/s": 1.0, "deg/s": np.pi / 180}
#: How vendors write those units (after lower-casing and dropping spaces).
_SPELLINGS = {"m/s^2": "m/s^2", "m/(s^2)": "m/s^2", "m/s2": "m/s^2", "m/s²": "m/s^2", "g": "g",
              "rad/s": "rad/s", "deg/s": "deg/s", "degs": "deg/s", "dps": "deg/s", "°/s": "deg/s"}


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
    return column_key(re.sub(r"\s+\d+\s*$", "", re.sub(r"\([^()]*\)\s*$", "", name).rstrip()))


def _find(names: list[str], wanted: str, path: Path, device: str | None, vendor: Vendor) -> int:
    """Index of the one column whose name ends with ``wanted`` (and names ``device``)."""
    key = column_key(wanted)
    hits = [k for k, n in enumerate(names) if _stem(n).endswith(key)]
    if device is not None:
        hits = [k for k in hits if device.lower() in names[k].lower()]
    if len(hits) == 1:
        return hits[0]
    if not hits:
        near = [n for n in names if key[:3] in column_key(n)]
        raise LabelError(f"{path}: no column named like {wanted!r}"
                         + (f" for device {device!r}" if device else "")
                         + f" ({vendor.label}); it has {', '.join(names)}"
                         + (f". Name the channels with imu.accel_channels / imu.gyro_channels "
                            f"(columns like {', '.join(near[:6])})" if near else
                            f". Is it a {vendor.label}? imu.source names the vendor"))
    shown = ", ".join(names[k] for k in hits)
    raise LabelError(f"{path}: {len(hits)} columns match {wanted!r} ({shown}): the file holds several "
                     "sensors; set imu.device to the one this sensor is (a text in its columns' names)")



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
    key = column_key(accel_first)
    for k, text in enumerate(lines):
        if spec.comment and text.lstrip().startswith(spec.comment):
            continue
        if key not in column_key(text):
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
    import pandas as pd  # here, not at the top: `import imubio.study.recordings` stays ~0.9 s lighter

    body = [t for t in lines[start:] if t.strip() and not (comment and t.lstrip().startswith(comment))]
    decimal = "," if delim == ";" and any("," in t for t in body[:5]) else "."
    try:
        df = pd.read_csv(io.StringIO("\n".join(body)), sep=delim, header=None, names=range(width),
                         decimal=decimal, skipinitialspace=True)
    except pd.errors.ParserError as err:
        raise CSVError(f"{path}: a data line has more cells than the {width} names ({str(err).strip()})") from None
    return df


def _numbers(path: Path, df, col: int, name: str, first_line: int) -> np.ndarray:
    import pandas as pd  # as in _data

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


def read_text(path: Path, spec: Vendor, device, accel_names, gyro_names, accel_units, gyro_units,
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
    values, dropped = place_on_counter(path, values, index, time, fs)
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
        hits = [c for c, n in enumerate(names) if column_key(n).endswith(column_key(column))]
        if not hits:
            continue
        raw = _numbers(path, df, hits[0], names[hits[0]], first)
        if not np.isfinite(raw).all():
            continue  # MT Manager leaves SampleTimeFine empty in some exports: the counter then
        if wrap is not None:
            check_wraps(path, raw, wrap, names[hits[0]], first)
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
        fs, index = rate_and_index(t)
        for stated, what in ((header_rate, "its header"), (rate_hz, "imu.rate_hz")):
            if stated is not None and abs(fs - stated) > RATE_AGREEMENT * stated:
                raise CSVError(f"{path}: {what} gives {stated:g} Hz but its clock {names[hits[0]]!r} steps "
                               f"at {fs:.6g} Hz; check the export (or leave imu.rate_hz out)")
        what = f"{names[hits[0]]} ({unit * 1e6:g} µs ticks" + (", unwrapped)" if wrap else ")")
        return t, what, fs, index
    found = [c[0] for c in spec.clock]
    raise CSVError(f"{path}: none of its columns is a clock of a {spec.label} ({', '.join(found)}); "
                   "export with the time or counter column")



def _orientation(path: Path, df, names, index, n, first) -> np.ndarray | None:
    """The vendor's quaternion (w, x, y, z), kept for the outlook notebook; None if absent."""
    want = ("quat_q0", "quat_q1", "quat_q2", "quat_q3"), ("quat_w", "quat_x", "quat_y", "quat_z")
    for group in want:
        cols = [next((c for c, nm in enumerate(names) if column_key(nm) == column_key(w)), None) for w in group]
        if None in cols:
            continue
        q = np.column_stack([_numbers(path, df, c, names[c], first) for c in cols])
        if index is not None:
            full = np.full((n, 4), np.nan)
            full[index.astype(np.int64)] = q
            q = full
        return q
    return None



def _per_signal(path: Path, df, names, cols_a, cols_g, ua, ug, first) -> VendorRecording:
    """Delsys: every signal has its own time column (the nearest ``X[s]`` to its left); the
    gyro is put on the first accelerometer channel's clock by linear interpolation."""
    def clock_of(c):
        left = [j for j in range(c - 1, -1, -1) if TIME_COLUMN.match(names[j].strip())]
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
    fs, _ = rate_and_index(t0)
    values = np.column_stack([np.interp(t0, t, v, left=np.nan, right=np.nan) for t, v, _ in series])
    accel = values[:, :3] * _TO_SI[ua]
    gyro = values[:, 3:6] * _TO_SI[ug]
    return VendorRecording(t0, fs, accel, gyro, tuple(s[2] for s in series[:6]),
                           f"X[s] of {series[0][2]} (the others interpolated onto it)",
                           sync=values[:, 6] if len(series) > 6 else None)
