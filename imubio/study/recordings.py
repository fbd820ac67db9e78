"""A study's recordings, read as the chain needs them: IMU channels and marker trials.

The readers (``imubio.files``: ``imu_files``, ``pose_files``, ``vendor_files``, ``c3d``) know the file
formats; this module knows the study's specs: which channels are the IMU, in which units, which file holds which
recording. It takes the specs (``ImuSpec``, ``Recording``), never the whole study. No math here.

Within :func:`each_file_read_once` (a chain's run opens it) every file is parsed once, however
many steps read it: the parsed record is kept, keyed by the file's path, size and modification
time and the reader's arguments, with its arrays made read-only so no step can change what
another reads.
"""

from __future__ import annotations

import contextlib
import contextvars
import dataclasses
import os
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from imubio import sensor
from imubio.errors import CSVError, StudyError
from imubio.files.c3d import Trial, read_c3d
from imubio.files.imu_files import read_imu_csv, read_imu_hdf5
from imubio.files.marker_files import read_marker_csv, read_trc
from imubio.files.pose_files import read_pose_hdf5, read_pose_table
from imubio.files.tables import TableLayout, require_finite, uniform_rate
from imubio.files.vendor_files import read_vendor
from imubio.study import ImuSpec, Recording
from imubio.units import ACCEL_UNITS, GYRO_UNITS, RAW_UNITS

#: Relative difference below which two sample rates count as the same rate.
RATE_TOLERANCE = 1e-4

#: The records parsed in the current :func:`each_file_read_once` (None outside one).
_PARSED: contextvars.ContextVar[dict | None] = contextvars.ContextVar("imubio_parsed", default=None)
#: How many times each reader parsed a file (for the tests that count the reads of a run).
PARSE_COUNT: dict[str, int] = {}


@contextlib.contextmanager
def each_file_read_once():
    """Within this, each recording file is parsed once (nested uses share the outer one)."""
    token = _PARSED.set({}) if _PARSED.get() is None else None
    try:
        yield
    finally:
        if token is not None:
            _PARSED.reset(token)


def _read_only(value):
    """``value`` with every numpy array in it (itself, a tuple's, a dataclass's) read-only."""
    if isinstance(value, np.ndarray):
        value.flags.writeable = False
    elif isinstance(value, tuple | list):
        for v in value:
            _read_only(v)
    elif dataclasses.is_dataclass(value):
        for f in dataclasses.fields(value):
            _read_only(getattr(value, f.name))
    elif isinstance(value, dict):
        for v in value.values():
            _read_only(v)
    return value


def parsed(reader, path, *args, **kwargs):
    """``reader(path, *args, **kwargs)``, parsed once per file within :func:`each_file_read_once`."""
    cache = _PARSED.get()
    if cache is None:
        return _count(reader, path, *args, **kwargs)
    st = os.stat(path)
    key = (reader.__module__, reader.__qualname__, str(Path(path).resolve()), st.st_size, st.st_mtime_ns,
           repr(args), repr(sorted(kwargs.items())))
    if key not in cache:
        cache[key] = _read_only(_count(reader, path, *args, **kwargs))
    return cache[key]


def _count(reader, path, *args, **kwargs):
    PARSE_COUNT[reader.__qualname__] = PARSE_COUNT.get(reader.__qualname__, 0) + 1
    return reader(path, *args, **kwargs)


@dataclass(frozen=True)
class ImuSignals:
    """The IMU's raw outputs for one recording, on the recording's own clock.

    Attributes
    ----------
    name : str
    time : ndarray, shape (N,) — sample times on the IMU clock [s]
    fs : float — sample rate [Hz]
    accel_raw, gyro_raw : ndarray, shape (N, 3) — sensor outputs, in the study's
        ``imu.units`` (volts, or already m/s² and rad/s), axes x, y, z of S
    """

    name: str
    time: np.ndarray
    fs: float
    accel_raw: np.ndarray
    gyro_raw: np.ndarray
    #: whose clock ``time`` is on, and the IMU clock minus the optical one [s] when it was its own
    #: (:func:`imubio.chains.clocks.trial_imu` brings it onto the optical clock)
    clock: str = "optical"
    clock_offset_s: float | None = None
    #: the study's ``imu.sync_column`` as logged, on the same samples; None without one
    sync: np.ndarray | None = None


