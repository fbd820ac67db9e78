"""Tests of imubio.alignment: eq. 1–5 (fit_rotation) and the joint lab-vertical fit."""

import warnings

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from imubio.alignment import fit_rotation, fit_rotation_and_vertical
from imubio.errors import DegenerateGeometryWarning, DegenerateInputError
from tests._static_set import DEG, _unit_rows


# --------------------------------------------------------------------------------------
# fit_rotation (eq. 1–5)
# --------------------------------------------------------------------------------------
def test_fit_rotation_noise_free_exact():
    rng = np.random.default_rng(100)
    R_true = Rotation.random(random_state=rng).as_matrix()
    v_S = rng.normal(size=(5, 3))
    fit = fit_rotation(v_S, 9.81 * _unit_rows(v_S) @ R_true.T)
    np.testing.assert_allclose(fit.R_B_S, R_true, atol=1e-12)
    np.testing.assert_allclose(fit.R_B_S, fit.R_B_S)
    assert fit.residuals.shape == (5,) and np.all(fit.residuals < 1e-12)
    assert fit.covariance.shape == (3, 3) and np.allclose(fit.covariance, 0, atol=1e-20)


def test_fit_rotation_two_vectors():
    rng = np.random.default_rng(101)
    R_true = Rotation.random(random_state=rng).as_matrix()
    v_S = np.array([[1.0, 0.0, 0.0], [0.6, 0.8, 0.0]])
    fit = fit_rotation(v_S, v_S @ R_true.T)
    np.testing.assert_allclose(fit.R_B_S, R_true, atol=1e-12)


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
    assert np.linalg.det(fit.R_B_S) == pytest.approx(1.0)
    np.testing.assert_allclose(fit.R_B_S.T @ fit.R_B_S, np.eye(3), atol=1e-12)
    # the optimum over proper rotations, independently: scipy's Kabsch
    r, _ = Rotation.align_vectors(b, a)
    np.testing.assert_allclose(fit.R_B_S, r.as_matrix(), atol=1e-10)
    assert fit.residuals.max() > 0.1  # a mirror cannot be matched by a rotation


def test_fit_rotation_matches_scipy_align_vectors_weighted():
    rng = np.random.default_rng(103)
    R_true = Rotation.random(random_state=rng).as_matrix()
    a = _unit_rows(rng.normal(size=(8, 3)))
    b = _unit_rows(a @ R_true.T + 0.01 * rng.normal(size=(8, 3)))
    w = rng.uniform(0.5, 2.0, 8)
    fit = fit_rotation(3.0 * a, 9.81 * b, weights=w)
    r, _, sens = Rotation.align_vectors(b, a, weights=w, return_sensitivity=True)
    np.testing.assert_allclose(fit.R_B_S, r.as_matrix(), atol=1e-10)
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
        errs[k] = Rotation.from_matrix(R_true @ fit.R_B_S.T).as_rotvec()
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

    rng = np.random.default_rng(710)
    sigma = np.radians(0.05)
    v_S, R_G_B, R_B_S, up_G = _tilted_poses(rng, 5, 0.3, sigma)
    plain = fit_rotation(v_S, np.einsum("nji,j->ni", R_G_B, [0.0, 0.0, 1.0]))
    joint, up = fit_rotation_and_vertical(v_S, R_G_B)

    def angle(R):
        return np.degrees(np.arccos(np.clip((np.trace(R.T @ R_B_S) - 1) / 2, -1, 1)))

    assert angle(plain.R_B_S) > 0.15  # most of the 0.3° tilt lands in the plain fit
    assert angle(joint.R_B_S) < 5 * np.degrees(sigma)
    assert np.degrees(np.arccos(np.clip(up @ up_G, -1, 1))) < 5 * np.degrees(sigma)


def test_fit_rotation_and_vertical_covariance_matches_monte_carlo():
    # The joint covariance (R's block, tilt uncertainty propagated) against the empirical
    # spread over 300 noisy repeats of one geometry; the mean squared error / predicted
    # trace ratio has a relative standard error of about sqrt(2 / (3·300)) ≈ 5 %, and the
    # σ² estimate from 2n − 5 = 5 dof adds scatter, so accept 1 ± 0.3.
    from scipy.spatial.transform import Rotation

    rng = np.random.default_rng(711)
    sigma = np.radians(0.1)
    _, R_G_B, R_B_S, up_G = _tilted_poses(rng, 5, 0.25, sigma)
    clean = np.einsum("ji,nkj,k->ni", R_B_S, R_G_B, up_G)
    sq_err, predicted = [], []
    for _ in range(300):
        noisy = Rotation.from_rotvec(rng.normal(scale=sigma, size=(5, 3))).apply(clean)
        fit, _ = fit_rotation_and_vertical(noisy, R_G_B)
        dtheta = Rotation.from_matrix(R_B_S @ fit.R_B_S.T).as_rotvec()
        sq_err.append(dtheta @ dtheta)
        predicted.append(np.trace(fit.covariance))
    ratio = np.mean(sq_err) / np.mean(predicted)
    assert 0.7 < ratio < 1.3, ratio


def test_fit_rotation_and_vertical_needs_three_poses():

    rng = np.random.default_rng(712)
    v_S, R_G_B, _, _ = _tilted_poses(rng, 2, 0.2, 1e-3)
    with pytest.raises(DegenerateInputError, match="at least 3"):
        fit_rotation_and_vertical(v_S, R_G_B)


