"""OpenSim's text tables: OpenSense orientation files (``.sto``) and IK results (``.mot``).

Frames. G is the optical lab frame; O is OpenSim's ground, **y up** (x and z horizontal).
:func:`opensim_from_lab` gives ``R_O_G``, the smallest rotation taking the lab's up
direction onto O's y axis (for a z-up lab: −90° about x, so x stays x, z becomes y and y
becomes −z); positions and orientations go to O as ``p_O = R_O_G @ p_G`` and
``R_O_B = R_O_G @ R_G_B``. An orientation column holds the orientation of the body's
segment frame B in O as a unit quaternion, scalar first ``(w, x, y, z)``, Hamilton, so
``v_O = R_O_B @ v_B`` (OpenSim's ``SimTK::Quaternion`` is the same convention).

- An **orientations file** (:func:`write_orientations_sto`) is what OpenSense's
  ``IMUPlacer`` and ``IMUInverseKinematicsTool`` read: a header of ``key=value`` lines
  (``DataRate``, ``DataType=Quaternion``, ``version=3``, ``OpenSimVersion``) up to
  ``endheader``, then a tab-separated table with a ``time`` column [s] and one column per
  sensor named ``<body>_imu``, each cell ``w,x,y,z``.
- A **motion file** (:func:`write_mot`): scalar columns (joint angles in degrees,
  ``inDegrees=yes``) in the ``.mot`` layout OpenSim's ``TimeSeriesTable`` reads.
- **OpenSense setup files** (:func:`write_imu_placer_setup`, :func:`write_imu_ik_setup`):
  the ``IMUPlacer`` and ``IMUInverseKinematicsTool`` XML that the GUI, ``opensense`` and
  ``osim.IMUPlacer(path)`` load, paths relative to the setup file's folder.
- An **IK result** (``.mot``, and the ``_orientationErrors.sto`` beside it) is read by
  :func:`read_opensim_table` into a pandas table, time as its index; ``inDegrees=yes``
  is kept in ``table.attrs``.

Nothing here needs the ``opensim`` package; the tests check the files with it.
"""

from __future__ import annotations

import io
import os
from collections.abc import Mapping, Sequence
from pathlib import Path
from xml.sax.saxutils import escape

import numpy as np

from imubio.errors import TableError

__all__ = ["opensim_from_lab", "write_orientations_sto", "read_orientations_sto", "read_opensim_table",
           "format_rotation", "write_mot", "write_imu_placer_setup", "write_imu_ik_setup"]


def opensim_from_lab(up_G: Sequence[float]) -> np.ndarray:
    """``R_O_G``: the smallest rotation taking the lab's up direction onto OpenSim's y axis.

    Parameters
    ----------
    up_G : array_like, shape (3,)
        The up direction (against gravity) in the lab frame G; need not be unit.

    Returns
    -------
    ndarray, shape (3, 3)
        ``R_O_G`` with ``R_O_G @ up_G / |up_G| = (0, 1, 0)``.

    Examples
    --------
    >>> opensim_from_lab([0, 0, 1]).round(12).tolist()
    [[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]]
    >>> opensim_from_lab([0, 1, 0]).tolist() == np.eye(3).tolist()
    True
    """
    up = np.asarray(up_G, float)
    if up.shape != (3,) or not np.isfinite(up).all() or np.linalg.norm(up) == 0:
        raise TableError(f"up_G is {up_G!r}; expected a direction, three finite numbers")
    a, b = up / np.linalg.norm(up), np.array([0.0, 1.0, 0.0])
    v, c = np.cross(a, b), float(a @ b)
    if c < -1.0 + 1e-12:  # the lab's up is O's down: half a turn about x
        return np.diag([1.0, -1.0, -1.0])
    K = np.array([[0.0, -v[2], v[1]], [v[2], 0.0, -v[0]], [-v[1], v[0], 0.0]])
    return np.eye(3) + K + K @ K / (1.0 + c)


def format_rotation(R: np.ndarray) -> str:
    """A rotation matrix on one line, rows in brackets, 9 decimals: ``[[1, 0, 0], ...]``."""
    return "[" + ", ".join("[" + ", ".join(f"{v:.9f}" for v in row) + "]" for row in np.asarray(R)) + "]"


