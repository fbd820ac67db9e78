"""Tests of imubio.files.imu_files, pose_files and tables: IMU logs and pose tables in other labs' layouts, HDF5 files.

References are independent of the reader: pandas' own multi-row header parsing
for the real gaitmap table, h5py for the BROAD files, scipy's Rotation for
unit quaternions. Values written as text with 17 significant digits read back
exactly; quaternions scaled in the file by 1.001 must come back unit to
float64 rounding (1e-12).
"""

from __future__ import annotations

from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from imubio.errors import CSVError, ImubioError, LabelError, TableError
from imubio.files.imu_files import read_imu_csv, read_imu_hdf5
from imubio.files.pose_files import read_pose_table
from imubio.files.tables import TableLayout


@pytest.fixture
def real_imu_dir() -> Path:
    """``../shared/real-imu-mocap`` beside the checkout; skipped when absent."""
    folder = Path(__file__).resolve().parents[2] / "shared" / "real-imu-mocap"
    if not folder.is_dir():
        pytest.skip(f"real IMU recordings not found at {folder}")
    return folder


def write(tmp_path, text, name="imu.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


# ---------------------------------------------------------------- read_imu_csv


def test_read_imu_csv_columns_in_order(tmp_path):
    p = write(tmp_path, "time_s, gx, ax\n0.000, 2.4, 2.5\n0.002, 2.41,\n0.004, 2.42, 2.7\n")
    t, v = read_imu_csv(p, "time_s", ["ax", "gx"])
    np.testing.assert_array_equal(t, [0.0, 0.002, 0.004])
    np.testing.assert_array_equal(v, [[2.5, 2.4], [np.nan, 2.41], [2.7, 2.42]])


def test_read_imu_csv_errors(tmp_path):
    p = write(tmp_path, "time_s,ax\n0.0,1\n0.0,2\n")
    with pytest.raises(LabelError, match="it has time_s, ax"):
        read_imu_csv(p, "time_s", ["gx"])
    with pytest.raises(CSVError, match=r"imu\.csv: time column 'time_s' is not strictly increasing \(line 3"):
        read_imu_csv(p, "time_s", ["ax"])
    p.write_text("time_s,ax\n0.0,1\n0.1,volt\n")
    with pytest.raises(CSVError, match="non-numeric value 'volt' on line 3"):
        read_imu_csv(p, "time_s", ["ax"])
    with pytest.raises(CSVError, match="no such file"):
        read_imu_csv(tmp_path / "absent.csv", "time_s", ["ax"])
    p.write_text("time_s,ax\n0.0,1\n,2\n")
    with pytest.raises(CSVError, match="empty or non-finite value on line 3"):
        read_imu_csv(p, "time_s", ["ax"])


def test_read_imu_csv_two_header_rows_and_index_column(tmp_path):
    rng = np.random.default_rng(0)
    vals = rng.normal(size=(6, 2))
    rows = "\n".join(f"{i},{float(a)!r},{float(b)!r}" for i, (a, b) in enumerate(vals))
    p = write(tmp_path, "sensor,left_sensor,right_sensor\naxis,acc_x,acc_x\n" + rows + "\n")
    lay = TableLayout(header_rows=2, time_column=None, rate_hz=204.8, index_column="sensor/axis")
    t, v = read_imu_csv(p, channels=["right_sensor/acc_x", "left_sensor/acc_x"], layout=lay)
    np.testing.assert_array_equal(t, np.arange(6) / 204.8)
    np.testing.assert_array_equal(v, vals[:, ::-1])
    t_all, v_all = read_imu_csv(p, layout=lay)  # every column but the index, in file order
    np.testing.assert_array_equal(v_all, vals)
    with pytest.raises(LabelError, match="did you mean 'left_sensor/acc_x'"):
        read_imu_csv(p, channels=["acc_x"], layout=lay)


def test_read_imu_csv_index_with_dropped_sample_keeps_times(tmp_path):
    p = write(tmp_path, "n,gx\n0,1\n1,2\n3,4\n")  # sample 2 lost by the logger
    t, v = read_imu_csv(p, channels=["gx"], layout=TableLayout(time_column=None, rate_hz=100.0,
                                                               index_column="n"))
    np.testing.assert_array_equal(t, [0.0, 0.01, 0.03])
    t_rows, _ = read_imu_csv(p, channels=["gx"], layout=TableLayout(time_column=None, rate_hz=100.0))
    np.testing.assert_array_equal(t_rows, [0.0, 0.01, 0.02])  # no index column: row numbers


def test_read_imu_csv_index_not_integer_raises(tmp_path):
    p = write(tmp_path, "n,gx\n0,1\n1.5,2\n")
    with pytest.raises(CSVError, match=r"imu\.csv: index column 'n' has a non-integer value 1.5 on line 3"):
        read_imu_csv(p, channels=["gx"], layout=TableLayout(time_column=None, rate_hz=100.0,
                                                            index_column="n"))


@pytest.mark.parametrize("unit, factor", [("ms", 1e-3), ("us", 1e-6)])
def test_read_imu_csv_time_units(tmp_path, unit, factor):
    p = write(tmp_path, "t,gx\n0,1\n5,2\n10,3\n")
    t, _ = read_imu_csv(p, channels=["gx"], layout=TableLayout(time_column="t", time_unit=unit))
    np.testing.assert_allclose(t, np.array([0.0, 5.0, 10.0]) * factor, rtol=1e-15)


def test_read_imu_csv_seconds_that_look_like_milliseconds_raise(tmp_path):
    p = write(tmp_path, "t,gx\n1000,1\n1002,2\n1006,3\n1011,4\n")  # 2, 4, 5 ms steps
    with pytest.raises(CSVError, match=r"imu\.csv: time column 't' steps by whole numbers \(2, 4, 5; "
                                       r"median 4\).*looks like milliseconds.*time_unit=\"ms\""):
        read_imu_csv(p, "t", ["gx"])
    t, _ = read_imu_csv(p, channels=["gx"], layout=TableLayout(time_column="t", time_unit="ms"))
    np.testing.assert_allclose(t, [1.0, 1.002, 1.006, 1.011], rtol=1e-15)
    slow = write(tmp_path, "t,gx\n0,1\n0.5,2\n1.0,3\n", "slow.csv")  # 2 Hz in seconds: fine
    np.testing.assert_array_equal(read_imu_csv(slow, "t", ["gx"])[0], [0.0, 0.5, 1.0])


def test_read_imu_csv_semicolon_delimiter(tmp_path):
    p = write(tmp_path, "time_s;gx\n0.0;1.5\n0.01;2.5\n")
    t, v = read_imu_csv(p, channels=["gx"], layout=TableLayout(delimiter=";"))
    np.testing.assert_array_equal(v[:, 0], [1.5, 2.5])
    with pytest.raises(LabelError, match=r"it has time_s;gx"):  # the wrong delimiter shows
        read_imu_csv(p, "time_s", ["gx"])


def test_read_imu_csv_duplicate_column_names_raise(tmp_path):
    # two header rows read as one: the sensor row is lost and the axis names repeat
    p = write(tmp_path, "axis,acc_x,acc_x\n0,1,2\n")
    with pytest.raises(CSVError, match=r"2 columns are named 'acc_x' \(columns 2, 3\).*header_rows"):
        read_imu_csv(p, channels=["acc_x"], layout=TableLayout(time_column=None, rate_hz=1.0))


def test_read_imu_csv_time_column_and_layout_conflict(tmp_path):
    p = write(tmp_path, "time_s,gx\n0,1\n")
    with pytest.raises(CSVError, match="give the time column in one place"):
        read_imu_csv(p, "t", ["gx"], layout=TableLayout(time_column="time_s"))


@pytest.mark.parametrize("kwargs, match", [
    (dict(time_column=None), "no time_column and no rate_hz"),
    (dict(time_unit="min"), "time_unit='min'"),
    (dict(time_column=None, rate_hz=-5.0), "rate_hz=-5.0"),
    (dict(header_rows=0), "header_rows=0"),
    (dict(delimiter=";;"), "delimiter"),
])
def test_table_layout_rejects_bad_descriptions(kwargs, match):
    with pytest.raises(CSVError, match=match):
        TableLayout(**kwargs)


def test_csv_error_is_a_table_error():
    assert issubclass(CSVError, TableError) and issubclass(TableError, ImubioError)


def test_read_imu_csv_real_gaitmap_two_header_rows(real_imu_dir):
    path = real_imu_dir / "gaitmap" / "imu_sample.csv"
    lay = TableLayout(header_rows=2, time_column=None, rate_hz=204.8, index_column="sensor/axis")
    names = ["left_sensor/acc_z", "right_sensor/gyr_x"]
    t, v = read_imu_csv(path, channels=names, layout=lay)
    ref = pd.read_csv(path, header=[0, 1])  # pandas' own multi-row header parsing
    np.testing.assert_array_equal(v[:, 0], ref[("left_sensor", "acc_z")].to_numpy())
    np.testing.assert_array_equal(v[:, 1], ref[("right_sensor", "gyr_x")].to_numpy())
    np.testing.assert_array_equal(t, ref[("sensor", "axis")].to_numpy() / 204.8)
    # the foot sensor lies still at the start: |acc| within 0.5 m/s² of g
    acc = read_imu_csv(path, channels=[f"left_sensor/acc_{a}" for a in "xyz"], layout=lay)[1]
    assert abs(np.linalg.norm(acc[:50], axis=1).mean() - 9.81) < 0.5


# -------------------------------------------------------------- read_pose_table


def _pose_file(tmp_path, q_wxyz, p_m, scale=1.001, scalar_last=False, unit_per_m=1000.0):
    qs = q_wxyz[:, [1, 2, 3, 0]] if scalar_last else q_wxyz
    lines = ["frame,time,qa,qb,qc,qd,px,py,pz"]
    for k, (q, p) in enumerate(zip(qs * scale, p_m * unit_per_m, strict=True)):
        cells = ["" if not np.isfinite(x) else repr(float(x)) for x in [*q, *p]]
        lines.append(",".join([str(k), repr(k / 120.0), *cells]))
    return write(tmp_path, "\n".join(lines) + "\n", "pose.csv")


@pytest.mark.parametrize("scalar_last", [False, True])
def test_read_pose_table_unit_quaternions_and_positions(tmp_path, scalar_last):
    rng = np.random.default_rng(1)
    rot = Rotation.random(8, random_state=rng)
    q_ref = rot.as_quat(scalar_first=True)
    p_ref = rng.uniform(-2, 2, size=(8, 3))
    q_file, p_file = q_ref.copy(), p_ref.copy()
    q_file[3, 2] = np.nan  # body lost in frame 3 (one cell empty)
    p_file[3] = np.nan
    path = _pose_file(tmp_path, q_file, p_file, scalar_last=scalar_last)
    t, q, p = read_pose_table(path, TableLayout(time_column="time"), ["qa", "qb", "qc", "qd"],
                              ["px", "py", "pz"], "mm", scalar_last=scalar_last)
    np.testing.assert_allclose(t, np.arange(8) / 120.0, rtol=1e-15)
    ok = np.arange(8) != 3
    np.testing.assert_allclose(q[ok], q_ref[ok], atol=1e-12)
    assert np.isnan(q[3]).all() and np.isnan(p[3]).all()
    np.testing.assert_allclose(p[ok], p_ref[ok], rtol=1e-12)


def test_read_pose_table_position_in_metres_and_rate_layout(tmp_path):
    q = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))
    path = _pose_file(tmp_path, q, np.full((3, 3), 0.25), scale=1.0, unit_per_m=1.0)
    t, _, p = read_pose_table(path, TableLayout(time_column=None, rate_hz=50.0, index_column="frame"),
                              ["qa", "qb", "qc", "qd"], ["px", "py", "pz"])
    np.testing.assert_array_equal(t, [0.0, 0.02, 0.04])
    np.testing.assert_array_equal(p, np.full((3, 3), 0.25))


