"""A study whose IMU is in a vendor's files, on the IMU's own clock, gives what the same
samples give on the optical clock (docs/vendor_files.md): R_B_S, the lag and |ω|'s RMSE."""

import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy.spatial.transform import Rotation

from imubio.chains import pipeline
from imubio.errors import ImubioWarning
from imubio.study import load_study
from imubio.study.recordings import sensor_specs
from tests import vendor_layouts
from tests._small_study import small_study

#: IMU clock minus optical clock per trial [s]: epoch clocks (a counter keeps them modulo its period)
SHIFTS = {"sts_natural_1": 1_764_000_123.4567, "sts_fast_1": 1_764_000_388.875}


def _si(table: pd.DataFrame, study) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """time, accel, gyro in SI from the twin's volts, by the datasheet's nominal model."""
    a_spec, g_spec = sensor_specs(study.imu)
    a = (table[list(study.imu.accel_channels)].to_numpy() - a_spec.nominal_zero) / a_spec.nominal_sensitivity
    g = (table[list(study.imu.gyro_channels)].to_numpy() - g_spec.nominal_zero) / g_spec.nominal_sensitivity
    return table["time_s"].to_numpy(), a, g


def _studies(folder, vendor):
    """The twin as a CSV study in SI on the optical clock, and as ``vendor``'s files on their own."""
    lab = small_study(folder, foreign=True)
    volts = load_study(lab)
    text = lab.read_text(encoding="utf-8")
    fs, t_start = None, {}
    for csv in sorted(folder.glob("*.csv")):
        if csv.name == "characterisation_imu.csv":
            continue
        t, a, g = _si(pd.read_csv(csv), volts)
        fs = 1 / np.median(np.diff(t))
        pd.DataFrame({"time_s": t, **{f"a{k}": a[:, k] for k in range(3)},
                      **{f"g{k}": g[:, k] for k in range(3)}}).to_csv(folder / f"si_{csv.name}", index=False)
        stem = csv.stem.removesuffix("_imu")
        t_start[stem] = t[0]
        shift = SHIFTS.get(stem, 500.0 + 17 * len(stem))  # a pose: still, its starts aligned
        vendor_layouts.write(vendor, folder / f"{vendor}_{csv.stem}{vendor_layouts.SUFFIX[vendor]}",
                             t + shift, a, g, fs)
    head, rest = text.split("[characterisation]")
    imu_block = head[head.index("[imu]"):]
    ref = head.replace(imu_block, '[imu]\nsource = "csv"\nunits = "SI"\naccel_channels = ["a0", "a1", "a2"]\n'
                                  'gyro_channels = ["g0", "g1", "g2"]\nlever_arm_B = [0.047, -0.058, 0.003]\n\n')
    ref_text = ref + "[characterisation]" + rest.replace('csv = "', 'csv = "si_')
    (folder / "ref.toml").write_text(ref_text, encoding="utf-8")
    device = '\ndevice = "Right Thigh"' if vendor == "apdm" else ""
    ven = head.replace(imu_block, f'[imu]\nsource = "{vendor}"{device}\nlever_arm_B = [0.047, -0.058, 0.003]\n\n')
    suffix = vendor_layouts.SUFFIX[vendor]
    import re

    body = re.sub(r'csv = "([^"]+)\.csv"', lambda m: f'imu = "{vendor}_{m.group(1)}{suffix}"', rest)
    (folder / "vendor.toml").write_text(ven + "[characterisation]" + body, encoding="utf-8")
    return load_study(folder / "ref.toml"), load_study(folder / "vendor.toml"), t_start


def _run(study):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ImubioWarning)
        return pipeline.run(study)


