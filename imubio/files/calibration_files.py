"""Calibration files: a characterisation kept, exchanged with imucal, and applied later.

Two JSON formats are written and read (``docs/calibration.md`` gives every key and the
mapping between them):

* **imubio's own** (:func:`write_calibration`): ``format = "imubio-calibration"``, its
  ``format_version``, the ``kind`` of sensor (``"accelerometer+gyroscope"``), the sensor
  id, the date, the session it came from (study, recordings with their SHA-256, rate,
  rests and turns as sample ranges), the frame definition, and per sensor the raw unit,
  the zero output, the full sensitivity matrix in S and, for the gyro, the g-sensitivity:
  ``raw_a = zero_a + K_a f_S`` and ``raw_g = zero_g + K_g ω_S + G f_S``, with f_S in
  m/s² and ω_S in rad/s.
* **imucal's Ferraris format** (:func:`write_imucal`), as ``imucal`` (mad-lab-fau) writes
  and loads it (``imucal.management.load_calibration_info``): ``cal_type`` ``"Ferraris"``,
  ``_format_version`` ``"2.0.0"``, ``K_a, R_a, b_a, K_g, R_g, K_ga, b_g`` with
  ``raw_a = K_a R_a a + b_a`` and ``raw_g = K_g R_g ω + K_ga a + b_g`` (a in m/s², ω in
  °/s, K diagonal, R with unit rows), and the units ``from_acc_unit`` / ``from_gyr_unit``
  (raw) and ``acc_unit`` / ``gyr_unit`` (calibrated).

Raw values are stored in the units the recordings are logged in (the study's
``imu.accel_units`` / ``gyro_units``: ``"V"``, ``"counts"``, ``"m/s^2"``, ``"g"``,
``"rad/s"``, ``"deg/s"``), so the file calibrates the logger's numbers as they are. In
memory (:class:`~imubio.characterisation.SensorCalibration`) raw values are as
:func:`imubio.study.recordings.load_imu` gives them (volts and counts as logged; g and °/s
already in SI): the factor between the two is :data:`imubio.units.ACCEL_UNITS` /
:data:`~imubio.units.GYRO_UNITS`.

:func:`read_calibration` reads either format (told apart by their keys) and refuses, with
a :class:`~imubio.errors.CalibrationFileError` naming the file, a file with missing keys,
wrong shapes, another format version, another kind of sensor, raw units other than the
study's, or another sensor's id; and warns of a file made from other channel labels than the
study reads (imubio's files record them; older files without them still read).
"""

from __future__ import annotations

import datetime
import json
import os
import warnings
from pathlib import Path

import numpy as np

from imubio.characterisation import AccelCalibration, GyroBias, GyroCalibration, SensorCalibration
from imubio.errors import CalibrationFileError, DataQualityWarning
from imubio.units import ACCEL_UNITS, GYRO_UNITS, LOCAL_GRAVITY

__all__ = ["FORMAT", "FORMAT_VERSION", "KIND", "IMUCAL_FORMAT_VERSION", "write_calibration",
           "write_imucal", "read_calibration"]

#: The ``format`` key of imubio's calibration file.
FORMAT = "imubio-calibration"
#: The version of imubio's format this module writes and reads.
FORMAT_VERSION = "1.0"
#: The kind of sensor an imubio calibration file describes (imucal's ``cal_type`` in spirit).
KIND = "accelerometer+gyroscope"
#: The imucal format version written and read (imucal 2.x writes ``"2.0.0"``).
IMUCAL_FORMAT_VERSION = "2.0.0"
#: imucal calibration types with the Ferraris model (a turntable's is the same model).
IMUCAL_TYPES = ("Ferraris", "Turntable")
#: Other spellings of the raw units met in imucal files.
_UNIT_ALIASES = {"m/s²": "m/s^2", "°/s": "deg/s", "dps": "deg/s", "a.u.": "counts", "volt": "V"}
_DEG = np.pi / 180.0
#: The frame S of a calibration characterised by imubio (docs/frames.md).
FRAME_S = ("S, defined by the accelerometer: x_S along the accelerometer's x sensitive axis, "
           "y_S in the plane of its x and y sensitive axes (on the side of y), z_S = x_S × y_S")
FRAME_H = "H, the housing: the faces the sensor stood on (each position ±g along one H axis)"
FRAME_IMUCAL = ("the frame of imucal's Ferraris calibration: the accelerometer axes as the six "
                "positions define them (each position ±g along one axis), the gyro axes as the "
                "three rotations define them")


