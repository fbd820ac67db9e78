"""A hinge's axis from two gyros (Seel, Raisch and Schauer 2014) and the heading it gives, on
synthetic hinges with known axes: tolerances from the simulated gyro and orientation noise,
the fits checked against scipy's least_squares."""

import numpy as np
import pytest
from scipy.optimize import least_squares
from scipy.spatial.transform import Rotation

from imubio import hinge_axis
from imubio.errors import DegenerateInputError

#: Simulated gyro white noise per axis [rad/s] (0.57 °/s, about the twin's gyro RMSE).
GYRO_SD = 0.01
#: The known axes: the hinge in the proximal sensor's frame and in the distal one's.
J1 = np.array([0.2, -0.3, 0.93]) / np.linalg.norm([0.2, -0.3, 0.93])
J2 = np.array([-0.4, 0.1, 0.91]) / np.linalg.norm([-0.4, 0.1, 0.91])


def _hinged_gyros(rng, n=1500, fs=100.0):
    """Two sensors on a hinge: the proximal one tumbling (a few rad/s about every axis), the
    hinge angle swinging; ω₂ = R_S2_S1 ω₁ + θ̇ j₂ (noise-free)."""
    t = np.arange(n) / fs
    omega1 = np.column_stack([a * np.sin(2 * np.pi * f * t + p) for a, f, p in
                              ((1.0, 0.31, 0.0), (0.7, 0.47, 1.0), (1.5, 0.23, 2.0))])
    theta = 1.2 * np.sin(2 * np.pi * 0.4 * t)
    theta_dot = 1.2 * 2 * np.pi * 0.4 * np.cos(2 * np.pi * 0.4 * t)
    R_c = Rotation.align_vectors([J1], [J2])[0].as_matrix()          # carries j₂ (in S₂) onto j₁ (in S₁)
    R_S1_S2 = R_c @ Rotation.from_rotvec(theta[:, None] * J2).as_matrix()
    omega2 = np.einsum("nji,nj->ni", R_S1_S2, omega1) + theta_dot[:, None] * J2
    return omega1, omega2


def _angle_deg(a, b):
    return float(np.degrees(np.arccos(np.clip(abs(np.dot(a, b)), -1.0, 1.0))))


def _predicted_axis_sd_deg(w1, w2, fit):
    """1σ of each axis's direction [°] from the residuals and the normal equations at the
    solution (Gauss–Newton's covariance σ_e² (JᵀJ)⁻¹, per axis the larger of its two)."""
    b1, b2 = hinge_axis._basis_about(fit.j1_S1), hinge_axis._basis_about(fit.j2_S2)
    J = np.hstack([hinge_axis._jacobian(w1, fit.j1_S1, hinge_axis._axis_derivatives(0, 0, b1)),
                   -hinge_axis._jacobian(w2, fit.j2_S2, hinge_axis._axis_derivatives(0, 0, b2))])
    cov = fit.rms_residual ** 2 * np.linalg.inv(J.T @ J)
    sd = np.sqrt(np.diag(cov))
    return np.degrees(max(sd[0], sd[1])), np.degrees(max(sd[2], sd[3]))


def test_hinge_axes_recover_the_known_axes_within_the_noise():
    rng = np.random.default_rng(28)
    w1, w2 = _hinged_gyros(rng)
    w1 = w1 + rng.normal(0.0, GYRO_SD, w1.shape)
    w2 = w2 + rng.normal(0.0, GYRO_SD, w2.shape)
    fit = hinge_axis.hinge_axes(w1, w2)
    sd1, sd2 = _predicted_axis_sd_deg(w1, w2, fit)
    # each of the two directions of an axis is within 4σ (4σ·√2 for the angle of both)
    assert _angle_deg(fit.j1_S1, J1) <= 4 * np.sqrt(2) * sd1, (_angle_deg(fit.j1_S1, J1), sd1)
    assert _angle_deg(fit.j2_S2, J2) <= 4 * np.sqrt(2) * sd2, (_angle_deg(fit.j2_S2, J2), sd2)
    assert 0.01 < sd1 < 1.0 and 0.01 < sd2 < 1.0        # the noise is resolved, and it matters
    # the residual is the noise's: |n × j| of both gyros, about √2 σ in all
    assert fit.rms_residual == pytest.approx(np.sqrt(2) * GYRO_SD, rel=0.2)


def test_hinge_axes_without_noise_are_exact():
    w1, w2 = _hinged_gyros(np.random.default_rng(1))
    fit = hinge_axis.hinge_axes(w1, w2)
    assert _angle_deg(fit.j1_S1, J1) < 1e-6 and _angle_deg(fit.j2_S2, J2) < 1e-6
    assert fit.rms_residual < 1e-9


