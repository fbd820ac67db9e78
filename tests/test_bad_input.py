"""Wrong studies and odd data, as a user makes them: each ends in a message that says what is
wrong and what to do, never in a crash deep inside or a silently wrong number (issue 13).

Every case starts from a small twin (a study file and its recordings, generated once per
module), edits the study file's text or the recordings the way a lab gets them wrong, and
runs the chain through ``pipeline.run`` or the notebook's own step.
"""

from __future__ import annotations

import dataclasses
import re
import shutil
import warnings
from pathlib import Path

import matplotlib.pyplot as plt
import numpy as np
import pandas as pd
import pytest

from imubio import report
from imubio.chains import pipeline, validation
from imubio.errors import AnatomyWarning, CSVError, DataQualityWarning, DegenerateInputError, StudyError
from imubio.files.c3d import read_c3d, write_c3d
from imubio.report import figures
from imubio.rests import find_rests
from imubio.study import load_study, recordings
from imubio.twin import TwinConfig, generate

# Rests of 4 s so the static set can be cut into one file per pose at the rests' middles.
CONFIG = TwinConfig.small(imu_source="csv", n_poses=5, seed=1313, char_rest_s=4.0, turn_rest_s=4.0)
LEFT = TwinConfig.small(imu_source="csv", n_poses=4, seed=1314, side="left",
                        cluster_labels=("LTHA", "LTHB", "LTHC", "LTHD"), proximal_label="L_TROCH",
                        lateral_distal_label="L_EPI_LAT", medial_distal_label="L_EPI_MED",
                        imu_rate=256.0, point_rate=120.0)