# ------------------------------------------------------------------------------- units
def _unit(text, path, what: str, table: dict) -> str:
    unit = _UNIT_ALIASES.get(str(text), str(text))
    if unit not in table:
        raise CalibrationFileError(f"{path}: {what} is {text!r}, not a unit imubio knows; expected one "
                                   f"of {', '.join(repr(u) for u in table)}")
    return unit


def _to_memory(unit: str, table: dict) -> float:
    """Factor from the file's raw unit to the in-memory raw unit (1 for volts and counts)."""
    return table[unit] or 1.0


def _check_units(path, accel_unit: str, gyro_unit: str, accel_units: str | None,
                 gyro_units: str | None) -> None:
    for what, have, want in (("accelerometer", accel_unit, accel_units),
                             ("gyroscope", gyro_unit, gyro_units)):
        if want is not None and have != want:
            key = "accel_units" if what == "accelerometer" else "gyro_units"
            raise CalibrationFileError(
                f"{path}: this calibration turns {what} values logged in {have!r} into SI, but the "
                f"study logs them in {want!r} (imu.{key}); use a calibration made from recordings "
                f"in {want!r}, or set imu.{key} = {have!r} if the recordings are in that unit")


# ------------------------------------------------------------------------------- writing
def _dumps(value, indent: int = 0) -> str:
    """JSON with objects one key a line and each list of numbers (a vector, a matrix row) on one line."""
    pad = "  " * (indent + 1)
    if isinstance(value, dict):
        if not value:
            return "{}"
        items = [f"{pad}{json.dumps(str(k))}: {_dumps(v, indent + 1)}" for k, v in value.items()]
        return "{\n" + ",\n".join(items) + "\n" + "  " * indent + "}"
    if isinstance(value, list) and value and all(isinstance(v, list) for v in value) \
            and not any(isinstance(x, (list, dict)) for v in value for x in v):
        return "[\n" + ",\n".join(pad + json.dumps(v, ensure_ascii=False) for v in value) + "\n" + "  " * indent + "]"
    if isinstance(value, list) and any(isinstance(v, (list, dict)) for v in value):
        return "[\n" + ",\n".join(pad + _dumps(v, indent + 1) for v in value) + "\n" + "  " * indent + "]"
    return json.dumps(value, ensure_ascii=False, allow_nan=False)


def _write_json(doc: dict, path) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    tmp.write_text(_dumps(doc) + "\n", encoding="utf-8")
    os.replace(tmp, path)  # never a half-written file under the final name
    return path


def _matrix(a) -> list:
    return np.asarray(a, dtype=float).tolist()


