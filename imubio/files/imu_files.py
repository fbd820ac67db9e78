"""IMU logs written by other labs' software: text tables and HDF5 files.

Every array is time-first and in SI units: time [s], shape (N,); channels as logged (the caller
converts volts or °/s), shape (N, K). A text table's layout is a
:class:`~imubio.files.tables.TableLayout` passed to :func:`read_imu_csv`; HDF5 recordings (BROAD
and similar: one dataset per signal, the rate as an attribute) are read by :func:`read_imu_hdf5`.
A rigid body's poses are :mod:`imubio.files.pose_files`' job, a calibration session's sections
:mod:`imubio.files.section_files`'.

Errors are :class:`~imubio.errors.CSVError` for text tables and
:class:`~imubio.errors.TableError` (their common base) for HDF5 files; a column asked for that
the file does not have is a :class:`~imubio.errors.LabelError`. Every message names the file,
the column or line, and what to do.
"""

from __future__ import annotations

import os
from collections.abc import Mapping, Sequence
from pathlib import Path

import numpy as np

from imubio.errors import CSVError, LabelError, TableError
from imubio.files.tables import TableLayout, TextTable

__all__ = ["read_imu_csv", "read_imu_hdf5"]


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
    table = TextTable(Path(path), layout)
    if channels is None:
        skip = {layout.time_column, layout.index_column}
        channels = [n for n in table.names if n not in skip]
    for name in channels:  # every missing column is reported before any cell is parsed
        table.index_of(name)
    t = table.time()
    values = (np.column_stack([table.numbers(c) for c in channels]) if len(channels)
              else np.zeros((t.size, 0)))
    return t, values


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
    import h5py  # here, not at the top: a study of CSV or C3D files never pays its ~0.6 s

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
