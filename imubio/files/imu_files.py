"""IMU logs and optical rigid-body (pose) tables written by other labs' software.

Every array is time-first and in SI units: time [s], shape (N,); channels as
logged (the caller converts volts or °/s), shape (N, K); positions [m],
shape (N, 3); quaternions scalar-first ``(w, x, y, z)``, unit norm, shape
(N, 4). A missing sample is NaN.

A table's layout — how many header rows, which column is time and in which
unit, or no time column but a fixed rate — is described once by a
:class:`TableLayout` and passed to :func:`read_imu_csv` or
:func:`read_pose_table`. HDF5 recordings (BROAD and similar: one dataset per
signal, the rate as an attribute) are read by :func:`read_imu_hdf5`.

Errors are :class:`~imubio.errors.CSVError` for text tables and
:class:`~imubio.errors.TableError` (their common base) for HDF5 files; a
column asked for that the file does not have is a
:class:`~imubio.errors.LabelError`. Every message names the file, the column
or line, and what to do.
"""

from __future__ import annotations

import csv
import io
import itertools
import os
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imubio._rows import row_norms, rows_finite
from imubio.errors import CSVError, LabelError, StudyError, TableError

__all__ = ["TableLayout", "read_imu_csv", "read_imu_hdf5", "read_pose_hdf5", "read_pose_table",
           "uniform_rate", "require_finite",
           "FERRARIS_SECTIONS", "read_section_list", "read_label_column", "sections_from_labels"]

#: Relative spread of one time step (of the median) above which a series is not uniformly
#: sampled: a quarter sample, far beyond clock rounding, well below one dropped sample.
UNEVEN_STEP = 0.25

_SECONDS_PER = {"s": 1.0, "ms": 1e-3, "us": 1e-6}
_METRES_PER = {"m": 1.0, "mm": 1e-3}
#: |q| may differ from 1 by this much before the columns are refused as not a quaternion;
#: exported quaternions are unit to ~1e-6, a wrong column is off by orders of magnitude
_QUAT_NORM_TOL = 0.1


@dataclass(frozen=True)
class TableLayout:
    """How a text table of samples is laid out.

    Parameters
    ----------
    header_rows : int, default 1
        Rows of column names before the data. With more than one, a column's
        name is its header cells joined with ``"/"`` (``left_sensor/acc_x``),
        empty cells left out; a column with no name at all is ``column<k>``
        (1-based).
    time_column : str or None, default "time_s"
        Column of sample times, in ``time_unit``; finite and strictly
        increasing. None: the table has no time column and time is
        sample index / ``rate_hz``.
    time_unit : {"s", "ms", "us"}, default "s"
        Unit of ``time_column``.
    rate_hz : float, optional
        Sampling rate [Hz]; required when ``time_column`` is None.
    index_column : str, optional
        Column of integer sample indices (e.g. a logger's counter). Without a
        time column, time = index / ``rate_hz``, so dropped samples keep their
        times; without it, time = row number / ``rate_hz``.
    delimiter : str, default ","
        Field separator (``";"``, ``"\\t"``, ...).
    skip_rows : int, default 0
        Lines before the column names to skip (a vendor's preamble: Movella DOT's
        ``DeviceTag:,…`` lines). A first line ``sep=,`` (a spreadsheet's hint) is always skipped.
    comment : str, optional
        Lines starting with this prefix are skipped wherever they are (Xsens MT Manager's ``//``).
    time_wrap : float, optional
        The period at which ``time_column`` wraps round, in ``time_unit`` (Movella's µs counter
        ``SampleTimeFine``: 4294967296): the time is unwrapped.
    time_origin : {"file", "first"}, default "file"
        ``"first"``: time counts from the first sample (a clock since the epoch, as Shimmer's ms,
        brought near the optical clock's zero; the delay search does the rest).
    sections_column : str, optional
        Column of section labels (imucal's annotated layout, ``characterisation.part_column``):
        rows come section by section, each a run of consecutive samples, and a counter in
        ``index_column`` may jump or restart between sections. The index then counts up by
        one within each section, and the sections are laid end to end in the file's order.

    Raises
    ------
    CSVError
        An unknown time unit, a non-positive rate, no time column and no rate,
        or fewer than one header row.

    Examples
    --------
    >>> TableLayout(header_rows=2, time_column=None, rate_hz=204.8,
    ...             index_column="sensor/axis")  # doctest: +NORMALIZE_WHITESPACE
    TableLayout(header_rows=2, time_column=None, time_unit='s', rate_hz=204.8,
                index_column='sensor/axis', delimiter=',', skip_rows=0, comment=None, time_wrap=None,
                time_origin='file', sections_column=None)
    """

    header_rows: int = 1
    time_column: str | None = "time_s"
    time_unit: str = "s"
    rate_hz: float | None = None
    index_column: str | None = None
    delimiter: str = ","
    skip_rows: int = 0
    comment: str | None = None
    time_wrap: float | None = None
    time_origin: str = "file"
    sections_column: str | None = None

    def __post_init__(self) -> None:
        if int(self.header_rows) != self.header_rows or self.header_rows < 1:
            raise CSVError(f"TableLayout: header_rows={self.header_rows!r}; the table needs at "
                           "least one row of column names")
        if self.time_unit not in _SECONDS_PER:
            raise CSVError(f"TableLayout: time_unit={self.time_unit!r}; expected 's', 'ms' or 'us'")
        if self.rate_hz is not None and not (np.isfinite(self.rate_hz) and self.rate_hz > 0):
            raise CSVError(f"TableLayout: rate_hz={self.rate_hz!r}; expected a positive rate in Hz")
        if self.time_column is None and self.rate_hz is None:
            raise CSVError("TableLayout: no time_column and no rate_hz; give the column of "
                           "sample times, or the sampling rate for time = index / rate")
        if len(self.delimiter) != 1:
            raise CSVError(f"TableLayout: delimiter={self.delimiter!r}; expected one character")
        if isinstance(self.skip_rows, bool) or int(self.skip_rows) != self.skip_rows or self.skip_rows < 0:
            raise CSVError(f"TableLayout: skip_rows={self.skip_rows!r}; expected a count of lines ≥ 0")
        if self.comment is not None and not (isinstance(self.comment, str) and self.comment.strip()):
            raise CSVError(f"TableLayout: comment={self.comment!r}; expected the prefix of comment lines, e.g. '//'")
        if self.time_wrap is not None and not (np.isfinite(self.time_wrap) and self.time_wrap > 0):
            raise CSVError(f"TableLayout: time_wrap={self.time_wrap!r}; expected the clock's period in time_unit")
        if self.time_origin not in ("file", "first"):
            raise CSVError(f"TableLayout: time_origin={self.time_origin!r}; expected 'file' or 'first'")


