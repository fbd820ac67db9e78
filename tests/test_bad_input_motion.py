"""Wrong studies and odd data on the path aligned from motion (issue 23): each ends in a
message that names the trial or file and the real cause, never in a crash deep inside, a
silently wrong number or advice about a parameter no study has.

Every case starts from BROAD trials 24 and 07 (an HDF5 IMU file and a CSV pose table
each; ``data/real/broad``), copied, and edits the study file or the recordings the way a
lab gets them wrong, then runs the chain through ``motion.run``.
"""

from __future__ import annotations

import shutil
import warnings
from pathlib import Path

import h5py
import numpy as np
import pandas as pd
import pytest

from imubio.chains import motion, pipeline
from imubio.errors import DegenerateInputError, StudyError, TableError
from imubio.study import load_study

BROAD = Path(__file__).resolve().parents[1] / "data" / "real" / "broad"
TRIAL = "24_disturbed_tapping_A"
POSE, IMU = f"{TRIAL}_pose.csv", f"{TRIAL}_imu.h5"


@pytest.fixture
def lab(tmp_path) -> Path:
    dest = tmp_path / "broad"
    shutil.copytree(BROAD, dest)
    return dest


def _study(lab: Path, edit=None) -> Path:
    path = lab / "study_24.toml"
    if edit is not None:
        text = path.read_text()
        new = edit(text)
        assert new != text, "the edit changed nothing"
        path.write_text(new)
    return path


def _run(path: Path):
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        result = motion.run(load_study(path))
    return result, caught


def _edit_hdf5(path: Path, dataset: str, edit) -> None:
    with h5py.File(path, "r+") as f:
        data = edit(np.array(f[dataset]))
        del f[dataset]
        f.create_dataset(dataset, data=data)


def _edit_pose(path: Path, edit) -> None:
    table = edit(pd.read_csv(path))
    table.to_csv(path, index=False, float_format="%.10g")


def test_broad_trials_pass_every_motion_check():
    for name in ("study_24.toml", "study_07.toml"):
        result, caught = _run(BROAD / name)
        assert not caught and result.warnings == (), [str(w.message) for w in caught]


def test_lag_scan_by_cross_correlation_matches_the_loop_over_lags():
    """motion_matches scans ±1 s of lags by FFT correlation; the loop (one np.interp a lag) is
    the reference: the same pairs, so the same r to rounding, with gaps and at the edges."""
    from imubio import motion_checks

    study = load_study(BROAD / "study_24.toml")
    rec = study.trials[0]
    imu, seg = motion.imu_rates(study, rec), motion.segment_orientation(study, rec)
    m_ref, m_imu = np.linalg.norm(seg.omega_B, axis=1), np.linalg.norm(imu.omega_S, axis=1)
    m_ref[500:800] = np.nan  # a dropout of the rigid body
    step = 1.0 / seg.fs
    lags = np.arange(-1.0, 1.0 + 0.5 * step, step)
    for shift in (0.0, 0.31, -0.77):  # the IMU clock moved: pairs drop out at one end
        loop = motion_checks.lag_scan(seg.time, m_ref, imu.time + shift, m_imu, lags)
        fast = motion_checks._lag_scan_uniform(seg.time, m_ref, imu.time + shift, m_imu, lags)
        assert np.array_equal(np.isnan(loop), np.isnan(fast))
        assert np.nanmax(np.abs(loop - fast)) < 1e-9  # r of 8000 pairs: rounding is ~1e-12
        assert np.nanargmax(fast) == np.nanargmax(loop)
    # a clock that is not uniform is left to the loop
    jitter = seg.time + np.where(np.arange(seg.time.size) % 2, 1e-4, 0.0)
    assert motion_checks._lag_scan_uniform(jitter, m_ref, imu.time, m_imu, lags) is None


# --------------------------------------------------------------------- raw crashes (23.3)
@pytest.mark.parametrize("dataset, column, axis", [("imu_acc", 1, "y"), ("imu_acc", 2, "z"), ("imu_gyr", 0, "x")])
def test_nan_in_one_hdf5_imu_column_names_that_dataset_and_column(lab, dataset, column, axis):
    def edit(a):
        a[400:410, column] = np.nan
        return a

    _edit_hdf5(lab / IMU, dataset, edit)
    with pytest.raises(TableError) as info:
        _run(_study(lab))
    msg = str(info.value)
    assert IMU in msg and f"dataset {dataset!r} column {axis}" in msg and "10 empty or non-finite" in msg, msg
    assert "first at sample 400" in msg