def _assert_same(ref, ven, vendor, t_start):
    angle = np.degrees(Rotation.from_matrix(ref.segment_cal.R_B_S @ ven.segment_cal.R_B_S.T).magnitude())
    assert angle < 0.01, angle
    for name, shift in SHIFTS.items():
        ik = ven.imu[name]
        assert ik.clock.startswith("own clock, offset") and "found from |ω|" in ik.clock
        # the IMU's whole lag behind the markers: its clock's offset plus the delay left (a clock
        # that wraps keeps the shift only modulo its period; Delsys' starts at the file's start)
        wrap = vendor_layouts.WRAP_S[vendor]
        shift = -t_start[name] if vendor == "delsys" else shift
        total = ik.clock_offset_s - shift + ven.delay_gyro_s
        if wrap:
            total = (total + wrap / 2) % wrap - wrap / 2
        assert abs(total - ref.delay_gyro_s) < 0.5e-3, (name, total, ref.delay_gyro_s)
    m_ref, m_ven = ref.metrics().set_index(["trial", "quantity", "axis"]), ven.metrics().set_index(
        ["trial", "quantity", "axis"])
    w = [i for i in m_ref.index if i[1] == "omega" and i[2] == "norm"] or [i for i in m_ref.index if i[1] == "omega"]
    diff = (m_ref.loc[w, "rmse"] - m_ven.loc[w, "rmse"]).abs()
    assert (np.degrees(diff) < 0.01).all(), diff


@pytest.mark.parametrize("vendor", ["xsens_dot"])
def test_vendor_files_on_their_own_clock_give_what_the_optical_clock_gives(tmp_path, vendor):
    ref, ven, t_start = _studies(tmp_path, vendor)
    _assert_same(_run(ref), _run(ven), vendor, t_start)


@pytest.mark.slow
@pytest.mark.parametrize("vendor", ["xsens_mt", "apdm", "delsys", "shimmer"])
def test_every_vendor_layout_gives_what_the_optical_clock_gives(tmp_path, vendor):
    ref, ven, t_start = _studies(tmp_path, vendor)
    _assert_same(_run(ref), _run(ven), vendor, t_start)


def test_a_given_offset_is_used_and_files_of_two_recordings_are_refused(tmp_path):
    from imubio.chains.clocks import trial_imu
    from imubio.errors import DegenerateInputError
    from imubio.study import load_study as load

    _, ven, _ = _studies(tmp_path, "xsens_dot")
    text = (tmp_path / "vendor.toml").read_text(encoding="utf-8")
    (tmp_path / "given.toml").write_text(text.replace('source = "xsens_dot"', 'source = "xsens_dot"\n'
                                                      'time_offset_s = 1220.5'), encoding="utf-8")
    given = load(tmp_path / "given.toml")
    rec = given.sit_to_stand[0]
    assert trial_imu(given, rec).clock_offset_s == 1220.5
    assert "imu.time_offset_s" in trial_imu(given, rec).clock
    # the natural rise's IMU beside the fast rise's markers
    natural, fast = 'c3d = "sts_natural_1.c3d"', 'c3d = "sts_fast_1.c3d"'
    swapped = text.replace(natural, "NATURAL").replace(fast, natural).replace("NATURAL", fast)
    (tmp_path / "mixed.toml").write_text(swapped, encoding="utf-8")
    mixed = load(tmp_path / "mixed.toml")
    # (two rises correlate as well as one, r = 0.86 here; their speeds, 121 and 260 °/s, do not)
    with pytest.raises(DegenerateInputError, match="gyro turns at up to .* of two recordings"):
        trial_imu(mixed, mixed.sit_to_stand[0])


def test_check_reads_every_recording_and_names_each_problem(tmp_path, capsys):
    from imubio.__main__ import _main

    _studies(tmp_path, "shimmer")
    assert _main(["check", str(tmp_path / "vendor.toml")]) == 0
    out = capsys.readouterr().out
    assert "own clock, offset" in out and "no problem found" in out
    bad = tmp_path / "bad.toml"
    bad.write_text((tmp_path / "vendor.toml").read_text(encoding="utf-8").replace(
        'cluster = ["LTHA"', 'cluster = ["LTHX"'), encoding="utf-8")
    assert _main(["check", str(bad)]) == 2
    out = capsys.readouterr().out
    assert "PROBLEM" in out and "LTHX" in out