def load_imu(imu: ImuSpec, recording: Recording) -> ImuSignals:
    """Read the IMU channels of ``recording`` (C3D analog channels, a CSV or an HDF5 file)
    as ``imu`` (the study's ``[imu]``) names them.

    Raises
    ------
    StudyError
        A CSV time column that does not increase or has uneven steps (a gap, jitter), or
        an empty / non-finite sample in any IMU channel (names file, channel and time).
    LabelError
        A channel the study names is not in the file (lists those it has).

    Examples
    --------
    >>> from imubio.study import load_study
    >>> study = load_study()
    >>> imu = load_imu(study.imu, study.poses[0])
    >>> imu.fs, imu.accel_raw.shape[1], imu.gyro_raw.shape[1]
    (500.0, 3, 3)
    """
    labels = list(imu.accel_channels) + list(imu.gyro_channels)
    sync = None
    if imu.source == "c3d":
        trial = parsed(read_c3d, recording.c3d)
        values = trial.analogs_of(labels)
        time, rate, source = trial.analog_time, float(trial.analog_rate), recording.c3d
    elif imu.source == "hdf5":
        time, arrays = parsed(read_imu_hdf5, recording.hdf5, labels, rate_attribute=imu.rate_attribute,
                                     columns=3, complete=True)
        source = recording.hdf5
        values = np.hstack([arrays[name] for name in labels])
        rate = uniform_rate(time, source, "IMU")
    elif imu.vendor:
        if recording.imu is None:
            raise StudyError(f"recording {recording.name!r} names no IMU file (imu = \"...\"), but "
                             f"imu.source is {imu.source!r}")
        rec = parsed(read_vendor, recording.imu, imu.source, device=imu.device, accel_channels=imu.accel_channels,
                          gyro_channels=imu.gyro_channels, accel_units=imu.file_units[0],
                          gyro_units=imu.file_units[1], rate_hz=imu.rate_hz, sync_column=imu.sync_column)
        time, rate, source = rec.time, rec.fs, recording.imu
        values = np.hstack([rec.accel, rec.gyro])
        labels = list(rec.columns)
        sync = rec.sync
    else:
        try:
            extra = [imu.sync_column] if imu.sync_column else []
            time, values = parsed(read_imu_csv, recording.csv, channels=labels + extra, layout=imu.layout)
            values, sync = (values[:, :6], values[:, 6]) if extra else (values, None)
        except CSVError as err:
            if "milliseconds" not in str(err):
                raise
            raise CSVError(f"{recording.csv}: the time column {imu.csv_time_column!r} steps "
                           "by whole numbers, so its time looks like milliseconds, not seconds: set "
                           "time_unit = \"ms\" (or \"us\") under [imu.layout] in the study file, or "
                           "convert the column to seconds") from None
        source = recording.csv
        rate = uniform_rate(time, source, "IMU")
    require_finite(values, labels, time, source)
    # Channels logged in g or °/s are put in SI here; volts stay volts for the sensor model.
    values = np.asarray(values, float)
    accel_to_si, gyro_to_si = ACCEL_UNITS[imu.accel_units], GYRO_UNITS[imu.gyro_units]
    accel = values[:, :3] * (accel_to_si or 1.0)
    gyro = values[:, 3:] * (gyro_to_si or 1.0)
    clock = "optical" if imu.clock == "optical" else "own (not yet brought onto the optical clock)"
    return ImuSignals(recording.name, np.asarray(time, float), rate, accel, gyro, clock, sync=sync)


def join(parts: list[ImuSignals], what: str) -> ImuSignals:
    """Several recordings end to end as one (e.g. a static set kept as one file per pose).

    Time runs on across the files (each next file starts one sample after the previous
    one ends), so sample indices into the joined recording are indices into ``time``.
    """
    if len(parts) == 1:
        return parts[0]
    fs = common_rate([p.fs for p in parts], what)
    n = sum(len(p.time) for p in parts)
    return ImuSignals("+".join(p.name for p in parts), np.arange(n) / fs, fs,
                      np.concatenate([p.accel_raw for p in parts]),
                      np.concatenate([p.gyro_raw for p in parts]))


