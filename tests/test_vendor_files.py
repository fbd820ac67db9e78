"""Vendors' IMU files (imubio.files.vendor_files): each layout read back to what was written into it."""

import numpy as np
import pytest

from imubio.errors import CSVError, DegenerateGeometryWarning, LabelError
from imubio.files.vendor_files import VENDORS, match_vendor, read_vendor
from tests import vendor_layouts

FS = 120.0


def _signals(n=600, fs=FS, seed=3):
    rng = np.random.default_rng(seed)
    t = np.arange(n) / fs
    accel = np.column_stack([np.sin(t), np.cos(2 * t), 9.8 + 0.1 * np.sin(3 * t)]) + 0.01 * rng.standard_normal((n, 3))
    gyro = np.column_stack([np.sin(4 * t), 0.5 * np.cos(t), -np.sin(2 * t)]) + 0.01 * rng.standard_normal((n, 3))
    return t, accel, gyro


# 6 decimals in the file's units: half a unit in the last place, in SI (g and °/s scale it)
ROUNDING = {"xsens_mt": (5e-7, 5e-7), "xsens_dot": (5e-7, 5e-7 * np.pi / 180), "apdm": (1e-12, 1e-12),
            "delsys": (5e-7 * 9.80665, 5e-7 * np.pi / 180), "shimmer": (5e-7, 5e-7 * np.pi / 180)}


@pytest.mark.parametrize("vendor", list(VENDORS))
def test_each_layout_reads_back_what_was_written(tmp_path, vendor):
    t, accel, gyro = _signals()
    path = tmp_path / f"imu{vendor_layouts.SUFFIX[vendor]}"
    wrap = vendor_layouts.WRAP_S[vendor]
    start = wrap - 2.0 if wrap else 1.764e9  # a wrap 2 s in; an epoch clock
    vendor_layouts.write(vendor, path, t + start, accel, gyro, FS)
    assert match_vendor(path) == vendor
    rec = read_vendor(path, vendor, device="Right Thigh" if vendor == "apdm" else None)
    # the rate from the clock's span: off by at most a tick over it (MT Manager's 100 µs, others' 1 µs)
    tick = 1e-4 if vendor == "xsens_mt" else 1e-6
    span = t[-1] - t[0]
    assert rec.fs == pytest.approx(FS, rel=tick / span)
    tol_a, tol_g = ROUNDING[vendor]
    np.testing.assert_allclose(rec.accel, accel, atol=tol_a * 1.01)
    np.testing.assert_allclose(rec.gyro, gyro, atol=tol_g * 1.01)
    # the clock is the file's own, but it steps at the rate and runs on past any wrap
    np.testing.assert_allclose(np.diff(rec.time), 1 / FS, atol=1e-6)  # an epoch clock in float64: 0.24 µs


def test_dropped_packets_are_filled_when_short_and_left_empty_when_long(tmp_path):
    t, accel, gyro = _signals()
    path = tmp_path / "dot.csv"
    vendor_layouts.xsens_dot(path, t, accel, gyro, FS, drop=[100, 101, 300, *range(400, 410)])
    with pytest.warns(DegenerateGeometryWarning, match="13 packet.*3 gap.*longest 10"):
        rec = read_vendor(path, "xsens_dot")
    assert len(rec.time) == len(t) and rec.dropped == 13
    # a linear fill between neighbours: within the signal's curvature over 3 samples
    assert np.abs(rec.gyro[100] - gyro[100]).max() < 0.01 * 3 * np.pi / 180 * 60 + 0.05
    assert np.isnan(rec.gyro[400:410]).all() and np.isfinite(rec.gyro[:400]).all()


def test_xsens_without_update_rate_line_uses_its_fine_clock(tmp_path):
    t, accel, gyro = _signals()
    path = tmp_path / "mt.txt"
    vendor_layouts.xsens_mt(path, t, accel, gyro, FS, rate_line=False)
    rec = read_vendor(path, "xsens_mt")
    assert rec.header_rate_hz is None and rec.fs == pytest.approx(FS, rel=1e-4)


def test_header_rate_that_disagrees_with_the_clock_is_refused(tmp_path):
    t, accel, gyro = _signals()
    path = tmp_path / "dot.csv"
    vendor_layouts.xsens_dot(path, t, accel, gyro, FS)
    path.write_text(path.read_text().replace(f"OutputRate:,{FS:g}Hz", "OutputRate:,60Hz"))
    with pytest.raises(CSVError, match="its header gives 60 Hz but its clock"):
        read_vendor(path, "xsens_dot")