@pytest.fixture(scope="module")
def twin(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad_input_twin")
    generate(root, CONFIG, progress=False)
    return root


@pytest.fixture(scope="module")
def left_twin(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad_input_left")
    generate(root, LEFT, progress=False)
    return root


def _copy(root: Path, tmp_path: Path, edit=None) -> Path:
    """A copy of a twin's study, its study.toml text passed through ``edit``."""
    dest = tmp_path / "study"
    shutil.copytree(root, dest)
    if edit is not None:
        path = dest / "study.toml"
        path.write_text(edit(path.read_text()))
    return dest


def _run(root: Path):
    """``pipeline.run`` on the study, every warning kept; returns (result, warnings)."""
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = pipeline.run(load_study(root / "study.toml"))
    return result, caught


def _of(caught, category):
    return [str(w.message) for w in caught if issubclass(w.category, category)]


def _swap(text: str, a: str, b: str) -> str:
    return text.replace(a, "\0").replace(b, a).replace("\0", b)


def _edit_csvs(root: Path, pattern: str, edit) -> None:
    for path in sorted(root.glob(pattern)):
        table = edit(pd.read_csv(path))
        table.to_csv(path, index=False, float_format="%.9g")


# ------------------------------------------------------- 1 a wrong anatomical frame
def test_twins_raise_no_anatomy_or_data_quality_warning(twin, left_twin, tmp_path):
    # No false alarms: a right thigh and a left one with their own labels, as generated.
    for root in (twin, left_twin):
        result, caught = _run(root)
        assert not _of(caught, AnatomyWarning) and not _of(caught, DataQualityWarning), caught
        assert validation.rotation_error_deg(result.segment_cal.R_B_S, result.study.truth()) < 1.0


@pytest.mark.parametrize("which, edit", [
    ("right thigh told left", lambda t: t.replace('side = "right"', 'side = "left"')),
    ("right thigh, epicondyles swapped", lambda t: _swap(t, '"RLFE"', '"RMFE"')),
])
def test_mirrored_segment_frame_warns_naming_side_and_labels(twin, tmp_path, which, edit):
    # Every notebook finishes and the residuals stay perfect (both sides of the comparison
    # use the same mirrored frame), but R_B_S is 180° off: the sit-to-stand's extension
    # about +z_B gives it away, and the warning names side and both epicondyle labels.
    root = _copy(twin, tmp_path, edit)
    result, caught = _run(root)
    assert validation.rotation_error_deg(result.segment_cal.R_B_S, result.study.truth()) > 170
    (message,) = _of(caught, AnatomyWarning)
    side = result.study.segment.side
    assert f"segment.side = {side!r}" in message and "'RLFE'" in message and "'RMFE'" in message
    assert "mirrored" in message and "swapped" in message


def test_left_thigh_told_right_warns(left_twin, tmp_path):
    root = _copy(left_twin, tmp_path, lambda t: t.replace('side = "left"', 'side = "right"'))
    _, caught = _run(root)
    (message,) = _of(caught, AnatomyWarning)
    assert "segment.side = 'right'" in message and "'L_EPI_LAT'" in message


@pytest.mark.parametrize("distal", ["RLFE", "RMFE"])
def test_proximal_swapped_with_a_distal_marker_is_refused(twin, tmp_path, distal):
    root = _copy(twin, tmp_path, lambda t: _swap(t, '"RGT"', f'"{distal}"'))
    study = load_study(root / "study.toml")
    with pytest.raises(StudyError, match="proximal label is swapped with a distal one") as err:
        pipeline.calibrate_segment(study, pipeline.characterise_sensor(study))
    assert "'RGT'" in str(err.value) and f"'{distal}'" in str(err.value)


def test_long_axis_never_up_in_the_trials_warns(twin):
    # Marker kinematics whose long axis y_B points down throughout (labels upside down):
    # the check says the thigh never points up in standing.
    from imubio.chains import checks

    study = load_study(twin / "study.toml")
    seg = pipeline.calibrate_segment(study, pipeline.characterise_sensor(study))
    flip = np.diag([1.0, -1.0, -1.0])  # y_B and z_B reversed: still a rotation
    trials = {r.name: pipeline.marker_kinematics(study, r, seg, 6.0) for r in study.sit_to_stand}
    flipped = {n: mk.R_G_B @ flip for n, mk in trials.items()}
    with pytest.warns(AnatomyWarning, match="never|no sit-to-stand trial does the thigh's long axis"):
        checks.anatomy_from_motion(study.segment, flipped, seg.up_G)


# ------------------------------------------------------------ 3 duplicate trial names
def test_same_name_given_twice_is_refused(twin, tmp_path):
    root = _copy(twin, tmp_path, lambda t: t.replace(
        '{ c3d = "sts_natural_1.c3d", csv = "sts_natural_1_imu.csv" }',
        '{ c3d = "sts_natural_1.c3d", csv = "sts_natural_1_imu.csv", name = "sts" }').replace(
        '{ c3d = "sts_fast_1.c3d", csv = "sts_fast_1_imu.csv" }',
        '{ c3d = "sts_fast_1.c3d", csv = "sts_fast_1_imu.csv", name = "sts" }'))
    with pytest.raises(StudyError, match="sit_to_stand.files.*'sts'.*unique name"):
        pipeline.run(load_study(root / "study.toml"))
    # the study file refuses it; the chain refuses it too for a study built in code
    study = load_study(twin / "study.toml")
    renamed = tuple(dataclasses.replace(r, name="sts") for r in study.sit_to_stand)
    same = dataclasses.replace(study, sit_to_stand=renamed)
    with pytest.raises(StudyError, match="2 recordings named 'sts'.*must be unique") as err:
        pipeline.run(same)
    assert "sts_natural_1.c3d" in str(err.value) and "sts_fast_1.c3d" in str(err.value)


def test_same_file_name_in_two_folders_never_merges(twin, tmp_path):
    # day1/sts.c3d and day2/sts.c3d: either the study names them apart (path within the
    # study) or the chain refuses them; never one overwriting the other's figure or row.
    root = _copy(twin, tmp_path)
    for day, trial in (("day1", "sts_natural_1"), ("day2", "sts_fast_1")):
        (root / day).mkdir()
        shutil.copy(root / f"{trial}.c3d", root / day / "sts.c3d")
        shutil.copy(root / f"{trial}_imu.csv", root / day / "sts_imu.csv")
    text = (root / "study.toml").read_text()
    start, stop = text.index("[sit_to_stand]"), text.index("[filters]")
    text = text[:start] + ('[sit_to_stand]\nfiles = [{ c3d = "day1/sts.c3d", csv = "day1/sts_imu.csv" }, '
                           '{ c3d = "day2/sts.c3d", csv = "day2/sts_imu.csv" }]\n\n') + text[stop:]
    (root / "study.toml").write_text(text)
    try:
        study = load_study(root / "study.toml")
        result = pipeline.run(study)
    except StudyError as err:
        assert "unique" in str(err) and "day1" in str(err) and "day2" in str(err)
    else:
        assert len({r.name for r in study.sit_to_stand}) == 2 and len(result.comparisons) == 2


@pytest.mark.parametrize("key, entry", [
    ("sit_to_stand", '{ c3d = "sts_fast_1.c3d", csv = "sts_fast_1_imu.csv" }'),
    ("poses", '{ c3d = "pose_2.c3d", csv = "pose_2_imu.csv" }'),
])
def test_same_file_listed_twice_is_refused(twin, tmp_path, key, entry):
    root = _copy(twin, tmp_path, lambda t: t.replace(entry, f'{entry}, {entry[:-2]}, name = "again" }}'))
    with pytest.raises(StudyError, match=f"{key}.files lists .*(twice|2 times).*; list each recording once"):
        pipeline.run(load_study(root / "study.toml"))


def test_static_pose_listed_as_a_trial_is_refused(twin, tmp_path):
    root = _copy(twin, tmp_path, lambda t: t.replace(
        '[sit_to_stand]\nfiles = [',
        '[sit_to_stand]\nfiles = [{ c3d = "pose_1.c3d", csv = "pose_1_imu.csv", name = "p1" }, '))
    with pytest.raises(StudyError, match="pose_1.c3d is listed both in poses.files and in sit_to_stand"):
        pipeline.run(load_study(root / "study.toml"))


# ------------------------------------------------------------------ 5 raw crashes
def test_static_set_in_one_file_per_pose_runs_end_to_end(twin, tmp_path):
    # Labs often record one file per pose: the characterisation set cut at the middle of
    # every rest (each turn stays inside one file, between two rests) gives the same
    # calibration as the one file, notebook 01's figure draws it, and the chain runs.
    root = _copy(twin, tmp_path)
    whole = pd.read_csv(root / "characterisation_imu.csv")
    study = load_study(root / "study.toml")
    imu = recordings.load_imu(study.imu, study.characterisation[0])
    cuts = [0] + [(r.start + r.stop) // 2 for r in find_rests(imu.accel_raw, imu.gyro_raw, imu.fs)[1:-1]]
    names = []
    for k, (a, b) in enumerate(zip(cuts, cuts[1:] + [len(whole)], strict=True)):
        part = whole.iloc[a:b].assign(time_s=lambda t, k=k: t.time_s - t.time_s.iloc[0] + 100.0 * k)
        part.to_csv(root / f"char_{k}.csv", index=False, float_format="%.9g")
        names.append(f'{{ csv = "char_{k}.csv" }}')
    text = (root / "study.toml").read_text()
    (root / "study.toml").write_text(text.replace('[{ csv = "characterisation_imu.csv" }]', f"[{', '.join(names)}]"))
    split = load_study(root / "study.toml")
    assert len(split.characterisation) == len(cuts) >= 8
    one, many = pipeline.characterise_sensor(study), pipeline.characterise_sensor(split)
    assert len(many.turns) == len(one.turns) == 3 and many.pose_labels == one.pose_labels
    np.testing.assert_allclose(many.accel.sensitivity, one.accel.sensitivity, rtol=1e-3)
    char = pipeline.characterisation_recording(split)
    fig = figures.characterisation_recording(char, many, split.imu.units)
    plt.close(fig)
    result, caught = _run(root)
    assert validation.rotation_error_deg(result.segment_cal.R_B_S, split.truth()) < 1.0


def test_trial_shorter_than_the_guard_window_is_named(twin, tmp_path):
    # 0.4 s of a trial: shorter than the saturation guard and the 0.5 s edges; the chain
    # names the trial and says to leave it out, instead of an array-length crash.
    root = _copy(twin, tmp_path)
    trial = read_c3d(root / "sts_natural_1.c3d")
    k0, n = int(2.0 * trial.point_rate), int(0.4 * trial.point_rate)
    write_c3d(root / "sts_natural_1.c3d", dataclasses.replace(
        trial, points=trial.points[k0:k0 + n], first_frame=trial.first_frame + k0), overwrite=True)
    t0 = trial.point_time[k0]
    _edit_csvs(root, "sts_natural_1_imu.csv", lambda t: t[(t.time_s >= t0) & (t.time_s < t0 + 0.4)])
    with pytest.raises(DegenerateInputError, match="'sts_natural_1'.*leave it out of sit_to_stand.files"):
        pipeline.run(load_study(root / "study.toml"))


def test_two_parallel_poses_marked_in_the_subset_table(twin, tmp_path):
    # A pose recorded twice (two files, same posture): the main fit works on five poses,
    # and the subset table marks the two-pose subset that cannot be fitted.
    root = _copy(twin, tmp_path)
    shutil.copy(root / "pose_1.c3d", root / "pose_1b.c3d")
    shutil.copy(root / "pose_1_imu.csv", root / "pose_1b_imu.csv")
    root.joinpath("study.toml").write_text(root.joinpath("study.toml").read_text().replace(
        '[poses]\nfiles = [', '[poses]\nfiles = [{ c3d = "pose_1b.c3d", csv = "pose_1b_imu.csv" }, '))
    study = load_study(root / "study.toml")
    seg = pipeline.calibrate_segment(study, pipeline.characterise_sensor(study))
    table = pipeline.pose_subsets(seg)
    pair = table.loc["pose_1b+pose_1"]
    assert np.isinf(pair["condition"]) and bool(pair["warned"]) and np.isnan(pair["predicted [°]"])
    assert np.isfinite(table[table["n"] >= 3]["predicted [°]"]).all()


# ---------------------------------------------------------- 7 messages that blame right
def test_volts_read_as_si_says_set_units_v(twin, tmp_path):
    root = _copy(twin, tmp_path, lambda t: t.replace('units = "V"', 'units = "SI"'))
    with pytest.raises(StudyError, match="look like volts: set imu.accel_units = 'V'"):
        pipeline.run(load_study(root / "study.toml"))


def test_si_read_as_volts_says_set_units_si(twin, tmp_path):
    from imubio import sensor

    root = _copy(twin, tmp_path)
    study = load_study(root / "study.toml")
    for labels, spec in ((study.imu.accel_channels, sensor.ADXL203), (study.imu.gyro_channels, sensor.ADXRS150)):
        _edit_csvs(root, "*_imu.csv", lambda t, labels=labels, spec=spec: t.assign(
            **{lab: (t[lab] - spec.nominal_zero) / spec.nominal_sensitivity for lab in labels}))
    with pytest.raises(StudyError, match=r"look like m/s²: set imu.accel_units = 'm/s\^2' \(imu.units = 'SI'"):
        pipeline.characterise_sensor(load_study(root / "study.toml"))


def test_accel_and_gyro_channels_swapped_are_named(twin, tmp_path):
    root = _copy(twin, tmp_path, lambda t: _swap(t, "accel_channels", "gyro_channels"))
    with pytest.raises(StudyError, match="imu.accel_channels and imu.gyro_channels look swapped"):
        pipeline.run(load_study(root / "study.toml"))


@pytest.mark.parametrize("swap", [('"IMU_GX"', '"IMU_GY"'), ('"IMU_AY"', '"IMU_AZ"')])
def test_axes_listed_in_another_order_are_named_not_the_turns(twin, tmp_path, swap):
    root = _copy(twin, tmp_path, lambda t: _swap(t, *swap))
    with pytest.raises(StudyError, match="must list the sensor's x, y, z in the same order"):
        pipeline.characterise_sensor(load_study(root / "study.toml"))


def test_max_delay_longer_than_the_trials_names_the_setting(twin, tmp_path):
    root = _copy(twin, tmp_path, lambda t: t.replace("[filters]", "[filters]\nmax_delay_s = 10"))
    with pytest.raises(StudyError, match=r"filters.max_delay_s.*10"):
        pipeline.run(load_study(root / "study.toml"))
    # a window the study file allows (≤ 1 s) but longer than the trials: the chain names it
    study = dataclasses.replace(load_study(twin / "study.toml"), max_delay_s=0.9)
    short = dataclasses.replace(study, sit_to_stand=study.sit_to_stand[1:])
    marker_trials = {r.name: pipeline.marker_kinematics(short, r, _seg(short), 6.0) for r in short.sit_to_stand}
    imu_trials = {r.name: dataclasses.replace(ik, time=ik.time[:500], omega_B=ik.omega_B[:500],
                                              excluded=ik.excluded[:500])
                  for r in short.sit_to_stand
                  for ik in [pipeline.imu_kinematics(short, r, pipeline.characterise_sensor(short), _seg(short), 6.0)]}
    with pytest.raises(StudyError, match=r"filters.max_delay_s = ±0.9 s is longer than the trials"):
        pipeline.estimate_delay(marker_trials, imu_trials, max_delay_s=0.9)


def test_delay_window_under_two_samples_names_max_delay_s(twin, tmp_path):
    root = _copy(twin, tmp_path, lambda t: t.replace("[filters]", "[filters]\nmax_delay_s = 0.001"))
    with pytest.raises(StudyError, match="filters.max_delay_s = ±0.001 s is under 2 IMU samples"):
        pipeline.run(load_study(root / "study.toml"))


def test_delay_beyond_the_window_names_max_delay_s(twin, tmp_path):
    # The twin's gyro lags the markers by ~7.7 ms; a 5 ms window puts the peak at its edge.
    truth_ms = load_study(twin / "study.toml").truth()["delay_gyro_s"] * 1e3
    assert truth_ms > 6
    root = _copy(twin, tmp_path, lambda t: t.replace("[filters]", "[filters]\nmax_delay_s = 0.005"))
    with pytest.raises(DegenerateInputError, match="raise filters.max_delay_s") as err:
        pipeline.run(load_study(root / "study.toml"))
    assert "max_lag_s" not in str(err.value)


def test_microsecond_clock_is_one_rate(left_twin, tmp_path):
    # 256 Hz logged with whole-µs time stamps (3906 or 3907 µs steps) from different starts.
    root = _copy(left_twin, tmp_path)
    for path in sorted(root.glob("*_imu.csv")):
        table = pd.read_csv(path)
        table["time_s"] = np.round(table["time_s"], 6)
        table.to_csv(path, index=False, float_format="%.10g")
    study = load_study(root / "study.toml")
    rates = [recordings.load_imu(study.imu, r).fs for r in study.sit_to_stand + study.poses]
    np.testing.assert_allclose(rates, 256.0, rtol=recordings.RATE_TOLERANCE / 4)
    result, _ = _run(root)
    assert len(result.comparisons) == len(study.sit_to_stand)


def test_csv_time_in_milliseconds_says_so_for_a_study(twin, tmp_path):
    root = _copy(twin, tmp_path)
    _edit_csvs(root, "*_imu.csv", lambda t: t.assign(time_s=np.round(t.time_s * 1000)))
    with pytest.raises(CSVError, match=r"looks like milliseconds.*time_unit = \"ms\".*\[imu.layout\]") as err:
        pipeline.run(load_study(root / "study.toml"))
    assert "TableLayout" not in str(err.value)


def test_residual_grid_fits_a_slower_later_trial(twin, tmp_path):
    # The second trial's markers at 20 Hz (every 5th frame): the cut-off grid stops at
    # 0.4 × 20 = 8 Hz for every trial instead of failing on the first trial's 20 Hz grid.
    root = _copy(twin, tmp_path)
    trial = read_c3d(root / "sts_fast_1.c3d")
    write_c3d(root / "sts_fast_1.c3d", dataclasses.replace(
        trial, points=trial.points[::5], point_rate=trial.point_rate / 5), overwrite=True)
    cutoff, table = pipeline.choose_marker_cutoff(load_study(root / "study.toml"))
    assert table.index.max() <= 8.0 and 1.0 <= cutoff <= 8.0
    assert list(table.columns) == ["sts_natural_1", "sts_fast_1"]


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.replace('cluster = ["RTC1", "RTC2", "RTC3", "RTC4"]', 'cluster = ["RTC1", "RTC2", "RTC2"]'),
     "segment.cluster (lists|names) \\[?'RTC2'\\]? (2 times|more than once)"),
    (lambda t: t.replace('cluster = ["RTC1", "RTC2", "RTC3", "RTC4"]', 'cluster = ["RTC1", "RTC2", "RTC3", "RTC1"]'),
     "segment.cluster (lists|names) \\[?'RTC1'\\]? (2 times|more than once)"),
    (lambda t: t.replace('medial_distal = "RMFE"', 'medial_distal = "RLFE"'),
     "segment.lateral_distal and segment.medial_distal are both 'RLFE'"),
])
def test_a_label_named_twice_is_named(twin, tmp_path, edit, message):
    root = _copy(twin, tmp_path, edit)
    with pytest.raises(StudyError, match=message):
        pipeline.run(load_study(root / "study.toml"))