def test_hdf5_imu_dataset_of_two_columns_is_named(lab):
    _edit_hdf5(lab / IMU, "imu_gyr", lambda a: a[:, :2])
    with pytest.raises(TableError, match=r"dataset 'imu_gyr' has shape \(8571, 2\); expected \(N, 3\)") as info:
        _run(_study(lab))
    assert IMU in str(info.value)


def test_transposed_hdf5_dataset_is_called_transposed(lab):
    _edit_hdf5(lab / IMU, "imu_gyr", lambda a: a.T)
    with pytest.raises(TableError, match=r"'imu_gyr' \(3, 8571\)\): 'imu_gyr' looks stored transposed") as info:
        _run(_study(lab))
    assert "different rates" not in str(info.value) and IMU in str(info.value)


# ------------------------------------------------------------------- motion checks (23.2)
def test_recording_without_motion_is_refused(lab):
    _edit_hdf5(lab / IMU, "imu_gyr", lambda a: np.random.default_rng(3).normal(0, 0.003, a.shape))
    _edit_pose(lab / POSE, lambda t: t.assign(qw=1.0, qx=0.0, qy=0.0, qz=0.0))
    with pytest.raises(DegenerateInputError, match="the segment hardly turns") as info:
        _run(_study(lab))
    assert TRIAL in str(info.value) and "static recording" in str(info.value)


def test_lag_outside_max_delay_is_refused_naming_the_key(lab):
    # The IMU's clock 0.3 s behind, the search ±0.05 s: before, a lag inside the window was
    # reported as if it were right, or the library's "widen max_lag_s"
    _edit_pose(lab / POSE, lambda t: t.assign(time_s=t.time_s - 0.3))
    with pytest.raises(StudyError, match=r"best 30\d ms apart.*set filters\.max_delay_s to at least 0\.5 s") as info:
        _run(_study(lab))
    assert TRIAL in str(info.value) and "max_lag_s" not in str(info.value)
    result, caught = _run(_study(lab, lambda t: t.replace("max_delay_s = 0.05", "max_delay_s = 0.5")))
    assert abs(result.alignments[TRIAL].lag_s - (0.3 + 0.0042)) < 1e-3 and not caught


def test_pose_file_of_another_trial_is_refused(lab):
    path = _study(lab, lambda t: t.replace(f'pose = "{POSE}"', 'pose = "07_undisturbed_fast_rotation_B_pose.csv"'))
    with pytest.raises(StudyError, match="not of one recording") as info:
        _run(path)
    msg = str(info.value)
    assert TRIAL in msg and "07_undisturbed_fast_rotation_B_pose.csv" in msg and "max_lag_s" not in msg


def test_gyro_in_degrees_declared_radians_is_named(lab):
    _edit_hdf5(lab / IMU, "imu_gyr", np.degrees)
    with pytest.raises(StudyError, match=r"gyro reads 57\.\d times the optical.*imu\.gyro_units = \"deg/s\"") as info:
        _run(_study(lab))
    assert TRIAL in str(info.value)


def test_gyro_in_radians_declared_degrees_is_named(lab):
    path = _study(lab, lambda t: t.replace('gyro_units = "rad/s"', 'gyro_units = "deg/s"'))
    with pytest.raises(StudyError, match=r"imu\.gyro_units = \"rad/s\""):
        _run(path)


def test_quaternions_scalar_last_read_as_scalar_first_are_named(lab):
    _edit_pose(lab / POSE, lambda t: t.assign(qw=t.qx, qx=t.qy, qy=t.qz, qz=t.qw))
    with pytest.raises(StudyError, match=r"scalar last.*set optical\.scalar_last = true") as info:
        _run(_study(lab))
    assert TRIAL in str(info.value)
    result, caught = _run(_study(lab, lambda t: t.replace('position_columns', 'scalar_last = true\nposition_columns')))
    assert result.alignment_table().loc[TRIAL, "R_B_S angle [°]"] < 1.0  # as the file read right


@pytest.mark.parametrize("edit", [lambda a: a[:, [1, 0, 2]], lambda a: a * [1, 1, -1]],
                         ids=["two axes swapped", "one axis flipped"])
def test_left_handed_gyro_is_refused(lab, edit):
    _edit_hdf5(lab / IMU, "imu_gyr", edit)
    with pytest.raises(StudyError, match="left-handed") as info:
        _run(_study(lab))
    assert TRIAL in str(info.value) and "imu.gyro_channels" in str(info.value)