def write_calibration(cal: SensorCalibration, path: str | os.PathLike, *, accel_units: str,
                      gyro_units: str, sensor_id: str | None = None, session: dict | None = None,
                      date: str | None = None, g: float = LOCAL_GRAVITY,
                      channels: tuple[tuple[str, ...], tuple[str, ...]] | None = None) -> Path:
    """Write a characterisation as imubio's calibration file (JSON).

    Parameters
    ----------
    cal : SensorCalibration
        From :func:`imubio.characterisation.characterise` (or :func:`read_calibration`);
        raw values as :func:`imubio.study.recordings.load_imu` gives them.
    path : path
        The file to write (replaced whole if it exists).
    accel_units, gyro_units : str
        The units the recordings are logged in (``imu.accel_units`` / ``gyro_units``); the
        file stores raw values in these.
    sensor_id : str, optional
        The unit's name or serial number.
    session : dict, optional
        Where the calibration came from (:func:`session_record`).
    date : str, optional
        ISO date (default: today).
    g : float, optional
        Local gravity the characterisation assumed [m/s²].
    channels : (tuple of str, tuple of str), optional
        The accelerometer's and the gyro's channel labels (``imu.accel_channels``,
        ``imu.gyro_channels``), x, y, z; a study reading other channels is warned of.

    Returns
    -------
    Path

    Examples
    --------
    >>> import numpy as np, tempfile, pathlib
    >>> from imubio.characterisation import AccelCalibration, GyroBias, GyroCalibration, SensorCalibration
    >>> acc = AccelCalibration(np.full(3, 2.5), np.eye(3) * 0.102, "tilt_robust", np.eye(3), np.zeros((0, 3)))
    >>> gyr = GyroCalibration(np.full(3, 2.5), np.zeros((3, 3)), np.eye(3) * 0.716)
    >>> cal = SensorCalibration(acc, gyr, GyroBias(gyr.bias_V, gyr.G, np.zeros((0, 3))), [], [], [], np.zeros((0, 3)))
    >>> path = pathlib.Path(tempfile.mkdtemp()) / "unit07.json"
    >>> back = read_calibration(write_calibration(cal, path, accel_units="V", gyro_units="V", date="2024-05-01"))
    >>> bool(np.allclose(back.gyro.K, gyr.K)), back.accel.method
    (True, 'tilt_robust')
    """
    ca, cg = _to_memory(accel_units, ACCEL_UNITS), _to_memory(gyro_units, GYRO_UNITS)
    acc, gyr = cal.accel, cal.gyro
    frame = FRAME_H if acc.method == "paper" else (FRAME_IMUCAL if acc.method == "imucal" else FRAME_S)
    doc = {
        "format": FORMAT,
        "format_version": FORMAT_VERSION,
        "kind": KIND,
        "sensor_id": sensor_id,
        "date": date or datetime.date.today().isoformat(),
        "session": {**(session or {}),  # the rests and turns used, as sample ranges of the session
                    "rests": [[r.start, r.stop, lab] for r, lab in zip(cal.rests, cal.pose_labels, strict=True)],
                    "turns": [[t.start, t.stop] for t in cal.turns],
                    "turn_up_S": _matrix(cal.turn_up_S)},
        "frame": {"name": "S", "definition": frame},
        "gravity_m_s2": float(g),
        "accelerometer": {
            "model": "raw = zero + K @ f_S",
            "raw_unit": accel_units,
            "unit": "m/s^2",
            "method": acc.method,
            "zero": _matrix(acc.zero_V / ca),
            "K": _matrix(acc.K / ca),
            "R_S_H": _matrix(acc.R_S_H),
        },
        "gyroscope": {
            "model": "raw = zero + K @ omega_S + G @ f_S",
            "raw_unit": gyro_units,
            "unit": "rad/s",
            "zero": _matrix(gyr.bias_V / cg),
            "K": _matrix(gyr.K / cg),
            "G": _matrix(gyr.G / cg),
            "reference_axes_S": _matrix(gyr.reference_axes_S),
            "turn_axes_S": _matrix(gyr.turn_axes_S),
        },
    }
    if channels is not None:  # the labels the unit was characterised under (absent in older files)
        doc["accelerometer"]["channels"], doc["gyroscope"]["channels"] = (list(map(str, c)) for c in channels)
    return _write_json(doc, path)


def write_imucal(cal: SensorCalibration, path: str | os.PathLike, *, accel_units: str,
                 gyro_units: str, comment: str | None = None) -> Path:
    """Write a characterisation in imucal's Ferraris format (JSON, ``_format_version`` 2.0).

    imucal's model is ``raw_a = K_a R_a a + b_a`` and ``raw_g = K_g R_g ω + K_ga a + b_g``
    (a in m/s², ω in °/s; K diagonal, R with unit rows). imubio's maps onto it one to one,
    in imubio's frame S: ``b_a = zero_a``, ``K_a R_a = K_accel`` (K_a the row norms, i.e.
    the sensitivities; R_a the sensitive axes in S), ``b_g = zero_g``, ``K_g R_g =
    K_gyro·π/180`` (per °/s), ``K_ga = G``. So imucal calibrates a recording to imubio's
    f_S and ω_S (in °/s). Raw values are in ``accel_units`` / ``gyro_units`` (the study's),
    stored as imucal's ``from_acc_unit`` / ``from_gyr_unit``.

    Returns
    -------
    Path
    """
    ca, cg = _to_memory(accel_units, ACCEL_UNITS), _to_memory(gyro_units, GYRO_UNITS)
    K_acc = cal.accel.K / ca
    K_gyr = cal.gyro.K / cg * _DEG  # raw per °/s
    s_a, s_g = np.linalg.norm(K_acc, axis=1), np.linalg.norm(K_gyr, axis=1)
    doc = {
        "acc_unit": "m/s^2",
        "gyr_unit": "deg/s",
        "from_acc_unit": accel_units,
        "from_gyr_unit": gyro_units,
        "comment": comment,
        "K_a": _matrix(np.diag(s_a)),
        "R_a": _matrix(K_acc / s_a[:, None]),
        "b_a": _matrix(cal.accel.zero_V / ca),
        "K_g": _matrix(np.diag(s_g)),
        "R_g": _matrix(K_gyr / s_g[:, None]),
        "K_ga": _matrix(cal.gyro.G / cg),
        "b_g": _matrix(cal.gyro.bias_V / cg),
        "cal_type": "Ferraris",
        "_format_version": IMUCAL_FORMAT_VERSION,
    }
    return _write_json(doc, path)


