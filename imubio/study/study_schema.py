"""Every key a study file may hold, with what it means: one source for the reader and the docs.

:mod:`imubio.study` refuses any key not listed here (``KEYS``, derived below), and
``docs/study_keys.md`` is :func:`reference` written out (``python -m imubio.study.study_schema``;
``tests/test_study.py`` checks the page is current), so the key list in the documentation
cannot drift from what the reader takes.
"""

from __future__ import annotations

import sys

_LAYOUT = {
    "header_rows": "rows of column names before the data (default 1); with more, a column's name is its "
                   "cells joined by `/` (`left_sensor/acc_x`), a nameless column is `column<k>`",
    "time_column": "the column of sample times (default `time_s`, or the study's `imu.csv_time_column`)",
    "time_unit": "`\"s\"` (default), `\"ms\"` or `\"us\"`: the unit of `time_column`",
    "rate_hz": "the sampling rate [Hz]; without `time_column`, time = sample index / rate",
    "index_column": "a column counting samples (a logger's counter): time = index / `rate_hz`, so dropped "
                    "samples keep their times",
    "delimiter": "the field separator (default `,`; `;`, `\\t`, ...)",
    "skip_rows": "lines to skip before the column names (a vendor's preamble; a first `sep=` line is always skipped)",
    "comment": "the prefix of comment lines, skipped wherever they are (Xsens MT Manager's `//`)",
    "time_wrap": "the period at which the time column wraps round, in `time_unit` (Movella's µs `SampleTimeFine`: "
                 "4294967296)",
    "time_origin": "`\"file\"` (default) or `\"first\"`: time from the first sample (a clock since the epoch)",
}

