"""The paper's chain on whole studies (imubio.chains.pipeline), beyond what the notebooks assert.

The notebooks check docs/goals.md's goals on the default study; these tests cover the
study-file options the default study does not use: a lever arm left for eq. 6 to fit,
and an IMU given in SI units instead of volts.
"""

import dataclasses
import shutil
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from imubio import rotations, sensor
from imubio.chains import pipeline, validation
from imubio.comparison import force_at
from imubio.errors import DegenerateGeometryWarning, DegenerateInputError, StudyError
from imubio.files.c3d import read_c3d, write_c3d
from imubio.study import load_study, recordings
from imubio.twin import TwinConfig, generate


def _chain(study):
    sensor_cal = pipeline.characterise_sensor(study)
    segment_cal = pipeline.calibrate_segment(study, sensor_cal)
    cutoff, _ = pipeline.choose_marker_cutoff(study)
    marker_trials = {r.name: pipeline.marker_kinematics(study, r, segment_cal, cutoff)
                     for r in study.sit_to_stand}
    imu_trials = {r.name: pipeline.imu_kinematics(study, r, sensor_cal, segment_cal, cutoff)
                  for r in study.sit_to_stand}
    return sensor_cal, segment_cal, cutoff, marker_trials, imu_trials


def test_lever_arm_fitted_by_eq6_is_as_good_as_a_tape():
    # With no lever arm in the study, eq. 6 is solved for it. The twin's study gives a
    # tape-measured one with σ = tape_error_sd_m per component; the fit must be within
    # 3σ of that tape on every component (the out-of-plane z_B component is the weakest:
    # only the few degrees of out-of-plane thigh rotation see it).
    study = load_study()
    truth = study.truth()
    no_tape = dataclasses.replace(study, imu=dataclasses.replace(study.imu, lever_arm_B=None))
    _, _, _, mks, iks = _chain(no_tape)
    _, delay_accel = pipeline.system_delays(no_tape, mks, iks)
    fitted, source = pipeline.lever_arm(no_tape, mks, iks, delay_accel)
    assert source.startswith("fitted")
    tape_sd = truth["config"]["tape_error_sd_m"]
    np.testing.assert_array_less(np.abs(fitted - truth["lever_arm_B_true_m"]), 3 * tape_sd)


def test_lever_arm_measured_in_study_carries_the_force_to_the_com():
    # The study's tape-measured lever arm is the one eq. 6 uses: the IMU's COM force in the
    # comparison is the sensor force carried along exactly that arm, and it agrees with the
    # markers' COM force better than the force at the sensor itself does.
    result = pipeline.run(load_study())
    np.testing.assert_array_equal(result.lever_arm_B, result.study.imu.lever_arm_B)
    name = next(iter(result.comparisons))
    c, ik = result.comparisons[name], result.imu[name]
    np.testing.assert_allclose(c.f_imu_B, force_at(ik, result.study.imu.lever_arm_B))
    at_com = np.sqrt(np.nanmean((c.f_imu_B - c.f_markers_B)[c.used] ** 2))
    at_sensor = np.sqrt(np.nanmean((ik.f_sensor_B - c.f_markers_B)[c.used] ** 2))
    assert at_com < 0.5 * at_sensor


@pytest.fixture(scope="module")
def si_study(tmp_path_factory):
    """A small twin whose IMU CSV files are rewritten in SI units (nominal conversion)."""
    root = tmp_path_factory.mktemp("si_study")
    generate(root, TwinConfig.small(imu_source="csv", seed=4242), progress=False)
    study = load_study(root / "study.toml")
    acc_spec, gyr_spec = sensor.ADXL203, sensor.ADXRS150
    for csv in sorted(root.glob("*_imu.csv")):
        table = pd.read_csv(csv)
        for labels, spec in ((study.imu.accel_channels, acc_spec), (study.imu.gyro_channels, gyr_spec)):
            for lab in labels:
                table[lab] = (table[lab] - spec.nominal_zero) / spec.nominal_sensitivity
        csv.unlink()
        table.to_csv(csv, index=False, float_format="%.9g")
    text = (root / "study.toml").read_text().replace('units = "V"', 'units = "SI"')
    (root / "study_si.toml").write_text(text)
    return load_study(root / "study_si.toml")


