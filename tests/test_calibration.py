"""Tests of imubio.calibration: eq. 1–5 (fit_rotation) and the sensor characterisation."""

import warnings

import numpy as np
import pandas as pd
import pytest
from scipy import signal
from scipy.spatial.transform import Rotation

from imubio.calibration import (
    GyroBias,
    accel_six_position,
    characterise,
    find_rests,
    fit_rotation,
    gyro_bias,
    gyro_from_turns,
)
from imubio.errors import DegenerateGeometryWarning, DegenerateInputError

DEG = np.pi / 180
G_STD = 9.80665  # datasheet "g" (unit conversion)
G_LOCAL = 9.81  # the simulated lab's gravity (and the library's default g)


# --------------------------------------------------------------------------------------
# a small private twin of the static characterisation set
# --------------------------------------------------------------------------------------
def _min_jerk(n, dur):
    tau = np.arange(n) / n
    s = 10 * tau**3 - 15 * tau**4 + 6 * tau**5
    sd = (30 * tau**2 - 60 * tau**3 + 30 * tau**4) / dur
    return s, sd


def _placement(rng, axis, sign, tilt_deg):
    """R_G_S with sensor axis `sign·e_axis` up, random yaw, table tilt of tilt_deg."""
    up = sign * np.eye(3)[axis]
    A, _ = Rotation.align_vectors([[0.0, 0.0, 1.0]], [up])
    yaw = Rotation.from_rotvec([0, 0, rng.uniform(-np.pi, np.pi)])
    phi = rng.uniform(0, 2 * np.pi)
    tilt = Rotation.from_rotvec(tilt_deg * DEG * np.array([np.cos(phi), np.sin(phi), 0.0]))
    return (tilt * yaw * A).as_matrix(), tilt.apply([0.0, 0.0, 1.0])  # R_G_S, table normal in G


def _simulate_static_set(
    rng,
    fs=500.0,
    poses=("+z", "-z", "+x", "-x", "+y", "-y"),
    turn_axes="xyz",
    rest_s=5.0,
    turn_s=6.0,
    tilt_deg=0.2,
    turn_about_normal=False,
    lever_m=0.0,
):
    """Volts (N, 3) of accelerometer and gyro for the six poses and the turns, and the truth.

    Each placement has its own table tilt of ``tilt_deg`` (random azimuth). The turns are
    about the true vertical, or with ``turn_about_normal`` about the tilted table normal
    (the sensor slid round on the table), about a point ``lever_m`` from the sensor.

    Sensor model (DESIGN table): ADXL203 sensitivity ±4 %, zero ±100 mg, cross-axis
    ±1.5 %, 110 µg/√Hz, 50 Hz single pole; ADXRS150 sensitivity ±10 %, zero ±16 °/s, axis
    misalignment ±1° per rotation component, g-sensitivity ≤ 0.2 (°/s)/g, 0.05 (°/s)/√Hz,
    40 Hz single pole; 12-bit ADC over 0–5 V at fs. The simulated frame is the housing H.
    """
    s_a = (1 + rng.uniform(-0.04, 0.04, 3)) / G_STD
    K_a = np.diag(s_a) @ (np.eye(3) + (1 - np.eye(3)) * rng.uniform(-0.015, 0.015, (3, 3)))
    z_a = 2.5 + rng.uniform(-0.1, 0.1, 3) * G_STD * s_a
    s_g = 12.5e-3 / DEG * (1 + rng.uniform(-0.1, 0.1, 3))
    M = np.array([Rotation.from_rotvec(rng.uniform(-1, 1, 3) * DEG).apply(e) for e in np.eye(3)])
    K_g = np.diag(s_g) @ M
    z_g = 2.5 + rng.uniform(-16, 16, 3) * DEG * s_g
    G = s_g[:, None] * 0.2 * DEG / G_STD * rng.uniform(-1, 1, (3, 3))

    Rs, Ws, As = [], [], []  # R_G_S, omega_S, lever-arm acceleration in S
    r_S = lever_m * _unit_rows(rng.normal(size=(1, 3)))[0]  # pivot → sensor, in S

    def rest(R, dur):
        n = int(dur * fs)
        Rs.append(np.broadcast_to(R, (n, 3, 3)))
        Ws.append(np.zeros((n, 3)))
        As.append(np.zeros((n, 3)))

    def move(Ra, Rb, dur):
        n = int(dur * fs)
        s, sd = _min_jerk(n, dur)
        phi = Rotation.from_matrix(Ra.T @ Rb).as_rotvec()
        Rs.append(Ra @ Rotation.from_rotvec(s[:, None] * phi).as_matrix())
        Ws.append(sd[:, None] * phi)
        As.append(np.zeros((n, 3)))

    def turn(Ra, dur, sense, n_G):
        n = int(dur * fs)
        s, sd = _min_jerk(n, dur)
        Rs.append(Rotation.from_rotvec(np.outer(sense * 2 * np.pi * s, n_G)).as_matrix() @ Ra)
        w = np.outer(sense * 2 * np.pi * sd, Ra.T @ n_G)
        Ws.append(w)
        wd = np.gradient(w, axis=0) * fs
        As.append(np.cross(wd, r_S) + np.cross(w, np.cross(w, r_S)))

    R_prev = None
    for p in poses:
        R, _ = _placement(rng, "xyz".index(p[1]), 1 if p[0] == "+" else -1, tilt_deg)
        if R_prev is not None:
            move(R_prev, R, 2.0)
        rest(R, rest_s)
        R_prev = R
    for a in turn_axes:
        R, n_G = _placement(rng, "xyz".index(a), 1, tilt_deg)
        move(R_prev, R, 2.0)
        rest(R, 3.0)
        turn(R, turn_s, rng.choice([-1.0, 1.0]), n_G if turn_about_normal else np.array([0, 0, 1.0]))
        rest(R, 3.0)
        R_prev = R
    R_G_S = np.concatenate(Rs)
    omega_S = np.concatenate(Ws)
    f_S = np.einsum("nji,j->ni", R_G_S, [0.0, 0.0, G_LOCAL]) + np.concatenate(As)

    def analog(clean, density_V, fc):
        x = clean + density_V * np.sqrt(fs / 2) * rng.normal(size=clean.shape)
        alpha = 1 - np.exp(-2 * np.pi * fc / fs)
        b, a = [alpha], [1.0, alpha - 1.0]
        zi = signal.lfilter_zi(b, a)[:, None] * x[0]
        y, _ = signal.lfilter(b, a, x, axis=0, zi=zi)
        q = 5.0 / 4096
        return np.clip(np.round(y / q), 0, 4095) * q

    acc_V = analog(z_a + f_S @ K_a.T, 110e-6 * G_STD * np.linalg.norm(K_a, axis=1), 50.0)
    gyro_V = analog(
        z_g + omega_S @ K_g.T + f_S @ G.T, 0.05 * DEG * np.linalg.norm(K_g, axis=1), 40.0
    )
    truth = dict(K_a=K_a, z_a=z_a, K_g=K_g, z_g=z_g, G=G)
    return acc_V, gyro_V, fs, truth


