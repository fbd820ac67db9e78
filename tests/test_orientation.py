"""Tests of imubio.chains.orientation: analytic motions, the filters called directly, scipy."""

import h5py
import numpy as np
import pandas as pd
import pytest
from ahrs.filters import Madgwick
from scipy.spatial.transform import Rotation
from vqf import VQF, offlineVQF

from imubio.chains.orientation import (
    error_angles,
    heading_offset,
    load_broad,
    orientation_madgwick,
    orientation_rmse,
    orientation_vqf,
    remove_heading_offset,
    sagittal_inclination_deg,
    strapdown_position,
    up_in_segment,
)
from imubio.errors import DegenerateInputError, StudyError
from imubio.rotations import matrix_from_quat, quat_multiply

G = 9.81
UP = np.array([0.0, 0.0, 1.0])


def _qz(angle):
    angle = np.asarray(angle, float)
    return np.stack([np.cos(angle / 2), 0 * angle, 0 * angle, np.sin(angle / 2)], axis=-1)


def _moving_imu(rng, n=3000, fs=200.0, sigma_g=0.002, sigma_a=0.02):
    """A sensor turning slowly about a tilted axis, with white noise: (gyr_S, acc_S, mag_S, fs)."""
    t = np.arange(n) / fs
    rot = Rotation.from_rotvec(np.outer(0.4 * np.sin(0.5 * t), [0.3, 0.5, 0.8]))
    omega_S = np.gradient(rot.as_rotvec(), t, axis=0)  # rough, fine for comparing implementations
    acc_S = rot.inv().apply(G * UP) + sigma_a * rng.normal(size=(n, 3))
    mag_S = rot.inv().apply([0.0, 20.0, -40.0]) + 0.1 * rng.normal(size=(n, 3))
    return omega_S + sigma_g * rng.normal(size=(n, 3)), acc_S, mag_S, fs


# ------------------------------------------------------------------- the wrapped filters
def test_orientation_vqf_equals_direct_call_6d_9d_offline():
    gyr, acc, mag, fs = _moving_imu(np.random.default_rng(1))
    direct = VQF(1 / fs).updateBatch(gyr, acc, mag)
    assert np.array_equal(orientation_vqf(gyr, acc, fs, mag), direct["quat9D"])
    assert np.array_equal(orientation_vqf(gyr, acc, fs), VQF(1 / fs).updateBatch(gyr, acc)["quat6D"])
    off = offlineVQF(gyr, acc, None, 1 / fs, None)["quat6D"]
    assert np.array_equal(orientation_vqf(gyr, acc, fs, offline=True), off)


def test_orientation_vqf_passes_params():
    gyr, acc, _, fs = _moving_imu(np.random.default_rng(2))
    direct = VQF(1 / fs, tauAcc=10.0).updateBatch(gyr, acc)["quat6D"]
    assert np.array_equal(orientation_vqf(gyr, acc, fs, params={"tauAcc": 10.0}), direct)
    assert not np.array_equal(orientation_vqf(gyr, acc, fs), direct)


def test_orientation_madgwick_equals_direct_call():
    gyr, acc, mag, fs = _moving_imu(np.random.default_rng(3), n=800)
    direct = Madgwick(gyr=gyr, acc=acc, frequency=fs, gain=0.1).Q
    assert np.array_equal(orientation_madgwick(gyr, acc, fs, gain=0.1), direct)


def test_orientation_madgwick_9d_is_enu():
    # A still sensor whose x axis points north (field north and down, as in Berlin):
    # in ENU its orientation is a turn of +90° about up (x_S → north = ENU's y).
    n, fs = 600, 100.0
    acc = np.tile(G * UP, (n, 1))
    mag = np.tile([20.0, 0.0, -45.0], (n, 1))
    q = orientation_madgwick(np.zeros((n, 3)), acc, fs, mag)
    R = matrix_from_quat(q[-1])
    assert np.allclose(R @ [1.0, 0, 0], [0.0, 1.0, 0.0], atol=1e-6)