#: table → key → one line on what it means. ``""`` is the file's top level; ``sensors`` is
#: each ``[[sensors]]`` entry of a session, ``joints`` each ``[[joints]]`` entry.
SCHEMA: dict[str, dict[str, str]] = {
    "": {
        "name": "the study's name, printed by every notebook",
        "ground_truth": "a truth JSON (the twin's `truth/truth.json`): only the validation cells read it",
        "segment": "the body segment the sensor is on: `[segment]`",
        "optical": "how the optical system's files are laid out: `[optical]`",
        "imu": "the IMU's channels, units and file layout: `[imu]`",
        "characterisation": "the sensor alone (offsets, sensitivities, gyro axes), or its calibration file",
        "noise": "a long still recording of the sensor alone (Allan deviation)",
        "poses": "the static poses of eq. 1–5 (three or more)",
        "sit_to_stand": "the sit-to-stand trials (the paper's Fig. 3)",
        "trials": "other motion trials (any movement), compared as the sit-to-stand trials are",
        "filters": "marker filtering, gap filling and the delay search",
        "alignment": "how R_B_S is found: `[alignment]`",
        "sensors": "a session of several sensors: one `[[sensors]]` entry each (docs/sessions.md)",
        "joints": "joint angles between two sensors' segments: one `[[joints]]` entry each",
    },
    "sensors": {
        "name": "the sensor's name (letters, digits, `-`, `_`): its folder in a run",
        "ground_truth": "as at the top level, for this sensor",
        "segment": "as `[segment]`, for this sensor",
        "optical": "as `[optical]`, for this sensor",
        "imu": "as `[imu]`, for this sensor",
        "characterisation": "as `[characterisation]`, for this sensor",
        "noise": "as `[noise]`, for this sensor",
        "alignment": "as `[alignment]`, for this sensor",
    },
    "joints": {
        "name": "the joint's name in reports (e.g. `right knee`)",
        "joint": "the joint's kind: `knee` (Grood and Suntay's joint coordinate system)",
        "proximal": "the sensor (`[[sensors]] name`) on the proximal segment",
        "distal": "the sensor on the distal segment",
    },
    "segment": {
        "name": "the segment's name in reports (default from `kind`)",
        "kind": "`thigh` (default), `shank`, `foot`, `pelvis`, `cluster` or `rigid_body`",
        "side": "`right` (default) or `left`",
        "cluster": "the labels of the technical cluster's markers (three or more)",
        "proximal": "thigh: the greater trochanter's label (hip end)",
        "lateral_distal": "thigh: the lateral femoral epicondyle's label",
        "medial_distal": "thigh: the medial femoral epicondyle's label",
        "landmarks": "other kinds: a table from role to label (shank: `lateral_malleolus`, `medial_malleolus`, "
                     "`lateral_condyle`, `medial_condyle`; foot: `toe`, `heel`, `fifth_metatarsal`; pelvis: "
                     "`right_asis`, `left_asis`, `right_psis`, `left_psis`)",
        "exact_axis": "thigh or shank: the axis its landmarks fix exactly, the other made normal to it: "
                      "`\"long\"` (y, from the distal to the proximal joint centre; the thigh's default) or "
                      "`\"mediolateral\"` (z, along the epicondyles or malleoli; the shank's default, "
                      "Wu et al. 2002)",
        "com_fraction": "the COM's distance from the proximal end as a fraction of the length (de Leva 1996)",
        "opensim_body": "the OpenSim body the sensor is exported on (default by kind and side)",
    },
    "optical": {
        "source": "`\"c3d\"` (default), `\"markers\"` (C3D, TRC or a marker CSV, by each recording's key) or "
                  "`\"pose_table\"` (the system's own rigid-body pose)",
        "quat_columns": "pose table: the orientation's four columns, w, x, y, z (or one HDF5 dataset (N, 4))",
        "position_columns": "pose table: the position's three columns (or one HDF5 dataset (N, 3))",
        "position_unit": "pose table or marker CSV: `\"m\"` or `\"mm\"`",
        "scalar_last": "pose table: the quaternion's columns are x, y, z, w (default false)",
        "layout": "the pose table's or marker CSV's layout: `[optical.layout]`",
        "rate_attribute": "pose HDF5: the attribute holding the rate [Hz]",
    },
    "optical.layout": _LAYOUT,
    "imu": {
        "source": "`\"c3d\"` (analog channels, default), `\"csv\"` or `\"hdf5\"`: where the IMU is; or a "
                  "vendor's file: `\"xsens_mt\"`, `\"xsens_dot\"`, `\"apdm\"`, `\"delsys\"`, `\"shimmer\"` "
                  "(docs/vendor_files.md)",
        "device": "a vendor's file of several sensors: the one this is (APDM's id or label, a text in its "
                  "columns' names)",
        "rate_hz": "a vendor's file: the output rate [Hz], where neither its header nor its clock gives it",
        "clock": "`\"optical\"` (the IMU's times are the optical system's; default but for vendors' files) or "
                 "`\"own\"` (found per trial by cross-correlating |ω|: docs/vendor_files.md)",
        "time_offset_s": "the IMU clock minus the optical clock [s], when known (instead of finding it)",
        "sync_column": "the IMU file's column holding a sync pulse the C3D also recorded (with `optical_sync`)",
        "optical_sync": "the C3D analog channel holding that pulse: the offset is the two rising edges' difference",
        "units": "`\"V\"` or `\"SI\"` for both sensors (or give `accel_units` and `gyro_units`)",
        "accel_units": "`\"V\"`, `\"counts\"`, `\"m/s^2\"` or `\"g\"`",
        "gyro_units": "`\"V\"`, `\"counts\"`, `\"rad/s\"` or `\"deg/s\"`",
        "accel_channels": "the accelerometer's three channels, for the sensor's x, y, z",
        "gyro_channels": "the gyroscope's three channels, in the same order of axes",
        "accel_model": "the accelerometer's model (`ADXL203`, the paper's, for volts when not named)",
        "gyro_model": "the gyroscope's model (`ADXRS150`, the paper's, for volts when not named)",
        "lever_arm_B": "sensor → segment COM in B [m], as measured; leave out to fit it by eq. 6",
        "csv_time_column": "the IMU CSV's time column (default `time_s`; `[imu.layout] time_column` too)",
        "layout": "the IMU CSV's layout: `[imu.layout]`",
        "rate_attribute": "IMU HDF5: the attribute holding the rate [Hz] (default `sampling_rate`)",
        "accel_rails": "where the accelerometer clips, `[low, high]` in its units (default: the model's; none "
                       "for a unit in SI or counts that names no model)",
        "gyro_rails": "where the gyro clips, `[low, high]` in its units (as `accel_rails`)",
        "sensor_id": "the unit's identity, written into calibration files and checked when one is reused",
        "accel_counts_per_g": "counts: the nominal scale, to recognise poses only",
        "gyro_counts_per_dps": "counts: the nominal scale, to recognise turns only",
        "accel_range_g": "counts: the full scale [g], with `accel_bits` for the nominal scale and rails",
        "gyro_range_dps": "counts: the full scale [°/s], with `gyro_bits`",
        "accel_bits": "counts: the converter's bits (2^(bits−1) counts a full scale)",
        "gyro_bits": "counts: the converter's bits",
    },
    "imu.layout": _LAYOUT,
    "characterisation": {
        "files": "the sensor alone: each axis up and down, three turns between rests",
        "turn_angle_deg": "each turn's angle: positive (default 360), its sense read from the gyro; "
                          "negative (−360), every turn clockwise about its axis (imucal's `expected_angle`)",
        "calibration": "a calibration file (imubio's or imucal's JSON) instead of `files`",
        "sections": "the operator's sections (imucal's section list, JSON or CSV)",
        "part_column": "imucal's annotated layout: the column naming each row's section",
    },
    "noise": {"files": "still recordings of the sensor alone (an hour or two), joined end to end"},
    "poses": {
        "files": "the static poses' recordings",
        "lab_up": "the optical frame's up axis (default `[0, 0, 1]`)",
        "lab_vertical": "`\"auto\"` (default), `\"estimate\"` (fit the vertical with R_B_S) or `\"given\"` "
                        "(`lab_up` is exact, the paper's)",
    },
    "sit_to_stand": {"files": "the sit-to-stand trials' recordings"},
    "trials": {"files": "other trials' recordings"},
    "filters": {
        "marker_cutoff_hz": "the markers' low-pass cut-off [Hz]; leave out for Winter's residual analysis",
        "max_gap_s": "marker gaps up to this long [s] are filled (default 0.1)",
        "max_delay_s": "the largest IMU–marker delay searched for [s] (default 0.05, at most 1)",
    },
    "alignment": {
        "method": "`\"static_poses\"` (eq. 1–5, the default with poses) or `\"motion\"` (from the paired ω)",
    },
}