def test_read_pose_table_not_unit_quaternion_raises_naming_line(tmp_path):
    q = np.tile([1.0, 0.0, 0.0, 0.0], (4, 1))
    q[2] = [0.2, 0.1, 0.1, 0.1]  # norm 0.26: not a quaternion column
    path = _pose_file(tmp_path, q, np.zeros((4, 3)), scale=1.0)
    with pytest.raises(CSVError, match=r"pose\.csv: line 4: quaternion columns \(qa, qb, qc, qd\) have "
                                       r"norm 0\.2646.*column names and their order.*scalar_last=True"):
        read_pose_table(path, TableLayout(time_column="time"), ["qa", "qb", "qc", "qd"],
                        ["px", "py", "pz"], "mm")


def test_read_pose_table_argument_errors(tmp_path):
    path = _pose_file(tmp_path, np.tile([1.0, 0, 0, 0], (2, 1)), np.zeros((2, 3)))
    lay = TableLayout(time_column="time")
    with pytest.raises(CSVError, match="quat_columns has 3 names"):
        read_pose_table(path, lay, ["qa", "qb", "qc"], ["px", "py", "pz"])
    with pytest.raises(CSVError, match="position_columns has 2 names"):
        read_pose_table(path, lay, ["qa", "qb", "qc", "qd"], ["px", "py"])
    with pytest.raises(CSVError, match="position_unit='cm'"):
        read_pose_table(path, lay, ["qa", "qb", "qc", "qd"], ["px", "py", "pz"], "cm")
    with pytest.raises(LabelError, match="column 'qw' not in .*pose.csv"):
        read_pose_table(path, lay, ["qw", "qb", "qc", "qd"], ["px", "py", "pz"])