def write_orientations_sto(path: str | os.PathLike, time: Sequence[float], columns: Mapping[str, np.ndarray],
                           *, rate_hz: float, header: Mapping[str, str] | None = None,
                           overwrite: bool = False) -> Path:
    """Write an OpenSense orientations file (``DataType=Quaternion``).

    Parameters
    ----------
    path : str or path-like
        Destination, by OpenSense's habit ``<trial>_orientations.sto``.
    time : array_like, shape (N,)
        Sample times [s], increasing.
    columns : mapping of str → ndarray, shape (N, 4)
        One column per sensor, named ``<body>_imu`` (OpenSense finds the body by the
        name): the orientation of the body's frame in ground, unit quaternions scalar
        first (w, x, y, z). A NaN row is written as ``nan,nan,nan,nan``.
    rate_hz : float
        ``DataRate`` [Hz].
    header : mapping of str → str, optional
        More ``key=value`` header lines (units, frames, provenance); a key may not hold
        ``=`` and a value no line break.
    overwrite : bool, default False
        Replace an existing file; otherwise an existing file is an error.

    Returns
    -------
    Path

    Raises
    ------
    TableError
        The file exists, a column has the wrong shape or is not unit, the names are
        not unique or hold white space, or the times do not increase.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = write_orientations_sto(Path(tmp) / "t_orientations.sto", [0.0, 0.01],
    ...                                {"femur_r_imu": np.array([[1.0, 0, 0, 0], [0, 1.0, 0, 0]])},
    ...                                rate_hz=100.0)
    ...     time, q = read_orientations_sto(p)
    >>> time.tolist(), q["femur_r_imu"][1].tolist()
    ([0.0, 0.01], [0.0, 1.0, 0.0, 0.0])
    """
    path = Path(path)
    if path.exists() and not overwrite:
        raise TableError(f"{path}: exists; refusing to overwrite it (write elsewhere)")
    t = np.asarray(time, float)
    if t.ndim != 1 or t.size == 0 or not np.isfinite(t).all() or np.any(np.diff(t) <= 0):
        raise TableError(f"{path}: time must be finite and strictly increasing, shape (N,)")
    if not columns:
        raise TableError(f"{path}: no orientation columns to write")
    cells = []
    for name, q in columns.items():
        q = np.asarray(q, float)
        if not name or any(ch.isspace() for ch in name) or "," in name:
            raise TableError(f"{path}: column name {name!r} is empty or holds white space or a comma")
        if q.shape != (t.size, 4):
            raise TableError(f"{path}: column {name!r} has shape {q.shape}; expected ({t.size}, 4), "
                             "one quaternion (w, x, y, z) per time")
        norm = np.linalg.norm(q, axis=1)
        ok = np.isfinite(norm)
        if np.any(np.abs(norm[ok] - 1.0) > 1e-6):
            raise TableError(f"{path}: column {name!r} holds quaternions that are not unit (|q| from "
                             f"{norm[ok].min():.6g} to {norm[ok].max():.6g}); normalise them first")
        text = np.char.mod("%.10f", q)
        text[~ok] = "nan"
        cells.append([",".join(row) for row in text.tolist()])
    lines = [f"DataRate={float(rate_hz):.6f}", "DataType=Quaternion", "version=3", "OpenSimVersion=4.6"]
    return _write_storage(path, lines, header, columns, t, cells)


def _header_and_rows(path: Path) -> tuple[dict, list[str], int]:
    if not path.is_file():
        raise TableError(f"{path}: no such file")
    lines = path.read_text(encoding="utf-8-sig").splitlines()
    for k, line in enumerate(lines):  # noqa: B007 (k: the header's end, used after the loop)
        if line.strip().lower() == "endheader":
            break
    else:
        raise TableError(f"{path}: no 'endheader' line; an OpenSim .sto/.mot file has a header of "
                         "key=value lines ending with 'endheader', then the column labels")
    meta = {}
    for line in lines[:k]:
        if "=" in line:
            key, value = line.split("=", 1)
            meta[key.strip()] = value.strip()
    return meta, lines, k + 1


def read_orientations_sto(path: str | os.PathLike) -> tuple[np.ndarray, dict[str, np.ndarray]]:
    """Read an OpenSense orientations file: time [s], shape (N,), and each column's (N, 4)
    quaternions (w, x, y, z).

    Raises
    ------
    TableError
        No ``endheader``, ``DataType`` not ``Quaternion``, or a cell that is not four
        comma-separated numbers (names the line).
    """
    path = Path(path)
    meta, lines, start = _header_and_rows(path)
    if meta.get("DataType", "Quaternion") != "Quaternion":
        raise TableError(f"{path}: DataType is {meta['DataType']!r}; an orientations file has "
                         "DataType=Quaternion")
    labels = lines[start].split("\t")
    if labels[0] != "time":
        raise TableError(f"{path}: line {start + 1}: the first column is {labels[0]!r}, expected 'time'")
    times, quats = [], []
    for number, line in enumerate(lines[start + 1:], start=start + 2):
        if not line.strip():
            continue
        cells = line.split("\t")
        if len(cells) != len(labels):
            raise TableError(f"{path}: line {number} has {len(cells)} cells for {len(labels)} columns")
        try:
            times.append(float(cells[0]))
            quats.append([[float(v) for v in c.split(",")] for c in cells[1:]])
        except ValueError:
            raise TableError(f"{path}: line {number}: a cell is not a number or 'w,x,y,z'") from None
        if any(len(q) != 4 for q in quats[-1]):
            raise TableError(f"{path}: line {number}: every orientation cell is w,x,y,z (four numbers)")
    q = np.asarray(quats, float).reshape(len(times), len(labels) - 1, 4)
    return np.asarray(times), {name: q[:, k] for k, name in enumerate(labels[1:])}