def test_orientation_vqf_static_tilt_inclination():
    rng = np.random.default_rng(4)
    n, fs, sigma_a = 2000, 100.0, 0.02
    R_E_S = Rotation.from_euler("xy", [25.0, -40.0], degrees=True)
    acc = R_E_S.inv().apply(G * UP) + sigma_a * rng.normal(size=(n, 3))
    q = orientation_vqf(1e-3 * rng.normal(size=(n, 3)), acc, fs)
    up_est = matrix_from_quat(q[-1])[2]  # E's up, in S
    # 3σ of a single noisy sample bounds the filter's tilt error (it averages many).
    assert np.degrees(np.arccos(up_est @ R_E_S.inv().apply(UP))) < np.degrees(3 * sigma_a / G)


def test_orientation_vqf_constant_rate_spin_about_vertical():
    n, fs, rate = 1000, 100.0, np.radians(30.0)
    gyr = np.tile([0.0, 0.0, rate], (n, 1))
    acc = np.tile(G * UP, (n, 1))
    for q in (orientation_vqf(gyr, acc, fs), orientation_madgwick(gyr, acc, fs)):
        turned = error_angles(q[1:], q[:-1])  # q(t+dt) ⊗ q(t)⁻¹: a turn about up by rate·dt
        assert np.allclose(turned["heading_signed"], rate / fs, atol=1e-9)
        assert np.allclose(turned["inclination"], 0.0, atol=1e-9)


def test_heading_drifts_by_vertical_gyro_bias():
    # 6-D: a bias on the vertical gyro axis is unobservable, so heading drifts by bias·t while
    # inclination stays. VQF's bias estimation is switched off to see the raw drift.
    rng = np.random.default_rng(5)
    n, fs, bias = 3000, 100.0, np.radians(0.5)
    gyr = np.array([0.0, 0.0, bias]) + 1e-4 * rng.normal(size=(n, 3))
    acc = G * UP + 0.01 * rng.normal(size=(n, 3))
    ref = np.tile([1.0, 0, 0, 0], (n, 1))
    params = {"motionBiasEstEnabled": False, "restBiasEstEnabled": False}
    for q in (orientation_vqf(gyr, acc, fs, params=params), orientation_madgwick(gyr, acc, fs)):
        e = error_angles(q, ref)
        t = np.arange(n) / fs
        # one sample's turn either way (the filters start integrating at sample 0 or 1), and
        # the gyro noise's random walk, σ/fs·√n, at 4σ
        assert np.allclose(e["heading_signed"], bias * t, atol=bias / fs + 4 * 1e-4 / fs * np.sqrt(n))
        assert e["inclination"].max() < 3 * 0.01 / G


def test_orientation_vqf_rejects_nan_and_mismatch():
    gyr, acc, _, fs = _moving_imu(np.random.default_rng(6), n=100)
    gyr[40] = np.nan
    with pytest.raises(DegenerateInputError, match="non-finite sample.*sample 40"):
        orientation_vqf(gyr, acc, fs)
    with pytest.raises(DegenerateInputError, match="differ in length"):
        orientation_vqf(acc[:50], acc, fs)
    with pytest.raises(DegenerateInputError, match="sampling rate"):
        orientation_vqf(acc, acc, 0.0)


# ----------------------------------------------------------------- BROAD's error metric
def test_error_angles_heading_and_inclination_split():
    rng = np.random.default_rng(7)
    n = 200
    h = rng.uniform(-2.5, 2.5, n)
    i = rng.uniform(0.0, 1.0, n)
    axis_az = rng.uniform(0, 2 * np.pi, n)
    axes = np.column_stack([np.cos(axis_az), np.sin(axis_az), np.zeros(n)])
    q_incl = Rotation.from_rotvec(axes * i[:, None]).as_quat(scalar_first=True)
    q_ref = Rotation.random(n, random_state=rng).as_quat(scalar_first=True)
    q_est = quat_multiply(quat_multiply(_qz(h), q_incl), q_ref)
    e = error_angles(q_est, q_ref)
    assert np.allclose(e["heading_signed"], h, atol=1e-9)
    assert np.allclose(e["inclination"], i, atol=1e-9)
    total = Rotation.from_quat(q_est, scalar_first=True) * Rotation.from_quat(q_ref, scalar_first=True).inv()
    assert np.allclose(e["total"], total.magnitude(), atol=1e-9)
    # the sign of a quaternion is no rotation
    e2 = error_angles(-q_est, q_ref)
    assert np.allclose(e2["total"], e["total"]) and np.allclose(e2["heading"], e["heading"])