# --------------------------------------------------------------- read_imu_hdf5


def _h5(tmp_path, rate=285.7, **data):
    p = tmp_path / "t.hdf5"
    with h5py.File(p, "w") as f:
        for k, v in data.items():
            f.create_dataset(k, data=v)
        if rate is not None:
            f.attrs["sampling_rate"] = rate
    return p


def test_read_imu_hdf5_mapping_and_sequence(tmp_path):
    rng = np.random.default_rng(2)
    gyr, quat = rng.normal(size=(10, 3)), rng.normal(size=(10, 4))
    path = _h5(tmp_path, imu_gyr=gyr, opt_quat=quat, movement=np.ones(10, bool))
    t, sig = read_imu_hdf5(path, {"gyro_S": "imu_gyr", "q": "opt_quat"})
    np.testing.assert_array_equal(t, np.arange(10) / 285.7)
    np.testing.assert_array_equal(sig["gyro_S"], gyr)
    np.testing.assert_array_equal(sig["q"], quat)
    _, sig = read_imu_hdf5(path, ["movement"])
    assert sig["movement"].dtype == bool and sig["movement"].all()


def test_read_imu_hdf5_errors(tmp_path):
    path = _h5(tmp_path, imu_gyr=np.zeros((10, 3)), imu_acc=np.zeros((9, 3)))
    with pytest.raises(LabelError, match=r"dataset 'imu_mag' not in .*t\.hdf5; it has imu_acc, imu_gyr"):
        read_imu_hdf5(path, ["imu_mag"])
    with pytest.raises(TableError, match=r"t\.hdf5: the datasets have different numbers of samples "
                                         r"\('imu_gyr' \(10, 3\), 'imu_acc' \(9, 3\)\); "
                                         r"read signals of different rates"):
        read_imu_hdf5(path, ["imu_gyr", "imu_acc"])
    with pytest.raises(TableError, match=r"no attribute 'rate' .* it has attributes sampling_rate"):
        read_imu_hdf5(path, ["imu_gyr"], rate_attribute="rate")
    bad_rate = _h5(tmp_path, rate=0.0, imu_gyr=np.zeros((3, 3)))
    with pytest.raises(TableError, match="expected a positive sampling rate"):
        read_imu_hdf5(bad_rate, ["imu_gyr"])
    text = write(tmp_path, "not hdf5\n", "x.hdf5")
    with pytest.raises(TableError, match=r"x\.hdf5: cannot be read as HDF5"):
        read_imu_hdf5(text, ["imu_gyr"])
    with pytest.raises(TableError, match="no such file"):
        read_imu_hdf5(tmp_path / "absent.hdf5", ["imu_gyr"])