def _seg(study):
    return pipeline.calibrate_segment(study, pipeline.characterise_sensor(study))


# ------------------------------------------------------------ 8 garbage trial data
def _gyro_column(root):
    return load_study(root / "study.toml").imu.gyro_channels


@pytest.mark.parametrize("what, edit", [
    ("sign-flipped", lambda t, c: t.assign(**{c: 5.0 - t[c]})),
    ("wired to another axis", lambda t, c: t.assign(**{c: t["IMU_GZ"]})),
])
def test_trial_with_a_broken_gyro_channel_is_flagged(twin, tmp_path, what, edit):
    # One trial's gyro x channel broken (the static sets are fine, so the calibration is):
    # that trial, and only that one, is flagged; the numbers are still returned.
    root = _copy(twin, tmp_path)
    _edit_csvs(root, "sts_natural_1_imu.csv", lambda t: edit(t, "IMU_GX"))
    result, caught = _run(root)
    flagged = _of(caught, DataQualityWarning)
    assert flagged and all("trial 'sts_natural_1'" in m and "check its IMU channels" in m for m in flagged)
    assert set(result.comparisons) == {"sts_natural_1", "sts_fast_1"}


def test_dead_gyro_channel_is_named(twin, tmp_path):
    root = _copy(twin, tmp_path)
    _edit_csvs(root, "sts_fast_1_imu.csv", lambda t: t.assign(IMU_GY=2.5))
    _, caught = _run(root)
    assert any("trial 'sts_fast_1': IMU channel(s) ['IMU_GY'] do not change" in m
               for m in _of(caught, DataQualityWarning))