def _accel_frame(K_a):
    """R_S_H of the accelerometer-defined frame (x along row 0, y in the rows-0/1 plane)."""
    x = K_a[0] / np.linalg.norm(K_a[0])
    y = K_a[1] - (K_a[1] @ x) * x
    y /= np.linalg.norm(y)
    return np.vstack([x, y, np.cross(x, y)])


def _unit_rows(K):
    return K / np.linalg.norm(K, axis=1, keepdims=True)


# --------------------------------------------------------------------------------------
# fit_rotation (eq. 1–5)
# --------------------------------------------------------------------------------------
def test_fit_rotation_noise_free_exact():
    rng = np.random.default_rng(100)
    R_true = Rotation.random(random_state=rng).as_matrix()
    v_S = rng.normal(size=(5, 3))
    fit = fit_rotation(v_S, 9.81 * _unit_rows(v_S) @ R_true.T)
    np.testing.assert_allclose(fit.R, R_true, atol=1e-12)
    np.testing.assert_allclose(fit.R_B_S, fit.R)
    assert fit.residuals.shape == (5,) and np.all(fit.residuals < 1e-12)
    assert fit.covariance.shape == (3, 3) and np.allclose(fit.covariance, 0, atol=1e-20)


def test_fit_rotation_two_vectors():
    rng = np.random.default_rng(101)
    R_true = Rotation.random(random_state=rng).as_matrix()
    v_S = np.array([[1.0, 0.0, 0.0], [0.6, 0.8, 0.0]])
    fit = fit_rotation(v_S, v_S @ R_true.T)
    np.testing.assert_allclose(fit.R, R_true, atol=1e-12)


