"""Each table of a study file into its record: ``[segment]``, ``[optical]``, ``[imu]``, ``[characterisation]``.

One function a table (``[segment]``'s anatomical markers and exact axis apart), each given the
:class:`~imubio.study.reader.StudyReader` and the table, each returning the values the
:class:`~imubio.study.records.Study` holds; which tables a study needs, and the checks across
tables, are :func:`imubio.study.parse.parse_study`'s.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from imubio.errors import StudyError
from imubio.files.vendor_files import VENDORS
from imubio.study.reader import StudyReader, is_number
from imubio.study.records import EXACT_AXIS_DEFAULTS, LANDMARKS, ImuSpec, OpticalSpec
from imubio.units import ACCEL_UNITS, GYRO_UNITS, STANDARD_GRAVITY

__all__ = ["calibration_keys", "exact_axis", "imu_spec", "landmarks", "optical_spec", "turn_angle"]


def landmarks(reader: StudyReader, seg: dict, kind: str) -> dict:
    """Role → label of the anatomical markers of ``kind`` (the thigh's may be top-level keys)."""
    given = reader.get(seg, "segment.landmarks", dict, {})
    roles = LANDMARKS[kind]
    unknown = sorted(set(given) - set(roles))
    if unknown:
        raise StudyError(f"{reader.where}: segment.landmarks has {unknown}, which a {kind!r} frame "
                         f"does not use; it takes {list(roles) or 'none'}"
                         + reader.suggest(unknown[0], roles))
    if kind != "thigh":
        for role in ("proximal", "lateral_distal", "medial_distal"):
            if role in seg:
                raise StudyError(f"{reader.where}: segment.{role} is a thigh landmark, but segment.kind "
                                 f"is {kind!r}; give segment.landmarks = {{{', '.join(roles)}}}")
    out = {}
    for role in roles:
        value = seg.get(role, given.get(role)) if kind == "thigh" else given.get(role)
        if not isinstance(value, str) or not value:
            where_key = f"segment.{role}" if kind == "thigh" else f"segment.landmarks.{role}"
            raise StudyError(f"{reader.where}: {where_key} is missing; a {kind!r} frame is built "
                             f"from the markers {list(roles)} whichever axis it keeps exact "
                             f"(segment.exact_axis): give {where_key} = \"<its label>\" (docs/frames.md)")
        out[role] = value
    return out


def exact_axis(reader: StudyReader, seg: dict, kind: str) -> str | None:
    """``segment.exact_axis``, or the kind's default (Wu et al. 2002); refused for a kind whose
    frame has one definition."""
    # imubio.markers brings scipy (~0.8 s): asked only for a thigh's or shank's frame, so importing
    # imubio.study (and reading a study of another segment) stays light
    from imubio.markers import EXACT_AXES

    if kind not in EXACT_AXIS_DEFAULTS:
        if "exact_axis" in seg:
            raise StudyError(f"{reader.where}: segment.exact_axis is given, but a {kind!r} frame has one "
                             f"definition; only a {' or '.join(map(repr, EXACT_AXIS_DEFAULTS))} frame "
                             "chooses which axis its landmarks fix exactly: remove the key")
        return None
    return reader.choice(seg, "segment.exact_axis", EXACT_AXES, EXACT_AXIS_DEFAULTS[kind])


def optical_spec(reader: StudyReader, table: dict, kind: str) -> OpticalSpec:
    source = reader.choice(table, "optical.source", ("c3d", "markers", "pose_table"),
                           "pose_table" if kind == "rigid_body" else "c3d")
    source = "c3d" if source == "markers" else source  # "markers": C3D, TRC or marker CSV
    if (source == "pose_table") != (kind == "rigid_body"):
        wants = "'rigid_body'" if source == "pose_table" else "a marker-based one"
        raise StudyError(f"{reader.where}: optical.source = {source!r} goes with segment.kind "
                         f"{wants}, but segment.kind is {kind!r}")
    if source == "c3d":
        # position_unit and layout also describe a marker CSV (markers_csv = ...)
        for key in ("quat_columns", "position_columns", "scalar_last", "rate_attribute"):
            if key in table:
                raise StudyError(f"{reader.where}: optical.{key} describes a pose table, but "
                                 "optical.source is 'c3d' (markers)")
        # A marker CSV (markers_csv = ... in a recording) is laid out as [optical.layout] says.
        return OpticalSpec(source, position_unit=reader.choice(table, "optical.position_unit",
                                                               ("m", "cm", "mm"), "mm"),
                           layout=reader.layout(table, "optical.layout", "time_s"))
    # A CSV pose table names its columns; an HDF5 file names one (N, 4) and one (N, 3) dataset.
    one = len(reader.get(table, "optical.quat_columns", list)) == 1
    quat = reader.names(table, "optical.quat_columns", 1 if one else 4,
                        "four column names (w, x, y, z), or one HDF5 dataset of shape (N, 4)")
    pos = reader.names(table, "optical.position_columns", 1 if one else 3,
                       "three column names (x, y, z), or one HDF5 dataset of shape (N, 3)")
    return OpticalSpec(source, quat, pos,
                       reader.choice(table, "optical.position_unit", ("m", "mm"), "m"),
                       reader.get(table, "optical.scalar_last", bool, False),
                       reader.layout(table, "optical.layout", "time_s"),
                       reader.get(table, "optical.rate_attribute", str, None))


def imu_spec(reader: StudyReader, table: dict) -> ImuSpec:
    source = reader.choice(table, "imu.source", ("c3d", "csv", "hdf5", *VENDORS), "c3d")
    if source in VENDORS:
        return _vendor_imu(reader, table, VENDORS[source])
    for key in ("device", "rate_hz"):
        if key in table:
            raise StudyError(f"{reader.where}: imu.{key} is for a vendor's file (imu.source one of "
                             f"{', '.join(VENDORS)}), but imu.source is {source!r}")
    shorthand = reader.choice(table, "imu.units", ("V", "SI"), None)
    default_a = {"V": "V", "SI": "m/s^2", None: "V"}[shorthand]
    default_g = {"V": "V", "SI": "rad/s", None: "V"}[shorthand]
    if shorthand is not None and ("accel_units" in table or "gyro_units" in table):
        raise StudyError(f"{reader.where}: give imu.units (both channels) or imu.accel_units and "
                         "imu.gyro_units, not both")
    accel_units = reader.choice(table, "imu.accel_units", tuple(ACCEL_UNITS), default_a)
    gyro_units = reader.choice(table, "imu.gyro_units", tuple(GYRO_UNITS), default_g)
    count = 1 if source == "hdf5" else 3
    what = ("one HDF5 dataset of shape (N, 3)" if source == "hdf5"
            else "three channel labels, for the sensor's x, y and z axes")
    if source != "csv" and ("layout" in table or "csv_time_column" in table):
        raise StudyError(f"{reader.where}: imu.layout / imu.csv_time_column describe a CSV file, but "
                         f"imu.source is {source!r}")
    time_column = reader.get(table, "imu.csv_time_column", str, "time_s")
    (accel_scale, accel_rails), (gyro_scale, gyro_rails) = (
        _counts_scale(reader, table, "accel", accel_units, "g", STANDARD_GRAVITY),
        _counts_scale(reader, table, "gyro", gyro_units, "dps", np.pi / 180.0))
    return ImuSpec(
        source=source,
        accel_channels=reader.names(table, "imu.accel_channels", count, what),
        gyro_channels=reader.names(table, "imu.gyro_channels", count, what),
        accel_model=reader.get(table, "imu.accel_model", str, "ADXL203"),
        gyro_model=reader.get(table, "imu.gyro_model", str, "ADXRS150"),
        models_named=("accel_model" in table, "gyro_model" in table),
        accel_units=accel_units, gyro_units=gyro_units,
        lever_arm_B=reader.numbers(table, "imu.lever_arm_B", 3,
                                   "three numbers in metres (sensor → segment COM, in B)"),
        layout=reader.layout(table, "imu.layout", time_column),
        rate_attribute=reader.get(table, "imu.rate_attribute", str, "sampling_rate"),
        accel_rails=reader.rails(table, "imu.accel_rails") or accel_rails,
        gyro_rails=reader.rails(table, "imu.gyro_rails") or gyro_rails,
        accel_counts_per_si=accel_scale, gyro_counts_per_si=gyro_scale,
        sensor_id=reader.get(table, "imu.sensor_id", str, None),
        **_clock(reader, table, source, "optical"))


def _clock(reader: StudyReader, table: dict, source: str, default: str) -> dict:
    """``clock`` and ``time_offset_s``: whose clock the IMU's times are on."""
    clock = reader.choice(table, "imu.clock", ("optical", "own"), default)
    offset = table.get("time_offset_s")
    if offset is not None and (not is_number(offset) or not np.isfinite(offset)):
        raise StudyError(f"{reader.where}: imu.time_offset_s is {offset!r}; expected the IMU clock minus "
                         "the optical clock in seconds (a number, may be negative)")
    if source == "c3d" and clock == "own":
        raise StudyError(f"{reader.where}: imu.clock = \"own\", but the IMU is in the C3D file's analog "
                         "channels, which share the markers' clock; leave imu.clock out")
    if offset is not None and "clock" in table and clock == "optical":
        raise StudyError(f"{reader.where}: imu.time_offset_s is given with imu.clock = \"optical\"; an "
                         "offset means the IMU has its own clock: leave imu.clock out or set it to \"own\"")
    sync = reader.get(table, "imu.sync_column", str, None), reader.get(table, "imu.optical_sync", str, None)
    if (sync[0] is None) != (sync[1] is None):
        given, missing = ("sync_column", "optical_sync") if sync[0] else ("optical_sync", "sync_column")
        raise StudyError(f"{reader.where}: imu.{given} is given without imu.{missing}; a sync pulse is found in "
                         "both systems: the IMU file's column (sync_column) and the C3D's analog channel "
                         "(optical_sync)")
    if sync[0] is not None and (source in ("c3d", "hdf5", "apdm") or offset is not None):
        why = ("imu.time_offset_s gives the offset already" if offset is not None
               else f"imu.source {source!r} keeps no sync column imubio reads")
        raise StudyError(f"{reader.where}: imu.sync_column does not apply: {why}")
    own = offset is not None or sync[0] is not None
    return {"clock": "own" if own else clock, "time_offset_s": None if offset is None else float(offset),
            "sync_column": sync[0], "optical_sync": sync[1]}


def _vendor_imu(reader: StudyReader, table: dict, vendor) -> ImuSpec:
    """``[imu]`` for a vendor's file: the layout, channels and units are the vendor's unless given."""
    for key in ("layout", "csv_time_column", "rate_attribute", "units") + tuple(
            k for k in table if k.endswith(("_counts_per_g", "_counts_per_dps", "_bits", "_range_g", "_range_dps"))):
        if key in table:
            raise StudyError(f"{reader.where}: imu.{key} does not apply to imu.source = {vendor.name!r}: "
                             f"imubio knows the layout of a {vendor.label} and reads it in SI; for a file "
                             "laid out otherwise use source = \"csv\" with an [imu.layout]")
    accel_units = reader.choice(table, "imu.accel_units", ("m/s^2", "g"), None)
    gyro_units = reader.choice(table, "imu.gyro_units", ("rad/s", "deg/s"), None)
    names = {}
    for what, default in (("accel", vendor.accel), ("gyro", vendor.gyro)):
        names[what] = (reader.names(table, f"imu.{what}_channels", 3, "three column names, x, y, z")
                       if f"{what}_channels" in table and vendor.kind != "hdf5" else default)
        if vendor.kind == "hdf5" and f"{what}_channels" in table:
            raise StudyError(f"{reader.where}: imu.{what}_channels does not apply to an APDM file (its datasets "
                             "are /Sensors/<id>/Accelerometer and Gyroscope); pick the sensor with imu.device")
    rate = table.get("rate_hz")
    return ImuSpec(
        source=vendor.name, accel_channels=names["accel"], gyro_channels=names["gyro"],
        accel_model=reader.get(table, "imu.accel_model", str, "ADXL203"),
        gyro_model=reader.get(table, "imu.gyro_model", str, "ADXRS150"),
        models_named=("accel_model" in table, "gyro_model" in table),
        accel_units="m/s^2", gyro_units="rad/s",
        lever_arm_B=reader.numbers(table, "imu.lever_arm_B", 3,
                                   "three numbers in metres (sensor → segment COM, in B)"),
        accel_rails=reader.rails(table, "imu.accel_rails"),
        gyro_rails=reader.rails(table, "imu.gyro_rails"),
        sensor_id=reader.get(table, "imu.sensor_id", str, None),
        device=reader.get(table, "imu.device", str, None),
        file_units=(accel_units, gyro_units),
        rate_hz=None if rate is None else reader.positive(table, "imu.rate_hz", 1.0),
        **_clock(reader, table, vendor.name, "own"))


def _counts_scale(reader: StudyReader, table: dict, what: str, units: str, per: str, si_per: float
                  ) -> tuple[float | None, tuple[float, float] | None]:
    """Nominal counts per SI unit of a channel in counts, and its rails from the bit depth.

    ``{what}_counts_per_{per}`` directly (e.g. 2048 counts per g, 16.4 per °/s), or
    ``{what}_range_{per}`` (± full scale) with ``{what}_bits``: 2^(bits−1) counts per full
    scale. Only to recognise poses and turns; the characterisation gives the true scale.
    """
    keys = (f"{what}_counts_per_{per}", f"{what}_range_{per}", f"{what}_bits")
    given = [k for k in keys if k in table]
    if units != "counts":
        if given:
            raise StudyError(f"{reader.where}: imu.{given[0]} is the nominal scale of a channel in "
                             f"counts, but imu.{what}_units is {units!r}; set imu.{what}_units = "
                             "\"counts\" or leave it out")
        return None, None
    per_unit = reader.positive(table, f"imu.{keys[0]}", 0.0, allow_zero=True) or None
    full = reader.positive(table, f"imu.{keys[1]}", 0.0, allow_zero=True) or None
    bits = table.get(keys[2])
    if bits is not None and (not isinstance(bits, int) or isinstance(bits, bool) or not 2 <= bits <= 32):
        raise StudyError(f"{reader.where}: imu.{keys[2]} is {bits!r}; expected the converter's bit "
                         "depth, a whole number such as 16")
    rails = None if bits is None else (-(2.0 ** (bits - 1)), 2.0 ** (bits - 1) - 1)
    if per_unit is None and full is not None and bits is not None:
        per_unit = 2.0 ** (bits - 1) / full
    if per_unit is None:
        raise StudyError(f"{reader.where}: imu.{what}_units is \"counts\", so imu.{keys[0]} (the "
                         f"nominal counts per {'g' if per == 'g' else '°/s'}, e.g. from the datasheet) "
                         f"or imu.{keys[1]} with imu.{keys[2]} is needed to recognise the poses and "
                         "turns; the characterisation then measures the true scale")
    return per_unit / si_per, rails


def turn_angle(reader: StudyReader, table: dict) -> float:
    """``characterisation.turn_angle_deg``: the angle of each turn, positive (each turn's sense read
    from the gyro) or negative (every turn clockwise about its sensor axis: imucal's ``expected_angle``)."""
    value = table.get("turn_angle_deg", 360.0)
    if not is_number(value) or not np.isfinite(value) or not 90.0 <= abs(value) <= 3600.0:
        raise StudyError(f"{reader.where}: characterisation.turn_angle_deg is {value!r}; expected the signed "
                         "angle of each turn in degrees, 90 to 3600 either way (360 for a full turn, its "
                         "sense read from the gyro; −360 for a full clockwise turn seen from the sensor "
                         "axis's tip, as imucal's expected_angle)")
    return float(value)


def calibration_keys(reader: StudyReader, table: dict, sensor_only: bool
                      ) -> tuple[Path | None, Path | None, str | None]:
    """``characterisation.calibration`` (a file instead of a set), ``sections``, ``part_column``."""
    cal = reader.get(table, "characterisation.calibration", str, None)
    sections = reader.get(table, "characterisation.sections", str, None)
    part = reader.get(table, "characterisation.part_column", str, None)
    if cal is not None and ("files" in table or sections or part):
        raise StudyError(f"{reader.where}: characterisation.calibration names a calibration file, "
                         "which replaces the characterisation set: give either calibration or "
                         "files (with sections / part_column), not both")
    if cal is None and table and "files" not in table:
        raise StudyError(f"{reader.where}: the [characterisation] table needs files = [...] (the "
                         "static set) or calibration = \"...json\" (a calibration file written "
                         "by an earlier characterisation, imubio's or imucal's)")
    if sections and part:
        raise StudyError(f"{reader.where}: characterisation.sections (a section list file) and "
                         "part_column (a column of section labels) both cut the session; give one")
    if sensor_only and cal is not None:
        raise StudyError(f"{reader.where}: a study of the sensor alone characterises it from files; "
                         "characterisation.calibration reuses one in a study with trials")
    return (None if cal is None else reader.existing(cal, "characterisation.calibration"),
            None if sections is None else reader.existing(sections, "characterisation.sections"),
            part)