def test_imu_in_si_units_gives_the_same_calibration_goals(si_study):
    # A lab whose logger already converts to m/s² and rad/s: the same characterisation
    # (now on SI "raw" values) and eq. 1–5 must reach the same goals as in volts.
    assert si_study.imu.units == "SI"
    truth = si_study.truth()
    sensor_cal = pipeline.characterise_sensor(si_study)
    segment_cal = pipeline.calibrate_segment(si_study, sensor_cal)
    err = validation.rotation_error_deg(segment_cal.R_B_S, truth)
    assert err <= validation.GOALS["R_B_S_error_deg"]
    # rails restated in SI: the fast trial's gyro saturation is still found
    fast = [r for r in si_study.sit_to_stand if "fast" in r.name][0]
    ik = pipeline.imu_kinematics(si_study, fast, sensor_cal, segment_cal, 6.0)
    true_sat = validation.truth_series(si_study.truth_series_path(fast))["gyro_saturated"] > 0
    assert true_sat.any() and not (true_sat.to_numpy() & ~ik.saturated).any()


@pytest.fixture(scope="module")
def csv_twin(tmp_path_factory):
    """A small twin with the IMU in CSV files (5 poses, so the vertical can be estimated)."""
    root = tmp_path_factory.mktemp("csv_twin")
    generate(root, TwinConfig.small(imu_source="csv", n_poses=5, seed=5150), progress=False)
    return root


def _copy(root, tmp_path):
    dest = tmp_path / "study"
    shutil.copytree(root, dest)
    return dest


def test_lab_up_other_than_z(csv_twin, tmp_path):
    # A lab whose optical frame has y pointing down: every C3D rotated by +90° about x
    # (z → −y) and rewritten through imubio.files.c3d. Told lab_up = [0, -1, 0], eq. 1–5 give the
    # R_B_S they give in the original z-up lab (the rotated lab changes nothing physical; the
    # C3D's float32 coordinates allow a few thousandths of a degree); left at the default z,
    # the poses' residuals are far above noise and it warns.
    original = pipeline.calibrate_segment(load_study(csv_twin / "study.toml"),
                                          pipeline.characterise_sensor(load_study(csv_twin / "study.toml")))
    root = _copy(csv_twin, tmp_path)
    R_new_old = np.array([[1.0, 0, 0], [0, 0, -1.0], [0, 1.0, 0]])  # maps old lab coords to new
    for path in sorted(root.glob("*.c3d")):
        trial = read_c3d(path)
        rotated = dataclasses.replace(trial, points=trial.points @ R_new_old.T)
        write_c3d(path, rotated, overwrite=True)
    text = (root / "study.toml").read_text()
    (root / "study_up.toml").write_text(text.replace("[poses]", "[poses]\nlab_up = [0, -1, 0]"))
    told = load_study(root / "study_up.toml")
    sensor_cal = pipeline.characterise_sensor(told)
    with warnings.catch_warnings():
        warnings.simplefilter("error", DegenerateGeometryWarning)
        seg = pipeline.calibrate_segment(told, sensor_cal)
    assert np.degrees(rotations.rotation_angle(seg.R_B_S.T @ original.R_B_S)) < 0.01
    assert validation.rotation_error_deg(seg.R_B_S, told.truth()) <= 3 * seg.fit.predicted_error_deg
    np.testing.assert_allclose(seg.up_G, [0, -1, 0], atol=0.01)  # the 0.2° tilt stays in it
    untold = load_study(root / "study.toml")
    with pytest.warns(DegenerateGeometryWarning, match="lab_up"):
        pipeline.calibrate_segment(untold, sensor_cal, lab_vertical="given")