def test_fit_rotation_reflection_case():
    # v_B is a mirror image of v_S: the plain eq. 4 (U Vᵀ) returns a reflection
    rng = np.random.default_rng(102)
    v_S = rng.normal(size=(6, 3))
    M = Rotation.random(random_state=rng).as_matrix() @ np.diag([1.0, 1.0, -1.0])
    v_B = v_S @ M.T
    a, b = _unit_rows(v_S), _unit_rows(v_B)
    U, _, Vt = np.linalg.svd(b.T @ a)
    assert np.linalg.det(U @ Vt) == pytest.approx(-1.0)  # the case eq. 5 exists for
    fit = fit_rotation(v_S, v_B)
    assert np.linalg.det(fit.R) == pytest.approx(1.0)
    np.testing.assert_allclose(fit.R.T @ fit.R, np.eye(3), atol=1e-12)
    # the optimum over proper rotations, independently: scipy's Kabsch
    r, _ = Rotation.align_vectors(b, a)
    np.testing.assert_allclose(fit.R, r.as_matrix(), atol=1e-10)
    assert fit.residuals.max() > 0.1  # a mirror cannot be matched by a rotation


def test_fit_rotation_matches_scipy_align_vectors_weighted():
    rng = np.random.default_rng(103)
    R_true = Rotation.random(random_state=rng).as_matrix()
    a = _unit_rows(rng.normal(size=(8, 3)))
    b = _unit_rows(a @ R_true.T + 0.01 * rng.normal(size=(8, 3)))
    w = rng.uniform(0.5, 2.0, 8)
    fit = fit_rotation(3.0 * a, 9.81 * b, weights=w)
    r, _, sens = Rotation.align_vectors(b, a, weights=w, return_sensitivity=True)
    np.testing.assert_allclose(fit.R, r.as_matrix(), atol=1e-10)
    # the geometry part of the covariance: scipy's sensitivity matrix (error as a rotation
    # vector of frame B) is ∝ (Σ w (I − b bᵀ))⁻¹; compare the shapes (scale-free). scipy
    # uses the measured b, imubio the fitted R a: they differ by the noise (0.01), hence atol
    P = fit.covariance / np.trace(fit.covariance)
    np.testing.assert_allclose(P, sens / np.trace(sens), atol=0.01)
    # residual angles, independently
    cosang = np.einsum("ij,ij->i", a @ r.as_matrix().T, b)
    np.testing.assert_allclose(fit.residuals, np.arccos(np.clip(cosang, -1, 1)), atol=1e-7)


def test_fit_rotation_collinear_raises():
    v = np.array([[0.0, 0.0, 1.0], [0.0, 0.0, 2.0], [0.0, 0.0, -1.0]])
    with pytest.raises(DegenerateInputError, match="parallel"):
        fit_rotation(v, v)


def test_fit_rotation_too_few_raises():
    with pytest.raises(DegenerateInputError, match="at least two"):
        fit_rotation(np.array([[0.0, 0.0, 1.0]]), np.array([[0.0, 1.0, 0.0]]))
    with pytest.raises(DegenerateInputError, match="at least two"):
        v = np.eye(3)
        fit_rotation(v, v, weights=[1.0, 0.0, 0.0])


def test_fit_rotation_nan_raises():
    v = np.eye(3)
    v_B = v.copy()
    v_B[1, 2] = np.nan
    with pytest.raises(DegenerateInputError, match=r"rows \[1\]"):
        fit_rotation(v, v_B)


def test_fit_rotation_mismatched_raises():
    with pytest.raises(DegenerateInputError, match="same shape"):
        fit_rotation(np.eye(3), np.eye(3)[:2])
    with pytest.raises(DegenerateInputError, match="same shape"):
        fit_rotation(np.ones((4, 2)), np.ones((4, 2)))
    with pytest.raises(DegenerateInputError, match="weights"):
        fit_rotation(np.eye(3), np.eye(3), weights=[1.0, -1.0, 1.0])
    with pytest.raises(ValueError):  # the base class a caller may catch
        fit_rotation(np.eye(3), np.zeros((3, 3)))


def test_fit_rotation_near_degenerate_warns():
    rng = np.random.default_rng(104)
    # five directions within ~2° of z: the rotation about z is poorly determined
    v_S = np.column_stack([0.03 * rng.normal(size=(5, 2)), np.ones(5)])
    with pytest.warns(DegenerateGeometryWarning, match="poorly determined"):
        fit = fit_rotation(v_S, v_S)
    assert fit.condition > 100
    v_S = np.eye(3)  # well spread: no warning
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        assert fit_rotation(v_S, v_S).condition == pytest.approx(1.0)