# ------------------------------------------------------------------------------- reading
def _load(path) -> dict:
    path = Path(path)
    if not path.exists():
        raise CalibrationFileError(f"calibration file {str(path)!r} does not exist")
    try:
        doc = json.loads(path.read_text(encoding="utf-8-sig"))
    except (json.JSONDecodeError, UnicodeDecodeError) as err:
        raise CalibrationFileError(f"{path}: not a JSON calibration file ({err})") from None
    if not isinstance(doc, dict):
        raise CalibrationFileError(f"{path}: not a calibration file (the JSON is a "
                                   f"{type(doc).__name__}, not an object with keys)")
    return doc


def _need(doc: dict, keys, path, where: str = "") -> None:
    missing = [k for k in keys if k not in doc or doc[k] is None]
    if missing:
        raise CalibrationFileError(f"{path}: {where}{', '.join(repr(k) for k in missing)} "
                                   f"{'is' if len(missing) == 1 else 'are'} missing; the file is "
                                   "incomplete — write it again from the characterisation")


def _array(doc: dict, key: str, shape: tuple, path, where: str = "") -> np.ndarray:
    try:
        a = np.asarray(doc[key], dtype=float)
    except (TypeError, ValueError):
        a = None
    if a is None or a.shape != shape or not np.all(np.isfinite(a)):
        got = "not numbers" if a is None else f"shape {a.shape}" if a.shape != shape else "NaN/inf"
        raise CalibrationFileError(f"{path}: {where}{key} is {got}; expected {shape[0]} numbers"
                                   + (f" × {shape[1]}" if len(shape) == 2 else ""))
    return a


def _invertible(K: np.ndarray, path, what: str) -> None:
    if abs(np.linalg.det(K)) < 1e-12 * max(np.abs(K).max(), 1e-300) ** 3:
        raise CalibrationFileError(f"{path}: the {what} sensitivity matrix is singular; the file "
                                   "cannot turn raw values into SI")


def _version_tuple(text) -> tuple[int, ...]:
    parts = [int(p) for p in str(text).split(".")]
    while len(parts) > 1 and parts[-1] == 0:
        parts.pop()
    return tuple(parts)