def _edit_first_csv(root, edit):
    csv = sorted(root.glob("sts_*_imu.csv"))[0]
    table = pd.read_csv(csv)
    table = edit(table)
    table.to_csv(csv, index=False, float_format="%.9g")
    return csv


@pytest.mark.parametrize("edit, message", [
    (lambda t: t.drop(index=range(400, 500)), "not uniform.*rows"),
    (lambda t: t.assign(**{t.columns[4]: t[t.columns[4]].mask(t.index == 300)}), "non-finite sample"),
])
def test_imu_csv_defects_are_named(csv_twin, tmp_path, edit, message):
    # Dropped rows (a gap in the IMU log) and an empty cell: each a StudyError naming the
    # file, instead of filters running over a hole or NaN spreading through the trial.
    root = _copy(csv_twin, tmp_path)
    csv = _edit_first_csv(root, edit)
    study = load_study(root / "study.toml")
    rec = [r for r in study.sit_to_stand if r.csv == csv.resolve()][0]
    with pytest.raises(StudyError, match=message) as err:
        recordings.load_imu(study.imu, rec)
    assert csv.name in str(err.value)


def test_imu_csv_rounded_clock_is_one_rate(csv_twin, tmp_path):
    # A logger that writes its clock rounded to 0.1 ms from an arbitrary start: each file's
    # rate comes out within RATE_TOLERANCE of the twin's true IMU rate, so the files count
    # as one rate and the chain's common_rate accepts them.
    root = _copy(csv_twin, tmp_path)
    for k, csv in enumerate(sorted(root.glob("*_imu.csv"))):
        table = pd.read_csv(csv)
        table["time_s"] = np.round(table["time_s"] + 12.3456 * k, 4)
        table.to_csv(csv, index=False, float_format="%.10g")
    study = load_study(root / "study.toml")
    true_fs = study.truth()["rates_hz"]["imu"]
    rates = [recordings.load_imu(study.imu, r).fs for r in study.sit_to_stand]
    np.testing.assert_allclose(rates, true_fs, rtol=recordings.RATE_TOLERANCE)
    assert recordings.common_rate(rates, "trials") == pytest.approx(true_fs, rel=recordings.RATE_TOLERANCE)


def test_common_rate_refuses_rates_that_differ():
    assert recordings.common_rate([500.0, 500.0 * (1 + 0.5e-4)], "trials") == pytest.approx(500.0, rel=1e-4)
    with pytest.raises(StudyError, match=r"different IMU rates \[500.0, 512.0\] Hz"):
        recordings.common_rate([500.0, 512.0], "trials")


def test_run_pairs_trials_by_name_when_one_is_left_out():
    # Results are keyed by trial name: leaving a trial out of the study (cut-off fixed, so
    # the other trials' marker kinematics do not change) leaves each remaining trial paired
    # with its own truth — its error against the truth is what it was in the full study.
    study = load_study()
    study = dataclasses.replace(study, marker_cutoff_hz=6.0)
    fewer = dataclasses.replace(study, sit_to_stand=study.sit_to_stand[1:])
    full, part = pipeline.run(study), pipeline.run(fewer)
    assert sorted(part.comparisons) == sorted(r.name for r in fewer.sit_to_stand)
    errors_full = validation.marker_omega_errors(study.truth(), full.segments)
    errors_part = validation.marker_omega_errors(fewer.truth(), part.segments)
    pd.testing.assert_frame_equal(errors_part, errors_full.loc[errors_part.index])
    assert errors_part["all axes [°/s]"].max() < 1.0  # a mis-paired truth would be tens of °/s