def test_accelerometer_in_g_declared_m_per_s2_is_named(lab):
    _edit_hdf5(lab / IMU, "imu_acc", lambda a: a / 9.80665)
    with pytest.raises(StudyError, match=r"median \|f\| over the trial is 1\.0\d m/s².*imu\.accel_units = \"g\"") \
            as info:
        _run(_study(lab))
    assert TRIAL in str(info.value) and IMU in str(info.value)


def test_dead_gyro_channel_on_the_motion_path_is_named(lab):
    def edit(a):
        a[:, 2] = 0.0125
        return a

    _edit_hdf5(lab / IMU, "imu_gyr", edit)
    try:
        _, caught = _run(_study(lab))
    except StudyError as err:  # a dead axis may also leave no rotation that fits
        pytest.fail(f"refused instead of naming the dead channel: {err}")
    dead = [str(w.message) for w in caught if "do not change at all" in str(w.message)]
    assert dead and "gyro z" in dead[0] and TRIAL in dead[0], [str(w.message) for w in caught]


# ------------------------------------------------------------------ misleading messages (23.4)
def test_two_trials_sharing_one_pose_file_is_a_study_error(lab):
    entry = f'{{ hdf5 = "07_undisturbed_fast_rotation_B_imu.h5", pose = "{POSE}", name = "07" }}'
    path = _study(lab, lambda t: t.replace('name = "24_disturbed_tapping_A" }]',
                                           f'name = "24_disturbed_tapping_A" }}, {entry}]'))
    with pytest.raises(StudyError, match=f"lists {POSE} twice .*pose file of entries 1 and 2"):
        load_study(path)


def test_pose_time_in_ms_declared_seconds_says_ms(lab):
    _edit_pose(lab / POSE, lambda t: t.assign(time_s=t.time_s * 1000))
    with pytest.raises(StudyError, match=r"optical time runs 1e\+03 times as long.*time_unit = \"ms\" under "
                                         r"\[optical\.layout\]") as info:
        _run(_study(lab))
    assert "hardly overlap" not in str(info.value) and TRIAL in str(info.value)


def test_all_nan_pose_says_the_body_was_never_seen(lab):
    _edit_pose(lab / POSE, lambda t: t.assign(qw=np.nan, qx=np.nan, qy=np.nan, qz=np.nan))
    with pytest.raises(DegenerateInputError, match="never seen") as info:
        _run(_study(lab))
    assert POSE in str(info.value) and "no finite samples" not in str(info.value)


def test_short_trial_names_the_trial_and_no_library_parameter(lab):
    # 1.6 s of motion: too short for the block bootstrap of R_B_S's uncertainty
    _edit_hdf5(lab / IMU, "imu_gyr", lambda a: a[2000:2460])
    _edit_hdf5(lab / IMU, "imu_acc", lambda a: a[2000:2460])
    _edit_hdf5(lab / IMU, "imu_mag", lambda a: a[2000:2460])
    _edit_hdf5(lab / IMU, "movement", lambda a: a[2000:2460])
    _edit_pose(lab / POSE, lambda t: t.iloc[2000:2460].assign(time_s=lambda d: d.time_s - d.time_s.iloc[0]))
    with pytest.raises(DegenerateInputError) as info:
        _run(_study(lab))
    msg = str(info.value)
    assert TRIAL in msg and POSE in msg, msg
    assert "block_s" not in msg and "max_lag_s" not in msg, msg


# ------------------------------------------------------------------------- cohorts (23.3, 23.5)
@pytest.mark.slow
def test_cohort_of_studies_aligned_from_motion_writes_its_table(tmp_path):
    from imubio.run import cohort

    out = cohort.run_cohort([BROAD / "study_24.toml", BROAD / "study_07.toml"], tmp_path / "c", workers=2,
                            progress=False)
    table = pd.read_csv(out / "cohort.csv")
    # one row a trial (the four stages stay in each subject's results.json)
    assert sorted(table["trial"]) == ["07_undisturbed_fast_rotation_B", TRIAL]
    assert set(table["alignment"]) == {"motion"}
    assert not list(out.glob("06_*.ipynb"))