class _Table:
    """The cells of a text table, with columns found by name and read as numbers."""

    def __init__(self, path: Path, layout: TableLayout):
        import pandas as pd

        self.path = path
        self.layout = layout
        if not path.is_file():
            raise CSVError(f"{path}: no such file")
        hr = layout.header_rows
        try:
            with open(path, newline="", encoding="utf-8-sig") as fh:
                first = fh.readline()
                # a first "sep=," line (a spreadsheet's hint) and the layout's preamble come first
                self._lead = (1 if first.strip().strip('"').lower().startswith("sep=") else 0) + layout.skip_rows
                fh.seek(0)
                if layout.comment:  # comment lines may sit anywhere: every line is looked at
                    kept = [(k + 1, text) for k, text in enumerate(fh.read().splitlines())
                            if k >= self._lead and text.strip() and not text.lstrip().startswith(layout.comment)]
                    head, self._numbers = [t for _, t in kept[:hr]], [n for n, _ in kept[hr:]]
                    source, skip = io.StringIO("\n".join(t for _, t in kept[hr:])), 0
                else:               # the common case: pandas reads the file itself
                    head = list(itertools.islice(fh, self._lead, self._lead + hr))
                    self._numbers, source, skip = None, path, self._lead + hr
            rows = list(csv.reader(head, delimiter=layout.delimiter))
        except (UnicodeDecodeError, csv.Error) as err:
            raise CSVError(f"{path}: cannot be read as a text table ({err})") from None
        if len(rows) < hr:
            raise CSVError(f"{path}: has {len(rows)} lines, fewer than the {hr} "
                           "header rows of the layout")
        width = max(len(r) for r in rows)
        names = []
        for k in range(width):
            parts = [r[k].strip() for r in rows if k < len(r) and r[k].strip()]
            names.append("/".join(parts) if parts else f"column{k + 1}")
        self.names = names
        try:
            self.df = pd.read_csv(source, sep=layout.delimiter, header=None, names=range(width), skiprows=skip,
                                  skipinitialspace=True, encoding="utf-8-sig")
        except (ValueError, UnicodeDecodeError, pd.errors.ParserError) as err:
            raise CSVError(f"{path}: cannot be read as a table of {width} columns ({str(err).strip()}); "
                           "check TableLayout.delimiter and header_rows") from None
        if len(self.df) == 0:
            raise CSVError(f"{path}: no data rows after the {hr} header row(s)")

    def line(self, row: int) -> int:
        """1-based line of data row ``row`` (0-based)."""
        if self._numbers is not None and row < len(self._numbers):
            return self._numbers[row]
        return self._lead + self.layout.header_rows + row + 1

    def _layout_hint(self, name: str) -> str:
        """Why a column may be missing when the layout, not the name, is wrong: another
        delimiter than the layout's, or names of several header rows read from fewer."""
        lay = self.layout
        seen = [d for d in ",;\t|" if d != lay.delimiter and len(self.names) == 1 and d in self.names[0]]
        if seen:
            return (f" (its first line holds no {lay.delimiter!r} but {seen[0]!r}: set delimiter = "
                    f"{seen[0]!r} under [imu.layout], TableLayout.delimiter)")
        rows = name.count("/") + 1
        if rows > lay.header_rows and name.split("/")[0] in self.names:
            return (f" (a name with '/' joins {rows} header rows; the layout reads {lay.header_rows}: "
                    f"set header_rows = {rows} under [imu.layout], TableLayout.header_rows)")
        return ""

    def index_of(self, name: str, role: str = "column") -> int:
        hits = [k for k, n in enumerate(self.names) if n == name]
        if len(hits) == 1:
            return hits[0]
        if len(hits) > 1:
            raise CSVError(f"{self.path}: {len(hits)} columns are named {name!r} (columns "
                           f"{', '.join(str(k + 1) for k in hits)}); if the file has more rows of names "
                           "(sensor, then axis), set TableLayout.header_rows so they differ")
        near = [n for n in self.names if n.lower() == name.lower() or n.split("/")[-1] == name]
        hint = f" (did you mean {near[0]!r}?)" if near else self._layout_hint(name)
        raise LabelError(f"{role} {name!r} not in {self.path}{hint}; it has "
                         f"{', '.join(self.names)}") from None

    def numbers(self, name: str, role: str = "column") -> np.ndarray:
        """Column ``name`` as float64, shape (N,); empty cells NaN, other text an error."""
        import pandas as pd

        col = self.df[self.index_of(name, role)]
        if pd.api.types.is_numeric_dtype(col.dtype):  # parsed as numbers by pandas' C reader
            return col.to_numpy(dtype=np.float64)
        vals = pd.to_numeric(col, errors="coerce")
        bad = vals.isna() & col.notna()
        if bad.any():
            row = int(np.flatnonzero(bad.to_numpy())[0])
            raise CSVError(f"{self.path}: column {name!r} has a non-numeric value "
                           f"{col.iloc[row]!r} on line {self.line(row)}")
        return vals.to_numpy(dtype=np.float64)

    def time(self) -> np.ndarray:
        """Sample times [s], shape (N,), from the time column or index / rate."""
        lay = self.layout
        if lay.time_column is not None:
            t = self.numbers(lay.time_column, "time column")
            if lay.time_wrap is not None and np.isfinite(t).all():  # a counter that wraps round
                t = np.unwrap(t, period=lay.time_wrap)
            t = t * _SECONDS_PER[lay.time_unit]
            if lay.time_origin == "first" and len(t):
                t = t - t[0]
            self._check_increasing(t, lay.time_column, "time")
            if lay.time_unit == "s":
                self._check_not_milliseconds(t, lay.time_column)
            return t
        if lay.index_column is not None and lay.sections_column is not None:
            return self._sections_end_to_end()
        if lay.index_column is not None:
            idx = self.numbers(lay.index_column, "index column")
            self._check_increasing(idx, lay.index_column, "index")
            if not np.array_equal(idx, np.round(idx)):
                row = int(np.flatnonzero(idx != np.round(idx))[0])
                raise CSVError(f"{self.path}: index column {lay.index_column!r} has a non-integer "
                               f"value {idx[row]} on line {self.line(row)}; a sample index counts "
                               "samples — give it as time_column with its time_unit if it is a time")
            return idx / lay.rate_hz
        return np.arange(len(self.df)) / lay.rate_hz

    def _sections_end_to_end(self) -> np.ndarray:
        """Times of an annotated table whose index restarts or jumps between sections: the
        index must count up by one within each run of a label; the runs follow one another."""
        lay = self.layout
        idx = self.numbers(lay.index_column, "index column")
        label = self.df[self.index_of(lay.sections_column, "section label column")].astype(str).to_numpy()
        same = label[1:] == label[:-1]
        bad = np.flatnonzero(same & (np.diff(idx) != 1))
        if bad.size:
            k = int(bad[0])
            raise CSVError(f"{self.path}: index column {lay.index_column!r} does not count up by one within "
                           f"section {label[k]!r} (line {self.line(k + 1)}: {idx[k + 1]:g} after {idx[k]:g}); "
                           "each section of an annotated session must be a run of consecutive samples")
        return np.arange(len(idx)) / lay.rate_hz

    def _check_increasing(self, t: np.ndarray, name: str, what: str) -> None:
        if not np.isfinite(t).all():
            row = int(np.flatnonzero(~np.isfinite(t))[0])
            raise CSVError(f"{self.path}: {what} column {name!r} has an empty or non-finite value "
                           f"on line {self.line(row)}")
        step = np.diff(t)
        if step.size and not (step > 0).all():
            k = int(np.flatnonzero(step <= 0)[0])
            raise CSVError(f"{self.path}: {what} column {name!r} is not strictly increasing "
                           f"(line {self.line(k + 1)}: {t[k + 1]:g} after {t[k]:g})")

    def _check_not_milliseconds(self, t: np.ndarray, name: str) -> None:
        """Refuse seconds that are milliseconds: a median step ≥ 0.5 s in whole numbers."""
        step = np.diff(t)
        if step.size == 0:
            return
        med = float(np.median(step))
        if med >= 0.5 and np.array_equal(step, np.round(step)):
            shown = ", ".join(f"{s:g}" for s in np.unique(step)[:4])
            raise CSVError(
                f"{self.path}: time column {name!r} steps by whole numbers ({shown}; median "
                f"{med:g}), which as seconds is a {1 / med:.3g} Hz log: the time looks like "
                "milliseconds — set TableLayout(time_unit=\"ms\") (or \"us\" for microseconds)"
            )