def test_imu_in_g_and_deg_per_s_reads_as_si(si_study, tmp_path):
    # A logger writing g and °/s: imu.accel_units = "g", imu.gyro_units = "deg/s" give the
    # same SI signals as the same recording written in m/s² and rad/s.
    root = tmp_path / "g_dps"
    shutil.copytree(si_study.root, root)
    for csv in sorted(root.glob("*_imu.csv")):
        table = pd.read_csv(csv)
        for lab in si_study.imu.accel_channels:
            table[lab] = table[lab] / 9.80665
        for lab in si_study.imu.gyro_channels:
            table[lab] = np.degrees(table[lab])
        table.to_csv(csv, index=False, float_format="%.12g")
    text = (root / "study_si.toml").read_text().replace('units = "SI"', 'accel_units = "g"\ngyro_units = "deg/s"')
    (root / "study_g.toml").write_text(text)
    study = load_study(root / "study_g.toml")
    assert (study.imu.accel_units, study.imu.gyro_units) == ("g", "deg/s")
    rec, ref = study.sit_to_stand[0], si_study.sit_to_stand[0]
    got, want = recordings.load_imu(study.imu, rec), recordings.load_imu(si_study.imu, ref)
    np.testing.assert_allclose(got.accel_raw, want.accel_raw, rtol=1e-9, atol=1e-9)
    np.testing.assert_allclose(got.gyro_raw, want.gyro_raw, rtol=1e-9, atol=1e-9)


def test_run_on_a_study_without_static_poses_aligns_from_motion():
    # BROAD trial 24 (an OptiTrack rigid body, no characterisation, no poses): one runner for
    # every study; the lag comes out at BROAD's 4.2 ms (tests/test_real_recordings.py checks
    # it against an independent chain).
    from imubio.chains import motion

    result = pipeline.run(load_study(Path(__file__).parents[1] / "data/real/broad/study_24.toml"))
    assert isinstance(result, motion.MotionStudyResult)
    table = result.alignment_table()
    assert len(table) == 1 and 4.0 < float(table.iloc[0]["lag [ms]"]) < 4.4


def test_pose_held_with_sway_uses_its_stillest_second(tmp_path):
    # A person holding a pose sways (~1 °/s). In the default cohort's fourth subject one pose
    # never gets as still as the sensor's noise, so no rest is found in it: its stillest
    # second is used, with a warning, and R_B_S still meets its goal.
    from imubio.twin import cohort_configs

    generate(tmp_path / "s4", cohort_configs(4)[3], progress=False)
    study = load_study(tmp_path / "s4" / "study.toml")
    sensor_cal = pipeline.characterise_sensor(study)
    with pytest.warns(DegenerateGeometryWarning, match=r"the subject sways\); its stillest second"):
        seg = pipeline.calibrate_segment(study, sensor_cal)
    assert validation.rotation_error_deg(seg.R_B_S, study.truth()) <= validation.GOALS["R_B_S_error_deg"]


def test_pose_that_moves_is_refused(csv_twin, tmp_path):
    # A "pose" turning at 8 °/s rms throughout is a movement: refused, saying how much it turned.
    root = _copy(csv_twin, tmp_path)
    study = load_study(root / "study.toml")
    csv = study.poses[0].csv
    table = pd.read_csv(csv)
    t = table["time_s"].to_numpy()
    volts_per_dps = sensor.ADXRS150.nominal_sensitivity * np.pi / 180
    for k, lab in enumerate(study.imu.gyro_channels):  # bursts of turning, never a quiet second
        burst = 1 + np.sin(2 * np.pi * 1.3 * t)
        table[lab] += 8.0 * volts_per_dps * burst * np.sin(2 * np.pi * (2.0 + 0.7 * k) * t)
    table.to_csv(csv, index=False, float_format="%.9g")
    with pytest.raises(DegenerateInputError, match=r"stillest second still turns at .* °/s rms"):
        pipeline.calibrate_segment(study, pipeline.characterise_sensor(study))