def test_fit_rotation_covariance_monte_carlo():
    # Five poses with an anisotropic geometry; both sides noisy (σ = 0.5° per tangent axis
    # each). The predicted covariance (mean over trials) must match the empirical spread of
    # δθ = log(R_true R_estᵀ) (in B). Each whitened variance is a mean of n_trials squared
    # standard normals: relative std sqrt(2/n_trials); tolerance 3 of those.
    rng = np.random.default_rng(105)
    n_trials = 3000
    R_true = Rotation.from_rotvec([0.4, -0.2, 1.1]).as_matrix()
    a0 = _unit_rows(np.array([[0.2, 0.1, 1.0], [0.6, 0.0, 0.8], [0.0, 0.5, 0.9],
                              [-0.4, 0.2, 0.9], [0.3, -0.5, 0.8]]))
    sigma = 0.5 * DEG
    errs = np.empty((n_trials, 3))
    covs = np.empty((n_trials, 3, 3))
    for k in range(n_trials):
        a = _unit_rows(a0 + sigma * rng.normal(size=a0.shape))
        b = _unit_rows(a0 @ R_true.T + sigma * rng.normal(size=a0.shape))
        fit = fit_rotation(a, b)
        errs[k] = Rotation.from_matrix(R_true @ fit.R.T).as_rotvec()
        covs[k] = fit.covariance
    P = covs.mean(axis=0)
    E = errs.T @ errs / n_trials
    tol = 3 * np.sqrt(2 / n_trials)
    assert np.trace(E) / np.trace(P) == pytest.approx(1.0, abs=tol)
    L = np.linalg.cholesky(np.linalg.inv(P))  # whiten with the prediction
    Ew = L.T @ E @ L
    np.testing.assert_allclose(np.diag(Ew), 1.0, atol=tol)
    # the geometry is anisotropic (not a test that cannot fail): the z error is largest
    ev = np.linalg.eigvalsh(P)
    assert ev[-1] / ev[0] > 3
    # predicted_error_deg is sqrt(trace) of the covariance
    assert fit.predicted_error_deg == pytest.approx(np.degrees(np.sqrt(np.trace(fit.covariance))))


# --------------------------------------------------------------------------------------
# rests
# --------------------------------------------------------------------------------------
def test_find_rests_recovers_static_stretches():
    rng = np.random.default_rng(200)
    acc, gyro, fs, _ = _simulate_static_set(rng, poses=("+z", "-x", "+y"), turn_axes="")
    rests = find_rests(acc, gyro, fs)
    # truth: rests at [0, 5), [7, 12), [14, 19) s (2 s moves between)
    true = [(0.0, 5.0), (7.0, 12.0), (14.0, 19.0)]
    assert len(rests) == 3
    for s, (t0, t1) in zip(rests, true):
        assert t0 * fs <= s.start and s.stop <= t1 * fs  # inside the true rest
        assert (s.stop - s.start) / fs > (t1 - t0) - 1.2  # and most of it


def test_find_rests_rejects_slow_constant_rate_turn():
    # a 1 s long stretch of constant 20 °/s rate has a low moving std but is no rest
    rng = np.random.default_rng(201)
    fs = 500.0
    n = int(12 * fs)
    t = np.arange(n) / fs
    rate = np.interp(t, [0, 4, 4.5, 7.5, 8, 12], [0, 0, 20, 20, 0, 0]) * DEG
    gyro = 2.5 + 0.0125 / DEG * rate[:, None] * [0, 0, 1] + 0.005 * rng.normal(size=(n, 3))
    acc = 2.5 + 0.001 * rng.normal(size=(n, 3))
    rests = find_rests(acc, gyro, fs)
    assert len(rests) == 2
    assert rests[0].stop <= 4 * fs and rests[1].start >= 8 * fs


def test_find_rests_nan_raises():
    acc = np.full((1000, 3), 2.5)
    acc[10, 1] = np.nan
    with pytest.raises(DegenerateInputError, match="1 NaN"):
        find_rests(acc, np.full((1000, 3), 2.5), 500.0)


# --------------------------------------------------------------------------------------
# accelerometer
# --------------------------------------------------------------------------------------
def _six_pose_means(K_H, zero, g=G_LOCAL, tilts=None):
    f = g * np.vstack([np.eye(3), -np.eye(3)])
    if tilts is not None:  # small rotations of the gravity direction, one per pose
        f = np.array([Rotation.from_rotvec(t).apply(fi) for t, fi in zip(tilts, f)])
    return zero + f @ K_H.T