@pytest.mark.parametrize("lines, message", [
    ('source = "xsens_dot"\n[imu.layout]\nskip_rows = 8', "does not apply to imu.source = 'xsens_dot'"),
    ('source = "csv"\ndevice = "x"\naccel_channels = ["a", "b", "c"]\ngyro_channels = ["d", "e", "f"]',
     "imu.device is for a vendor's file"),
    ('source = "c3d"\nclock = "own"\naccel_channels = ["a", "b", "c"]\ngyro_channels = ["d", "e", "f"]',
     "share the markers' clock"),
    ('source = "xsens_dot"\ntime_offset_s = "12 s"', "expected the IMU clock minus the optical clock"),
    ('source = "xsens_dot"\nclock = "optical"\ntime_offset_s = 3.0', "an offset means the IMU has its own clock"),
    ('source = "xsense_dot"', "did you mean"),
    ('source = "xsens_mt"\nsync_column = "SyncIn"', "without imu.optical_sync"),
    ('source = "apdm"\nsync_column = "S"\noptical_sync = "T"', "keeps no sync column"),
])
def test_vendor_keys_that_do_not_fit_are_refused(tmp_path, lines, message):
    from imubio.errors import StudyError

    (tmp_path / "imu.csv").write_text("x\n1\n")
    (tmp_path / "s.toml").write_text(f'[segment]\nname = "t"\nside = "right"\ncluster = ["A", "B", "C"]\n'
                                     f'proximal = "P"\nlateral_distal = "L"\nmedial_distal = "M"\n[imu]\n{lines}\n'
                                     '[characterisation]\nfiles = [{ imu = "imu.csv" }]\n', encoding="utf-8")
    with pytest.raises(StudyError, match=message):
        load_study(tmp_path / "s.toml")


def test_a_session_names_each_sensors_own_file_per_trial(tmp_path):
    from imubio.errors import StudyError
    from imubio.study.session import load_session

    for name in ("rise1.c3d", "rise1_thigh.txt", "rise1_shank.txt"):
        (tmp_path / name).write_text("x")
    sensor = ('[[sensors]]\nname = "{n}"\n[sensors.segment]\nname = "{n}"\nkind = "cluster"\nside = "right"\n'
              'cluster = ["{n}1", "{n}2", "{n}3"]\n[sensors.imu]\nsource = "xsens_mt"\n')
    files = 'files = [{ c3d = "rise1.c3d", imu = { thigh = "rise1_thigh.txt", shank = "rise1_shank.txt" } }]\n'
    text = "[trials]\n" + files + sensor.format(n="thigh") + sensor.format(n="shank")
    (tmp_path / "session.toml").write_text(text, encoding="utf-8")
    session = load_session(tmp_path / "session.toml")
    assert {n: s.trials[0].imu.name for n, s in session.studies.items()} == {
        "thigh": "rise1_thigh.txt", "shank": "rise1_shank.txt"}
    (tmp_path / "session.toml").write_text(text.replace(', shank = "rise1_shank.txt"', ""), encoding="utf-8")
    with pytest.raises(StudyError, match="none for sensor 'shank'"):
        load_session(tmp_path / "session.toml")