def _read_imubio(doc: dict, path) -> tuple[SensorCalibration, str, str, dict]:
    version = doc.get("format_version")
    try:
        same = _version_tuple(version)[0] == _version_tuple(FORMAT_VERSION)[0]
    except ValueError:
        same = False
    if not same:
        raise CalibrationFileError(f"{path}: imubio calibration format_version {version!r}; this "
                                   f"imubio reads version {FORMAT_VERSION} (write the file again with "
                                   "this imubio, or read it with the imubio that wrote it)")
    if doc.get("kind") != KIND:
        raise CalibrationFileError(f"{path}: the file calibrates a {doc.get('kind')!r} sensor; imubio "
                                   f"applies {KIND!r} calibrations (an accelerometer and a gyroscope "
                                   "of one unit)")
    _need(doc, ("accelerometer", "gyroscope"), path)
    acc_t, gyr_t = doc["accelerometer"], doc["gyroscope"]
    _need(acc_t, ("raw_unit", "zero", "K"), path, "accelerometer.")
    _need(gyr_t, ("raw_unit", "zero", "K", "G"), path, "gyroscope.")
    au = _unit(acc_t["raw_unit"], path, "accelerometer.raw_unit", ACCEL_UNITS)
    gu = _unit(gyr_t["raw_unit"], path, "gyroscope.raw_unit", GYRO_UNITS)
    for t, name, unit in ((acc_t, "accelerometer", "m/s^2"), (gyr_t, "gyroscope", "rad/s")):
        if t.get("unit", unit) != unit:
            raise CalibrationFileError(f"{path}: {name}.unit is {t['unit']!r}; imubio's files "
                                       f"calibrate into {unit!r}")
    ca, cg = _to_memory(au, ACCEL_UNITS), _to_memory(gu, GYRO_UNITS)
    K_a = _array(acc_t, "K", (3, 3), path, "accelerometer.") * ca
    K_g = _array(gyr_t, "K", (3, 3), path, "gyroscope.") * cg
    _invertible(K_a, path, "accelerometer")
    _invertible(K_g, path, "gyroscope")
    R_S_H = (_array(acc_t, "R_S_H", (3, 3), path, "accelerometer.") if "R_S_H" in acc_t else np.eye(3))
    accel = AccelCalibration(_array(acc_t, "zero", (3,), path, "accelerometer.") * ca, K_a,
                             str(acc_t.get("method", "file")), R_S_H, np.zeros((0, 3)))
    bias = _array(gyr_t, "zero", (3,), path, "gyroscope.") * cg
    G = _array(gyr_t, "G", (3, 3), path, "gyroscope.") * cg
    ref = (_array(gyr_t, "reference_axes_S", (3, 3), path, "gyroscope.")
           if "reference_axes_S" in gyr_t else accel.axes_S)
    turn_axes = np.asarray(gyr_t.get("turn_axes_S") or np.zeros((0, 3)), dtype=float).reshape(-1, 3)
    gyro = GyroCalibration(bias, G, K_g, ref, turn_axes)
    session = doc.get("session") or {}
    rests = [slice(int(r[0]), int(r[1])) for r in session.get("rests", [])]
    labels = [str(r[2]) if len(r) > 2 else "other" for r in session.get("rests", [])]
    turns = [slice(int(r[0]), int(r[1])) for r in session.get("turns", [])]
    up = np.asarray(session.get("turn_up_S") or np.zeros((0, 3)), dtype=float).reshape(-1, 3)
    cal = SensorCalibration(accel, gyro, GyroBias(bias, G, np.zeros((0, 3))), rests, labels, turns, up)
    return cal, au, gu, doc


def _read_imucal(doc: dict, path) -> tuple[SensorCalibration, str, str, dict]:
    cal_type = doc.get("cal_type")
    if cal_type not in IMUCAL_TYPES:
        raise CalibrationFileError(f"{path}: an imucal calibration of type {cal_type!r}; imubio reads "
                                   f"the Ferraris model ({', '.join(IMUCAL_TYPES)}: accelerometer and "
                                   "gyroscope of one unit)")
    version = doc.get("_format_version")
    try:
        ok = version is not None and _version_tuple(version) == _version_tuple(IMUCAL_FORMAT_VERSION)
    except ValueError:
        ok = False
    if not ok:
        old = "none (imucal's 1.x format)" if version is None else repr(version)
        raise CalibrationFileError(f"{path}: imucal _format_version {old}; imubio reads imucal's "
                                   f"format {IMUCAL_FORMAT_VERSION} (convert older files with "
                                   "imucal.legacy, then save them again)")
    keys = ("K_a", "R_a", "b_a", "K_g", "R_g", "K_ga", "b_g", "from_acc_unit", "from_gyr_unit")
    _need(doc, keys, path)
    au = _unit(doc["from_acc_unit"], path, "from_acc_unit", ACCEL_UNITS)
    gu = _unit(doc["from_gyr_unit"], path, "from_gyr_unit", GYRO_UNITS)
    out = {"acc_unit": ("m/s^2", "m/s²"), "gyr_unit": ("deg/s", "°/s", "dps")}
    for key, allowed in out.items():
        if doc.get(key, allowed[0]) not in allowed:
            raise CalibrationFileError(f"{path}: {key} is {doc[key]!r}; imucal's Ferraris calibration "
                                       f"gives {allowed[0]!r} (a file that says otherwise was edited "
                                       "by hand or made by another tool)")
    ca, cg = _to_memory(au, ACCEL_UNITS), _to_memory(gu, GYRO_UNITS)
    arr = {k: _array(doc, k, (3,) if k.startswith("b_") else (3, 3), path) for k in keys[:7]}
    K_acc = arr["K_a"] @ arr["R_a"] * ca
    K_gyr = arr["K_g"] @ arr["R_g"] / _DEG * cg  # raw per rad/s
    _invertible(K_acc, path, "accelerometer")
    _invertible(K_gyr, path, "gyroscope")
    accel = AccelCalibration(arr["b_a"] * ca, K_acc, "imucal", np.eye(3), np.zeros((0, 3)))
    bias, G = arr["b_g"] * cg, arr["K_ga"] * cg
    gyro = GyroCalibration(bias, G, K_gyr, accel.axes_S, np.zeros((0, 3)))
    cal = SensorCalibration(accel, gyro, GyroBias(bias, G, np.zeros((0, 3))), [], [], [], np.zeros((0, 3)))
    return cal, au, gu, doc