def test_accel_six_position_noise_free_full_matrix():
    rng = np.random.default_rng(300)
    K_H = np.diag([0.1, 0.104, 0.097]) + (1 - np.eye(3)) * rng.uniform(-0.0015, 0.0015, (3, 3))
    zero = np.array([2.49, 2.52, 2.47])
    v = _six_pose_means(K_H, zero)
    for method in ("six_position", "tilt_robust"):
        cal = accel_six_position(v, method=method)
        np.testing.assert_allclose(cal.zero_V, zero, atol=1e-12)
        # K in S times R_S_H gives back the housing-frame matrix; K lower-triangular
        np.testing.assert_allclose(cal.K @ cal.R_S_H, K_H, atol=1e-12)
        assert np.allclose(np.triu(cal.K, 1), 0) and np.all(np.diag(cal.K) > 0)
        np.testing.assert_allclose(cal.R_S_H, _accel_frame(K_H), atol=1e-12)
        np.testing.assert_allclose(cal.sensitivity, np.linalg.norm(K_H, axis=1), rtol=1e-12)
        # apply(): the +x pose reads +g along the accelerometer x axis (S x)
        f = cal.apply(v[0])
        np.testing.assert_allclose(f, _accel_frame(K_H) @ [G_LOCAL, 0, 0], atol=1e-12)


def test_accel_six_position_paper_method_diagonal():
    K_H = np.diag([0.1, 0.104, 0.097])
    zero = np.array([2.49, 2.52, 2.47])
    v = _six_pose_means(K_H, zero)
    cal = accel_six_position(v[:3], method="paper")  # up poses suffice in the paper's method
    np.testing.assert_allclose(cal.zero_V, zero, atol=1e-12)
    np.testing.assert_allclose(cal.K, K_H, atol=1e-12)
    assert cal.method == "paper"


def test_accel_six_position_tilt_robust_offset():
    # 0.2° tilt per pose, 1.5 % cross-axis: the plain least squares offset takes up the
    # tilt of the horizontal poses (≈ g·ε·2/6 ≈ 0.7 mg here); the tilt-robust one only
    # cross-axis × tilt (≤ 0.02·g·ε ≈ 0.07 mg) plus the second order g·ε²/2.
    rng = np.random.default_rng(301)
    K_H = np.diag([0.1, 0.104, 0.097]) @ (np.eye(3) + (1 - np.eye(3)) * 0.015)
    zero = np.array([2.49, 2.52, 2.47])
    eps = 0.2 * DEG
    phis = rng.uniform(0, 2 * np.pi, 6)
    tilts = eps * np.column_stack([np.cos(phis), np.sin(phis), np.zeros(6)])
    tilts = np.array([Rotation.align_vectors([[0, 0, 1]], [f])[0].inv().apply(t)
                      for t, f in zip(tilts, np.vstack([np.eye(3), -np.eye(3)]))])
    v = _six_pose_means(K_H, zero, tilts=tilts)
    sens = np.linalg.norm(K_H, axis=1)
    err = {m: np.abs(accel_six_position(v, method=m).zero_V - zero) / sens / G_LOCAL
           for m in ("six_position", "tilt_robust")}
    bound = 0.03 * eps + eps**2  # in g
    assert np.all(err["tilt_robust"] < bound)
    assert err["six_position"].max() > 3 * bound  # the plain method really is affected


def test_accel_six_position_missing_down_names_axis():
    v = _six_pose_means(np.eye(3) * 0.1, np.full(3, 2.5))
    with pytest.raises(DegenerateInputError, match="no 'down' pose for z"):
        accel_six_position(v[:5])
    with pytest.raises(DegenerateInputError, match="not one axis up or down"):
        accel_six_position(np.vstack([v, 2.5 + 0.07 * np.array([[1, 1, 0]])]))
    with pytest.raises(DegenerateInputError, match="unknown method"):
        accel_six_position(v, method="magic")


# --------------------------------------------------------------------------------------
# gyro
# --------------------------------------------------------------------------------------
def test_gyro_bias_separates_g_sensitivity():
    rng = np.random.default_rng(400)
    f = G_LOCAL * np.vstack([np.eye(3), -np.eye(3), np.eye(3)])  # unbalanced: extra up rests
    G = 2e-4 * rng.uniform(-1, 1, (3, 3))
    b = np.array([2.4, 2.55, 2.6])
    gb = gyro_bias(b + f @ G.T, f)
    np.testing.assert_allclose(gb.bias_V, b, atol=1e-12)
    np.testing.assert_allclose(gb.G, G, atol=1e-12)
    np.testing.assert_allclose(gb.at(f[:2]), b + f[:2] @ G.T, atol=1e-12)
    gb0 = gyro_bias(b + f @ G.T, f, fit_g_sensitivity=False)
    np.testing.assert_allclose(gb0.G, 0)