def test_static_recordings_listed_as_trials_are_flagged(twin, tmp_path):
    # Copies of the static poses put under sit_to_stand (other file names): the thigh does not move.
    root = _copy(twin, tmp_path)
    for k in (1, 2):
        shutil.copy(root / f"pose_{k}.c3d", root / f"sts_still_{k}.c3d")
        shutil.copy(root / f"pose_{k}_imu.csv", root / f"sts_still_{k}_imu.csv")
    root.joinpath("study.toml").write_text(root.joinpath("study.toml").read_text().replace(
        '[sit_to_stand]\nfiles = [', '[sit_to_stand]\nfiles = [{ c3d = "sts_still_1.c3d", csv = '
        '"sts_still_1_imu.csv" }, { c3d = "sts_still_2.c3d", csv = "sts_still_2_imu.csv" }, '))
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            pipeline.run(load_study(root / "study.toml"))
        except DegenerateInputError as err:  # too still to compare: a named trial is fine too
            assert "sts_still" in str(err)
    flagged = _of(caught, DataQualityWarning)
    for k in (1, 2):
        assert any(f"trial 'sts_still_{k}'" in m and "static recording" in m for m in flagged)


# ------------------------------------------------------------------- 10 cosmetics
def test_cluster_marker_missing_from_every_pose_is_named_by_label(twin, tmp_path):
    root = _copy(twin, tmp_path)
    for path in root.glob("pose_*.c3d"):
        trial = read_c3d(path)
        points = trial.points.copy()
        points[:, trial.point_labels.index("RTC3")] = np.nan
        write_c3d(path, dataclasses.replace(trial, points=points), overwrite=True)
    study = load_study(root / "study.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # no "Mean of empty slice" on the way
        with pytest.raises(DegenerateInputError, match=r"cluster marker\(s\) \['RTC3'\].*every static pose"):
            pipeline.calibrate_segment(study, pipeline.characterise_sensor(study))


def test_marker_missing_in_one_pose_gives_no_runtime_warning(twin, tmp_path):
    root = _copy(twin, tmp_path)
    trial = read_c3d(root / "pose_2.c3d")
    points = trial.points.copy()
    points[:, trial.point_labels.index("RTC2")] = np.nan
    write_c3d(root / "pose_2.c3d", dataclasses.replace(trial, points=points), overwrite=True)
    study = load_study(root / "study.toml")
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)
        seg = pipeline.calibrate_segment(study, pipeline.characterise_sensor(study))
    assert validation.rotation_error_deg(seg.R_B_S, study.truth()) < 1.0