@pytest.mark.slow
def test_cohort_mixing_motion_and_static_pose_studies_counts_each_trial_once(tmp_path):
    from imubio.run import cohort

    twin = BROAD.parents[1] / "study.toml"  # the suite's twin: static poses, four trials
    out = cohort.run_cohort([twin, BROAD / "study_24.toml"], tmp_path / "c", notebooks=False, progress=False)
    table = pd.read_csv(out / "cohort.csv")
    assert table.groupby("alignment").size().to_dict() == {"motion": 1, "static_poses": 4}
    # notebook 06 runs on the mixed table: the Bland–Altman counts the unclipped trials once each
    nb = (out / "06_cohort.ipynb").read_text(encoding="utf-8")
    limits = cohort.bland_altman_peaks(table)
    assert limits["trials"] == int((table["saturated_samples"].fillna(0) == 0).sum()) and "trials" in nb


def test_cohort_same_study_twice_is_refused(tmp_path):
    from imubio.errors import ImubioError
    from imubio.run import cohort

    with pytest.raises(ImubioError, match="study_24.toml is given twice"):
        cohort.run_cohort([BROAD / "study_24.toml", BROAD / ".." / "broad" / "study_24.toml"], tmp_path / "c",
                          progress=False)


def test_cohort_subject_failing_outside_imubio_is_a_message_not_a_crash(monkeypatch, tmp_path):
    # under --keep-going a bug's exception in one subject must not end the cohort with a traceback
    from imubio.run import cohort, runner

    def broken(*args, **kwargs):
        raise KeyError("imu_gyr")

    monkeypatch.setattr(runner, "run_study", broken)
    doc = cohort._run_one("s1", str(BROAD / "study_24.toml"), str(tmp_path / "s1"), False)
    assert doc["error"].startswith("KeyError: 'imu_gyr'") and "please report" in doc["error"]


# ----------------------------------------------------------------------- silent shifts (23.5)
def test_optical_dropouts_do_not_move_the_automatic_low_pass(lab):
    # one lost frame every 1.75 s: residual analysis on the longest gap-free stretch went
    # from 8.7 Hz to 1.8 Hz; pooled over every stretch it stays within the grid's step
    full = motion.run(load_study(_study(lab))).cutoff_hz[TRIAL]
    step = int(round(1.75 * 285.714))
    _edit_pose(lab / POSE, lambda t: t.assign(**{c: t[c].mask(t.index % step == step - 1)
                                                for c in ("qw", "qx", "qy", "qz")}))
    result, _ = _run(_study(lab))
    assert abs(result.cutoff_hz[TRIAL] - full) < 0.5, (result.cutoff_hz[TRIAL], full)


# ---------------------------------------------------------------------- HDF5 pose files (23.4, 23.8)
def _pose_hdf5(lab: Path, rate_attribute: str = "sampling_rate", q_scale: float = 1.0) -> Path:
    table = pd.read_csv(lab / POSE)
    path = lab / f"{TRIAL}_pose.h5"
    with h5py.File(path, "w") as f:
        f.attrs[rate_attribute] = 285.7142857142857
        f.create_dataset("opt_quat", data=table[["qw", "qx", "qy", "qz"]].to_numpy() * q_scale)
        f.create_dataset("opt_pos", data=table[["x_m", "y_m", "z_m"]].to_numpy())
    return _study(lab, lambda t: t.replace(f'pose = "{POSE}"', f'pose = "{path.name}"')
                  .replace('quat_columns = ["qw", "qx", "qy", "qz"]', 'quat_columns = ["opt_quat"]')
                  .replace('position_columns = ["x_m", "y_m", "z_m"]', 'position_columns = ["opt_pos"]'))


def test_hdf5_pose_whose_rate_attribute_differs_from_the_imu_file_is_read_by_its_own_key(lab):
    path = _pose_hdf5(lab, rate_attribute="fs")
    with pytest.raises(TableError, match=r"no attribute 'sampling_rate' .*optical\.rate_attribute") as info:
        _run(path)
    assert f"{TRIAL}_pose.h5" in str(info.value)
    text = path.read_text().replace('position_unit = "m"', 'position_unit = "m"\nrate_attribute = "fs"')
    path.write_text(text)
    result, caught = _run(path)
    assert abs(result.alignments[TRIAL].lag_s - 0.0042) < 5e-4 and not caught


def test_hdf5_quaternions_far_from_unit_norm_are_a_table_error_not_csv(lab):
    from imubio.errors import CSVError

    with pytest.raises(TableError, match=r"quaternion columns \(opt_quat\) have norm 2") as info:
        _run(_pose_hdf5(lab, q_scale=2.0))
    assert not isinstance(info.value, CSVError) and f"{TRIAL}_pose.h5" in str(info.value)