def read_opensim_table(path: str | os.PathLike):
    """Read an OpenSim table of numbers (an IK ``.mot``, an ``_orientationErrors.sto``).

    Parameters
    ----------
    path : str or path-like
        A ``.mot`` or ``.sto`` file with scalar columns.

    Returns
    -------
    pandas.DataFrame
        Index ``time`` [s]; one column per coordinate or sensor, in the file's units:
        ``table.attrs["in_degrees"]`` is True when the header says ``inDegrees=yes``
        (IK's rotational coordinates in degrees, translations in metres); an
        orientation error file holds each sensor's angle error in radians.
        ``table.attrs["header"]`` holds every ``key=value`` of the header.

    Raises
    ------
    TableError
        No ``endheader``, no ``time`` column, or cells that are not numbers.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = Path(tmp) / "ik.mot"
    ...     _ = p.write_text("inDegrees=yes\\nendheader\\ntime\\thip_flexion_r\\n0\\t10.5\\n0.01\\t11\\n")
    ...     table = read_opensim_table(p)
    >>> table["hip_flexion_r"].tolist(), table.attrs["in_degrees"]
    ([10.5, 11.0], True)
    """

    import pandas as pd  # pandas only for the DataFrame reader

    path = Path(path)
    meta, lines, start = _header_and_rows(path)
    if start >= len(lines):
        raise TableError(f"{path}: no column labels after 'endheader'")
    try:
        table = pd.read_csv(io.StringIO("\n".join(lines[start:])), sep="\t")
    except (ValueError, pd.errors.ParserError) as err:
        raise TableError(f"{path}: cannot be read as a tab-separated table ({err})") from None
    table.columns = [str(c).strip() for c in table.columns]
    if "time" not in table.columns:
        raise TableError(f"{path}: no 'time' column; it has {', '.join(table.columns)}")
    bad = [c for c in table.columns if not pd.api.types.is_numeric_dtype(table[c])]
    if bad:
        raise TableError(f"{path}: column(s) {bad} are not numbers (an orientations file? read it with "
                         "read_orientations_sto)")
    table = table.set_index("time")
    table.attrs["in_degrees"] = meta.get("inDegrees", "no").lower() == "yes"
    table.attrs["header"] = meta
    table.attrs["source"] = str(path)
    return table


def write_mot(path: str | os.PathLike, time: Sequence[float], columns: Mapping[str, np.ndarray], *,
              in_degrees: bool = True, header: Mapping[str, str] | None = None, digits: int = 3) -> Path:
    """Write scalar columns (joint angles) as an OpenSim motion file (``.mot``).

    Parameters
    ----------
    path : str or path-like
        Destination; an existing file is an error.
    time : array_like, shape (N,)
        Sample times [s], strictly increasing.
    columns : mapping of str → ndarray, shape (N,)
        One column per coordinate; NaN is written ``nan`` (OpenSim reads it as NaN).
    in_degrees : bool, default True
        ``inDegrees=yes``: rotational columns in degrees.
    header : mapping of str → str, optional
        More ``key=value`` header lines (units, provenance).
    digits : int
        Decimals written (3: 1e-3°, far below any joint angle's noise).

    Returns
    -------
    Path

    Raises
    ------
    TableError
        The file exists, a column has the wrong length or a bad name, or the times do not increase.

    Examples
    --------
    >>> import tempfile
    >>> with tempfile.TemporaryDirectory() as tmp:
    ...     p = write_mot(Path(tmp) / "knee.mot", [0.0, 0.01], {"knee_flexion_imu": np.array([90.0, np.nan])})
    ...     table = read_opensim_table(p)
    >>> table.attrs["in_degrees"], table["knee_flexion_imu"].tolist()[0]
    (True, 90.0)
    """
    path = Path(path)
    if path.exists():
        raise TableError(f"{path}: exists; refusing to overwrite it (write elsewhere)")
    t = np.asarray(time, float)
    if t.ndim != 1 or t.size == 0 or not np.isfinite(t).all() or np.any(np.diff(t) <= 0):
        raise TableError(f"{path}: time must be finite and strictly increasing, shape (N,)")
    cells = []
    for name, values in columns.items():
        values = np.asarray(values, float)
        if not name or any(ch.isspace() for ch in name):
            raise TableError(f"{path}: column name {name!r} is empty or holds white space")
        if values.shape != t.shape:
            raise TableError(f"{path}: column {name!r} has shape {values.shape}; expected {t.shape}")
        text = np.char.mod(f"%.{digits}f", values)
        text[~np.isfinite(values)] = "nan"
        cells.append(text.tolist())
    lines = [path.stem, "version=1", f"nRows={t.size}", f"nColumns={len(columns) + 1}",
             f"inDegrees={'yes' if in_degrees else 'no'}"]
    return _write_storage(path, lines, header, columns, t, cells)