def test_lab_up_warning_prints_plain_numbers(twin, tmp_path):
    root = _copy(twin, tmp_path, lambda t: t.replace("[poses]", "[poses]\nlab_up = [0, 1, 0]"))
    study = load_study(root / "study.toml")
    with pytest.warns(Warning) as caught:
        pipeline.calibrate_segment(study, pipeline.characterise_sensor(study), lab_vertical="given")
    text = " ".join(str(w.message) for w in caught)
    assert "poses.lab_up = [0.0, 1.0, 0.0]" in text and "np.float64" not in text


def test_si_tables_are_headed_in_si(twin):
    study = load_study(twin / "study.toml")
    cal = pipeline.characterise_sensor(study)
    volts_a, volts_g = report.accel_table({"m": cal}, "V"), report.gyro_table(cal, "V")
    si_a, si_g = report.accel_table({"m": cal}, "SI"), report.gyro_table(cal, "SI")
    assert ("m", "sensitivity [mV/g]") in volts_a and "gyro_zero_V" in volts_g
    heads = " ".join(map(str, list(si_a.columns) + list(si_g.columns)))
    assert not re.search(r"\[V\]|mV|_V\b", heads) and "zero [m/s²]" in heads and "gyro_zero_radps" in heads
    np.testing.assert_allclose(si_g["gyro_gain"], cal.gyro.sensitivity)


def test_accel_in_g_read_as_m_per_s2_says_g(twin, tmp_path):
    # Another unit mix-up: a logger writing g, the study saying m/s² for both sensors.
    from imubio import sensor

    root = _copy(twin, tmp_path, lambda t: t.replace('units = "V"', 'units = "SI"'))
    study = load_study(root / "study.toml")
    spec = sensor.ADXL203
    _edit_csvs(root, "*_imu.csv", lambda t: t.assign(
        **{lab: (t[lab] - spec.nominal_zero) / spec.nominal_sensitivity / 9.80665 for lab in study.imu.accel_channels}))
    with pytest.raises(StudyError, match="look like g: set imu.accel_units = 'g'"):
        pipeline.characterise_sensor(load_study(root / "study.toml"))


# ----------------------------------------------------------------------------- run: the user's files (issue 23.1)
def _tree(folder: Path) -> dict[str, bytes]:
    return {p.relative_to(folder).as_posix(): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()}


@pytest.mark.slow
def test_run_into_a_data_folder_with_its_own_results_json_keeps_every_file(twin, tmp_path):
    import subprocess
    import sys

    lab = _copy(twin, tmp_path)
    (lab / "results.json").write_text('{"my": "own results"}\n')
    before = _tree(lab)
    proc = subprocess.run([sys.executable, "-m", "imubio", "run", str(lab / "study.toml"), "--out", str(lab),
                           "--quiet"], capture_output=True, text=True, timeout=300,
                          cwd=Path(__file__).resolve().parents[1])
    assert proc.returncode == 2, proc.stderr
    assert "Traceback" not in proc.stderr
    assert "did not write" in proc.stderr and "results.json is not one an imubio run wrote" in proc.stderr, \
        proc.stderr
    assert str(lab) in proc.stderr and "refusing" in proc.stderr
    assert _tree(lab) == before, "imubio run changed or deleted a file of the user's data folder"


def test_rerun_refuses_to_delete_a_note_added_to_an_earlier_run(twin, tmp_path):
    from imubio.run import runner

    lab = _copy(twin, tmp_path)
    out = runner.run_study(lab / "study.toml", tmp_path / "run", progress=False, notebooks=False)
    assert (out / runner.RUN_MANIFEST).is_file()
    runner.run_study(lab / "study.toml", out, progress=False, notebooks=False)  # unchanged: replaced
    (out / "my_notes.txt").write_text("subject 3 wore the strap loose")
    with pytest.raises(runner.RunError, match=r"'my_notes\.txt', which imubio run did not write"):
        runner.run_study(lab / "study.toml", out, progress=False, notebooks=False)
    assert (out / "my_notes.txt").read_text() == "subject 3 wore the strap loose"
    (out / "my_notes.txt").unlink()
    (out / "trials.csv").write_text("edited by hand\n")
    with pytest.raises(runner.RunError, match=r"'trials\.csv', which was changed after imubio run wrote it"):
        runner.run_study(lab / "study.toml", out, progress=False, notebooks=False)
    assert (out / "trials.csv").read_text() == "edited by hand\n"


