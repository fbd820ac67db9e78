"""align_from_motion: R_B_S, lag and gyro offset from paired angular velocities."""

import json
import warnings
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import signal
from scipy.interpolate import CubicSpline
from scipy.spatial.transform import Rotation

from imubio.alignment import align_from_motion
from imubio.errors import DegenerateInputError, ImubioWarning

DATA = Path(__file__).resolve().parents[1] / "data"


def _angle_deg(R_a, R_b):
    return float(np.degrees(Rotation.from_matrix(R_a @ R_b.T).magnitude()))


def _three_axis_motion(t):
    return np.stack([1.5 * np.sin(1.3 * t), np.cos(0.7 * t) + 0.5 * np.sin(3.1 * t),
                     np.sin(2.1 * t + 1.0)], axis=1)


def test_align_from_motion_recovers_rotation_lag_and_bias():
    rng = np.random.default_rng(7)
    R_B_S = Rotation.from_euler("zyx", [35, -55, 120], degrees=True).as_matrix()
    lag, bias_S = 0.0062, np.array([0.02, -0.01, 0.015])
    t_ref = np.arange(0, 40, 0.01)                      # 100 Hz reference
    t_imu = np.arange(0, 40, 1 / 512.0)                 # 512 Hz gyro, own time stamps
    omega_B = _three_axis_motion(t_ref) + 0.01 * rng.standard_normal((t_ref.size, 3))
    omega_S = _three_axis_motion(t_imu - lag) @ R_B_S + bias_S
    omega_S += 0.01 * rng.standard_normal(omega_S.shape)
    al = align_from_motion(t_ref, omega_B, t_imu, omega_S)
    # noise 0.01 rad/s per sample against ~1 rad/s motion over 4000 pairs:
    # angle ~0.01/1/sqrt(4000) rad = 0.01°; lag ~ 0.01 / |ω̇| / sqrt(4000) ≈ 0.2 ms
    assert _angle_deg(al.R_B_S, R_B_S) < 0.05
    assert abs(al.lag_s - lag) < 0.5e-3
    np.testing.assert_allclose(al.bias_S, bias_S, atol=2e-3)
    assert al.predicted_error_deg < 0.05


def test_align_from_motion_directions_only_would_be_wrong():
    # the case of the issue: most samples slow (noise-dominated directions), a few fast
    rng = np.random.default_rng(3)
    R_B_S = Rotation.from_rotvec([0.3, 1.1, -0.4]).as_matrix()
    t = np.arange(0, 30, 0.01)
    burst = (np.sin(2 * np.pi * 0.5 * t) > 0.9)[:, None]
    omega_B = np.where(burst, _three_axis_motion(t) * 3, 0.0) + 0.05 * rng.standard_normal((t.size, 3))
    omega_S = (np.where(burst, _three_axis_motion(t) * 3, 0.0)) @ R_B_S
    omega_S += 0.05 * rng.standard_normal(omega_S.shape)
    al = align_from_motion(t, omega_B, t, omega_S, lag_s=0.0)
    R_dir = Rotation.align_vectors(omega_B / np.linalg.norm(omega_B, axis=1)[:, None],
                                   omega_S / np.linalg.norm(omega_S, axis=1)[:, None])[0]
    assert _angle_deg(al.R_B_S, R_B_S) < 0.5
    assert _angle_deg(R_dir.as_matrix(), R_B_S) > 2.0


