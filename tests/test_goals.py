"""The goals (docs/goals.md) on the default study, through ``pipeline.run`` (not the notebooks).

Each notebook asserts its own figures in its validation cell; this file computes the same
figures by running the chain once through the library, so a regression in the library
fails here with a plain pytest message even before nbval runs the notebooks.
"""

import numpy as np
import pytest

from imubio.chains import pipeline, validation
from imubio.study import load_study


@pytest.fixture(scope="module")
def result():
    return pipeline.run(load_study())


def test_goals_every_figure_of_merit_passes(result):
    table = validation.check_goals(validation.goal_figures(result))
    assert set(table.index) == set(validation.GOALS)
    assert table["pass"].all(), f"goals missed:\n{table}"


def test_goals_saturated_samples_flagged_and_left_out(result):
    saturation = validation.saturation_check(result.study.truth(), result.comparisons)
    assert saturation["truly saturated"].sum() > 0  # the fast trial does clip
    assert (saturation["missed"] == 0).all() and (saturation["in the metrics"] == 0).all()


def test_goals_natural_trials_are_the_goal_population(result):
    errors = validation.marker_omega_errors(result.study.truth(), result.segments)
    assert errors["natural"].sum() >= 3  # the twin's three natural-speed trials (data/README.md)


def test_paper_fit_is_worse_than_the_joint_vertical_fit(result):
    # The extension must earn its place: with the twin's 0.2° lab tilt, estimating the
    # vertical with R_B_S beats the paper's fit that takes the optical z axis as up.
    study, truth = result.study, result.study.truth()
    paper = pipeline.calibrate_segment(study, result.sensor_cal, lab_vertical="given")
    joint = validation.rotation_error_deg(result.segment_cal.R_B_S, truth)
    assert joint < validation.rotation_error_deg(paper.R_B_S, truth)
    # The vertical itself: the angle between the estimated and the twin's true up (from its
    # gravity vector in G, whatever the lab's up axis) is within 3× the joint fit's predicted
    # 1σ of R, which carries the vertical's uncertainty (≈ 0.12° here).
    up_true = -np.asarray(truth["gravity_G"], float)
    up_true /= np.linalg.norm(up_true)
    angle = np.degrees(np.arccos(np.clip(result.segment_cal.up_G @ up_true, -1, 1)))
    assert angle <= 3 * result.segment_cal.fit.predicted_error_deg