def test_gyro_bias_degenerate_raises():
    f = G_LOCAL * np.tile([0.0, 0.0, 1.0], (5, 1))
    with pytest.raises(DegenerateInputError, match="fit_g_sensitivity=False"):
        gyro_bias(np.full((5, 3), 2.5), f)


def test_gyro_from_turns_misaligned_both_senses():
    # noise-free analytic turns: ∫ ω dt = ±2π u exactly (Riemann sum of min-jerk ≈ exact)
    rng = np.random.default_rng(401)
    fs, T = 500.0, 6.0
    n = int(T * fs)
    _, sd = _min_jerk(n, T)
    K = np.diag([0.70, 0.75, 0.66]) @ np.array(
        [Rotation.from_rotvec(rng.uniform(-1, 1, 3) * DEG).apply(e) for e in np.eye(3)])
    G = 1e-4 * rng.uniform(-1, 1, (3, 3))
    b = np.array([2.45, 2.5, 2.55])
    ups = _unit_rows(np.eye(3) + 0.01 * rng.normal(size=(3, 3)))
    senses = np.array([1.0, -1.0, 1.0])
    parts = [b + np.outer(s * 2 * np.pi * sd, K @ u) + G_LOCAL * u @ G.T
             for u, s in zip(ups, senses)]
    v = np.vstack(parts)
    turns = [slice(i * n, (i + 1) * n) for i in range(3)]
    cal = gyro_from_turns(v, fs, turns, ups, GyroBias(b, G, np.zeros((0, 3))))
    np.testing.assert_allclose(cal.K, K, rtol=1e-6, atol=1e-7)
    np.testing.assert_allclose(cal.turn_axes_S, senses[:, None] * ups, atol=1e-12)
    assert cal.misalignment_deg() == pytest.approx(
        np.degrees(np.arccos(np.diag(_unit_rows(K)))), abs=1e-4)
    # apply(): a rate about S z reads back
    w = np.array([[0.1, -0.2, 0.3]])
    np.testing.assert_allclose(cal.apply(b + w @ K.T + [[0, 0, G_LOCAL]] @ G.T,
                                         f_S=[[0, 0, G_LOCAL]]), w, atol=1e-6)


def test_gyro_from_turns_too_few_raises():
    bias = GyroBias(np.full(3, 2.5), np.zeros((3, 3)), np.zeros((0, 3)))
    v = np.full((3000, 3), 2.5)
    with pytest.raises(DegenerateInputError, match="three turns"):
        gyro_from_turns(v, 500.0, [slice(0, 1000)] * 2, np.eye(3)[:2], bias)
    with pytest.raises(DegenerateInputError, match="do not span"):
        v2 = v.copy()
        v2[:, 2] += 0.1
        gyro_from_turns(v2, 500.0, [slice(0, 1000)] * 3, np.tile([0, 0, 1.0], (3, 1)), bias)


# --------------------------------------------------------------------------------------
# the whole characterisation on the private twin: the DESIGN goals
# --------------------------------------------------------------------------------------
def _errors(cal, truth):
    acc, gyr = cal.accel, cal.gyro
    s_a = np.linalg.norm(truth["K_a"], axis=1)
    s_g = np.linalg.norm(truth["K_g"], axis=1)
    e = {
        "accel_offset_mg": np.abs(acc.zero_V - truth["z_a"]) / s_a / G_STD * 1e3,
        "accel_sens_pct": np.abs(acc.sensitivity / s_a - 1) * 100,
        "gyro_bias_dps": np.abs(gyr.bias_V - truth["z_g"]) / s_g / DEG,
        "gyro_sens_pct": np.abs(gyr.sensitivity / s_g - 1) * 100,
    }
    # misalignment of gyro axis k relative to accelerometer axis k, as a small-rotation
    # vector m_k = a_k × g_k in the accelerometer-defined frame (truth: frame S* built from
    # the true accelerometer matrix, independently of the library)
    R_S_H = _accel_frame(truth["K_a"])
    a_true = _unit_rows(truth["K_a"]) @ R_S_H.T
    g_true = _unit_rows(truth["K_g"]) @ R_S_H.T
    m_true = np.cross(a_true, g_true)
    m_est = np.cross(acc.axes_S, gyr.axes_S)
    e["gyro_misalignment_deg"] = np.degrees(np.linalg.norm(m_est - m_true, axis=1))
    e["gyro_axis_in_S_deg"] = np.degrees(np.linalg.norm(np.cross(gyr.axes_S, g_true), axis=1))
    return e


