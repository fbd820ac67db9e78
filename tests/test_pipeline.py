"""The paper's chain on whole studies (imubio.pipeline), beyond what the notebooks assert.

The notebooks check the DESIGN's goals on the default study; these tests cover the
study-file options the default study does not use: a lever arm left for eq. 6 to fit,
and an IMU given in SI units instead of volts.
"""

import dataclasses

import numpy as np
import pandas as pd
import pytest

from imubio import pipeline, sensor, validation
from imubio.simulate import TwinConfig, generate
from imubio.study import load_study


def _chain(study, lever_arm_B=None):
    sensor_cal = pipeline.characterise_sensor(study)
    segment_cal = pipeline.calibrate_segment(study, sensor_cal)
    cutoff, _ = pipeline.choose_marker_cutoff(study)
    marker_trials = [pipeline.marker_kinematics(study, r, segment_cal, cutoff)
                     for r in study.sit_to_stand]
    zero = np.zeros(3) if lever_arm_B is None else lever_arm_B
    imu_trials = [pipeline.imu_kinematics(study, r, sensor_cal, segment_cal, cutoff, zero)
                  for r in study.sit_to_stand]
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


def test_lever_arm_measured_in_study_is_used_as_given():
    study = load_study()
    arm, source = pipeline.lever_arm(study, [], [], 0.0)
    np.testing.assert_array_equal(arm, study.imu.lever_arm_B)
    assert source.startswith("measured")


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
    ik = pipeline.imu_kinematics(si_study, fast, sensor_cal, segment_cal, 6.0, np.zeros(3))
    true_sat = validation.truth_series(si_study.truth_series_path(fast))["gyro_saturated"] > 0
    assert true_sat.any() and not (true_sat.to_numpy() & ~ik.saturated).any()