def test_cohort_refuses_a_run_folder_and_a_folder_of_other_files(twin, tmp_path):
    from imubio.run import cohort, runner

    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "cohort.csv").write_text("subject,trial\n")
    with pytest.raises(runner.RunError, match=r"'cohort\.csv' and 0 more"):
        cohort.run_cohort([twin], tmp_path / "mine", progress=False)
    assert (tmp_path / "mine" / "cohort.csv").read_text() == "subject,trial\n"
    lab = _copy(twin, tmp_path)
    out = runner.run_study(lab / "study.toml", tmp_path / "run", progress=False, notebooks=False)
    with pytest.raises(runner.RunError, match="written by imubio run, not by imubio cohort"):
        cohort.run_cohort([lab], out, progress=False)


# ----------------------------------------------------------------------------- C3D (issue 23.7)
def test_c3d_point_units_cut_to_mete_read_as_metres_with_a_warning(tmp_path):
    from imubio.errors import C3DError, C3DWarning
    from tests.c3d_forge import forge_c3d, make_trial, replace_param

    trial = make_trial(np.random.default_rng(2307), gap=0.0)
    path = tmp_path / "sample15_FP1.c3d"  # c3d.org sample15 stores 'mete' for metres
    path.write_bytes(forge_c3d(trial, units="m",
                               params_hook=lambda w: replace_param(w, "POINT", "UNITS", w.string("mete"))))
    with pytest.warns(C3DWarning, match=r"POINT:UNITS is 'mete', read as meters") as caught:
        back = read_c3d(path)
    assert str(path) in str(caught[0].message)
    np.testing.assert_allclose(back.points, trial.points, atol=1e-6)  # metres, not millimetres
    path.write_bytes(forge_c3d(trial, units="m",
                               params_hook=lambda w: replace_param(w, "POINT", "UNITS", w.string("me"))))
    with pytest.raises(C3DError, match=r"sample15_FP1\.c3d: POINT:UNITS is 'me'"):
        read_c3d(path)  # too short to tell


def test_c3d_analog_offset_stored_as_float_is_subtracted_as_stored(tmp_path):
    # c3d.org sample13 (PhoeniX): ANALOG:OFFSET as float32 where the specification has
    # 16-bit integers. The analog value is (raw - OFFSET) * SCALE * GEN_SCALE with the
    # number stored; rounding it would move channel 0 by 0.4 * SCALE.
    from imubio.errors import C3DWarning
    from tests.c3d_forge import forge_c3d, make_trial, replace_param

    trial = make_trial(np.random.default_rng(2313), gap=0.0)
    scale, offsets = 0.002, np.array([2047.6, 2048.0, -3.25])
    raw = np.random.default_rng(1).integers(0, 4096, size=trial.analogs.shape)
    trial = dataclasses.replace(trial, analogs=raw * scale)
    path = tmp_path / "golfswing.c3d"
    path.write_bytes(forge_c3d(trial, integer_scale=0.1, analog_scale=scale, params_hook=lambda w: replace_param(
        w, "ANALOG", "OFFSET", w.floats(offsets))))
    with pytest.warns(C3DWarning, match="ANALOG:OFFSET is stored as floating point") as caught:
        back = read_c3d(path)
    assert str(path) in str(caught[0].message)
    scale32 = float(np.float32(scale))
    np.testing.assert_allclose(back.analogs, (raw - offsets.astype(np.float32)) * scale32, rtol=0, atol=1e-9)
    assert abs(back.analogs[:, 0] - (raw[:, 0] - 2048) * scale32).min() > 0.3 * scale  # not rounded


def test_a_unit_on_the_wrong_segment_is_named_with_what_the_chain_warned(tmp_path):
    # the knee session's thigh study reading the shank unit's channels (and its calibration):
    # the data overlap in time, but the gyro follows no trial's markers. The error says that,
    # names the likely causes, and carries the warnings that said why (the poses' residuals)
    knee = Path(__file__).resolve().parents[1] / "data" / "knee"
    text = (knee / "study.toml").read_text()
    for a, b in (('["IMU_AX", "IMU_AY", "IMU_AZ"]', '["SHK_AX", "SHK_AY", "SHK_AZ"]'),
                 ('["IMU_GX", "IMU_GY", "IMU_GZ"]', '["SHK_GX", "SHK_GY", "SHK_GZ"]'),
                 ('files = ["characterisation.c3d"]', 'files = ["characterisation_shank.c3d"]'),
                 ('ground_truth = "truth/truth.json"', '')):
        assert a in text
        text = text.replace(a, b)
    for c3d in knee.glob("*.c3d"):
        (tmp_path / c3d.name).symlink_to(c3d)
    (tmp_path / "study.toml").write_text(text)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with pytest.raises(DegenerateInputError) as caught:
            pipeline.run(load_study(tmp_path / "study.toml"))
    text = str(caught.value)
    assert "overlap in time in 4 sit-to-stand trial(s)" in text and "in none does the gyro follow" in text
    assert "another segment" in text and "another unit's" in text and "max_delay_s" in text
    assert "before this, the chain warned:" in text and "eq. 1–5 leave residuals" in text


# ------------------------------------------------- issue 32: every segment's anatomy checked
KNEE = Path(__file__).resolve().parents[1] / "data" / "knee"
_SHANK_RIGHT = ('lateral_malleolus = "RLM", medial_malleolus = "RMM", lateral_condyle = "RLTC", '
                'medial_condyle = "RMTC"')


def _knee_copy(tmp_path: Path, name: str, edit) -> Path:
    """The twin's knee session (its C3Ds linked, never copied or written) with the study file ``name``
    passed through ``edit`` and its ground truth left out (a lab's study has none)."""
    for c3d in KNEE.glob("*.c3d"):
        (tmp_path / c3d.name).symlink_to(c3d)
    text = re.sub(r'(?m)^ground_truth = .*$', "", (KNEE / name).read_text())
    path = tmp_path / name
    path.write_text(edit(text))
    return path