def test_hinge_axes_agree_with_scipy_least_squares():
    rng = np.random.default_rng(7)
    w1, w2 = _hinged_gyros(rng, n=800)
    w1, w2 = w1 + rng.normal(0.0, GYRO_SD, w1.shape), w2 + rng.normal(0.0, GYRO_SD, w2.shape)
    fit = hinge_axis.hinge_axes(w1, w2)

    def sph(x):
        return np.array([np.cos(x[0]) * np.cos(x[1]), np.cos(x[0]) * np.sin(x[1]), np.sin(x[0])])

    guesses = [v / np.linalg.norm(v) for v in (J1 + 0.1, J2 - 0.1)]
    start = np.concatenate([[np.arcsin(v[2]), np.arctan2(v[1], v[0])] for v in guesses])
    ref = least_squares(lambda x: hinge_axis.hinge_residual(w1, w2, sph(x[:2]), sph(x[2:])), start,
                        xtol=1e-14, ftol=1e-14, gtol=1e-14)
    assert _angle_deg(fit.j1_S1, sph(ref.x[:2])) < 1e-5
    assert _angle_deg(fit.j2_S2, sph(ref.x[2:])) < 1e-5


def test_hinge_axes_refuse_still_segments_and_too_few_samples():
    with pytest.raises(DegenerateInputError, match="do not determine"):
        hinge_axis.hinge_axes(np.zeros((100, 3)), np.zeros((100, 3)), guess1_S1=[0, 0, 1.0],
                              guess2_S2=[0, 0, 1.0])
    with pytest.raises(DegenerateInputError, match="at least"):
        hinge_axis.hinge_axes(np.ones((5, 3)), np.ones((5, 3)))
    with pytest.raises(DegenerateInputError, match="same instants"):
        hinge_axis.hinge_axes(np.ones((50, 3)), np.ones((40, 3)))


def test_point_along_flips_only_an_axis_pointing_away():
    assert np.allclose(hinge_axis.point_along([0, 0, -1.0], [0, 0.2, 1.0]), [0, 0, 1.0])
    assert np.allclose(hinge_axis.point_along([0, 0, 1.0], [0, 0.2, 1.0]), [0, 0, 1.0])


#: Simulated orientation noise of each 6-D filter, per axis [rad] (0.2°).
ORIENTATION_SD = np.radians(0.2)


def _hinged_orientations(rng, delta_deg, n=600):
    """Two segments on a hinge about j (z of both frames) in earth frames a turn δ apart: the
    proximal segment pitching 90° and rolling, the distal one flexing by 0–90° against it."""
    s = np.linspace(0.0, 1.0, n)
    R_1 = (Rotation.from_euler("y", 15 * np.sin(3 * s)[:, None], degrees=True)
           * Rotation.from_euler("z", 90 * s[:, None], degrees=True)).as_matrix()
    R_2 = R_1 @ Rotation.from_euler("z", (-90 * s + 30 * np.sin(5 * s))[:, None], degrees=True).as_matrix()
    R_2 = Rotation.from_euler("z", -delta_deg, degrees=True).as_matrix() @ R_2
    noise = [Rotation.from_rotvec(rng.normal(0.0, ORIENTATION_SD, (n, 3))).as_matrix() for _ in range(2)]
    return R_1 @ noise[0], R_2 @ noise[1]


def test_hinge_heading_recovers_the_turn_within_its_formal_error():
    rng = np.random.default_rng(3)
    R_1, R_2 = _hinged_orientations(rng, 40.0)
    fit = hinge_axis.hinge_heading(R_1, R_2, [0.05, 0.05, 1.0], [-0.05, 0.0, 1.0], turn_rad=np.radians(35.0))
    # white noise, as the formal error assumes: within 4σ of it
    assert abs(np.degrees(fit.turn_rad) - 40.0) <= 4 * np.degrees(fit.turn_sd_rad), fit
    assert np.degrees(fit.turn_sd_rad) < 0.2
    assert _angle_deg(fit.j1_B1, [0, 0, 1.0]) < 0.5 and _angle_deg(fit.j2_B2, [0, 0, 1.0]) < 0.5


#: Simulated accelerometer white noise per axis [m/s²] (about the twin's residual after 6 Hz low-pass).
FORCE_SD = 0.02
#: The known joint centre in each sensor's frame [m] and the known heading between the filters [°].
O1, O2, TURN_DEG = np.array([-0.10, 0.25, 0.06]), np.array([-0.05, -0.05, -0.12]), -137.0


def _ball_joint(rng, n=800):
    """Two sensors on a ball joint (three rotational degrees of freedom, not a hinge): each
    orientation, rate and angular acceleration drawn at random, the joint centre's specific force
    in E₁ a random horizontal movement plus gravity; each sensor's specific force the centre's
    less K o (eq. 6), so the constraint holds exactly before noise."""
    R1 = Rotation.random(n, random_state=rng.integers(1 << 30)).as_matrix()
    R2 = Rotation.random(n, random_state=rng.integers(1 << 30)).as_matrix()
    w1, w2 = rng.normal(0, 1.0, (n, 3)), rng.normal(0, 1.0, (n, 3))
    wd1, wd2 = rng.normal(0, 3.0, (n, 3)), rng.normal(0, 3.0, (n, 3))
    F_E1 = np.column_stack([rng.normal(0, 0.5, (n, 2)), 9.81 + rng.normal(0, 0.5, n)])
    Rz = Rotation.from_euler("z", TURN_DEG, degrees=True).as_matrix()          # E₁ = R_z E₂

    def force(R, F_E, w, wd, o):
        return np.einsum("nji,nj->ni", R, F_E) - np.cross(wd, o) - np.cross(w, np.cross(w, o))

    return R1, force(R1, F_E1, w1, wd1, O1), w1, wd1, R2, force(R2, F_E1 @ Rz, w2, wd2, O2), w2, wd2