def test_read_imu_hdf5_real_broad_trial(real_imu_dir):
    path = real_imu_dir / "broad" / "07_undisturbed_fast_rotation_B.hdf5"
    t, sig = read_imu_hdf5(path, {"gyro_S": "imu_gyr", "acc_S": "imu_acc", "q_G_B": "opt_quat"})
    with h5py.File(path) as f:  # the reference: h5py directly
        rate = float(f.attrs["sampling_rate"])
        n = f["imu_gyr"].shape[0]
        np.testing.assert_array_equal(sig["q_G_B"], f["opt_quat"][()])
    assert sig["gyro_S"].shape == (n, 3) and t.shape == (n,)
    np.testing.assert_allclose(t[-1], (n - 1) / rate, rtol=1e-15)
    assert np.isnan(sig["q_G_B"]).any(axis=1).any()  # optical gaps stay NaN


def test_read_imu_csv_table_shape_errors(tmp_path):
    with pytest.raises(CSVError, match=r"imu\.csv: no data rows after the 1 header row"):
        read_imu_csv(write(tmp_path, "time_s,gx\n"), "time_s", ["gx"])
    with pytest.raises(CSVError, match=r"has 1 lines, fewer than the 2 header rows"):
        read_imu_csv(write(tmp_path, "time_s,gx\n"), channels=["gx"],
                     layout=TableLayout(header_rows=2, time_column=None, rate_hz=1.0))
    with pytest.raises(CSVError, match=r"cannot be read as a table of 2 columns.*delimiter"):
        read_imu_csv(write(tmp_path, "time_s,gx\n0,1\n0.1,2,3,4\n"), "time_s", ["gx"])