def test_inclination_error_ignores_a_heading_offset():
    rng = np.random.default_rng(8)
    q_ref = Rotation.random(100, random_state=rng).as_quat(scalar_first=True)
    q_est = quat_multiply(Rotation.from_rotvec(0.02 * rng.normal(size=(100, 3))).as_quat(scalar_first=True), q_ref)
    turned = quat_multiply(_qz(1.3), q_est)
    assert np.allclose(error_angles(turned, q_ref)["inclination"], error_angles(q_est, q_ref)["inclination"],
                       atol=1e-12)


def test_orientation_rmse_removes_constant_heading_offset():
    rng = np.random.default_rng(9)
    n, sigma = 500, 0.01
    q_ref = Rotation.random(n, random_state=rng).as_quat(scalar_first=True)
    noise = Rotation.from_rotvec(sigma * rng.normal(size=(n, 3))).as_quat(scalar_first=True)
    q_est = quat_multiply(quat_multiply(_qz(2.0), noise), q_ref)
    assert heading_offset(q_est, q_ref) == pytest.approx(2.0, abs=3 * sigma / np.sqrt(n))
    raw = orientation_rmse(q_est, q_ref)
    fixed = orientation_rmse(q_est, q_ref, remove_heading=True)
    assert raw["heading_rmse_deg"] == pytest.approx(np.degrees(2.0), abs=1.0)
    # what is left is the noise: σ per axis, so heading ≈ σ and inclination ≈ σ√2 (in rad)
    assert fixed["heading_rmse_deg"] == pytest.approx(np.degrees(sigma), rel=0.15)
    assert fixed["inclination_rmse_deg"] == pytest.approx(np.degrees(sigma * np.sqrt(2)), rel=0.15)
    assert fixed["inclination_rmse_deg"] == pytest.approx(raw["inclination_rmse_deg"], abs=1e-9)
    back = remove_heading_offset(q_est, 2.0)
    assert np.allclose(error_angles(back, q_ref)["heading"].mean(), 0.0, atol=3 * sigma)


def test_orientation_rmse_mask_and_nan_reference():
    q = np.tile([1.0, 0, 0, 0], (4, 1))
    ref = q.copy()
    ref[1] = [np.cos(0.05), np.sin(0.05), 0, 0]
    ref[2] = np.nan
    r = orientation_rmse(q, ref, mask=[True, True, True, False])
    assert r["n"] == 2
    assert r["inclination_rmse_deg"] == pytest.approx(np.degrees(0.1) / np.sqrt(2))


# ----------------------------------------------------------------- segment inclination
def test_sagittal_inclination_of_a_segment_flexed_about_its_z_axis():
    theta = np.radians(np.linspace(-30.0, 120.0, 16))
    # upright: x_B anterior (E's x), y_B up (E's z), z_B = x_B × y_B (E's −y); then flexed by θ about z_B
    upright = np.column_stack([[1.0, 0, 0], [0, 0, 1.0], [0, -1.0, 0]])
    R_E_B = upright @ Rotation.from_rotvec(np.outer(theta, [0, 0, 1.0])).as_matrix()
    heading = Rotation.from_rotvec([0, 0, 0.7]).as_matrix()  # any turn about the vertical
    for R in (R_E_B, heading @ R_E_B):
        # up in B: (sin θ, cos θ, 0) → θ
        assert np.allclose(sagittal_inclination_deg(up_in_segment(R)), np.degrees(theta), atol=1e-9)


def test_up_in_segment_tilted_lab_vertical():
    up_G = np.array([0.01, -0.02, 1.0])
    R_G_B = Rotation.from_euler("x", 0.3).as_matrix()[None]
    up_B = up_in_segment(R_G_B, up_G)
    assert np.allclose(R_G_B[0] @ up_B[0], up_G / np.linalg.norm(up_G))


# ------------------------------------------------------------------------- strapdown
def _rise(n_rest=300, n_move=1000, fs=500.0, d=(0.1, 0.0, 0.3), pitch_deg=80.0):
    """A sensor that rises by d (minimum jerk) while it pitches about y: (f_S, q_E_S, fs, rests)."""
    n = 2 * n_rest + n_move
    t = np.arange(n) / fs
    T = n_move / fs
    tau = np.clip((t - n_rest / fs) / T, 0.0, 1.0)
    s_dd = (60 * tau - 180 * tau ** 2 + 120 * tau ** 3) / T ** 2
    a_E = np.outer(s_dd, d)
    pitch = np.radians(pitch_deg)
    rot = Rotation.from_rotvec(np.outer(pitch * (10 * tau ** 3 - 15 * tau ** 4 + 6 * tau ** 5), [0, 1.0, 0]))
    f_S = rot.inv().apply(a_E + G * UP)
    return f_S, rot.as_quat(scalar_first=True), fs, slice(0, n_rest), slice(n_rest + n_move, n)