def test_a_sync_pulse_both_systems_recorded_gives_the_offset(tmp_path):
    from imubio.chains.clocks import trial_imu
    from imubio.files.c3d import Trial, read_c3d, write_c3d

    _studies(tmp_path, "xsens_mt")
    c3d = read_c3d(tmp_path / "sts_natural_1.c3d")
    fs_opt, edge = float(c3d.point_rate), 1.0  # the pulse rises at 1 s on both clocks' own terms
    t_an = np.arange(c3d.n_frames * 4) / (4 * fs_opt)
    write_c3d(tmp_path / "synced.c3d", Trial(c3d.points, c3d.point_labels, fs_opt, (t_an >= edge)[:, None] * 5.0,
                                             ["TRIG"], ["V"], 4 * fs_opt))
    table = pd.read_csv(tmp_path / "si_sts_natural_1_imu.csv")
    t = table["time_s"].to_numpy()
    shift = SHIFTS["sts_natural_1"]
    fs = 1 / np.median(np.diff(t))
    vendor_layouts.xsens_mt(tmp_path / "synced.txt", t + shift, table[["a0", "a1", "a2"]].to_numpy(),
                            table[["g0", "g1", "g2"]].to_numpy(), fs, sync=(t >= edge).astype(float))
    text = (tmp_path / "vendor.toml").read_text(encoding="utf-8").replace(
        'source = "xsens_mt"', 'source = "xsens_mt"\nsync_column = "SyncIn"\noptical_sync = "TRIG"')
    text = text.replace('c3d = "sts_natural_1.c3d", imu = "xsens_mt_sts_natural_1_imu.txt"',
                        'c3d = "synced.c3d", imu = "synced.txt", name = "synced"')
    (tmp_path / "synced.toml").write_text(text, encoding="utf-8")
    study = load_study(tmp_path / "synced.toml")
    rec = next(r for r in study.sit_to_stand if r.name == "synced")
    sig = trial_imu(study, rec)
    # each edge is found halfway between the samples either side of it; the clock wraps every 429 ks
    wrap = vendor_layouts.WRAP_S["xsens_mt"]
    found = (sig.clock_offset_s - shift + wrap / 2) % wrap - wrap / 2
    assert abs(found) <= 0.5 / fs + 0.5 / (4 * fs_opt) + 1e-4, found  # + a tick of 100 µs
    assert "sync pulse" in sig.clock


@pytest.mark.parametrize("vendor", ["xsens_dot", "apdm"])
def test_broads_recording_in_a_vendor_layout_aligned_from_motion_gives_the_shipped_result(tmp_path, vendor):
    # BROAD trial 24 (a rigid body, 285.7 Hz IMU, aligned from motion), its IMU on a clock of its own
    from imubio.chains import motion
    from imubio.files.imu_files import read_imu_hdf5

    broad = Path(__file__).resolve().parents[1] / "data" / "real" / "broad"
    t, data = read_imu_hdf5(broad / "24_disturbed_tapping_A_imu.h5", ["imu_acc", "imu_gyr"], columns=3)
    shift = 1_764_000_000.0 + 0.3456
    fs = 1 / np.median(np.diff(t))
    name = f"imu{vendor_layouts.SUFFIX[vendor]}"
    vendor_layouts.write(vendor, tmp_path / name, t + shift, data["imu_acc"], data["imu_gyr"], fs)
    (tmp_path / "pose.csv").symlink_to(broad / "24_disturbed_tapping_A_pose.csv")
    text = (broad / "study_24.toml").read_text(encoding="utf-8")
    imu = text[text.index("[imu]"):text.index("[trials]")]
    device = '\ndevice = "Right Thigh"' if vendor == "apdm" else ""
    text = text.replace(imu, f'[imu]\nsource = "{vendor}"{device}\n\n').replace(
        'hdf5 = "24_disturbed_tapping_A_imu.h5", pose = "24_disturbed_tapping_A_pose.csv"',
        f'imu = "{name}", pose = "pose.csv"')
    (tmp_path / "study.toml").write_text(text, encoding="utf-8")
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ImubioWarning)
        new = motion.run(load_study(tmp_path / "study.toml"))
        shipped = motion.run(load_study(broad / "study_24.toml"))
    a, b = new.alignments["24_disturbed_tapping_A"], shipped.alignments["24_disturbed_tapping_A"]
    assert np.degrees(Rotation.from_matrix(a.R_B_S @ b.R_B_S.T).magnitude()) < 0.01
    wrap = vendor_layouts.WRAP_S[vendor]
    total = new.imu["24_disturbed_tapping_A"].clock_offset_s - shift + a.lag_s
    total = (total + wrap / 2) % wrap - wrap / 2 if wrap else total
    assert abs(total - b.lag_s) < 0.5e-3, (total, b.lag_s)
    # |ω| RMSE at every stage after the alignment ("as shipped" is before it: on the IMU's own clock
    # the shipped timing is another one, set by the offset found)
    st_new, st_old = new.stage_table(), shipped.stage_table()
    diff = (st_new["rmse_|ω| [°/s]"] - st_old["rmse_|ω| [°/s]"]).abs().drop("as shipped", level="stage")
    assert len(diff) == 3 and (diff < 0.01).all(), diff
