"""An optical rigid body's poses as other labs' software writes them: a text table or HDF5.

Every array is time-first and in SI units: time [s], shape (N,); positions [m], shape (N, 3);
quaternions scalar-first ``(w, x, y, z)``, unit norm, shape (N, 4). A frame where the body was
not seen is NaN. A text table's layout is a :class:`~imubio.files.tables.TableLayout` passed to
:func:`read_pose_table`; :func:`read_pose_hdf5` reads the two datasets of an HDF5 file (BROAD
keeps its optical poses beside the IMU) through :func:`imubio.files.imu_files.read_imu_hdf5`.

Errors are :class:`~imubio.errors.CSVError` (text) or :class:`~imubio.errors.TableError`
(HDF5), among them quaternion columns far from unit norm (columns in another order, or not a
quaternion); a column asked for that the file does not have is a
:class:`~imubio.errors.LabelError`. Every message names the file, the column or line, and
what to do.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from imubio._rows import row_norms, rows_finite
from imubio.errors import CSVError, TableError
from imubio.files.imu_files import read_imu_hdf5
from imubio.files.tables import TableLayout, TextTable

__all__ = ["read_pose_table", "read_pose_hdf5"]

_METRES_PER = {"m": 1.0, "mm": 1e-3}
#: |q| may differ from 1 by this much before the columns are refused as not a quaternion;
#: exported quaternions are unit to ~1e-6, a wrong column is off by orders of magnitude
_QUAT_NORM_TOL = 0.1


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
    table = TextTable(Path(path), layout)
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