def test_strapdown_known_displacement_with_noise_and_bias():
    rng = np.random.default_rng(10)
    f_S, q, fs, s0, s1 = _rise()
    sigma, bias_E = 0.005, np.array([0.01, -0.02, 0.015])  # a constant error in E (e.g. in g)
    R_E_S = matrix_from_quat(q)
    f = f_S + sigma * rng.normal(size=f_S.shape) + np.einsum("nji,j->ni", R_E_S, bias_E)
    sd = strapdown_position(f, q, fs, s0, s1, gravity="constant")
    # white noise σ integrates to a position error of about σ·√dt·T^1.5/√3 ≈ 0.1 mm; 1 mm is ≥ 5σ
    assert np.allclose(sd.p_E[-1], [0.1, 0.0, 0.3], atol=1e-3)
    assert np.allclose(sd.v_E[[0, -1]], 0.0, atol=1e-12)
    assert sd.window == slice(s0.stop - 1, s1.start + 1)
    # a constant error integrates to bias·T at the end: exactly what the drift removal takes out
    T = (sd.window.stop - sd.window.start - 1) / fs
    assert np.allclose(sd.velocity_drift_E, bias_E * T, atol=4 * sigma * np.sqrt(T / fs))


def test_strapdown_rests_gravity_takes_out_an_attitude_dependent_error():
    # A 0.3 % scale error on the sensor's z axis: it senses 9.81·1.003 when z is up (start)
    # and ≈ 9.81 after an 80° pitch. Constant gravity leaves that step in; the rests' do not.
    f_S, q, fs, s0, s1 = _rise()
    f = f_S * [1.0, 1.0, 1.003]
    err_rests = np.abs(strapdown_position(f, q, fs, s0, s1).p_E[-1, 2] - 0.3)
    err_const = np.abs(strapdown_position(f, q, fs, s0, s1, gravity="constant").p_E[-1, 2] - 0.3)
    # The rests' gravity is carried linearly in the turned angle θ, the error goes as cos²θ:
    # the residual is at most 0.003·g·max|cos²θ − linear| (≈ 0.125 over 0..80°)·T²/8 ≈ 1.8 mm.
    assert err_rests < 2e-3
    # a step of 0.003·g·(1 − cos²80°) halfway leaves ≈ step·T²/8 ≈ 14 mm
    assert err_const > 5e-3


def test_strapdown_rejects_bad_rests():
    f_S, q, fs, s0, s1 = _rise()
    with pytest.raises(DegenerateInputError, match="does not end before"):
        strapdown_position(f_S, q, fs, s1, s0)
    with pytest.raises(DegenerateInputError, match="expected a slice"):
        strapdown_position(f_S, q, fs, (0, 10), s1)
    with pytest.raises(DegenerateInputError, match="gravity"):
        strapdown_position(f_S, q, fs, s0, s1, gravity="earth")


# ---------------------------------------------------------------------------- loading
def _write_broad(folder, n=50, rate=2000 / 7):
    rng = np.random.default_rng(11)
    arrays = {"imu_gyr": rng.normal(size=(n, 3)), "imu_acc": rng.normal(size=(n, 3)),
              "imu_mag": rng.normal(size=(n, 3)), "movement": rng.random(n) > 0.5}
    q = Rotation.random(n, random_state=rng).as_quat(scalar_first=True)
    pos = rng.normal(size=(n, 3))
    with h5py.File(folder / "t01_imu.h5", "w") as h5:
        for k, v in arrays.items():
            h5[k] = v
        h5.attrs["sampling_rate"] = rate
    pd.DataFrame(np.column_stack([np.arange(n) / rate, q, pos]),
                 columns=["time_s", "qw", "qx", "qy", "qz", "x_m", "y_m", "z_m"]
                 ).to_csv(folder / "t01_pose.csv", index=False)
    with h5py.File(folder / "t01.hdf5", "w") as h5:
        for k, v in arrays.items():
            h5[k] = v
        h5["opt_quat"], h5["opt_pos"] = q, pos
        h5.attrs["sampling_rate"] = rate
    return arrays, q


