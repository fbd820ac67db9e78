"""Tests of imubio.files.c3d.trial: the Trial record, its selectors and time vectors."""

from __future__ import annotations

import numpy as np
import pytest

from imubio.errors import C3DError, LabelError
from imubio.files.c3d import Trial
from tests.c3d_forge import make_trial

# -------------------------------------------------------------- Trial & labels


def test_marker_missing_label_lists_available(tmp_path):
    trial = make_trial(np.random.default_rng(26), m=3)
    with pytest.raises(LabelError) as info:
        trial.marker("RTH5")
    msg = str(info.value)
    assert "'RTH5'" in msg and all(lab in msg for lab in trial.point_labels)
    with pytest.raises(LabelError, match="IMU_CH0, IMU_CH1, IMU_CH2"):
        trial.analog("IMU_GX")
    with pytest.raises(LabelError, match="did you mean 'IMU_CH1'"):
        trial.analogs_of(["imu_ch1"])


def test_trial_selectors_and_time_vectors():
    rng = np.random.default_rng(27)
    trial = make_trial(rng, n=10, m=3, c=2, apf=4, first_frame=11, point_rate=50.0)
    np.testing.assert_array_equal(trial.markers(["MARKER_2_LONGLABEL", "MARKER_0_LONGLABEL"]),
                                  trial.points[:, [2, 0]])
    np.testing.assert_array_equal(trial.analogs_of(["IMU_CH1"]), trial.analogs[:, [1]])
    np.testing.assert_allclose(trial.point_time, 0.2 + np.arange(10) * 0.02)
    np.testing.assert_allclose(trial.analog_time, 0.2 + np.arange(40) * 0.005)


def test_trial_rejects_bad_shapes():
    with pytest.raises(C3DError, match=r"expected \(N, M, 3\)"):
        Trial(np.zeros((5, 3)), ["A"], 100.0, np.zeros((5, 0)), [], [], 100.0)
    with pytest.raises(LabelError, match="1 point labels for 2 markers"):
        Trial(np.zeros((5, 2, 3)), ["A"], 100.0, np.zeros((5, 0)), [], [], 100.0)


def test_trial_markers_only_in_one_line_written_and_read_by_ezc3d(tmp_path):
    import ezc3d

    from imubio.files.c3d import read_c3d, write_c3d

    rng = np.random.default_rng(50)
    pts = rng.uniform(-1, 1, size=(30, 2, 3))
    pts[4:7, 1] = np.nan
    for trial in (Trial(pts, ["RTH1", "RTH2"], 120.0), Trial.from_points(pts, ["RTH1", "RTH2"], 120.0)):
        assert trial.analogs.shape == (0, 0) and trial.analog_labels == [] and trial.analog_rate == 0.0
        np.testing.assert_allclose(trial.point_time, np.arange(30) / 120.0)
        path = write_c3d(tmp_path / "m.c3d", trial, overwrite=True)
        back = read_c3d(path)
        np.testing.assert_allclose(back.points, pts, atol=1e-6)
        assert np.array_equal(np.isnan(back.points), np.isnan(pts)) and back.analogs.shape[1] == 0
        e = ezc3d.c3d(str(path))
        np.testing.assert_allclose(e["data"]["points"][:3].transpose(2, 1, 0) * 1e-3, pts, atol=1e-6)


def test_trial_from_points_keeps_first_frame_events_source():
    t = Trial.from_points(np.zeros((5, 1, 3)), ["A"], 50.0, first_frame=11,
                          events=[("Seat off", 0.3)], source="lab.c3d")
    assert t.first_frame == 11 and t.events == [("Seat off", 0.3)] and t.source == "lab.c3d"
    np.testing.assert_allclose(t.point_time, 0.2 + np.arange(5) * 0.02)
    with pytest.raises(LabelError, match="0 analog labels and 0 units for 2 channels"):
        Trial(np.zeros((5, 1, 3)), ["A"], 50.0, np.zeros((25, 2)))