def test_align_from_motion_uncertainty_holds_on_twin_sit_to_stand():
    """Monte Carlo on the twin's true ω_B: predicted 1σ against the spread of actual errors.

    Reference = true ω_B at 100 Hz + low-passed (5 Hz) noise of 0.03 rad/s (marker-like,
    correlated over ~0.1 s); gyro = R_S_B ω_B(t − lag) + bias + white noise at 500 Hz.
    With 24 seeds the rms of the actual angle errors has a relative standard error of
    about 1/sqrt(2·24) ≈ 0.15 (one axis dominates: ~24 degrees of freedom), so the ratio
    actual/predicted must lie within 1 ± 3·0.15 → [0.55, 1.6]. Markley's covariance, which
    treats samples as independent, must fail the same check (it is 3× too small here).
    """
    truth = json.loads((DATA / "truth" / "truth.json").read_text())
    R_B_S = np.array(truth["R_B_S"])
    ser = pd.read_csv(DATA / "truth" / "sts_natural_1.csv")
    t = ser["time_s"].to_numpy()
    spline = CubicSpline(t, ser[["omega_B_x", "omega_B_y", "omega_B_z"]].to_numpy())
    lag = float(truth["delay_gyro_s"])
    sos = signal.butter(2, 5.0, fs=100.0, output="sos")
    t_ref = np.arange(0, t[-1], 0.01)
    t_imu = t[t >= lag]
    err2, pred2, markley2 = [], [], []
    for seed in range(24):
        rng = np.random.default_rng(seed)
        noise = signal.sosfiltfilt(sos, rng.standard_normal((t_ref.size, 3)), axis=0)
        omega_ref = spline(t_ref) + 0.03 * noise / noise.std()
        omega_S = spline(t_imu - lag) @ R_B_S + [0.01, -0.02, 0.015]
        omega_S += 0.02 * rng.standard_normal(omega_S.shape)
        with warnings.catch_warnings():  # the split-half warning may fire on one seed
            warnings.simplefilter("ignore", ImubioWarning)
            al = align_from_motion(t_ref, omega_ref, t_imu, omega_S)
        err2.append(_angle_deg(al.R_B_S, R_B_S) ** 2)
        pred2.append(al.predicted_error_deg ** 2)
        markley2.append(al.fit.predicted_error_deg ** 2)
    ratio = np.sqrt(np.mean(err2) / np.mean(pred2))
    ratio_markley = np.sqrt(np.mean(err2) / np.mean(markley2))
    print(f"actual rms {np.sqrt(np.mean(err2)):.2f}°, predicted {np.sqrt(np.mean(pred2)):.2f}°, "
          f"Markley {np.sqrt(np.mean(markley2)):.2f}°")
    assert 0.55 < ratio < 1.6, (ratio, np.sqrt(np.mean(err2)))
    assert ratio_markley > 1.6


def test_align_from_motion_with_the_gyros_spline_given_is_the_same():
    # the caller's Resampler stands in for the one align_from_motion builds: the same
    # splines, so the same numbers, bit for bit; one of other samples is refused
    from imubio.signals import Resampler

    rng = np.random.default_rng(3)
    t_ref, t_imu = np.arange(0, 20, 0.01), np.arange(0, 20, 1 / 256.0)
    omega_B = _three_axis_motion(t_ref) + 0.01 * rng.standard_normal((t_ref.size, 3))
    omega_S = _three_axis_motion(t_imu - 0.004) + 0.01 * rng.standard_normal((t_imu.size, 3))
    own = align_from_motion(t_ref, omega_B, t_imu, omega_S)
    given = align_from_motion(t_ref, omega_B, t_imu, omega_S, imu_spline=Resampler(t_imu, omega_S))
    assert np.array_equal(own.R_B_S, given.R_B_S) and own.lag_s == given.lag_s
    assert np.array_equal(own.covariance, given.covariance)
    with pytest.raises(DegenerateInputError, match="imu_spline"):
        align_from_motion(t_ref, omega_B, t_imu, omega_S, imu_spline=Resampler(t_imu[1:], omega_S[1:]))


def test_align_from_motion_rejects_signals_that_do_not_overlap():
    t = np.arange(0, 10, 0.01)
    w = _three_axis_motion(t)
    with pytest.raises(DegenerateInputError, match="overlap"):
        align_from_motion(t, w, t + 100.0, w)


def test_align_from_motion_rejects_bad_shapes():
    t = np.arange(0, 10, 0.01)
    with pytest.raises(DegenerateInputError, match=r"\(N, 3\)"):
        align_from_motion(t, np.zeros((t.size, 4)), t, np.zeros((t.size, 3)))
    with pytest.raises(DegenerateInputError, match="increasing"):
        align_from_motion(t[::-1], np.zeros((t.size, 3)), t, np.zeros((t.size, 3)))


def test_static_poses_beat_motion_alignment_on_the_twin():
    # README's claim: on the twin the paper's five static poses get closer to the true R_B_S
    # than alignment from motion on any single natural sit-to-stand (one rise turns about one
    # axis, so the rotation about the others is weakly seen).
    from imubio.alignment import align_from_motion
    from imubio.chains import pipeline, validation
    from imubio.study import load_study, recordings

    result = pipeline.run(load_study())
    truth = result.study.truth()
    static = validation.rotation_error_deg(result.segment_cal.R_B_S, truth)
    motion = []
    for rec in result.study.sit_to_stand:
        if not validation.is_natural_trial(truth, rec.name):
            continue
        imu = recordings.load_imu(result.study.imu, rec)
        _, omega_S = result.sensor_cal.apply(imu.accel_raw, imu.gyro_raw)
        mk = result.segments[rec.name]
        fit = align_from_motion(mk.time, mk.omega_B, imu.time, omega_S, max_lag_s=0.05)
        motion.append(validation.rotation_error_deg(fit.R_B_S, truth))
    assert len(motion) >= 3 and static < min(motion), (static, motion)