def read_imu_csv(path: str | os.PathLike, time_column: str | None = None,
                 channels: Sequence[str] | None = None, *,
                 layout: TableLayout | None = None) -> tuple[np.ndarray, np.ndarray]:
    """Read an IMU log kept apart from the optical system (a text table).

    Parameters
    ----------
    path : str or path-like
        Delimited text file with header row(s) of column names.
    time_column : str, optional
        Name of the time column [s]; the old call ``read_imu_csv(path, "time_s",
        channels)``. Give either this or ``layout``.
    channels : sequence of str, length K, optional
        Columns to return, in this order (volts or SI, as logged). None: every
        column except the time and index columns, in file order.
    layout : TableLayout, optional
        The table's layout; default ``TableLayout(time_column=time_column)``
        (one header row, time in seconds, comma-separated).

    Returns
    -------
    t : ndarray, shape (N,)
        Sample times [s], strictly increasing.
    values : ndarray, shape (N, K)
        The channels; empty cells are NaN.

    Raises
    ------
    CSVError
        Missing or unreadable file, non-numeric cells, time not increasing,
        time in seconds that looks like milliseconds, duplicate column names.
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
    ...     _ = p.write_text("sensor,left,left\\naxis,acc_x,gyr_x\\n0,1.0,0.1\\n1,1.1,0.2\\n")
    ...     t2, v2 = read_imu_csv(p, channels=["left/gyr_x"], layout=TableLayout(
    ...         header_rows=2, time_column=None, rate_hz=200.0, index_column="sensor/axis"))
    >>> t.tolist(), v.tolist()
    ([0.0, 0.002], [[2.4, 2.5], [2.41, 2.6]])
    >>> t2.tolist(), v2.tolist()
    ([0.0, 0.005], [[0.1], [0.2]])
    """
    if layout is None:
        layout = TableLayout() if time_column is None else TableLayout(time_column=time_column)
    elif time_column is not None and time_column != layout.time_column:
        raise CSVError(f"read_imu_csv: time_column={time_column!r} but layout.time_column="
                       f"{layout.time_column!r}; give the time column in one place")
    table = _Table(Path(path), layout)
    if channels is None:
        skip = {layout.time_column, layout.index_column}
        channels = [n for n in table.names if n not in skip]
    for name in channels:  # every missing column is reported before any cell is parsed
        table.index_of(name)
    t = table.time()
    values = (np.column_stack([table.numbers(c) for c in channels]) if len(channels)
              else np.zeros((t.size, 0)))
    return t, values