#: What each recording in a ``files`` list may be: a path, or a table of these keys.
RECORDING: dict[str, str] = {
    "c3d": "a C3D file: the markers (and, with `imu.source = \"c3d\"`, the IMU's analog channels)",
    "trc": "OpenSim's marker text (TRC) instead of a C3D file",
    "markers_csv": "a marker table (CSV), laid out as `[optical.layout]` says, in `optical.position_unit`",
    "csv": "the IMU as a CSV file (`imu.source = \"csv\"`)",
    "hdf5": "the IMU as an HDF5 file (`imu.source = \"hdf5\"`)",
    "imu": "the IMU as a vendor's file (`imu.source` naming the vendor: docs/vendor_files.md)",
    "pose": "a rigid-body pose table (`optical.source = \"pose_table\"`)",
    "name": "the trial's name (default the file's stem)",
}

#: The keys each table may hold, as the reader checks them.
KEYS: dict[str, tuple[str, ...]] = {table: tuple(keys) for table, keys in SCHEMA.items()}


def reference() -> str:
    """``docs/study_keys.md``: every table and key, with what it means.

    >>> text = reference()
    >>> "| `turn_angle_deg` |" in text and text.startswith("# Every study key")
    True
    """
    lines = ["# Every study key", "",
             "Written by `python -m imubio.study.study_schema` from the schema the study reader uses "
             "(`imubio/study/study_schema.py`); a key not listed here is refused, with the table it belongs "
             "in when it is another's. Examples of whole study files: [study_files.md](study_files.md), "
             "[other_protocols.md](other_protocols.md), [calibration.md](calibration.md), "
             "[sessions.md](sessions.md).", ""]
    for table, keys in SCHEMA.items():
        lines += [f"## {'the top level' if not table else f'`[{table}]`'}", "", "| key | meaning |", "| --- | --- |"]
        lines += [f"| `{k}` | {v} |" for k, v in keys.items()]
        lines.append("")
    lines += ["## a recording in `files`", "",
              "A path (its kind from `imu.source` and `optical.source`), or a table of:", "",
              "| key | meaning |", "| --- | --- |"]
    lines += [f"| `{k}` | {v} |" for k, v in RECORDING.items()]
    return "\n".join(lines) + "\n"


if __name__ == "__main__":
    sys.stdout.write(reference())
