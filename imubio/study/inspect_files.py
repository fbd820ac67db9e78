"""``imubio inspect FILE``: what a file holds, before a study describes it.

C3D files get :func:`imubio.files.c3d.inspect_report`; every other kind the suite reads gets a
summary of its own: a text table (its preamble, delimiter, header rows, columns, a time or
counter column and the rate it implies, and the ``[imu.layout]`` that reads it), an HDF5 file
(every dataset with its shape, every attribute, rate-like attributes named), a TRC file, a study
file (checked as ``imubio run`` would read it). The text is deterministic.
"""

from __future__ import annotations

import csv
import os
import re
import warnings
from pathlib import Path

import numpy as np

from imubio.errors import ImubioError
from imubio.files.c3d import inspect_report
from imubio.files.marker_files import read_trc
from imubio.files.vendor_files import VENDORS, match_vendor, read_vendor
from imubio.study.session import load_session
from imubio.units import STANDARD_GRAVITY

#: Lines read from a text table to describe it (the whole file is not needed).
SAMPLE_LINES = 400


class InspectError(ImubioError):
    """A path that is not a file the suite reads."""


def inspect_any(path: str | os.PathLike) -> str:
    """A report on ``path`` by its kind (see the module notes).

    Raises
    ------
    InspectError
        ``path`` is missing, a folder, or of a kind the suite does not read.
    """
    path = Path(path)
    if path.is_dir():
        raise InspectError(f"{path} is a folder; give one file (C3D, CSV or TXT, HDF5, TRC, or a study TOML)")
    if not path.is_file():
        raise InspectError(f"{path}: no such file")
    suffix = path.suffix.lower()
    head = path.read_bytes()[:512]
    if suffix == ".c3d" or (len(head) > 1 and head[1] == 0x50 and suffix not in (".csv", ".txt", ".toml")):

        return inspect_report(path)

    vendor = match_vendor(path) if suffix not in (".trc", ".toml") else None
    if vendor is not None:
        return _vendor(path, vendor)[0] + ("\n" + _hdf5(path) if vendor == "apdm" else "")
    if suffix in (".h5", ".hdf5", ".hdf") or head.startswith(b"\x89HDF"):
        return _hdf5(path)
    if suffix == ".trc":
        return _trc(path)
    if suffix == ".toml":
        return _study(path)
    if b"\x00" in head:
        raise InspectError(f"{path}: a binary file of a kind imubio does not read (C3D, HDF5 and text "
                           "tables it does); export it as C3D or CSV")
    return _table(path)


def inspect_json(path: str | os.PathLike) -> dict:
    """:func:`inspect_any` for scripts: ``file``, ``kind``, ``report`` (the text), and for a
    vendor's file ``vendor``, ``rate_hz``, ``samples``, ``clock``, ``channels`` and ``imu_lines``
    (the ``[imu]`` lines to paste)."""

    path = Path(path)
    text = inspect_any(path)
    kind = next((ln.split(": ", 1)[1] for ln in text.splitlines() if ln.startswith("Kind: ")), "")
    out = {"file": str(path), "kind": kind, "report": text}
    vendor = match_vendor(path) if path.suffix.lower() not in (".trc", ".toml") else None
    if vendor is not None:
        out.update(_vendor(path, vendor)[1])
    return out


# ------------------------------------------------------------------------------ vendors' files
def _vendor(path: Path, vendor: str) -> tuple[str, dict]:
    """What a vendor's reader makes of ``path`` and the ``[imu]`` lines that read it: the report,
    and the same facts for scripts (empty when the file does not read as the vendor's)."""

    spec = VENDORS[vendor]
    out = [f"File: {path}", f"Kind: {spec.label} (imu.source = \"{vendor}\")"]
    device = None
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            try:
                rec = read_vendor(path, vendor)
            except ImubioError as err:
                device = _first_device(path, vendor, str(err))
                if device is None:
                    raise
                rec = read_vendor(path, vendor, device=device)
    except ImubioError as err:
        out.append(f"Read as {vendor}: no — {err}")
        return "\n".join(out) + "\n", {}
    span = rec.time[-1] - rec.time[0]
    out.append(f"Clock: {rec.clock}; {len(rec.time)} samples at {rec.fs:.6g} Hz ({span:.4g} s)"
               + (f"; the header says {rec.header_rate_hz:g} Hz" if rec.header_rate_hz else ""))
    if rec.dropped:
        out.append(f"Dropped packets: {rec.dropped}")
    out += [f"Note: {w.message}" for w in caught]
    out.append(f"Channels read: {', '.join(rec.columns)}")
    f = np.linalg.norm(rec.accel, axis=1)
    w = np.degrees(np.linalg.norm(rec.gyro, axis=1))
    out.append(f"Accelerometer: median |f| {np.nanmedian(f):.4g} m/s² ({np.nanmedian(f) / STANDARD_GRAVITY:.3g} g; "
               "about 1 g at rest means the units are right)")
    out.append(f"Gyro: median |ω| {np.nanmedian(w):.3g} °/s, 99th percentile {np.nanpercentile(w, 99):.4g} °/s")
    if rec.orientation is not None:
        out.append("Orientation: the vendor's quaternion is in the file (kept for the outlook notebook)")
    imu_lines = ["[imu]", f"source = \"{vendor}\""] + ([f"device = \"{device}\""] if device is not None else [])
    out.append("Read it with (in the study file):")
    out += [f"  {ln}" for ln in imu_lines]
    if device is not None:
        out[-1] += "   # the file holds several sensors; pick yours"
    out.append(f"  # and in each trial: {{ c3d = \"….c3d\", imu = \"{path.name}\" }}")
    facts = {"vendor": vendor, "rate_hz": rec.fs, "samples": len(rec.time), "clock": rec.clock,
             "channels": list(rec.columns), "device": device, "imu_lines": imu_lines}
    return "\n".join(out) + "\n", facts