@pytest.mark.parametrize("unit, scale, says", [("m", 1.0, "millimetres read as metres"),
                                              ("mm", 1e-3, "metres read as millimetres")])
def test_markers_in_the_wrong_length_unit_are_refused(tmp_path, unit, scale, says):
    # gaitmap's marker CSV (mm) declared as metres, and the same table written in metres but
    # declared as mm: a foot's markers 20 cm apart become 200 m or 0.2 mm, named before any number
    gaitmap = Path(__file__).resolve().parents[1] / "data" / "real" / "gaitmap"
    lines = (gaitmap / "mocap.csv").read_text().splitlines()
    rows = [",".join([r.split(",")[0]] + [repr(float(v) * scale) if v else "" for v in r.split(",")[1:]])
            for r in lines[2:]]
    (tmp_path / "mocap.csv").write_text("\n".join(lines[:2] + rows) + "\n")
    shutil.copy(gaitmap / "imu.csv", tmp_path / "imu.csv")
    text = (gaitmap / "study_left_foot_csv.toml").read_text()
    assert 'position_unit = "mm"' in text
    (tmp_path / "study.toml").write_text(text.replace('position_unit = "mm"', f'position_unit = "{unit}"'))
    with pytest.raises(StudyError, match=says):
        pipeline.run(load_study(tmp_path / "study.toml"))


@pytest.mark.parametrize("edit", [
    lambda t: t.replace('side = "left"', 'side = "right"'),
    lambda t: t.replace('toe = "L_TOE"', 'toe = "@"').replace('heel = "L_FCC"', 'heel = "L_TOE"')
    .replace('"@"', '"L_FCC"'),
])
def test_a_foot_turned_over_by_its_side_or_labels_is_named(tmp_path, edit):
    # gaitmap's left foot, walking: y_B (the sole's normal) within 0.3–1.5° of up in stance, as
    # recorded; with the side wrong or heel and toe swapped, y_B = z_B × x_B flips, and the foot's
    # most upright moment is its toe-off pitch upside down (109°), where the cut-off is 45°
    from imubio.errors import AnatomyWarning

    gaitmap = Path(__file__).resolve().parents[1] / "data" / "real" / "gaitmap"
    for name in ("mocap.c3d", "imu.csv"):
        (tmp_path / name).symlink_to(gaitmap / name)
    text = (gaitmap / "study_left_foot.toml").read_text()
    for study, given in (("as_recorded.toml", text), ("wrong.toml", edit(text))):
        (tmp_path / study).write_text(given)
    with warnings.catch_warnings():
        warnings.simplefilter("error", AnatomyWarning)
        pipeline.run(load_study(tmp_path / "as_recorded.toml"))
    says = r"'left foot' \(foot\): its long axis y_B .* never comes within 45° of up"
    with pytest.warns(AnatomyWarning, match=says) as w:
        pipeline.run(load_study(tmp_path / "wrong.toml"))
    assert "walking" in str(w[0].message) and "segment.side" in str(w[0].message)


def test_a_marker_never_seen_is_named_by_label(tmp_path):
    # gaitmap's left FM5 emptied throughout its marker table: the frame needs it, and the error
    # names it (the cluster's reference said "marker(s) [2] (0-based) ... in the static stretch")
    gaitmap = Path(__file__).resolve().parents[1] / "data" / "real" / "gaitmap"
    lines = (gaitmap / "mocap.csv").read_text().splitlines()
    empty = [i for i, h in enumerate(lines[0].split(",")) if h == "L_FM5"]
    assert len(empty) == 3
    rows = [",".join("" if i in empty else c for i, c in enumerate(r.split(","))) for r in lines[2:]]
    (tmp_path / "mocap.csv").write_text("\n".join(lines[:2] + rows) + "\n")
    (tmp_path / "imu.csv").symlink_to(gaitmap / "imu.csv")
    (tmp_path / "study.toml").write_text((gaitmap / "study_left_foot_csv.toml").read_text())
    says = r"marker\(s\) \['L_FM5'\] \(segment.cluster\) are never seen"
    with pytest.raises(DegenerateInputError, match=says) as err:
        pipeline.run(load_study(tmp_path / "study.toml"))
    assert "mocap.csv" in str(err.value) and "'walking'" in str(err.value)