# --------------------------------------------------------------------------------------
# an error common to every v_S (map_covariance_S)
# --------------------------------------------------------------------------------------
def _common_error_draws(vertical: bool, noise: float, n_draws: int):
    """Fit five poses whose v_S share one linear error Δ ~ N(0, C) (plus independent direction
    noise): the errors δθ (R_true = exp([δθ]×) R_est) and each fit's covariance."""
    rng = np.random.default_rng(120 + vertical)
    R_true = Rotation.random(random_state=rng).as_matrix()
    R_G_B = Rotation.random(5, random_state=rng).as_matrix()
    up_G = Rotation.from_euler("x", 0.3, degrees=True).apply([0, 0, 1.0])
    up_B = np.einsum("nji,j->ni", R_G_B, up_G)
    A = rng.normal(size=(9, 9)) * 1e-3
    C = A @ A.T / 9                                    # Δ entries of ~1e-3 (0.06°), correlated
    errors, covs = [], []
    for _ in range(n_draws):
        delta = (np.linalg.cholesky(C) @ rng.normal(size=9)).reshape(3, 3)
        v_S = up_B @ R_true @ (np.eye(3) + delta).T  # (I + Δ) R_trueᵀ up_B
        v_S = _unit_rows(v_S) + noise * rng.normal(size=(5, 3))
        if vertical:
            fit, _ = fit_rotation_and_vertical(v_S, R_G_B, map_covariance_S=C)
        else:
            fit = fit_rotation(v_S, up_B, map_covariance_S=C)
        errors.append(Rotation.from_matrix(R_true @ fit.R_B_S.T).as_rotvec())
        covs.append(fit.covariance)
    return np.array(errors), np.array(covs), C


@pytest.mark.parametrize("vertical,n_draws", [(False, 400), (True, 100)])
@pytest.mark.parametrize("noise", [0.0, 1e-3])
def test_common_error_is_carried_into_the_covariance(vertical, n_draws, noise):
    # The fit's covariance, residual part plus common part, must describe the scatter of its
    # errors: the Mahalanobis d² = δθᵀ P⁻¹ δθ averages 3 (χ²₃) when it does. The part of Δ that
    # bends the directions also shows in the residuals, so it is counted twice and d² comes out
    # a little below 3 (2.3–3.0 seen; lowest with noise = 0, where the residuals hold Δ alone).
    # Noise of 1e-3 rad with σ² estimated on 2n − 3 = 7 (2n − 5 = 5) degrees of freedom could
    # raise the mean to 3·ν/(ν − 2): 4.2 (5.0). d²'s mean over N draws has sd ≈ √(6/N): 0.12
    # (400) and 0.25 (100, the vertical's fit is slow). Bounds 1.5 and 5.3; without the common
    # term the noisy fits give 13.4 (6.5 with the vertical), the noise-free ones ∞.
    errors, covs, C = _common_error_draws(vertical, noise, n_draws)
    d2 = np.einsum("ni,nij,nj->n", errors, np.linalg.inv(covs), errors)
    assert 1.5 < d2.mean() < 5.3


def test_common_error_covariance_is_the_fits_response():
    # The propagated covariance against an independent reference: the fit's response to each
    # entry of Δ by central differences (refitting), G, gives G C Gᵀ. The propagation uses the
    # Gauss–Newton Hessian, which differs from the refit's by terms of the residuals' size
    # (1e-3 rad here): within 3e-3 of the largest entry (4e-4 seen).
    rng = np.random.default_rng(130)
    R_true = Rotation.random(random_state=rng).as_matrix()
    R_G_B = Rotation.random(5, random_state=rng).as_matrix()
    up_B = R_G_B[:, 2, :]                               # R_G_Bᵀ ẑ per pose
    v_S = up_B @ R_true + 1e-3 * rng.normal(size=(5, 3))
    A = rng.normal(size=(9, 9)) * 1e-3
    C = A @ A.T
    for fit_of in (lambda v, **k: fit_rotation(v, up_B, **k),
                   lambda v, **k: fit_rotation_and_vertical(v, R_G_B, **k)[0]):
        R0 = fit_of(v_S).R_B_S
        h = 1e-6
        G = np.empty((3, 9))
        for k in range(9):
            dD = np.zeros(9)
            dD[k] = h
            plus = fit_of(v_S @ (np.eye(3) + dD.reshape(3, 3)).T).R_B_S
            minus = fit_of(v_S @ (np.eye(3) - dD.reshape(3, 3)).T).R_B_S
            G[:, k] = (Rotation.from_matrix(plus @ R0.T).as_rotvec()
                       - Rotation.from_matrix(minus @ R0.T).as_rotvec()) / (2 * h)
        common = fit_of(v_S, map_covariance_S=C).common_covariance
        np.testing.assert_allclose(common, G @ C @ G.T, rtol=0, atol=3e-3 * np.abs(common).max())


def test_map_covariance_of_the_wrong_shape_is_refused():
    v_S = np.eye(3) + 0.1
    with pytest.raises(DegenerateInputError, match=r"map_covariance_S has shape \(3, 3\)"):
        fit_rotation(v_S, v_S, map_covariance_S=np.eye(3))