def test_centre_heading_without_noise_is_exact_and_takes_a_filters_tilt_as_an_offset():
    R1, f1, w1, wd1, R2, f2, w2, wd2 = _ball_joint(np.random.default_rng(5))
    fit = hinge_axis.centre_heading(R1, f1, w1, wd1, R2, f2, w2, wd2)
    assert np.degrees(fit.turn_rad) == pytest.approx(TURN_DEG, abs=1e-6)
    assert np.allclose(fit.o1_S1, O1, atol=1e-9) and np.allclose(fit.o2_S2, O2, atol=1e-9)
    assert fit.rms_residual_mps2 < 1e-9 and np.allclose(fit.offset_E1_mps2, 0.0, atol=1e-9)
    # the proximal filter's earth frame tilted by 0.3° (its vertical off): gravity leaks into the
    # horizontal as a constant 9.81·sin(0.3°) = 0.051 m/s², which the offset takes, δ unmoved to
    # first order (the centre's own force, 0.5 m/s² horizontal, tilts by 0.3° as well: 0.003 m/s²)
    tilt = Rotation.from_euler("x", 0.3, degrees=True).as_matrix()
    tilted = hinge_axis.centre_heading(tilt @ R1, f1, w1, wd1, R2, f2, w2, wd2)
    assert np.degrees(tilted.turn_rad) == pytest.approx(TURN_DEG, abs=0.02)
    assert np.linalg.norm(tilted.offset_E1_mps2) == pytest.approx(9.81 * np.sin(np.radians(0.3)), rel=0.1)


def test_centre_heading_recovers_the_turn_within_its_formal_error_and_agrees_with_least_squares():
    rng = np.random.default_rng(28)
    R1, f1, w1, wd1, R2, f2, w2, wd2 = _ball_joint(rng)
    f1 = f1 + rng.normal(0, FORCE_SD, f1.shape)
    f2 = f2 + rng.normal(0, FORCE_SD, f2.shape)
    fit = hinge_axis.centre_heading(R1, f1, w1, wd1, R2, f2, w2, wd2)
    # white noise, as the formal error assumes: within 4σ of the truth, and σ resolved
    sd = np.degrees(fit.turn_sd_rad)
    assert abs(np.degrees(fit.turn_rad) - TURN_DEG) <= 4 * sd and 0.001 < sd < 0.5, (fit, sd)
    # the residual is the two accelerometers' noise: √2 σ per component (10 % for the estimate's spread)
    assert fit.rms_residual_mps2 == pytest.approx(np.sqrt(2) * FORCE_SD, rel=0.1)

    # an independent reference: scipy's least_squares over all seven unknowns at once
    def residual(x):                 # x: o₁, o₂, the horizontal offset (2), δ
        Rz = Rotation.from_euler("z", x[8]).as_matrix()
        a = np.einsum("nij,nj->ni", R1, f1 + np.cross(wd1, x[:3]) + np.cross(w1, np.cross(w1, x[:3])))
        b = np.einsum("nij,nj->ni", R2, f2 + np.cross(wd2, x[3:6]) + np.cross(w2, np.cross(w2, x[3:6])))
        return (a - b @ Rz.T + np.r_[x[6:8], 0.0]).ravel()

    ref = least_squares(residual, np.r_[np.zeros(8), np.radians(TURN_DEG + 5.0)], xtol=1e-14, ftol=1e-14).x
    assert np.degrees(fit.turn_rad) == pytest.approx(np.degrees(ref[8]), abs=1e-5)
    assert np.allclose(np.r_[fit.o1_S1, fit.o2_S2, fit.offset_E1_mps2], ref[:8], atol=1e-7)


def test_centre_heading_refuses_still_segments_and_mismatched_arrays():
    R1, f1, w1, wd1, R2, f2, w2, wd2 = _ball_joint(np.random.default_rng(1))
    zero = np.zeros_like(w1)
    with pytest.raises(DegenerateInputError, match="do not determine the joint's centre"):
        hinge_axis.centre_heading(R1, f1, zero, zero, R2, f2, zero, zero)
    with pytest.raises(DegenerateInputError, match="on the same instants"):
        hinge_axis.centre_heading(R1, f1, w1, wd1, R2[:-1], f2[:-1], w2[:-1], wd2[:-1])
    nan = np.full_like(w1, np.nan)
    with pytest.raises(DegenerateInputError, match="only 0 samples"):
        hinge_axis.centre_heading(R1, f1, nan, wd1, R2, f2, w2, wd2)
