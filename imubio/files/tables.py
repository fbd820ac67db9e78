"""Tables of samples, whoever reads them: how a text table is laid out, its cells, and the two
checks every recording's samples pass.

A table's layout — how many header rows, which column is time and in which unit, or no time
column but a fixed rate — is described once by a :class:`TableLayout`; :class:`TextTable` reads
the cells it describes (columns found by name, read as numbers, sample times). The readers of
IMU logs (:mod:`imubio.files.imu_files`), pose tables (:mod:`imubio.files.pose_files`), marker
tables (:mod:`imubio.files.marker_files`) and section labels (:mod:`imubio.files.section_files`)
all read through it. :func:`uniform_rate` and :func:`require_finite` are the checks a
recording's times and channels pass before the chain uses them, whatever file they came from.

Errors are :class:`~imubio.errors.CSVError` for a text table that does not fit its layout, a
:class:`~imubio.errors.LabelError` for a column asked for that the file does not have, and a
:class:`~imubio.errors.StudyError` for a recording that is not uniformly sampled or complete.
Every message names the file, the column or line, and what to do.
"""

from __future__ import annotations

import csv
import io
import itertools
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from imubio.errors import CSVError, LabelError, StudyError

__all__ = ["TableLayout", "TextTable", "UNEVEN_STEP", "uniform_rate", "require_finite"]

#: Relative spread of one time step (of the median) above which a series is not uniformly
#: sampled: a quarter sample, far beyond clock rounding, well below one dropped sample.
UNEVEN_STEP = 0.25

_SECONDS_PER = {"s": 1.0, "ms": 1e-3, "us": 1e-6}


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


class TextTable:
    """The cells of a text table, with columns found by name and read as numbers."""

    def __init__(self, path: Path, layout: TableLayout):
        import pandas as pd  # here, not at the top: `import imubio.study` stays ~0.9 s lighter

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
        import pandas as pd  # as in __init__: off `import imubio.study`'s path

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