def _sensor_run(path: Path, sensor: str | None = None):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pipeline.run(load_study(path, sensor=sensor))
    return caught


@pytest.mark.parametrize("sensor", ["thigh", "shank"])
def test_knee_session_as_generated_raises_no_anatomy_warning(tmp_path, sensor):
    caught = _sensor_run(_knee_copy(tmp_path, "study_knee.toml", lambda t: t), sensor)
    assert not _of(caught, AnatomyWarning) and not _of(caught, DataQualityWarning), caught


def test_shank_condyles_and_malleoli_swapped_is_named_by_the_shank_chain(tmp_path):
    # the shank's y_B then runs from the condyles down to the malleoli: ~160° from up in every trial
    # (the true shank: 8–10° in standing), where the cut-off is 45°
    assert _SHANK_RIGHT in (KNEE / "study_shank.toml").read_text()
    path = _knee_copy(tmp_path, "study_shank.toml", lambda t: t.replace(_SHANK_RIGHT, (
        'lateral_malleolus = "RLTC", medial_malleolus = "RMTC", lateral_condyle = "RLM", medial_condyle = "RMM"')))
    (message,) = _of(_sensor_run(path), AnatomyWarning)
    assert "'right shank' (shank)" in message and "never comes within 45° of up" in message
    assert "condyles and malleoli are swapped" in message and "'RLTC'" in message and "'RLM'" in message
    assert "sts_natural_1" in message


@pytest.mark.parametrize("which, edit", [
    ("both sides left", lambda t: t.replace('side = "right"', 'side = "left"')),
    ("lateral and medial swapped", lambda t: _swap(_swap(t, '"RLM"', '"RMM"'), '"RLTC"', '"RMTC"')),
])
def test_mirrored_shank_in_a_knee_session_is_named(tmp_path, which, edit):
    # mirrored, the shank's x_B and z_B turn round its long axis, which stays up: only the sense of
    # the turn back from its lean over the feet gives it away (the twin: cosine with +z_B 0.73–0.89
    # per trial; mirrored −0.73 to −0.89, where the cut-off is −0.5)
    path = _knee_copy(tmp_path, "study_knee.toml", edit)
    (message,) = _of(_sensor_run(path, "shank"), AnatomyWarning)
    assert "'right shank' (shank): the segment frame is mirrored" in message
    assert "sts_fast_1" in message and "segment.side" in message and "'RLM'" in message
    if which == "both sides left":  # the thigh says so for itself, as before
        (thigh,) = _of(_sensor_run(path, "thigh"), AnatomyWarning)
        assert "'right thigh'" in thigh and "mirrored" in thigh


def _frames(yaw_deg: float, tilt_deg: np.ndarray) -> np.ndarray:
    """ISB frames (x anterior, y up, z right) of a segment facing lab heading ``yaw_deg`` (lab z up),
    tilted forward by ``tilt_deg`` (shape (N,)) about its z: shape (N, 3, 3)."""
    from scipy.spatial.transform import Rotation

    face = Rotation.from_euler("z", yaw_deg, degrees=True) * Rotation.from_matrix(
        [[1, 0, 0], [0, 0, -1], [0, 1, 0]])  # B's x, y, z along lab x, z, −y
    return (face * Rotation.from_euler("z", -np.asarray(tilt_deg)[:, None], degrees=True)).as_matrix()


@pytest.mark.parametrize("kind", ["foot", "pelvis"])
def test_foot_and_pelvis_upside_down_are_named_and_upright_pass(kind):
    # a flat foot or an upright pelvis raises nothing; turned over (a foot's side wrong, a pelvis'
    # right and left ASIS swapped: y_B = z_B × x_B flips with z_B) the warning names the segment
    from imubio.chains import checks
    from imubio.study import LANDMARKS, SegmentSpec

    seg = SegmentSpec(name=f"right {kind}", side="right", cluster=(), kind=kind,
                      landmarks={r: r.upper() for r in LANDMARKS[kind]})
    tilt = 15.0 * np.sin(np.linspace(0, np.pi, 200))   # a pelvis' lean in a rise, a foot's roll
    upright = {"walk_1": _frames(30.0, tilt)}
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        checks.anatomy_from_motion(seg, upright, np.array([0.0, 0.0, 1.0]))
    over = {n: R @ np.diag([1.0, -1.0, -1.0]) for n, R in upright.items()}
    with pytest.warns(AnatomyWarning, match=f"'right {kind}' \\({kind}\\): its long axis y_B .* never comes") as w:
        checks.anatomy_from_motion(seg, over, np.array([0.0, 0.0, 1.0]))
    assert "walk_1" in str(w[0].message) and ("HEEL" in str(w[0].message) or "RIGHT_ASIS" in str(w[0].message))


# ------------------------------------------------- issue 32: a trial paired with another's files
FOUR = TwinConfig.small(imu_source="csv", n_poses=5, seed=3232, natural_rise_s=(1.8, 2.0, 2.3), fast_rise_s=(0.9,))


@pytest.fixture(scope="module")
def four_trials(tmp_path_factory):
    root = tmp_path_factory.mktemp("bad_input_four")
    generate(root, FOUR, progress=False)
    return root