def test_counter_jumping_back_other_than_by_a_wrap_is_refused(tmp_path):
    t, accel, gyro = _signals()
    path = tmp_path / "dot.csv"
    vendor_layouts.xsens_dot(path, t + 10.0, accel, gyro, FS)
    lines = path.read_text().splitlines()
    head, body = lines[:9], lines[9:]
    path.write_text("\n".join(head + body[:300] + body[100:]) + "\n")  # a block repeated
    with pytest.raises(CSVError, match="jumps back .* not a wrap"):
        read_vendor(path, "xsens_dot")


def test_a_line_cut_short_at_the_end_is_left_out_with_a_warning(tmp_path):
    t, accel, gyro = _signals()
    path = tmp_path / "mt.txt"
    vendor_layouts.xsens_mt(path, t, accel, gyro, FS)
    text = path.read_text()
    path.write_text(text[: text.rstrip().rfind("\t", 0, len(text) - 60)])
    with pytest.warns(DegenerateGeometryWarning, match="cut short"):
        rec = read_vendor(path, "xsens_mt")
    assert len(rec.time) == len(t) - 1


def test_wrong_vendor_named_says_which_it_is_not(tmp_path):
    t, accel, gyro = _signals()
    path = tmp_path / "shimmer.csv"
    vendor_layouts.shimmer(path, t, accel, gyro, FS)
    with pytest.raises(CSVError, match="not a Delsys Trigno"):
        read_vendor(path, "delsys")


def test_apdm_with_several_sensors_needs_the_device(tmp_path):
    t, accel, gyro = _signals()
    path = tmp_path / "opal.h5"
    vendor_layouts.apdm(path, t, accel, gyro, FS)
    with pytest.raises(LabelError, match=r"2 sensors among XI-010203 \(Right Thigh\), XI-999999 \(Lumbar\)"):
        read_vendor(path, "apdm")
    np.testing.assert_array_equal(read_vendor(path, "apdm", device="XI-999999").gyro, gyro[::-1] * 0.5)


def test_units_the_file_states_win_over_the_vendors_default_and_a_contrary_study_is_refused(tmp_path):
    t, accel, gyro = _signals()
    path = tmp_path / "shimmer.csv"
    vendor_layouts.shimmer(path, t, accel, gyro, FS)
    with pytest.raises(CSVError, match="gives the gyro in deg/s, but imu.gyro_units is 'rad/s'"):
        read_vendor(path, "shimmer", gyro_units="rad/s")


@pytest.mark.parametrize("semicolon, numbered", [(True, False), (False, True)])
def test_delsys_semicolon_locale_and_numbered_channel_names(tmp_path, semicolon, numbered):
    t, accel, gyro = _signals()
    path = tmp_path / "trigno.csv"
    vendor_layouts.delsys(path, t, accel, gyro, FS, semicolon=semicolon, numbered=numbered)
    rec = read_vendor(path, "delsys")
    np.testing.assert_allclose(rec.gyro, gyro, atol=ROUNDING["delsys"][1] * 1.01)


def test_opensims_xsens_reader_reads_the_mt_layout_as_imubio_does(tmp_path):
    # OpenSim's own XsensDataReader (opensim-core) as the oracle of the layout and the numbers
    osim = pytest.importorskip("opensim")
    t, accel, gyro = _signals(n=400, fs=100.0)
    vendor_layouts.xsens_mt(tmp_path / "trial_00B4A1C2.txt", t + 3.0, accel, gyro, 100.0, drop=[])
    settings = osim.XsensDataReaderSettings()
    settings.append_ExperimentalSensors(osim.ExperimentalSensor("trial_00B4A1C2", "thigh"))
    settings.set_trial_prefix("")
    reader = osim.XsensDataReader(settings)
    tables = reader.read(str(tmp_path) + "/")
    theirs = {}
    for name, table in (("accel", reader.getLinearAccelerationsTable(tables)),
                        ("gyro", reader.getAngularVelocityTable(tables))):
        theirs[name] = np.array([[table.getRowAtIndex(k)[0][j] for j in range(3)] for k in range(table.getNumRows())])
    rate = float(reader.getLinearAccelerationsTable(tables).getTableMetaDataAsString("DataRate"))
    ours = read_vendor(tmp_path / "trial_00B4A1C2.txt", "xsens_mt")
    assert rate == pytest.approx(ours.fs, rel=1e-4)
    np.testing.assert_array_equal(ours.accel, theirs["accel"])  # the same decimal text, parsed alike
    np.testing.assert_array_equal(ours.gyro, theirs["gyro"])