# The DESIGN's goals. Expected errors from the simulated noise (for orientation):
# accel offset: tilt-robust pairs → cross-axis·g·ε ≈ 0.02·3.5 mrad ≈ 0.07 mg, 5 s means of
# 1 mg rms noise ≈ 0.03 mg; sensitivity ≈ ε²/2 + noise ≈ 0.003 %. Gyro bias: 0.05 (°/s)/√Hz
# over ≥ 45 s of rests ≈ 0.005 °/s; sensitivity: angle random walk over a 7 s turn
# 0.05·√3.5 ≈ 0.09° of 360° ≈ 0.03 %; misalignment ≈ 0.1° (turn-angle noise and the
# accelerometer's tilt-limited cross-axis terms). Goals sit ≥ 2× above those.
GOALS = {
    "accel_offset_mg": 1.0,
    "accel_sens_pct": 0.1,
    "gyro_bias_dps": 0.05,
    "gyro_sens_pct": 0.3,
    "gyro_misalignment_deg": 0.2,
}


@pytest.mark.parametrize(
    "seed, turns",
    [(500, dict()), (501, dict(turn_about_normal=True, lever_m=0.03))],
    ids=["turns-about-vertical", "turns-about-tilted-table-normal-3cm-off-axis"],
)
def test_characterise_meets_design_goals(seed, turns):
    rng = np.random.default_rng(seed)
    acc, gyro, fs, truth = _simulate_static_set(rng, **turns)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # a clean static set raises no warning
        cal = characterise(acc, gyro, fs)
    assert cal.pose_labels.count("other") == 0
    assert sorted(set(cal.pose_labels)) == ["+x", "+y", "+z", "-x", "-y", "-z"]
    assert len(cal.turns) == 3
    e = _errors(cal, truth)
    for k, goal in GOALS.items():
        assert np.all(e[k] <= goal), (k, e[k])
    s = cal.summary()
    assert isinstance(s, pd.DataFrame) and list(s.index) == ["x", "y", "z"]
    np.testing.assert_allclose(s["gyro_misalignment_deg"], cal.gyro.misalignment_deg())
    # calibrated rest readings: |f| = g and ω ≈ 0
    f_S, omega_S = cal.apply(acc[cal.rests[0]], gyro[cal.rests[0]])
    assert np.linalg.norm(f_S.mean(axis=0)) == pytest.approx(G_LOCAL, rel=1e-3)
    assert np.all(np.abs(omega_S.mean(axis=0)) < 0.05 * DEG)


def test_characterise_turn_axis_fit_removes_table_tilt():
    # turns slid round on a table tilted 0.2°: the axis is the table normal, not the
    # vertical of the rests. Taking the vertical puts ~0.2° into the gyro axes (≈ the
    # tilt, 0.24° median over seeds); the fitted circle centre removes it (≈ 0.04°).
    rng = np.random.default_rng(504)
    acc, gyro, fs, truth = _simulate_static_set(rng, turn_about_normal=True, tilt_deg=0.3)
    fitted = _errors(characterise(acc, gyro, fs), truth)["gyro_misalignment_deg"]
    vertical = _errors(characterise(acc, gyro, fs, refine_turn_axis=False), truth)[
        "gyro_misalignment_deg"]
    assert fitted.max() < 0.1
    assert vertical.max() > 0.2


def test_characterise_paper_method_runs_without_down_poses():
    rng = np.random.default_rng(505)
    acc, gyro, fs, truth = _simulate_static_set(rng, poses=("+z", "+x", "+y"), rest_s=3.0)
    with pytest.warns(DegenerateGeometryWarning, match="g-sensitivity is not fitted"):
        cal = characterise(acc, gyro, fs, accel_method="paper")
    assert cal.accel.method == "paper" and np.allclose(np.triu(cal.accel.K, 1), 0)
    # the paper's offsets carry the cross-axis terms and the tilt: a few mg, not 1 mg
    e = _errors(cal, truth)
    # v0 of axis j = mean of the two other "up" poses: their ±1.5 % cross-axis (≤ 15 mg)
    # plus the tilt (3.5 mg) enter it; a sign or pose mix-up would be ≥ 100 mg
    assert np.all(e["accel_offset_mg"] < 20)


def test_characterise_missing_down_pose_message():
    rng = np.random.default_rng(502)
    acc, gyro, fs, _ = _simulate_static_set(rng, poses=("+z", "+x", "-x", "+y", "-y"),
                                            turn_axes="", rest_s=2.0)
    with pytest.raises(DegenerateInputError, match="no 'down' pose for z") as ei:
        characterise(acc, gyro, fs)
    assert "found rests" in str(ei.value) and "up and down" in str(ei.value)