def test_load_broad_suite_and_original_files_agree(tmp_path):
    arrays, q = _write_broad(tmp_path)
    a, b = load_broad(tmp_path / "t01_imu.h5"), load_broad(tmp_path / "t01.hdf5")
    assert a.name == b.name == "t01"
    assert np.array_equal(a.gyr_S, arrays["imu_gyr"]) and np.array_equal(a.movement, arrays["movement"])
    # both through pose_files' readers, which normalise: equal to the last bits
    assert np.allclose(a.q_ref, q) and np.allclose(b.q_ref, q, rtol=0, atol=1e-15)
    assert a.rate == pytest.approx(2000 / 7)


def test_load_broad_missing_pose_or_column(tmp_path):
    _write_broad(tmp_path)
    pd.read_csv(tmp_path / "t01_pose.csv").drop(columns="qz").to_csv(tmp_path / "t01_pose.csv", index=False)
    with pytest.raises(StudyError, match="qz"):
        load_broad(tmp_path / "t01_imu.h5")
    (tmp_path / "t01_pose.csv").unlink()
    with pytest.raises(StudyError, match="t01_pose.csv"):
        load_broad(tmp_path / "t01_imu.h5")
    with pytest.raises(StudyError, match="no such BROAD file"):
        load_broad(tmp_path / "nothing.h5")


def test_outlook_by_gravity_equals_one_outlook_per_model():
    # the models share the filter pass; every array of every trial must equal the separate run's
    import dataclasses

    from imubio.chains import orientation, pipeline
    from imubio.study import load_study

    result = pipeline.run(load_study())
    both = orientation.outlook_by_gravity(result, ("rests", "constant"))
    for gravity in ("rests", "constant"):
        alone = orientation.outlook(result, gravity=gravity)
        assert list(both[gravity]) == list(alone)
        for name, trial in alone.items():
            for field in dataclasses.fields(trial):
                a, b = getattr(both[gravity][name], field.name), getattr(trial, field.name)
                if isinstance(b, np.ndarray):
                    np.testing.assert_array_equal(a, b)
            np.testing.assert_array_equal(both[gravity][name].strapdown.p_E, trial.strapdown.p_E)
    # the models differ where they should: the COM, not the orientation
    name = result.trial_names[0]
    assert not np.array_equal(both["rests"][name].com_imu_L, both["constant"][name].com_imu_L)
    # a few trials (a report's featured ones): those only, in the study's order, the same arrays
    some = orientation.outlook_by_gravity(result, ("rests",), trials=result.trial_names[:0:-2])
    assert list(some["rests"]) == result.trial_names[1::2]
    for name, trial in some["rests"].items():
        np.testing.assert_array_equal(trial.strapdown.p_E, both["rests"][name].strapdown.p_E)
    with pytest.raises(StudyError, match="no sit-to-stand trial 'nope' in the study; it has sts_natural_1"):
        orientation.outlook_by_gravity(result, trials=["nope"])


def test_notebook_07s_outlook_is_the_filters_run_on_the_trials_it_shows():
    # VQF on the featured trials (or all), both gravity models from one pass; Madgwick on those shown
    from imubio.chains import orientation, pipeline
    from imubio.report import outlook
    from imubio.study import load_study

    result = pipeline.run(load_study())
    featured = outlook.imu_only(result)
    assert featured.shown == result.featured_trials() == list(featured.vqf) == list(featured.madgwick)
    name = featured.shown[0]
    alone = orientation.outlook_trial(result, name)
    np.testing.assert_array_equal(featured.vqf[name].strapdown.p_E, alone.strapdown.p_E)
    constant = orientation.outlook_trial(result, name, gravity="constant")
    np.testing.assert_array_equal(featured.vqf_constant_g[name].com_imu_L, constant.com_imu_L)
    madgwick = orientation.outlook_trial(result, name, method="madgwick").metrics()
    table = featured.inclination()
    assert table.loc[name, "Madgwick RMSE [°]"] == madgwick["inclination_rmse_deg"]
    assert table.loc[name, "VQF RMSE [°]"] == alone.metrics()["inclination_rmse_deg"]
    every = outlook.imu_only(result, every_trial=True)
    assert list(every.vqf) == result.trial_names and list(every.madgwick) == featured.shown