def read_pose_table(path: str | os.PathLike, layout: TableLayout, quat_columns: Sequence[str],
                    position_columns: Sequence[str], position_unit: str = "m", *,
                    scalar_last: bool = False) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Read an optical rigid body's orientation and position from a text table.

    Parameters
    ----------
    path : str or path-like
        Delimited text file (one row a frame).
    layout : TableLayout
        Header rows, time column or rate, delimiter.
    quat_columns : sequence of 4 str
        Quaternion columns of the body B in the lab frame G, scalar first
        ``(w, x, y, z)``; with ``scalar_last=True``, ``(x, y, z, w)``.
    position_columns : sequence of 3 str
        Position of the body's origin in G, in ``position_unit``.
    position_unit : {"m", "mm"}, default "m"
        Unit of the position columns.
    scalar_last : bool, default False
        The quaternion columns are given scalar last (many exporters' order).

    Returns
    -------
    t : ndarray, shape (N,)
        Frame times [s].
    q_G_B : ndarray, shape (N, 4)
        Unit quaternions, scalar first (w, x, y, z); a row with any empty
        component (body not seen) is all NaN.
    p_G : ndarray, shape (N, 3)
        Positions in G [m]; NaN where not seen.

    Raises
    ------
    CSVError
        Wrong number of columns, an unknown unit, unreadable cells, or a
        quaternion whose norm is far from 1 (the columns are probably not a
        quaternion in the given order; the message names the line).
    LabelError
        A column is not in the file.

    Examples
    --------
    >>> import tempfile
    >>> from pathlib import Path
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = Path(tmp) / "body.csv"
    ...     _ = p.write_text("t,qx,qy,qz,qw,x,y,z\\n0.00,0,0,0,0.9999,10,0,0\\n0.01,,,,,,,\\n")
    ...     t, q, pos = read_pose_table(p, TableLayout(time_column="t"), ["qx", "qy", "qz", "qw"],
    ...                                 ["x", "y", "z"], "mm", scalar_last=True)
    >>> q.tolist()[0], bool(np.isnan(q[1]).all()), pos[0].tolist()
    ([1.0, 0.0, 0.0, 0.0], True, [0.01, 0.0, 0.0])
    """
    quat_columns, position_columns = list(quat_columns), list(position_columns)
    if len(quat_columns) != 4:
        raise CSVError(f"read_pose_table: quat_columns has {len(quat_columns)} names; give the "
                       "4 quaternion columns (w, x, y, z, or x, y, z, w with scalar_last=True)")
    if len(position_columns) != 3:
        raise CSVError(f"read_pose_table: position_columns has {len(position_columns)} names; "
                       "give the 3 position columns (x, y, z)")
    if position_unit not in _METRES_PER:
        raise CSVError(f"read_pose_table: position_unit={position_unit!r}; expected 'm' or 'mm'")
    table = _Table(Path(path), layout)
    for name in quat_columns + position_columns:
        table.index_of(name)
    t = table.time()
    q = np.column_stack([table.numbers(c) for c in quat_columns])
    if scalar_last:
        q = q[:, [3, 0, 1, 2]]
    p = np.column_stack([table.numbers(c) for c in position_columns]) * _METRES_PER[position_unit]
    q = _unit_quaternions(q, lambda row: f"{table.path}: line {table.line(row)}",
                          ", ".join(quat_columns))
    return t, q, p


def _unit_quaternions(q: np.ndarray, where, columns: str, error=CSVError) -> np.ndarray:
    """Normalise (N, 4) quaternions; rows with a NaN all NaN; refuse norms far from 1 (``error``)."""
    q = np.array(q, dtype=np.float64)
    missing = ~rows_finite(q)
    q[missing] = np.nan
    norm = row_norms(q)
    off = ~missing & ~(np.abs(norm - 1.0) <= _QUAT_NORM_TOL)
    if off.any():
        row = int(np.flatnonzero(off)[0])
        raise error(
            f"{where(row)}: quaternion columns ({columns}) have norm {norm[row]:.4g}, expected 1 "
            f"(± {_QUAT_NORM_TOL:g}) — in {int(off.sum())} of {int((~missing).sum())} rows; these "
            "columns are probably not a unit quaternion: check the column names and their order "
            "(w, x, y, z; or x, y, z, w with scalar_last=True)"
        )
    return q / norm[:, None]


def read_imu_hdf5(path: str | os.PathLike, datasets: Mapping[str, str] | Sequence[str],
                  rate_attribute: str = "sampling_rate", *, columns: int | None = None,
                  complete: bool = False) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Read equally sampled signals from an HDF5 file (one dataset per signal).

    Parameters
    ----------
    path : str or path-like
        The ``.hdf5`` / ``.h5`` file (e.g. a BROAD trial: ``imu_gyr`` [rad/s],
        ``imu_acc`` [m/s²], ``imu_mag`` [µT], ``opt_quat``, ``opt_pos`` [m],
        ``movement``).
    datasets : mapping of str to str, or sequence of str
        ``{name: dataset path}`` to return under ``name``, or dataset paths
        returned under their own names.
    rate_attribute : str, default "sampling_rate"
        File attribute holding the sampling rate [Hz].
    columns : int, optional
        Every dataset must have shape (N, ``columns``) (e.g. 3 for an accelerometer).
    complete : bool, default False
        Refuse an empty or non-finite sample (an IMU channel has no gaps; optical
        poses may, and are read with NaN where the body was not seen).

    Returns
    -------
    t : ndarray, shape (N,)
        Sample times [s], index / rate.
    signals : dict of str to ndarray, each shape (N, ...)
        The datasets as stored (units as the file states; no conversion).

    Raises
    ------
    TableError
        Missing or non-HDF5 file, a missing rate attribute or a rate that is
        not positive, datasets of different lengths, a dataset not of ``columns``
        columns, or (``complete``) a non-finite sample, named by dataset, column and sample.
    LabelError
        A dataset is not in the file (the message lists those it has).

    Examples
    --------
    >>> import tempfile, h5py
    >>> from pathlib import Path
    >>> rng = np.random.default_rng(4)
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = Path(tmp) / "trial.hdf5"
    ...     with h5py.File(p, "w") as f:
    ...         _ = f.create_dataset("imu_gyr", data=rng.normal(size=(5, 3)))
    ...         f.attrs["sampling_rate"] = 100.0
    ...     t, sig = read_imu_hdf5(p, {"gyro_S": "imu_gyr"})
    >>> t.tolist(), sig["gyro_S"].shape
    ([0.0, 0.01, 0.02, 0.03, 0.04], (5, 3))
    """
    import h5py

    path = Path(path)
    if not path.is_file():
        raise TableError(f"{path}: no such file")
    wanted = dict(datasets) if isinstance(datasets, Mapping) else {str(d): str(d) for d in datasets}
    if not wanted:
        raise TableError(f"{path}: no datasets asked for; give their names, e.g. ['imu_gyr']")
    try:
        fh = h5py.File(path, "r")
    except OSError as err:
        raise TableError(f"{path}: cannot be read as HDF5 ({err})") from None
    with fh:
        have = sorted(fh.keys())
        for key in wanted.values():
            if key not in fh or not isinstance(fh[key], h5py.Dataset):
                raise LabelError(f"dataset {key!r} not in {path}; it has {', '.join(have)}")
        if rate_attribute not in fh.attrs:
            raise TableError(f"{path}: no attribute {rate_attribute!r} for the sampling rate; it has "
                             f"attributes {', '.join(sorted(fh.attrs)) or 'none'} — name the one that holds "
                             "the rate (rate_attribute=; in a study file imu.rate_attribute for the IMU, "
                             "optical.rate_attribute for a pose file)")
        try:
            rate = float(np.asarray(fh.attrs[rate_attribute]).reshape(-1)[0])
        except (TypeError, ValueError, IndexError):
            rate = float("nan")
        if not (np.isfinite(rate) and rate > 0):
            raise TableError(f"{path}: attribute {rate_attribute!r} is {fh.attrs[rate_attribute]!r}; "
                             "expected a positive sampling rate in Hz")
        signals = {name: np.asarray(fh[key][()]) for name, key in wanted.items()}
    lengths = {name: (a.shape[0] if a.ndim else 0) for name, a in signals.items()}
    if len(set(lengths.values())) != 1:
        shown = ", ".join(f"{wanted[n]!r} {signals[n].shape}" for n in lengths)
        others = {n: k for n, k in lengths.items()}
        for name, a in signals.items():  # one sample a column: stored transposed
            rest = {k for n, k in others.items() if n != name}
            if a.ndim == 2 and len(rest) == 1 and a.shape[0] < a.shape[1] and a.shape[1] in rest:
                raise TableError(f"{path}: the datasets have different numbers of samples ({shown}): "
                                 f"{wanted[name]!r} looks stored transposed (one sample a column); "
                                 "transpose it to one sample a row")
        raise TableError(f"{path}: the datasets have different numbers of samples ({shown}); "
                         "read signals of different rates separately")
    n = next(iter(lengths.values()))
    for name, a in signals.items():
        if columns is not None and (a.ndim != 2 or a.shape[1] != columns):
            raise TableError(f"{path}: dataset {wanted[name]!r} has shape {a.shape}; expected "
                             f"(N, {columns}): one sample a row, one axis a column")
        if complete:
            _check_complete(path, wanted[name], a, rate)
    return np.arange(n) / rate, signals


def _check_complete(path: Path, dataset: str, a: np.ndarray, rate: float) -> None:
    """Refuse a dataset with a non-numeric or non-finite sample, naming its column and sample."""
    if not np.issubdtype(a.dtype, np.number):
        raise TableError(f"{path}: dataset {dataset!r} holds {a.dtype} values, not numbers")
    bad = ~np.isfinite(a.reshape(len(a), -1))
    if bad.any():
        rows, cols = np.nonzero(bad)
        axis = "xyz"[cols[0]] if bad.shape[1] == 3 else str(cols[0])
        raise TableError(f"{path}: dataset {dataset!r} column {axis} has {int(bad[:, cols[0]].sum())} "
                         f"empty or non-finite sample(s), the first at sample {rows[0]} "
                         f"(t = {rows[0] / rate:.6g} s); the IMU must be complete — fill or cut "
                         "the gap before using the recording")


def read_pose_hdf5(path: str | os.PathLike, quat_dataset: str, position_dataset: str,
                   position_unit: str = "m", *, scalar_last: bool = False,
                   rate_attribute: str = "sampling_rate") -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A rigid body's poses kept in an HDF5 file (one (N, 4) and one (N, 3) dataset).

    The HDF5 counterpart of :func:`read_pose_table` (BROAD ships its optical poses this
    way, beside the IMU in the same file), read through :func:`read_imu_hdf5`.

    Returns
    -------
    time : ndarray, shape (N,) — index / rate [s]
    q_G_B : ndarray, shape (N, 4) — unit quaternions, scalar first; NaN rows stay NaN
    p_G : ndarray, shape (N, 3) — positions [m]

    Raises
    ------
    TableError
        Datasets of the wrong shape, a unit not known, or quaternions far from unit norm.
    LabelError
        A dataset is not in the file.

    Examples
    --------
    >>> import tempfile, h5py
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     f = Path(tmp) / "poses.h5"
    ...     with h5py.File(f, "w") as h:
    ...         h.attrs["sampling_rate"] = 100.0
    ...         _ = h.create_dataset("q", data=[[1.0, 0, 0, 0], [0, 0, 0, -1.01]])
    ...         _ = h.create_dataset("p", data=[[10.0, 0, 0], [0, 0, 0]])
    ...     t, q, p = read_pose_hdf5(f, "q", "p", "mm")
    >>> t.tolist(), q[1].tolist(), p[0].tolist()
    ([0.0, 0.01], [0.0, 0.0, 0.0, -1.0], [0.01, 0.0, 0.0])
    """
    if position_unit not in _METRES_PER:
        raise TableError(f"read_pose_hdf5: position_unit={position_unit!r}; expected 'm' or 'mm'")
    t, arrays = read_imu_hdf5(path, [quat_dataset, position_dataset], rate_attribute=rate_attribute)
    q, p = np.asarray(arrays[quat_dataset], float), np.asarray(arrays[position_dataset], float)
    if q.ndim != 2 or q.shape[1] != 4 or p.ndim != 2 or p.shape[1] != 3:
        raise TableError(f"{path}: datasets {quat_dataset!r} {q.shape} and {position_dataset!r} "
                         f"{p.shape}; expected quaternions (N, 4) and positions (N, 3)")
    if scalar_last:
        q = q[:, [3, 0, 1, 2]]
    q = _unit_quaternions(q, lambda row: f"{path}: sample {row}", quat_dataset, TableError)
    return t, q, p * _METRES_PER[position_unit]


# --------------------------------------------------------------- timing and completeness
def uniform_rate(time: np.ndarray, source, what: str) -> float:
    """The sample rate [Hz] of a series that must be uniformly sampled; refuse one that is not.

    Every recording the chain reads (IMU in CSV or HDF5, pose tables) passes here. The
    rate is the mean step's (a clock rounded to whole µs or ms steps unevenly, e.g. 3906
    and 3907 µs at 256 Hz, but its mean step is exact to the rounding / N).

    Parameters
    ----------
    time : ndarray, shape (N,) — sample times [s]
    source : path or str — the file, for the message
    what : str — what the series is ("IMU", "pose table"), for the message

    Raises
    ------
    StudyError
        Fewer than three samples, times that do not increase strictly, or a step that
        differs from the median by more than :data:`UNEVEN_STEP` of it (a gap, jitter).

    Examples
    --------
    >>> round(uniform_rate(np.arange(5) / 256.0, "log.csv", "IMU"), 6)
    256.0
    >>> try:
    ...     uniform_rate(np.array([0.0, 0.01, 0.02, 0.05, 0.06]), "log.csv", "IMU")
    ... except StudyError as err:
    ...     print(str(err)[:89])
    log.csv: the IMU's time steps are not uniform: 1 step(s) differ from 1/100 s by more than
    """
    time = np.asarray(time, float)
    steps = np.diff(time)
    if time.size < 3 or not np.all(steps > 0):
        raise StudyError(f"{source}: the {what}'s time stamps must increase strictly (over at least "
                         "3 samples); sort the file or fix the clock")
    rate = float(1.0 / np.median(steps))
    uneven = np.flatnonzero(np.abs(steps * rate - 1.0) > UNEVEN_STEP)
    if uneven.size:
        k = int(uneven[0])
        raise StudyError(
            f"{source}: the {what}'s time steps are not uniform: {uneven.size} step(s) differ from "
            f"1/{rate:.6g} s by more than a quarter sample, the first between rows {k + 1} and "
            f"{k + 2} (t = {time[k]:.6g} → {time[k + 1]:.6g} s). Samples were dropped or the clock "
            "jitters; resample it to a uniform rate (or split the recording at the gap)")
    return float((len(time) - 1) / (time[-1] - time[0]))


def require_finite(values: np.ndarray, labels: Sequence[str], time: np.ndarray, source) -> None:
    """Refuse a recording with an empty or non-finite sample in any channel.

    Raises
    ------
    StudyError
        Names the file, the channel, the count and the first sample (and its time).
    """
    bad = ~np.isfinite(np.asarray(values, float))
    if bad.any():
        row, col = (int(v[0]) for v in np.nonzero(bad))
        raise StudyError(f"{source}: channel {labels[col]!r} has {int(bad[:, col].sum())} empty or "
                         f"non-finite sample(s), the first at sample {row} (t = {time[row]:.6g} s); "
                         "the IMU must be complete — fill or cut the gap before using the recording")

#: The sections of a Ferraris session as imucal names them: each axis up (``_p``) and down
#: (``_a``), and one turn about each axis.
FERRARIS_SECTIONS = ("x_p", "x_a", "y_p", "y_a", "z_p", "z_a", "x_rot", "y_rot", "z_rot")


def read_section_list(path: str | os.PathLike) -> dict[str, slice]:
    """A session's sections, as imucal saves them: start and end sample of each, JSON or CSV.

    JSON: ``{"x_p": {"start": 540, "end": 1271}, ...}``; CSV: a header row with a first
    (label) column and ``start`` and ``end`` columns (``section_list.to_csv()`` in imucal).
    ``start``/``end`` are row positions in the recording, ``end`` excluded (imucal's
    ``data.iloc[start:end]``).

    Returns
    -------
    dict of str to slice

    Raises
    ------
    CSVError
        The file cannot be read, a section lacks start or end, a start/end is not a
        whole number ≥ 0, or end ≤ start (names the file and the section).

    Examples
    --------
    >>> import tempfile, pathlib
    >>> p = pathlib.Path(tempfile.mkdtemp()) / "sections.csv"
    >>> _ = p.write_text(",start,end\\nx_p,10,200\\nx_rot,300,420\\n")
    >>> read_section_list(p)
    {'x_p': slice(10, 200, None), 'x_rot': slice(300, 420, None)}
    """
    import json

    path = Path(path)
    if not path.is_file():
        raise CSVError(f"{path}: no such section list")
    if path.suffix.lower() == ".json":
        try:
            doc = json.loads(path.read_text(encoding="utf-8-sig"))
        except (json.JSONDecodeError, UnicodeDecodeError) as err:
            raise CSVError(f"{path}: not a JSON section list ({err})") from None
        if not isinstance(doc, dict) or not all(isinstance(v, dict) for v in doc.values()):
            raise CSVError(f"{path}: a JSON section list maps each section to "
                           "{\"start\": ..., \"end\": ...}")
        rows = {str(k): (v.get("start"), v.get("end")) for k, v in doc.items()}
    else:
        with open(path, newline="", encoding="utf-8-sig") as fh:
            table = list(csv.reader(fh))
        if not table:
            raise CSVError(f"{path}: the section list is empty")
        head = [h.strip() for h in table[0]]
        if "start" not in head or "end" not in head:
            raise CSVError(f"{path}: a CSV section list has a label column and the columns start and "
                           f"end; its header is {head}")
        i0, i1 = head.index("start"), head.index("end")
        rows = {r[0].strip(): (r[i0].strip(), r[i1].strip()) for r in table[1:] if r and r[0].strip()}
    out = {}
    for name, (start, end) in rows.items():
        try:
            a, b = int(str(start)), int(str(end))
        except (TypeError, ValueError):
            raise CSVError(f"{path}: section {name!r} has start {start!r} and end {end!r}; expected "
                           "whole sample numbers") from None
        if a < 0 or b <= a:
            raise CSVError(f"{path}: section {name!r} runs from sample {a} to {b}; a section needs "
                           "0 ≤ start < end")
        out[name] = slice(a, b)
    return out


def read_label_column(path: str | os.PathLike, column: str, layout: TableLayout | None = None) -> np.ndarray:
    """One text column of a table (e.g. imucal's annotated ``part`` column), shape (N,), as str."""
    table = _Table(Path(path), layout or TableLayout())
    col = table.df[table.index_of(column, "section label column")]
    if col.isna().any():
        row = int(np.flatnonzero(col.isna().to_numpy())[0])
        raise CSVError(f"{path}: section label column {column!r} is empty on line {table.line(row)}; "
                       "every sample of an annotated session belongs to a section")
    return col.astype(str).str.strip().to_numpy()


def sections_from_labels(labels: Sequence[str], where: str = "the session") -> dict[str, slice]:
    """Each label's run of samples in an annotated session (its sections back to back).

    Raises
    ------
    CSVError
        A label that occurs in two separate runs (the sections must be contiguous).

    Examples
    --------
    >>> sections_from_labels(["x_p", "x_p", "x_a", "x_rot", "x_rot"])
    {'x_p': slice(0, 2, None), 'x_a': slice(2, 3, None), 'x_rot': slice(3, 5, None)}
    """
    lab = np.asarray(labels, dtype=str)
    if lab.size == 0:
        return {}
    edges = np.flatnonzero(lab[1:] != lab[:-1]) + 1
    starts, stops = np.r_[0, edges], np.r_[edges, lab.size]
    out = {}
    for a, b in zip(starts, stops, strict=True):
        name = str(lab[a])
        if name in out:
            raise CSVError(f"{where}: section {name!r} occurs twice (samples {out[name].start}–"
                           f"{out[name].stop} and {a}–{b}); each section must be one run of samples")
        out[name] = slice(int(a), int(b))
    return out