def test_characterise_missing_turn_message():
    rng = np.random.default_rng(503)
    acc, gyro, fs, _ = _simulate_static_set(rng, turn_axes="xy", rest_s=2.0)
    with pytest.raises(DegenerateInputError, match=r"with x, y up"):
        characterise(acc, gyro, fs)


# --------------------------------------------------------------------------------------
# eq. 1–5 with the lab vertical estimated
# --------------------------------------------------------------------------------------
def _tilted_poses(rng, n, tilt_deg, sigma):
    """n random thigh orientations, a lab tilted by tilt_deg, direction noise σ [rad]."""
    from scipy.spatial.transform import Rotation

    R_B_S = Rotation.random(random_state=rng).as_matrix()
    axis = np.array([np.cos(rng.uniform(0, 2 * np.pi)), np.sin(rng.uniform(0, 2 * np.pi)), 0.0])
    up_G = Rotation.from_rotvec(np.radians(tilt_deg) * axis).apply([0.0, 0.0, 1.0])
    R_G_B = Rotation.random(n, random_state=rng).as_matrix()
    clean = np.einsum("ji,nkj,k->ni", R_B_S, R_G_B, up_G)  # R_B_Sᵀ R_G_Bᵀ up_G
    noise = Rotation.from_rotvec(rng.normal(scale=sigma, size=(n, 3))).apply(clean)
    return 9.81 * noise, R_G_B, R_B_S, up_G


def test_fit_rotation_and_vertical_removes_the_lab_tilt():
    # A 0.3° lab tilt with 0.05° direction noise: the plain fit (z taken as up) carries the
    # tilt into R; the joint fit must recover R to the noise level (≤ 5σ_angle with 5 poses)
    # and the vertical likewise.
    from imubio.calibration import fit_rotation_and_vertical

    rng = np.random.default_rng(710)
    sigma = np.radians(0.05)
    v_S, R_G_B, R_B_S, up_G = _tilted_poses(rng, 5, 0.3, sigma)
    plain = fit_rotation(v_S, np.einsum("nji,j->ni", R_G_B, [0.0, 0.0, 1.0]))
    joint, up = fit_rotation_and_vertical(v_S, R_G_B)

    def angle(R):
        return np.degrees(np.arccos(np.clip((np.trace(R.T @ R_B_S) - 1) / 2, -1, 1)))

    assert angle(plain.R) > 0.15  # most of the 0.3° tilt lands in the plain fit
    assert angle(joint.R) < 5 * np.degrees(sigma)
    assert np.degrees(np.arccos(np.clip(up @ up_G, -1, 1))) < 5 * np.degrees(sigma)


def test_fit_rotation_and_vertical_covariance_matches_monte_carlo():
    # The joint covariance (R's block, tilt uncertainty propagated) against the empirical
    # spread over 300 noisy repeats of one geometry; the mean squared error / predicted
    # trace ratio has a relative standard error of about sqrt(2 / (3·300)) ≈ 5 %, and the
    # σ² estimate from 2n − 5 = 5 dof adds scatter, so accept 1 ± 0.3.
    from scipy.spatial.transform import Rotation
    from imubio.calibration import fit_rotation_and_vertical

    rng = np.random.default_rng(711)
    sigma = np.radians(0.1)
    _, R_G_B, R_B_S, up_G = _tilted_poses(rng, 5, 0.25, sigma)
    clean = np.einsum("ji,nkj,k->ni", R_B_S, R_G_B, up_G)
    sq_err, predicted = [], []
    for _ in range(300):
        noisy = Rotation.from_rotvec(rng.normal(scale=sigma, size=(5, 3))).apply(clean)
        fit, _ = fit_rotation_and_vertical(noisy, R_G_B)
        dtheta = Rotation.from_matrix(R_B_S @ fit.R.T).as_rotvec()
        sq_err.append(dtheta @ dtheta)
        predicted.append(np.trace(fit.covariance))
    ratio = np.mean(sq_err) / np.mean(predicted)
    assert 0.7 < ratio < 1.3, ratio


def test_fit_rotation_and_vertical_needs_three_poses():
    from imubio.calibration import fit_rotation_and_vertical

    rng = np.random.default_rng(712)
    v_S, R_G_B, _, _ = _tilted_poses(rng, 2, 0.2, 1e-3)
    with pytest.raises(DegenerateInputError, match="at least 3"):
        fit_rotation_and_vertical(v_S, R_G_B)