def test_the_chain_parses_each_file_once(monkeypatch):
    # the cut-off choice, the marker kinematics, the IMU's kinematics and its clock all read a
    # trial's C3D file; within a run it is parsed once (imubio.study.recordings.each_file_read_once)
    monkeypatch.setattr(recordings, "PARSE_COUNT", {})
    study = load_study()
    pipeline.run(study)
    files = {r.c3d for r in (*study.characterisation, *study.poses, *study.sit_to_stand)}
    assert recordings.PARSE_COUNT == {"read_c3d": len(files)}


def test_parsed_records_are_read_only_within_a_run():
    # one step cannot change what another reads from the same file
    from imubio.study.recordings import each_file_read_once, load_markers

    rec = load_study().sit_to_stand[0]
    with each_file_read_once():
        trial = load_markers(rec)
        assert load_markers(rec) is trial
        with pytest.raises(ValueError, match="read-only"):
            trial.points[0, 0, 0] = 0.0
    assert load_markers(rec) is not trial and load_markers(rec).points.flags.writeable


# ------------------------------------------------ R_B_S's predicted error on unseen units
#: The twins of the Monte Carlo: other draws of the lab at four IMU/marker rates, both sides,
#: each with a thigh and a shank unit and the paper's five poses (issue 28, item 5).
_COVERAGE_RATES = ((500.0, 100.0), (1000.0, 200.0), (2000.0, 250.0), (100.0, 50.0))


def _rbs_error_and_prediction(folder, seed):
    """Per unit: (actual angle of R_est⁻¹ R_true, predicted_error_deg) [°] of one small twin."""
    imu_rate, point_rate = _COVERAGE_RATES[seed % 4]
    config = TwinConfig.small(seed=seed, shank=True, n_poses=5, imu_rate=imu_rate, point_rate=point_rate,
                              side="left" if seed % 2 else "right")
    generate(folder, config=config, progress=False)
    out = {}
    for unit, name in (("thigh", "study.toml"), ("shank", "study_shank.toml")):
        study = load_study(folder / name)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")  # the small twin's short rests and gaps warn
            seg = pipeline.calibrate_segment(study, pipeline.characterise_sensor(study))
        out[unit] = (validation.rotation_error_deg(seg.R_B_S, study.truth()), seg.fit.predicted_error_deg)
    return out


@pytest.mark.slow
def test_rbs_predicted_error_covers_the_truth_on_unseen_units(tmp_path):
    # predicted_error_deg is the rms total angle √tr(P), not a per-axis σ. For a Gaussian δθ
    # with covariance P the angle stays below it with probability 0.608 when P is isotropic
    # (Maxwell: P(χ²₃ ≤ 3)) up to 0.683 when one axis dominates; σ² estimated from the
    # residuals on 2n − 5 = 5 degrees of freedom lowers that to 0.535 (isotropic: P(F(3, 5) ≤ 1)).
    # So a prediction that covers the truth puts 0.53–0.68 of the draws within it. Tolerance:
    # two binomial sd of N draws, √(p(1 − p)/N) at p = 0.53 (0.68) for the lower (upper) end:
    # N = 20 per unit: ≥ 0.31; N = 40 pooled: 0.37–0.83.
    draws = [_rbs_error_and_prediction(tmp_path / str(seed), seed) for seed in range(201, 221)]
    within = {unit: np.array([d[unit][0] <= d[unit][1] for d in draws]) for unit in ("thigh", "shank")}
    for unit, hits in within.items():
        assert hits.mean() >= 0.53 - 2 * np.sqrt(0.53 * 0.47 / hits.size), (unit, draws)
    pooled = np.concatenate(list(within.values()))
    assert (0.53 - 2 * np.sqrt(0.53 * 0.47 / pooled.size) <= pooled.mean()
            <= 0.68 + 2 * np.sqrt(0.68 * 0.32 / pooled.size)), draws