def common_rate(rates: list[float], what: str) -> float:
    """The one sample rate of several recordings, within :data:`RATE_TOLERANCE`."""
    if max(rates) - min(rates) > RATE_TOLERANCE * max(rates):
        raise StudyError(f"the {what} have different IMU rates {sorted(set(round(r, 6) for r in rates))} Hz; "
                         "record (or resample) them at one rate")
    return float(np.median(rates))


#: The spread of a recording's markers (median distance between two of them) a lab can have
#: [m]: a cluster of 2 cm to a whole body's markers, about a metre. A length unit read wrongly moves it 1000×.
MARKER_SPREAD_M = (0.005, 5.0)


def marker_scale(name: str, path, labels, points: np.ndarray) -> None:
    """Refuse markers whose spread is not a body segment's: metres read as mm, or mm as metres.

    Parameters
    ----------
    name : str — the recording; path — its marker file (for the message)
    labels : the markers, shape (M,) names
    points : ndarray, shape (N, M, 3) — their positions as read [m]; NaN where unseen

    Raises
    ------
    StudyError
        The median distance between two markers is below 5 mm or above 5 m.

    Examples
    --------
    >>> p = np.array([[[0, 0, 0], [0.1, 0, 0], [0, 0.08, 0]]], float)
    >>> marker_scale("pose_1", "pose_1.c3d", ["A", "B", "C"], p)
    >>> try:
    ...     marker_scale("pose_1", "pose_1.trc", ["A", "B", "C"], p * 1e-3)
    ... except StudyError as err:
    ...     print(str(err).split(" (median")[0])
    pose_1.trc: the markers A, B, C lie only 0.1 mm apart
    """
    pts = np.asarray(points, float)
    if pts.ndim != 3 or pts.shape[1] < 2:
        return
    i, j = np.triu_indices(pts.shape[1], 1)
    with np.errstate(invalid="ignore"):
        d = np.linalg.norm(pts[:, i] - pts[:, j], axis=-1)
    d = d[np.isfinite(d)]
    if d.size == 0:
        return
    spread = float(np.median(d))
    low, high = MARKER_SPREAD_M
    if low <= spread <= high:
        return
    shown = ", ".join(list(labels)[:6]) + (f" and {len(labels) - 6} more" if len(labels) > 6 else "")
    fix = ("its length unit: a C3D file's POINT:UNITS, a TRC's Units (header line 3), or a marker "
           "CSV's optical.position_unit in the study")
    if spread < low:
        raise StudyError(f"{path}: the markers {shown} lie only {spread * 1e3:.2g} mm apart (median) in "
                         f"{name!r}, where markers on a body lie centimetres to a metre apart: coordinates in "
                         f"metres read as millimetres? Check {fix}")
    raise StudyError(f"{path}: the markers {shown} lie {spread:.3g} m apart (median) in {name!r}, where "
                     f"markers on a body lie centimetres to a metre apart: coordinates in millimetres read as "
                     f"metres? Check {fix}")


def load_pose(study, rec: Recording) -> tuple[np.ndarray, float, np.ndarray]:
    """``(time [s], rate [Hz], q_G_B (N, 4))`` of a rigid body from its pose table (CSV or HDF5),
    as the study's ``[optical]`` describes it (``segment.kind = "rigid_body"``)."""
    opt = study.optical
    if rec.pose is None:
        raise StudyError(f"recording {rec.name!r} names no pose table, but segment.kind is "
                         "'rigid_body'")
    if rec.pose.suffix.lower() in (".h5", ".hdf5"):
        if len(opt.quat_columns) != 1:
            raise StudyError(f"{rec.pose} is HDF5: optical.quat_columns and position_columns "
                             "name one dataset each (e.g. [\"opt_quat\"] and [\"opt_pos\"])")
        time, q, _ = parsed(read_pose_hdf5, rec.pose, opt.quat_columns[0], opt.position_columns[0],
                            opt.position_unit, scalar_last=opt.scalar_last,
                            rate_attribute=opt.rate_attribute or study.imu.rate_attribute)
    else:
        if len(opt.quat_columns) != 4:
            raise StudyError(f"{rec.pose} is a CSV pose table: optical.quat_columns names its "
                             "four quaternion columns")
        time, q, _ = parsed(read_pose_table, rec.pose, opt.layout, opt.quat_columns, opt.position_columns,
                            opt.position_unit, scalar_last=opt.scalar_last)
    return time, uniform_rate(time, rec.pose, "pose table"), q