def _first_device(path: Path, vendor: str, message: str) -> str | None:
    """The first sensor a 'several sensors' message names (APDM's id), to show one of them."""

    if vendor == "apdm":
        m = re.search(r"among ([^ ,(]+)", message)
        return m.group(1) if m else None
    return None


# ------------------------------------------------------------------------------ text tables
def _is_number(cell: str) -> bool:
    try:
        float(cell)
    except ValueError:
        return False
    return True


def _delimiter(lines: list[str]) -> str:
    text = "\n".join(lines[-50:])
    try:
        return csv.Sniffer().sniff(text, delimiters=",;\t| ").delimiter
    except csv.Error:
        return ","


def _table(path: Path) -> str:
    with open(path, encoding="utf-8", errors="replace") as fh:
        lines = [fh.readline().rstrip("\r\n") for _ in range(SAMPLE_LINES)]
    lines = [ln for ln in lines if ln != ""] or [""]
    sep_line = lines[0].strip().strip('"').lower().startswith("sep=")
    delim = lines[0].strip().strip('"')[4:5] if sep_line else None
    body = lines[1:] if sep_line else lines
    delim = delim or _delimiter(body)
    rows = [[c.strip().strip('"') for c in ln.split(delim)] for ln in body]
    # the data start where every later sampled row is numbers (empty cells allowed)
    # (a text column, such as imucal's section labels, may sit among the numbers)
    numeric = [len([c for c in r if c]) >= 2 and 2 * sum(_is_number(c) for c in r if c) > len([c for c in r if c])
               for r in rows]
    start = next((k for k in range(len(rows)) if all(numeric[k:])), len(rows))
    width = max((len(r) for r in rows[start:]), default=0)
    preamble = [k for k in range(start) if len([c for c in rows[k] if c]) < max(2, width // 2)]
    header = [k for k in range(start) if k not in preamble]
    names = []
    for j in range(width):
        cells = [rows[k][j] for k in header if j < len(rows[k]) and rows[k][j]]
        names.append("/".join(cells) or f"column{j + 1}")
    out = [f"File: {path}", "Kind: text table",
           f"Delimiter: {'tab' if delim == chr(9) else repr(delim)}" + (" (from its sep= line)" if sep_line else "")]
    if sep_line or preamble:
        shown = ([lines[0]] if sep_line else []) + [body[k] for k in preamble]
        out.append(f"Preamble ({len(shown)} line(s) before the column names):")
        out += [f"  {ln[:100]}" for ln in shown[:12]]
    out.append(f"Header rows: {len(header)} (the data start on line {start + 1 + (1 if sep_line else 0)})")
    if start >= len(rows):
        out.append("No rows of numbers found in the first lines: not a table of samples?")
        return "\n".join(out) + "\n"
    data = np.array([[float(c) if _is_number(c) else np.nan for c in (r + [""] * (width - len(r)))[:width]]
                     for r in rows[start:]])
    text = [names[j] for j in range(width) if all(not _is_number(r[j]) for r in rows[start:] if j < len(r) and r[j])
            and any(j < len(r) and r[j] for r in rows[start:])]
    out.append(f"Columns ({width}): " + ", ".join(names))
    out.append(f"Rows read: {len(data)} of the first {SAMPLE_LINES} lines")
    clock = _clock(names, data)
    if clock:
        out.append(clock[0])
    if text:
        out.append(f"Text columns: {', '.join(text)} (labels, e.g. imucal's sections: characterisation.part_column)")
    empty = [names[j] for j in range(width) if names[j] not in text and np.isnan(data[:, j]).any()]
    if empty:
        out.append(f"Empty cells in: {', '.join(empty[:10])}")
    layout = [f"skip_rows = {len(preamble)}"] if preamble else []
    layout += [f"header_rows = {max(len(header), 1)}"] if len(header) != 1 else []
    if delim != ",":
        layout.append(f"delimiter = {delim!r}".replace("'", '"'))
    if clock:
        layout += clock[1]
    out.append("Read it with (in the study file, under [imu.layout] or [optical.layout]):")
    out += [f"  {ln}" for ln in layout] or ["  (the defaults: one header row, ',' between cells)"]
    if sep_line:
        out.append("  (the first line, sep=, is skipped by itself)")
    return "\n".join(out) + "\n"


def _clock(names: list[str], data: np.ndarray) -> tuple[str, list[str]] | None:
    """A column that counts time or samples, and the layout keys it implies (a column named as a
    time first, then any clock, then a sample counter)."""
    order = sorted(range(len(names)), key=lambda j: 0 if "time" in names[j].lower() else 1)
    found = [c for c in (_clock_of(names[j], data[:, j]) for j in order) if c is not None]
    timed = [c for c in found if c[0].startswith("Time")]
    return (timed or found or [None])[0]


def _clock_of(name: str, col: np.ndarray) -> tuple[str, list[str]] | None:
    """One column as a clock: a counter (steps of 1) or a time in s, ms or µs (1 Hz to 20 kHz)."""
    if len(col) < 3 or not np.isfinite(col).all() or not (np.diff(col) > 0).all():
        return None
    step = np.diff(col)
    med = float(np.median(step))
    lowered = name.lower()
    whole = np.array_equal(col, np.round(col))
    if whole and med == 1:
        return (f"Sample counter: {name!r} (steps of 1): give the rate",
                [f'index_column = "{name}"', "rate_hz = ...   # the logger's"])
    for unit, per_s in (("s", 1.0), ("ms", 1e3), ("us", 1e6)):
        rate = per_s / med
        # seconds step by fractions; whole-number steps are ms or µs (or a name says so)
        if 1.0 <= rate <= 20000.0 and (unit != "s" or not whole) and (
                unit == "s" or whole or "ms" in lowered or "us" in lowered or "µs" in lowered):
            spread = float(np.std(step) / med)
            return (f"Time column: {name!r}, steps of {med:.6g} {unit} → {rate:.6g} Hz (step spread {spread:.1%})",
                    [f'time_column = "{name}"', f'time_unit = "{unit}"'])
    return None


# ------------------------------------------------------------------------------ HDF5, TRC, study
def _hdf5(path: Path) -> str:
    import h5py  # h5py only for an HDF5 file

    out = [f"File: {path}", "Kind: HDF5"]
    rates = []
    try:
        with h5py.File(path, "r") as f:
            def attrs(obj, where):
                for k in sorted(obj.attrs):
                    v = obj.attrs[k]
                    v = v.decode() if isinstance(v, bytes) else v
                    text = np.array2string(np.asarray(v), threshold=6) if not isinstance(v, str) else repr(v)
                    out.append(f"  {where}@{k} = {text[:80]}")
                    if "rate" in k.lower() or "freq" in k.lower():
                        rates.append(f"{where}@{k}")

            attrs(f, "/")

            def visit(name, obj):
                if isinstance(obj, h5py.Dataset):
                    out.append(f"  /{name}: dataset {obj.shape} {obj.dtype}")
                else:
                    out.append(f"  /{name}/: group")
                attrs(obj, f"/{name}")

            f.visititems(visit)
    except OSError as err:
        raise InspectError(f"{path}: cannot be read as HDF5 ({err})") from None
    if rates:
        out.append("Rate-like attributes: " + ", ".join(rates) + " (imu.rate_attribute names a root one)")
    return "\n".join(out) + "\n"


def _trc(path: Path) -> str:

    trial = read_trc(path)
    seen = np.isfinite(trial.points[..., 0])
    return "\n".join([f"File: {path}", "Kind: TRC (markers, read into metres)",
                      f"Rate: {trial.point_rate:g} Hz; frames: {trial.n_frames} "
                      f"({trial.n_frames / trial.point_rate:.4g} s)",
                      f"Markers ({len(trial.point_labels)}): " + ", ".join(
                          f"{lab} ({100 * (1 - seen[:, k].mean()):.1f} % gaps)"
                          for k, lab in enumerate(trial.point_labels))]) + "\n"


def _study(path: Path) -> str:

    session = load_session(path)    # a bad study says what is wrong, as imubio run would
    out = [f"File: {path}", f"Kind: study file: {session.name!r}, read as `imubio run` reads it"]
    for name, study in session.studies.items():
        sets = {k: len(getattr(study, k)) for k in ("characterisation", "noise", "poses", "sit_to_stand")}
        out.append(f"  sensor {name!r}: segment {study.segment.kind} ({study.segment.side}), IMU from "
                   f"{study.imu.source} in {study.imu.units}; " + ", ".join(f"{k} {v}" for k, v in sets.items()))
    out.append(f"Run it: imubio run {path} --out DIR")
    return "\n".join(out) + "\n"