def test_read_imu_csv_names_a_layout_that_does_not_fit_the_file(tmp_path):
    """A column missing because of the layout says which layout key to set."""
    p = write(tmp_path, "clock;unit;unit\nt_ms;acc_x;gyr_x\n0;1.5;2.0\n2;2.5;2.1\n")
    lay = TableLayout(header_rows=2, time_column="clock/t_ms", time_unit="ms")
    with pytest.raises(LabelError, match=r"first line holds no ',' but ';': set delimiter = ';' under \[imu\.layout"):
        read_imu_csv(p, channels=["unit/acc_x"], layout=lay)
    lay = TableLayout(header_rows=1, time_column="clock/t_ms", time_unit="ms", delimiter=";")
    with pytest.raises(LabelError, match=r"joins 2 header rows; the layout reads 1: set header_rows = 2"):
        read_imu_csv(p, channels=["unit/acc_x"], layout=lay)
    t, v = read_imu_csv(p, channels=["unit/acc_x"], layout=TableLayout(header_rows=2, time_column="clock/t_ms",
                                                                       time_unit="ms", delimiter=";"))
    np.testing.assert_array_equal(v[:, 0], [1.5, 2.5])
    with pytest.raises(LabelError, match=r"column 'unit/acc_q' not in .*; it has clock/t_ms"):  # no hint to give
        read_imu_csv(p, channels=["unit/acc_q"], layout=TableLayout(header_rows=2, time_column="clock/t_ms",
                                                                    time_unit="ms", delimiter=";"))