def load_markers(recording: Recording) -> Trial:
    """Read the markers of ``recording``: its TRC file, marker CSV or C3D file.

    Every path gives the same :class:`~imubio.files.c3d.Trial`: points in metres in the lab
    frame, NaN where a marker is not seen (:mod:`imubio.files.marker_files` for the text formats).
    """

    if recording.trc is not None:
        trial = parsed(read_trc, recording.trc)
    elif recording.markers_csv is not None:
        trial = parsed(read_marker_csv, recording.markers_csv, recording.marker_layout or TableLayout(),
                                recording.marker_unit)
    elif recording.c3d is None:
        raise StudyError(f"recording {recording.name!r} has no marker file (c3d, trc or markers_csv), "
                         "but markers are needed")
    else:
        trial = parsed(read_c3d, recording.c3d)
    # one check for every reader and every chain: a length unit read wrongly moves markers 1000×
    marker_scale(recording.name, recording.markers_file, trial.point_labels, trial.points)
    return trial


def sensor_specs(imu: ImuSpec) -> tuple[sensor.AnalogSensorSpec, sensor.AnalogSensorSpec]:
    """The accelerometer and gyroscope specs ``imu`` (the study's ``[imu]``) names (datasheet values).

    For a channel the study gives in SI units (or in g or °/s, which :func:`load_imu`
    converts to SI), the spec is restated in SI (zero 0, sensitivity 1, rails converted), so the same
    characterisation and saturation checks apply. For a channel in counts the study's
    nominal scale stands in (zero 0, counts per SI unit; rails the converter's range when
    ``imu.*_bits`` is given, else none). A channel in SI units whose model the study does not
    name has no rails (the paper's ADXRS150 clips at ±150 °/s; another unit's range is
    unknown). ``imu.accel_rails`` / ``imu.gyro_rails`` in the study replace them all.
    """
    specs = sensor.spec_by_name(imu.accel_model), sensor.spec_by_name(imu.gyro_model)
    in_si = (imu.accel_units not in RAW_UNITS, imu.gyro_units not in RAW_UNITS)  # load_imu converted them
    specs = tuple(replace(s, nominal_zero=0.0, nominal_sensitivity=1.0,
                          rails=tuple((r - s.nominal_zero) / s.nominal_sensitivity for r in s.rails))
                  if si else s for s, si in zip(specs, in_si, strict=True))
    # Counts: the nominal scale (counts per SI unit) stands in for the datasheet, only to
    # recognise poses and turns; the rails are the converter's range when its bit depth is given.
    specs = tuple(replace(s, nominal_zero=0.0, nominal_sensitivity=per_si, rails=(-np.inf, np.inf),
                          name=f"{s.quantity or 'channel'} in counts ({per_si:.6g} per {s.unit})")
                  if units == "counts" else s
                  for s, units, per_si in zip(specs, (imu.accel_units, imu.gyro_units),
                                              (imu.accel_counts_per_si, imu.gyro_counts_per_si), strict=True))
    # A unit in SI that names no model has no datasheet rails: none are assumed.
    specs = tuple(replace(s, rails=(-np.inf, np.inf)) if si and not named else s
                  for s, si, named in zip(specs, in_si, imu.models_named, strict=True))
    # A lab's own unit may clip elsewhere than the datasheet says: the study can say where.
    return tuple(s if rails is None else replace(s, rails=rails)
                 for s, rails in zip(specs, (imu.accel_rails, imu.gyro_rails), strict=True))