def test_trials_paired_with_each_others_imu_files_are_named_and_left_out(four_trials, tmp_path):
    # natural rises 1 and 2 with their IMU files exchanged: each follows its markers at zero delay
    # (two rises of one subject), but its own lag is 96 and −81 ms where the others' are 7.0–8.2 ms
    # (floor 10 ms, window ±50 ms), so both are named and sit out: the study's delay is then the
    # other two trials' alone
    _, caught = _run(four_trials)
    assert not _of(caught, DataQualityWarning), caught
    root = _copy(four_trials, tmp_path, lambda t: _swap(t, '"sts_natural_1_imu.csv"', '"sts_natural_2_imu.csv"'))
    result, caught = _run(root)
    dragged = [m for m in _of(caught, DataQualityWarning) if "drags the study's delay" in m]
    assert sorted(re.search(r"trial '(\w+)'", m).group(1) for m in dragged) == ["sts_natural_1", "sts_natural_2"]
    assert all("another trial's" in m and "sits out of the delay" in m and "sit_to_stand.files" in m for m in dragged)
    text = (root / "study.toml").read_text()
    two = re.sub(r'\{ c3d = "sts_natural_[12].c3d", csv = "sts_natural_[12]_imu.csv" \}, ', "", text)
    assert two.count("sts_natural") == 2, two
    # the same marker cut-off (residual analysis would choose it over these two trials alone)
    cutoff = f"[filters]\nmarker_cutoff_hz = {result.marker_cutoff_hz!r}"
    (root / "study.toml").write_text(two.replace("[filters]", cutoff))
    alone, _ = _run(root)
    assert result.delay_gyro_s == pytest.approx(alone.delay_gyro_s, abs=1e-9)


def test_a_slow_and_a_fast_rise_exchanged_are_told_from_a_broken_channel(four_trials, tmp_path):
    # natural rise 2 and the fast rise exchanged: their gyro does not follow the markers at all
    # (RMS difference ≥ the motion), and the warning names another trial's file among the causes
    root = _copy(four_trials, tmp_path, lambda t: _swap(t, '"sts_natural_2_imu.csv"', '"sts_fast_1_imu.csv"'))
    _, caught = _run(root)
    named = [m for m in _of(caught, DataQualityWarning) if "does not follow the markers" in m]
    assert {"sts_natural_2", "sts_fast_1"} <= {re.search(r"trial '(\w+)'", m).group(1) for m in named}
    assert all("another trial's" in m for m in named)


# ------------------------------------------------- issue 32: the gyro's units from the turns
@pytest.mark.parametrize("logged, given, says", [
    ("deg/s", 'units = "SI"', 'set imu.gyro_units = "deg/s"'),
    ("rad/s", 'accel_units = "m/s^2"\ngyro_units = "deg/s"', 'set imu.gyro_units = "rad/s"'),
])
def test_gyro_units_wrong_are_named_from_the_turns(twin, tmp_path, logged, given, says):
    # the static set's IMU converted to m/s² and the gyro to `logged`; read in the other gyro unit,
    # each 360° turn integrates to 57.3 times (or 1/57.3 of) its angle (within 25 %: the
    # accelerometer's check's band), where "0 usable turns" said nothing of units; as logged, it runs
    from imubio import sensor

    root = _copy(twin, tmp_path)
    study = load_study(root / "study.toml")
    per = np.degrees(1.0) if logged == "deg/s" else 1.0
    for labels, spec, f in ((study.imu.accel_channels, sensor.ADXL203, 1.0),
                            (study.imu.gyro_channels, sensor.ADXRS150, per)):
        _edit_csvs(root, "characterisation_imu.csv", lambda t, labels=labels, spec=spec, f=f: t.assign(
            **{lab: f * (t[lab] - spec.nominal_zero) / spec.nominal_sensitivity for lab in labels}))
    text = (root / "study.toml").read_text()
    (root / "wrong.toml").write_text(text.replace('units = "V"', given))
    (root / "right.toml").write_text(text.replace('units = "V"', f'accel_units = "m/s^2"\ngyro_units = "{logged}"'))
    pipeline.characterise_sensor(load_study(root / "right.toml"))
    with pytest.raises(StudyError, match=re.escape(says)) as err:
        pipeline.characterise_sensor(load_study(root / "wrong.toml"))
    ratio = float(re.search(r", ([\d.e+-]+) times characterisation.turn_angle_deg", str(err.value)).group(1))
    assert 0.75 < ratio / (np.degrees(1.0) if logged == "deg/s" else np.radians(1.0)) < 1.25


# ------------------------------------------------- issue 32: the smaller points
def test_a_missing_study_file_given_as_an_argument_is_not_blamed_on_imubio_study(tmp_path, monkeypatch, capsys):
    from imubio.__main__ import main

    monkeypatch.delenv("IMUBIO_STUDY", raising=False)
    (tmp_path / "study.toml").write_text("")
    assert main(["run", str(tmp_path / "nope.toml"), "--out", str(tmp_path / "out")]) == 2
    err = capsys.readouterr().err
    assert "nope.toml' does not exist" in err and "holds study.toml" in err and "IMUBIO_STUDY" not in err
    monkeypatch.setenv("IMUBIO_STUDY", str(tmp_path / "nope.toml"))
    with pytest.raises(StudyError, match=r"\(IMUBIO_STUDY\) does not exist"):
        load_study()
    assert not (tmp_path / "out").exists()


@pytest.mark.parametrize("args", [["run", "STUDY", "--jobs", "0"], ["cohort", "STUDY", "--workers", "0"],
                                  ["run", "STUDY", "--jobs", "-2"]])
def test_zero_jobs_or_workers_are_refused_before_anything_runs(tmp_path, capsys, args):
    from imubio.__main__ import main

    study = tmp_path / "study.toml"
    study.write_text("")
    with pytest.raises(SystemExit) as code:
        main([str(study) if a == "STUDY" else a for a in args] + ["--out", str(tmp_path / "out")])
    assert code.value.code == 2 and "fewer than 1" in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_out_a_symlink_to_a_folder_is_named_as_a_link(tmp_path):
    from imubio.files.run_folders import RunError, check_target

    (tmp_path / "real").mkdir()
    (tmp_path / "link").symlink_to(tmp_path / "real")
    with pytest.raises(RunError, match="is a symbolic link") as err:
        check_target(tmp_path / "link")
    assert str(tmp_path / "real") in str(err.value) and "is a file" not in str(err.value)
    (tmp_path / "file").write_text("x")
    with pytest.raises(RunError, match="is a file, not a folder"):
        check_target(tmp_path / "file")