# ------------------------------------------------------------------ vendors' layouts (issue 34)
def test_movella_dot_preamble_and_wrapping_microsecond_clock(tmp_path):
    # sep= line, seven preamble lines, then PacketCounter and SampleTimeFine, which wraps at 2^32 µs
    n, step = 120, 16_667
    t_us = (2**32 - 50 * step + step * np.arange(n)) % 2**32
    rows = [f"{k + 1},{t_us[k]},{0.01 * k:.4f},0,9.81,0.1,0.2,0.3" for k in range(n)]
    head = ["sep=,", "DeviceTag:,D422CD0045AB", "FirmwareVersion:,2.0.0", "AppVersion:,2022.0.0",
            "SyncStatus:,Unsynced", "Filter Profile:,General", "Measurement Mode:,Custom Mode 4",
            "StartTime: ,2023-01-01 10:00:00", "PacketCounter,SampleTimeFine,Acc_X,Acc_Y,Acc_Z,Gyr_X,Gyr_Y,Gyr_Z"]
    path = tmp_path / "dot.csv"
    path.write_text("\n".join(head + rows) + "\n")
    layout = TableLayout(skip_rows=7, time_column="SampleTimeFine", time_unit="us", time_wrap=2**32)
    time, values = read_imu_csv(path, channels=["Acc_X", "Gyr_Z"], layout=layout)
    np.testing.assert_allclose(np.diff(time), step * 1e-6, rtol=0, atol=1e-9)   # across the wrap
    np.testing.assert_allclose(values[:, 0], 0.01 * np.arange(n), atol=1e-9)
    # without time_wrap the reader names the wrap as a time that does not increase
    with pytest.raises(CSVError, match="not strictly increasing"):
        read_imu_csv(path, channels=["Acc_X"], layout=TableLayout(skip_rows=7, time_column="SampleTimeFine",
                                                                   time_unit="us"))


def test_xsens_comment_lines_and_tabs(tmp_path):
    # MT Manager's .txt: // lines (with the update rate), tab-separated, an empty cell
    lines = ["// Start Time: Unknown", "// Update Rate: 100.0Hz", "// Filter Profile: human (46.1)",
             "PacketCounter\tSampleTimeFine\tAcc_X\tAcc_Y\tAcc_Z\tGyr_X\tGyr_Y\tGyr_Z"]
    lines += [f"{k}\t{10_000 * k}\t0.1\t0.2\t9.8\t0\t0\t{0.5 if k != 3 else ''}" for k in range(10)]
    path = tmp_path / "MT_0123.txt"
    path.write_text("\n".join(lines) + "\n")
    layout = TableLayout(comment="//", delimiter="\t", time_column="SampleTimeFine", time_unit="us")
    time, values = read_imu_csv(path, channels=["Acc_Z", "Gyr_Z"], layout=layout)
    np.testing.assert_allclose(np.diff(time), 0.01)
    assert np.isnan(values[3, 1]) and values[4, 1] == 0.5


def test_shimmer_units_line_trailing_delimiter_and_epoch_clock(tmp_path):
    # Consensys: "sep=," then names and units (two header rows), a trailing comma, ms since the epoch
    lines = ['"sep=,"', "Timestamp,Accel_X,Accel_Y,Accel_Z,", "ms,m/(s^2),m/(s^2),m/(s^2),"]
    lines += [f"{1.6e12 + 5.0 * k:.1f},0.1,0.2,9.8," for k in range(40)]
    path = tmp_path / "shimmer.csv"
    path.write_text("\n".join(lines) + "\n")
    layout = TableLayout(header_rows=2, time_column="Timestamp/ms", time_unit="ms", time_origin="first")
    time, values = read_imu_csv(path, channels=["Accel_Z/m/(s^2)"], layout=layout)
    assert time[0] == 0.0 and time[-1] == pytest.approx(39 * 0.005)
    np.testing.assert_allclose(values[:, 0], 9.8)


def test_layout_keys_are_checked(tmp_path):
    for bad, says in ((dict(skip_rows=-1), "skip_rows"), (dict(time_wrap=0.0), "time_wrap"),
                      (dict(time_origin="epoch"), "time_origin"), (dict(comment=" "), "comment")):
        with pytest.raises(CSVError, match=says):
            TableLayout(**bad)