def _xml_text(value) -> str:

    return escape(str(value))


def _vec3(values: Sequence[float]) -> str:
    return " ".join(f"{float(v):.12g}" for v in values)


def _write_setup(path: Path, tool: str, elements: list[tuple[str, str, str]]) -> Path:
    """An OpenSim setup document: ``<tool>`` holding each (tag, text, comment) in order."""
    if path.exists():
        raise TableError(f"{path}: exists; refusing to overwrite it (write elsewhere)")
    lines = ['<?xml version="1.0" encoding="UTF-8" ?>', '<OpenSimDocument Version="40600">', f"\t<{tool}>"]
    for tag, text, comment in elements:
        lines += [f"\t\t<!--{_xml_text(comment)}-->", f"\t\t<{tag}>{_xml_text(text)}</{tag}>"]
    lines += [f"\t</{tool}>", "</OpenSimDocument>"]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path


def write_imu_placer_setup(path: str | os.PathLike, *, model_file: str, calibration_file: str,
                           sensor_to_opensim_rad: Sequence[float], output_model_file: str) -> Path:
    """Write an ``IMUPlacer`` setup (OpenSim 4.6), file names relative to its folder.

    Parameters
    ----------
    sensor_to_opensim_rad : array_like, shape (3,)
        OpenSense's ``sensor_to_opensim_rotations``: space-fixed X, Y, Z angles [rad] of the
        rotation OpenSense applies to every orientation of the file (``R · q``) before use.

    No ``base_imu_label`` is written: OpenSense's heading correction is applied by the placer
    only, never by IK (OpenSim 4.6), so any heading is carried by ``sensor_to_opensim_rad``
    in both setups instead.
    """
    return _write_setup(Path(path), "IMUPlacer", [
        ("model_file", model_file, "the model whose default pose is the calibration pose"),
        ("sensor_to_opensim_rotations", _vec3(sensor_to_opensim_rad),
         "space-fixed XYZ angles [rad] from the files' ground to OpenSim's: the heading turn (imubio)"),
        ("orientation_file_for_calibration", calibration_file, "the calibration pose, one row"),
        ("output_model_file", output_model_file, "the model with its IMUs placed"),
    ])


def write_imu_ik_setup(path: str | os.PathLike, *, model_file: str, orientations_file: str,
                       sensor_to_opensim_rad: Sequence[float], time_range_s: tuple[float, float],
                       results_directory: str, accuracy: float = 1e-5) -> Path:
    """Write an ``IMUInverseKinematicsTool`` setup (OpenSim 4.6), file names relative to its folder.

    Parameters
    ----------
    sensor_to_opensim_rad : array_like, shape (3,)
        As :func:`write_imu_placer_setup`'s; the same turn the placer used for the
        calibration pose, so calibration and trial are in one ground.
    time_range_s : (float, float)
        The times solved [s].
    """
    return _write_setup(Path(path), "IMUInverseKinematicsTool", [
        ("results_directory", results_directory, "where IK writes its .mot and orientation errors"),
        ("model_file", model_file, "the model the placer wrote (IMUs placed)"),
        ("accuracy", f"{accuracy:g}", "the solver's accuracy"),
        ("time_range", _vec3(time_range_s), "the times solved [s]"),
        ("sensor_to_opensim_rotations", _vec3(sensor_to_opensim_rad),
         "space-fixed XYZ angles [rad] from the files' ground to OpenSim's: the heading turn (imubio)"),
        ("orientations_file", orientations_file, "the sensors' orientations, quaternions"),
    ])


def _write_storage(path: Path, lines: list[str], header, columns, t: np.ndarray, cells: list) -> Path:
    """An OpenSim storage file (.sto, .mot): ``lines`` then the ``key=value`` header, ``endheader``,
    the column names and one tab-separated row a time [s]."""
    for key, value in (header or {}).items():
        if "=" in key or "\n" in str(value) or not key.strip():
            raise TableError(f"{path}: header line {key!r}={value!r} cannot be written as key=value")
        lines.append(f"{key}={value}")
    lines += ["endheader", "\t".join(["time", *columns])]
    lines += ["\t".join([f"{ti:.6f}", *row]) for ti, *row in zip(t.tolist(), *cells, strict=True)]
    path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    return path
