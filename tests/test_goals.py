"""The DESIGN's goals on the default study, through the library (not through the notebooks).

Each notebook asserts its own figures in its validation cell; this file computes the same
figures by calling imubio directly, so a regression in the library fails here with a
plain pytest message even before nbval runs the notebooks.
"""

import numpy as np
import pytest

from imubio import pipeline, validation
from imubio.study import load_study


@pytest.fixture(scope="module")
def chain():
    study = load_study()
    sensor_cal = pipeline.characterise_sensor(study)
    segment_cal = pipeline.calibrate_segment(study, sensor_cal)
    cutoff, _ = pipeline.choose_marker_cutoff(study)
    marker_trials = [pipeline.marker_kinematics(study, r, segment_cal, cutoff) for r in study.sit_to_stand]
    imu_trials = [pipeline.imu_kinematics(study, r, sensor_cal, segment_cal, cutoff, study.imu.lever_arm_B)
                  for r in study.sit_to_stand]
    delay_gyro, delay_accel = pipeline.system_delays(study, marker_trials, imu_trials)
    comparisons = [pipeline.compare_trial(mk, ik, delay_gyro, delay_accel)
                   for mk, ik in zip(marker_trials, imu_trials)]
    return dict(study=study, truth=study.truth(), sensor_cal=sensor_cal, segment_cal=segment_cal,
                marker_trials=marker_trials, comparisons=comparisons, delay_gyro=delay_gyro)


def _assert_goals(measured):
    table = validation.check_goals(measured)
    assert table["pass"].all(), f"goals missed:\n{table}"


def test_goals_01_characterisation(chain):
    worst = validation.characterisation_errors(chain["sensor_cal"], chain["truth"]).max()
    _assert_goals({k: float(worst[k]) for k in worst.index})


def test_goals_02_rotation(chain):
    _assert_goals({"R_B_S_error_deg": validation.rotation_error_deg(chain["segment_cal"].R_B_S,
                                                                    chain["truth"])})


def test_goals_03_marker_omega(chain):
    errors = validation.marker_omega_errors(chain["study"], chain["marker_trials"])
    assert errors["natural"].sum() >= 3  # the DESIGN's three natural-speed trials
    _assert_goals({"marker_omega_rmse_dps": float(errors.loc[errors["natural"], "all axes [°/s]"].max())})


def test_goals_04_comparison_delay_and_saturation(chain):
    pooled = pipeline.pooled_metrics(chain["comparisons"])
    _assert_goals({
        "gyro_omega_rmse_dps": float(pooled.loc["omega_B", "rmse"]),
        "gyro_omega_r": float(pooled.loc["omega_B", "r"]),
        "com_force_rmse_mps2": float(pooled.loc["f_com_B", "rmse"]),
        "com_force_r": float(pooled.loc["f_com_B", "r"]),
        "delay_error_ms": abs(chain["delay_gyro"] - chain["truth"]["delay_gyro_s"]) * 1e3})
    saturation = validation.saturation_check(chain["study"], chain["comparisons"])
    assert saturation["truly saturated"].sum() > 0  # the fast trial does clip
    assert (saturation["missed"] == 0).all() and (saturation["in the metrics"] == 0).all()


def test_paper_fit_is_worse_than_the_joint_vertical_fit(chain):
    # The extension must earn its place: with the twin's 0.2° lab tilt, estimating the
    # vertical with R_B_S beats the paper's fit that takes the optical z axis as up.
    study, truth = chain["study"], chain["truth"]
    paper = pipeline.calibrate_segment(study, chain["sensor_cal"], lab_vertical="given")
    joint = validation.rotation_error_deg(chain["segment_cal"].R_B_S, truth)
    assert joint < validation.rotation_error_deg(paper.R_B_S, truth)
    # the tilt is known about as well as R itself (predicted 1σ ≈ 0.12° here)
    assert np.isclose(np.degrees(np.arccos(chain["segment_cal"].up_G[2])), truth["lab_tilt_deg"], atol=0.15)