def _check_channels(path, doc: dict, channels) -> None:
    """Warn when the file was made from other channel labels than the study reads."""
    if channels is None or "format" not in doc:
        return
    for (key, table), theirs, ours in zip((("accel_channels", "accelerometer"), ("gyro_channels", "gyroscope")),
                                          (doc[t].get("channels") for t in ("accelerometer", "gyroscope")),
                                          channels, strict=True):
        if theirs is not None and [str(c) for c in theirs] != [str(c) for c in ours]:
            recs = ", ".join(str(r.get("file", r.get("name"))) for r in
                             (doc.get("session") or {}).get("recordings", []) if isinstance(r, dict))
            warnings.warn(
                f"{path}: this calibration was made from the {table} channels {list(theirs)}"
                + (f" (of {recs})" if recs else "") + f", but the study reads {list(ours)} (imu.{key}): "
                "is it this unit's calibration, with its axes in this order? Name this unit's calibration "
                f"file in characterisation.calibration, or list the channels as the file's x, y, z",
                DataQualityWarning, stacklevel=3)


def read_calibration(path: str | os.PathLike, *, accel_units: str | None = None,
                     gyro_units: str | None = None, sensor_id: str | None = None,
                     channels: tuple[tuple[str, ...], tuple[str, ...]] | None = None
                     ) -> SensorCalibration:
    """Read a calibration file, imubio's or imucal's (told apart by their keys).

    Parameters
    ----------
    path : path
        The JSON file.
    accel_units, gyro_units : str, optional
        The units the study logs (``imu.accel_units`` / ``gyro_units``); the file must
        calibrate values in these. None: not checked.
    sensor_id : str, optional
        The study's ``imu.sensor_id``; an imubio file naming another sensor is refused.
    channels : (tuple of str, tuple of str), optional
        The study's ``imu.accel_channels`` and ``imu.gyro_channels``; an imubio file that
        records other labels is warned of (files without labels, and imucal's, are not checked).

    Returns
    -------
    SensorCalibration
        Raw values as :func:`imubio.study.recordings.load_imu` gives them (volts and counts as
        logged, g and °/s in SI), so ``cal.apply(acc, gyro)`` gives f_S [m/s²] and ω_S
        [rad/s]. For an imubio file, ``rests``, ``pose_labels`` and ``turns`` are the
        session's; for an imucal file they are empty, ``accel.method`` is ``"imucal"``
        and S is imucal's frame (``docs/calibration.md``).

    Raises
    ------
    CalibrationFileError
        The file is missing, not JSON, lacks keys, has another format version, is of
        another kind of sensor, calibrates other raw units than the study's, or names
        another sensor; the message names the file.

    Warns
    -----
    DataQualityWarning
        The file was made from other channel labels than ``channels``.
    """
    doc = _load(path)
    if "format" in doc:
        if doc["format"] != FORMAT:
            raise CalibrationFileError(f"{path}: format is {doc['format']!r}, not {FORMAT!r}; "
                                       "imubio reads its own calibration files and imucal's")
        cal, au, gu, doc = _read_imubio(doc, path)
    elif "cal_type" in doc:
        cal, au, gu, doc = _read_imucal(doc, path)
    else:
        raise CalibrationFileError(f"{path}: not a calibration file: it has neither 'format' "
                                   f"(imubio's) nor 'cal_type' (imucal's); its keys are "
                                   f"{', '.join(list(doc)[:8]) or 'none'}")
    _check_units(path, au, gu, accel_units, gyro_units)
    theirs = doc.get("sensor_id")
    if sensor_id is not None and theirs is not None and str(theirs) != str(sensor_id):
        raise CalibrationFileError(f"{path}: the calibration is of sensor {theirs!r}, but the study's "
                                   f"imu.sensor_id is {sensor_id!r}; name that sensor's calibration file")
    _check_channels(path, doc, channels)
    return cal
