"""Sensor characterisation and the sensor-to-body rotation (paper eq. 1–5).

Two jobs, both from the paper's Sections 2–3:

* :func:`fit_rotation` — the least-squares rotation between paired vector
  observations (eq. 1–5: SVD of the cross-dispersion matrix with the
  det(UVᵀ) correction), with residuals and a covariance (Markley's, for the
  unit-vector Wahba problem).
* The characterisation of the sensor alone from a static set: rests found by
  :func:`find_rests`, accelerometer offsets/sensitivities/cross-axis terms by
  :func:`accel_six_position`, gyro bias and g-sensitivity by
  :func:`gyro_bias`, gyro scale and axis alignment from hand turns of a known
  angle by :func:`gyro_from_turns`, all at once by :func:`characterise`.

Rules for the whole module
--------------------------
* The first dimension of every array is time (or the rest / pose index).
* Volts in, SI out: specific force f = a − g_vec in m/s², angular rate in rad/s.
* **The sensor frame S is defined by the accelerometer**: x_S is the
  accelerometer x sensitive axis, y_S lies in the plane of the x and y
  sensitive axes (on the side of y), z_S = x_S × y_S. The accelerometer
  sensitivity matrix ``K`` (volts = zero_V + K @ f_S) is therefore
  lower-triangular with a positive diagonal; row k of any sensitivity matrix
  is channel k's sensitive axis in S times its sensitivity. The gyro
  sensitivity matrix is full: its rows' deviations from the accelerometer
  axes are the gyro axis misalignments. (With ``method="paper"`` K is
  diagonal and S is the frame of the housing faces.)
* Local gravity ``g`` is a keyword (default 9.81 m/s²); the nominal datasheet
  sensitivities are used only to *recognise* poses and turns, never in a
  result.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from imubio.errors import DegenerateGeometryWarning, DegenerateInputError, SaturationWarning
from imubio.sensor import ADXL203, ADXRS150, STANDARD_GRAVITY, AnalogSensorSpec, saturation_mask
from imubio.signals import true_runs

__all__ = [
    "RotationFit",
    "fit_rotation",
    "find_rests",
    "AccelCalibration",
    "accel_six_position",
    "GyroBias",
    "gyro_bias",
    "GyroCalibration",
    "gyro_from_turns",
    "SensorCalibration",
    "characterise",
]

_AXES = "xyz"


# --------------------------------------------------------------------------------------
# eq. 1–5: the rotation between paired vectors
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class RotationFit:
    """Result of :func:`fit_rotation`.

    Attributes
    ----------
    R : ndarray, shape (3, 3)
        Proper rotation with ``v_B ≈ R @ v_S`` (the paper's ``A_b = R A_m``;
        for sensor-on-thigh data this is ``R_B_S``).
    residuals : ndarray, shape (n,)
        Angle between ``R @ v_S[i]`` and ``v_B[i]`` [rad].
    covariance : ndarray, shape (3, 3)
        Covariance of the small-angle error δθ of ``R``, expressed in B, with
        ``R_true = expm([δθ]×) @ R`` [rad²]. Markley's
        ``σ² (Σ w_i (I − b_i b_iᵀ))⁻¹`` with σ² estimated from the residuals.
    sigma : float
        Estimated direction noise (per tangent axis) of a vector pair of unit
        weight, ``sqrt(Σ w_i θ_i² / (2n − 3))`` [rad].
    predicted_error_deg : float
        ``sqrt(trace(covariance))`` in degrees: the expected (rms) total angle
        of ``R_est⁻¹ R_true``.
    condition : float
        Ratio of the largest to the smallest eigenvalue of the geometry
        (information) matrix ``Σ w_i (I − b_i b_iᵀ)``; 1–2 for well-spread
        directions, → ∞ as the directions become parallel.
    weights : ndarray, shape (n,)
        The weights used (normalised to mean 1).
    """

    R: np.ndarray
    residuals: np.ndarray
    covariance: np.ndarray
    sigma: float
    predicted_error_deg: float
    condition: float
    weights: np.ndarray

    @property
    def R_B_S(self) -> np.ndarray:
        """Alias of :attr:`R` named by its frames (maps S coordinates into B)."""
        return self.R


def _check_pairs(v_S, v_B, weights):
    a = np.asarray(v_S, dtype=float)
    b = np.asarray(v_B, dtype=float)
    if a.ndim != 2 or a.shape[-1] != 3 or b.shape != a.shape:
        raise DegenerateInputError(
            f"v_S has shape {a.shape} and v_B has shape {b.shape}; expected two arrays of the "
            "same shape (n, 3), one row per paired observation"
        )
    n = a.shape[0]
    bad = ~(np.all(np.isfinite(a), axis=1) & np.all(np.isfinite(b), axis=1))
    if bad.any():
        raise DegenerateInputError(
            f"{bad.sum()} of {n} vector pairs contain NaN or inf (rows {np.flatnonzero(bad).tolist()}); "
            "drop those poses before fitting"
        )
    na = np.linalg.norm(a, axis=1)
    nb = np.linalg.norm(b, axis=1)
    zero = (na == 0) | (nb == 0)
    if zero.any():
        raise DegenerateInputError(
            f"vector pairs {np.flatnonzero(zero).tolist()} have zero length; a direction is needed"
        )
    if weights is None:
        w = np.ones(n)
    else:
        w = np.asarray(weights, dtype=float)
        if w.shape != (n,) or not np.all(np.isfinite(w)) or np.any(w < 0):
            raise DegenerateInputError(
                f"weights must be finite, non-negative, shape ({n},); got shape {w.shape}"
            )
    if np.count_nonzero(w > 0) < 2:
        raise DegenerateInputError(
            f"got {np.count_nonzero(w > 0)} vector pair(s) with positive weight; a rotation needs at "
            "least two non-parallel directions (the paper uses five poses)"
        )
    return a / na[:, None], b / nb[:, None], w / w[w > 0].mean()


def fit_rotation(
    v_S: np.ndarray,
    v_B: np.ndarray,
    weights: np.ndarray | None = None,
    *,
    warn_condition: float = 100.0,
) -> RotationFit:
    """Least-squares rotation between paired directions (paper eq. 1–5).

    Minimises ``Σ w_i |R a_i − b_i|²`` over proper rotations (eq. 1), with
    ``a_i = v_S[i]/|v_S[i]|`` and ``b_i = v_B[i]/|v_B[i]|``: equivalently
    maximises ``tr(R C)`` (eq. 2–3) with the cross-dispersion matrix
    ``C = Σ w_i b_i a_iᵀ / Σ w_i`` (the paper's ``(1/n) Σ A_bi^T A_mi``, read as
    the outer product ``A_b A_mᵀ``). With ``C = U W Vᵀ`` the solution is
    ``R = U diag(1, 1, det(U Vᵀ)) Vᵀ`` (eq. 5), which equals ``U Vᵀ`` (eq. 4)
    except when that would be a reflection.

    The vectors are normalised: the fit uses directions only (for gravity
    measured in static poses both sides have length g, so this is the paper's
    fit with the magnitude noise removed); use ``weights`` to weight poses.

    Parameters
    ----------
    v_S : array_like, shape (n, 3)
        Vectors observed in frame S (e.g. mean specific force of each static
        pose from the calibrated accelerometer) [any unit].
    v_B : array_like, shape (n, 3)
        The same physical vectors observed in frame B (e.g. gravity direction
        in the thigh frame from markers) [any unit].
    weights : array_like, shape (n,), optional
        Relative weights, ∝ 1/variance of each pair's direction error.
        Default: all equal.
    warn_condition : float, optional
        Warn with :class:`DegenerateGeometryWarning` when
        :attr:`RotationFit.condition` exceeds this (100 ≈ all directions
        within ~11° of each other).

    Returns
    -------
    RotationFit
        ``.R`` (3, 3) with ``v_B ≈ R @ v_S``; ``.residuals`` (n,) rad;
        ``.covariance`` (3, 3) rad² of δθ in B, ``R_true = expm([δθ]×) R``;
        ``.sigma`` rad; ``.predicted_error_deg``; ``.condition``; ``.weights``.

    Raises
    ------
    DegenerateInputError
        Mismatched shapes, NaN, zero vectors, fewer than two pairs, or
        directions that are all parallel (the rotation about them is free).

    Warns
    -----
    DegenerateGeometryWarning
        When the directions span a narrow cone (condition > warn_condition).

    Notes
    -----
    Covariance (Markley & Crassidis, *Fundamentals of Spacecraft Attitude
    Determination and Control*, 2014, §5.5; Shuster 1989): if each direction
    b_i has isotropic tangent error of variance σ²/w_i per axis, the error
    δθ of the optimal rotation has covariance
    ``P = σ² (Σ w_i (I − b_i b_iᵀ))⁻¹``. σ² is estimated from the residuals
    with 2n − 3 degrees of freedom (two tangent components per pair, three
    rotation parameters); with n = 2 it rests on a single degree of freedom.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> from imubio.calibration import fit_rotation
    >>> rng = np.random.default_rng(0)
    >>> R_B_S = Rotation.from_rotvec([0.3, -0.5, 0.9]).as_matrix()
    >>> v_S = rng.normal(size=(5, 3))
    >>> v_B = v_S @ R_B_S.T + 1e-3 * rng.normal(size=(5, 3))
    >>> fit = fit_rotation(v_S, v_B)
    >>> bool(np.allclose(fit.R, R_B_S, atol=3e-3)), fit.residuals.shape
    (True, (5,))
    """
    a, b, w = _check_pairs(v_S, v_B, weights)
    C = (w[:, None, None] * b[:, :, None] * a[:, None, :]).sum(axis=0) / w.sum()
    U, W, Vt = np.linalg.svd(C)
    d = np.sign(np.linalg.det(U @ Vt)) or 1.0
    R = U @ np.diag([1.0, 1.0, d]) @ Vt
    # geometry of the directions in B (the fitted ones, less noisy than b alone)
    bh = a @ R.T
    F = (w[:, None, None] * (np.eye(3) - bh[:, :, None] * bh[:, None, :])).sum(axis=0)
    lam = np.linalg.eigvalsh(F)
    if lam[0] <= 1e-12 * lam[-1] or W[1] + d * W[2] <= 1e-12 * W[0]:
        raise DegenerateInputError(
            f"the {a.shape[0]} directions are all parallel (or anti-parallel), so the rotation about "
            "them is undetermined; eq. 1–5 need at least two non-parallel directions "
            "(e.g. static poses with different segment orientations)"
        )
    condition = float(lam[-1] / lam[0])
    if condition > warn_condition:
        spread = np.degrees(np.arccos(np.clip(1.0 - 2.0 * lam[0] / max(lam[-1], 1e-300), -1, 1)))
        warnings.warn(
            f"near-degenerate geometry: the directions span only ~{spread:.1f}° "
            f"(condition {condition:.0f} > {warn_condition:g}); the rotation about their mean "
            "direction is poorly determined — use poses that differ more",
            DegenerateGeometryWarning,
            stacklevel=2,
        )
    cross = np.linalg.norm(np.cross(bh, b), axis=1)
    residuals = np.arctan2(cross, np.einsum("ij,ij->i", bh, b))
    n = np.count_nonzero(w > 0)
    sigma2 = float(np.sum(w * residuals**2) / (2 * n - 3))
    P = sigma2 * np.linalg.inv(F)
    P = 0.5 * (P + P.T)
    return RotationFit(
        R=R,
        residuals=residuals,
        covariance=P,
        sigma=float(np.sqrt(sigma2)),
        predicted_error_deg=float(np.degrees(np.sqrt(np.trace(P)))),
        condition=condition,
        weights=w,
    )


# --------------------------------------------------------------------------------------
# static stretches
# --------------------------------------------------------------------------------------


def fit_rotation_and_vertical(
    v_S: np.ndarray,
    R_G_B: np.ndarray,
    weights: np.ndarray | None = None,
    *,
    max_iter: int = 500,
    tol: float = 1e-12,
    up_start: np.ndarray | None = None,
) -> tuple[RotationFit, np.ndarray]:
    """Eq. 1–5 with the lab's true vertical estimated too (an extension of the paper).

    The paper takes gravity in the body frame as ``R_G_Bᵀ ẑ``: exact only when the
    optical frame's z axis is truly vertical. A lab frame tilted by a fraction of a
    degree rotates every pose's reference direction alike, leaves no residual, and goes
    straight into R. Here the up direction ``up_G`` (2 unknowns) is fitted with R
    (3 unknowns) so that ``R v_S[i] ∥ R_G_B[i]ᵀ up_G`` for every pose, by alternating
    least squares: R by eq. 1–5 for the current ``up_G``, then ``up_G`` as the normalised
    mean of ``R_G_B[i] R a_i``; each step lowers the same cost, so it converges. It needs
    at least three poses whose thigh orientations differ by more than a turn about the
    vertical (a turn about the vertical alone leaves the tilt unseen).

    Parameters
    ----------
    v_S : array_like, shape (n, 3)
        Vectors in S pointing up in each pose (mean specific force at rest) [any unit].
    R_G_B : array_like, shape (n, 3, 3)
        Segment orientation in the lab, per pose (from the markers).
    weights : array_like, shape (n,), optional
        As :func:`fit_rotation`.
    max_iter, tol : int, float
        Iteration limit, and the change of ``up_G`` below which it stops.
    up_start : array_like, shape (3,), optional
        The lab's nominal up axis in G to start from (default G's z axis).

    Returns
    -------
    fit : RotationFit
        As :func:`fit_rotation`, against the references ``R_G_B[i]ᵀ up_G``; its
        covariance is that of R in the joint problem (the uncertainty of ``up_G``
        propagated), with σ² from the residuals on 2n − 5 degrees of freedom.
    up_G : ndarray, shape (3,)
        The estimated true vertical in G (unit).

    Raises
    ------
    DegenerateInputError
        Fewer than 3 poses, shapes that do not match, or NaN.

    Examples
    --------
    >>> from scipy.spatial.transform import Rotation
    >>> rng = np.random.default_rng(3)
    >>> R_B_S = Rotation.from_euler("zyx", [30, -50, 110], degrees=True).as_matrix()
    >>> up_G = Rotation.from_euler("x", 0.3, degrees=True).apply([0, 0, 1.0])
    >>> R_G_B = Rotation.random(5, random_state=rng).as_matrix()
    >>> v_S = np.einsum("ji,nkj,k->ni", R_B_S, R_G_B, up_G)  # R_B_Sᵀ R_G_Bᵀ up_G
    >>> fit, up = fit_rotation_and_vertical(v_S, R_G_B)
    >>> bool(np.allclose(fit.R, R_B_S, atol=1e-8)), bool(np.allclose(up, up_G, atol=1e-8))
    (True, True)
    """
    a = np.asarray(v_S, dtype=float)
    R_G_B = np.asarray(R_G_B, dtype=float)
    if a.ndim != 2 or a.shape[1] != 3 or R_G_B.shape != (a.shape[0], 3, 3):
        raise DegenerateInputError(
            f"v_S has shape {a.shape} and R_G_B {R_G_B.shape}; expected (n, 3) and (n, 3, 3)")
    if a.shape[0] < 3:
        raise DegenerateInputError(
            f"{a.shape[0]} pose(s) given; estimating the lab vertical with R needs at least 3 "
            "(5 unknowns from 2 per pose). Use fit_rotation, which takes G's z as vertical.")
    if not (np.isfinite(a).all() and np.isfinite(R_G_B).all()):
        raise DegenerateInputError("v_S or R_G_B has NaN or infinite values; drop those poses")
    a = a / np.linalg.norm(a, axis=1, keepdims=True)
    up = np.array([0.0, 0.0, 1.0]) if up_start is None else np.asarray(up_start, float)
    up = up / np.linalg.norm(up)
    for _ in range(max_iter):
        fit = fit_rotation(a, np.einsum("nji,j->ni", R_G_B, up), weights)
        new = np.einsum("nij,nj->i", R_G_B, a @ fit.R.T)
        new /= np.linalg.norm(new)
        done = np.linalg.norm(new - up) < tol
        up = new
        if done:
            break
    fit = fit_rotation(a, np.einsum("nji,j->ni", R_G_B, up), weights)
    # Covariance of the joint problem: residual r_i = R a_i − R_G_Bᵢᵀ up, linearised in the
    # small rotation δθ of R (in B) and the tilt δφ of up in its tangent plane (basis E);
    # the 3×3 block of σ² (Σ w Jᵀ P J)⁻¹, with σ² on 2n − 5 degrees of freedom.
    n = a.shape[0]
    c = a @ fit.R.T
    E = np.linalg.svd(np.eye(3) - np.outer(up, up))[0][:, :2]
    skew = np.zeros((n, 3, 3))
    skew[:, 0, 1], skew[:, 0, 2], skew[:, 1, 2] = -c[:, 2], c[:, 1], -c[:, 0]
    skew -= skew.transpose(0, 2, 1)
    J = np.concatenate([-skew, -np.einsum("nji,jk->nik", R_G_B, E)], axis=2)  # (n, 3, 5)
    P = np.eye(3) - np.einsum("ni,nj->nij", c, c)
    info = np.einsum("n,nki,nkl,nlj->ij", fit.weights, J, P, J)
    sigma2 = float(np.sum(fit.weights * fit.residuals ** 2) / max(2 * n - 5, 1))
    covariance = sigma2 * np.linalg.inv(info)[:3, :3]
    fit = RotationFit(R=fit.R, residuals=fit.residuals, covariance=covariance,
                      sigma=float(np.sqrt(sigma2)),
                      predicted_error_deg=float(np.degrees(np.sqrt(np.trace(covariance)))),
                      condition=fit.condition, weights=fit.weights)
    return fit, up

def _check_recording(acc_V, gyro_V, fs):
    acc = np.asarray(acc_V, dtype=float)
    gyr = np.asarray(gyro_V, dtype=float)
    if acc.ndim != 2 or acc.shape[1] != 3 or gyr.shape != acc.shape:
        raise DegenerateInputError(
            f"acc_V has shape {acc.shape} and gyro_V {gyr.shape}; expected both (N, 3) volts, same N"
        )
    if not (np.isfinite(fs) and fs > 0):
        raise DegenerateInputError(f"fs must be a positive sampling rate in Hz; got {fs}")
    n_bad = int(np.count_nonzero(~np.isfinite(acc)) + np.count_nonzero(~np.isfinite(gyr)))
    if n_bad:
        raise DegenerateInputError(
            f"the recording has {n_bad} NaN/inf samples; the characterisation needs a gap-free "
            "IMU recording (trim or re-record)"
        )
    return acc, gyr


def _moving_std(x: np.ndarray, w: int) -> np.ndarray:
    """Std over centred windows of w samples (inf where the window leaves x)."""
    n = x.shape[0]
    out = np.full(x.shape, np.inf)
    if n < w:
        return out
    xc = x - np.median(x, axis=0)
    c1 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(xc, axis=0)])
    c2 = np.vstack([np.zeros((1, x.shape[1])), np.cumsum(xc**2, axis=0)])
    s1 = c1[w:] - c1[:-w]
    s2 = c2[w:] - c2[:-w]
    var = np.maximum(s2 / w - (s1 / w) ** 2, 0.0)
    h = w // 2
    out[h : h + n - w + 1] = np.sqrt(var)
    return out


def find_rests(
    acc_V: np.ndarray,
    gyro_V: np.ndarray,
    fs: float,
    window_s: float = 0.5,
    min_duration_s: float = 1.0,
    *,
    threshold_factor: float = 3.0,
    floor_quantile: float = 0.05,
    trim_s: float = 0.1,
    gyro_consensus_factor: float = 30.0,
) -> list[slice]:
    """Find the static stretches of an IMU recording.

    A sample is static when, on every one of the six channels, the standard
    deviation over a centred window of ``window_s`` is below
    ``threshold_factor`` × that channel's noise floor. The noise floor is the
    ``floor_quantile`` quantile of the moving std (the quietest 5 % of
    windows), so the thresholds adapt to the sensor and ADC without
    calibration; the recording must be still for at least that fraction of
    its length. Runs of static samples shorter than ``min_duration_s`` (after
    trimming ``trim_s`` from both ends) are dropped. Finally the rests must
    agree on the gyro level: a slow, nearly constant-rate turn also has a low
    moving std, so a candidate whose median gyro output differs from the
    median over all candidates by more than ``gyro_consensus_factor`` × the
    gyro noise floor (≈ 12 °/s for the ADXRS150) is dropped.

    Parameters
    ----------
    acc_V : array_like, shape (N, 3)
        Accelerometer outputs [V].
    gyro_V : array_like, shape (N, 3)
        Gyro outputs [V], same samples.
    fs : float
        Sampling rate [Hz].
    window_s : float, optional
        Length of the moving window [s].
    min_duration_s : float, optional
        Shortest rest kept [s].
    threshold_factor, floor_quantile, trim_s, gyro_consensus_factor : float, optional
        See above.

    Returns
    -------
    list of slice
        Sample ranges of the rests, in time order (``acc_V[s]`` is one rest).

    Raises
    ------
    DegenerateInputError
        NaN samples, mismatched shapes, or a recording shorter than a window.

    Examples
    --------
    >>> import numpy as np
    >>> from imubio.calibration import find_rests
    >>> rng = np.random.default_rng(1)
    >>> fs = 500.0
    >>> t = np.arange(int(6 * fs)) / fs
    >>> gyro = 2.5 + 0.005 * rng.normal(size=(t.size, 3))
    >>> gyro[(t > 2) & (t < 4), 2] += 0.5 * np.sin(np.pi * (t[(t > 2) & (t < 4)] - 2))
    >>> acc = 2.5 + 0.001 * rng.normal(size=(t.size, 3))
    >>> [(round(s.start / fs, 2), round(s.stop / fs, 2)) for s in find_rests(acc, gyro, fs)]
    [(0.35, 1.7), (4.3, 5.65)]
    """
    acc, gyr = _check_recording(acc_V, gyro_V, fs)
    w = max(int(round(window_s * fs)), 3)
    if acc.shape[0] < w:
        raise DegenerateInputError(
            f"the recording has {acc.shape[0]} samples, fewer than one {window_s} s window ({w} samples)"
        )
    x = np.hstack([acc, gyr])
    sd = _moving_std(x, w)
    finite = np.isfinite(sd[:, 0])
    floor = np.maximum(np.quantile(sd[finite], floor_quantile, axis=0), 1e-6)
    static = np.all(sd <= threshold_factor * floor, axis=1)
    trim = int(round(trim_s * fs))
    min_len = int(np.ceil(min_duration_s * fs))
    cands = [(a + trim, b - trim) for a, b in zip(*true_runs(static)) if (b - trim) - (a + trim) >= min_len]
    if not cands:
        return []
    med = np.array([np.median(gyr[a:b], axis=0) for a, b in cands])
    consensus = np.median(med, axis=0)
    ok = np.all(np.abs(med - consensus) <= gyro_consensus_factor * floor[3:], axis=1)
    return [slice(int(a), int(b)) for (a, b), k in zip(cands, ok) if k]


# --------------------------------------------------------------------------------------
# accelerometer
# --------------------------------------------------------------------------------------
class _SensitivityMatrix:
    """Per-channel sensitivity and sensitive axis of a model whose rows are ``K``."""

    K: np.ndarray

    @property
    def sensitivity(self) -> np.ndarray:
        """Sensitivity along each channel's sensitive axis, shape (3,) [V per SI unit]."""
        return np.linalg.norm(self.K, axis=1)

    @property
    def axes_S(self) -> np.ndarray:
        """Unit sensitive axes in S, one per row, shape (3, 3)."""
        return self.K / self.sensitivity[:, None]


@dataclass(frozen=True)
class AccelCalibration(_SensitivityMatrix):
    """Accelerometer model ``volts = zero_V + K @ f_S``.

    Attributes
    ----------
    zero_V : ndarray, shape (3,)
        Output at zero specific force per channel [V].
    K : ndarray, shape (3, 3)
        Sensitivity matrix [V/(m/s²)]; row k = channel k's sensitive axis in
        S × its sensitivity. Lower-triangular (S defined by the accelerometer
        axes, see the module notes) or diagonal for ``method="paper"``.
    method : str
        ``"paper"``, ``"six_position"`` or ``"tilt_robust"``.
    R_S_H : ndarray, shape (3, 3)
        Rotation from the housing frame H (the faces the sensor stood on:
        each pose assumed exactly ±g along one H axis) into S. Identity for
        ``"paper"``.
    residuals_V : ndarray, shape (K, 3)
        Rest means minus the model at the assumed ±g poses [V]; with the
        table tilt these are ~g·tilt·sensitivity on the horizontal channels.
    """

    zero_V: np.ndarray
    K: np.ndarray
    method: str
    R_S_H: np.ndarray
    residuals_V: np.ndarray

    def apply(self, volts: np.ndarray) -> np.ndarray:
        """Specific force in S from accelerometer volts.

        Parameters
        ----------
        volts : array_like, shape (N, 3) or (3,)
            Accelerometer outputs [V].

        Returns
        -------
        ndarray, shape like ``volts``
            Specific force ``f_S`` [m/s²] (+g on the up axis at rest).

        Examples
        --------
        >>> import numpy as np
        >>> from imubio.calibration import AccelCalibration
        >>> cal = AccelCalibration(np.full(3, 2.5), np.eye(3) * 0.1, "paper", np.eye(3),
        ...                        np.zeros((0, 3)))
        >>> cal.apply(np.array([[2.5, 2.5, 3.481]])).round(2)
        array([[0.  , 0.  , 9.81]])
        """
        v = np.asarray(volts, dtype=float)
        return np.linalg.solve(self.K, (np.atleast_2d(v) - self.zero_V).T).T.reshape(v.shape)


def _classify_poses(mean_V: np.ndarray, spec: AnalogSensorSpec, g: float):
    """Dominant axis (0..2) and sign (±1) of each rest, and whether it is a clean pose."""
    u = (mean_V - spec.nominal_zero) / (spec.nominal_sensitivity * g)
    axis = np.argmax(np.abs(u), axis=1)
    dom = u[np.arange(u.shape[0]), axis]
    other = np.sqrt(np.maximum(np.sum(u**2, axis=1) - dom**2, 0.0))
    clean = (np.abs(dom) > 0.7) & (np.abs(dom) < 1.3) & (other < 0.4)
    return axis, np.where(dom >= 0, 1, -1), clean, u


def _pose_name(axis: int, sign: int) -> str:
    return ("+" if sign > 0 else "-") + _AXES[axis]


def _coverage_message(axis, sign) -> list[str]:
    missing = []
    for j in range(3):
        for s, word in ((1, "up"), (-1, "down")):
            if not np.any((axis == j) & (sign == s)):
                missing.append(f"no '{word}' pose for {_AXES[j]}")
    return missing


def _lq(K_H: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """K_H = L @ R_S_H with L lower-triangular (positive diagonal), R_S_H proper."""
    Q, Rt = np.linalg.qr(K_H.T)
    D = np.diag(np.sign(np.diag(Rt)))
    L = (D @ Rt).T
    R_S_H = D @ Q.T
    return L, R_S_H


def accel_six_position(
    mean_V: np.ndarray,
    *,
    method: str = "tilt_robust",
    g: float = 9.81,
    spec: AnalogSensorSpec = ADXL203,
) -> AccelCalibration:
    """Accelerometer offsets, sensitivities and cross-axis terms from static poses.

    Each rest is assigned automatically to the pose "axis j up" (+g along j)
    or "axis j down" (−g) from its dominant channel, using the nominal
    datasheet model ``spec`` only for this assignment. More than six rests
    are allowed (repeated poses are averaged in proportion).

    Methods
    -------
    ``"paper"``
        The paper's Section 3: the 1 g output of axis j (mean over its "up"
        rests) and its 0 g output (mean over the rests where j is
        horizontal): ``zero_V[j] = v0``, ``K[j, j] = (v1 − v0)/g``; K diagonal,
        no cross-axis terms, S = housing frame. Needs an up and a horizontal
        pose per axis. Table tilt enters the offset at first order.
    ``"six_position"``
        Least squares of ``v_i = zero_V + K_H f_i`` over all rests with
        ``f_i = ±g e_j`` (full 3×3 K_H, i.e. cross-axis sensitivity and chip
        misalignment). The offset is the mean over all poses, so the table
        tilt of the four horizontal poses of each axis leaks into it
        (≈ g·tilt/3 per axis, ~0.8 mg rms for 0.2° tilt).
    ``"tilt_robust"`` (default)
        K_H as in ``"six_position"`` (for equal numbers of up and down rests
        the same: column j = (v̄_up,j − v̄_down,j)/(2g)), but each offset from
        its own axis's up/down pair only, ``zero_V[j] = (v̄_up,j[j] + v̄_down,j[j])/2``:
        a tilt ε changes the vertical axis's reading by g(1 − cos ε) ≈ 0 and
        the horizontal ones only through the cross-axis terms (~2 % of g·ε),
        so the offset is insensitive to table tilt to first order.

    For ``"six_position"`` and ``"tilt_robust"`` K_H is then factored
    ``K_H = K @ R_S_H`` (LQ) so that S is the accelerometer-defined frame of
    the module notes and K is lower-triangular.

    Parameters
    ----------
    mean_V : array_like, shape (K, 3)
        Mean accelerometer output of each rest [V].
    method : {"tilt_robust", "six_position", "paper"}, optional
    g : float, optional
        Local gravity [m/s²].
    spec : AnalogSensorSpec, optional
        Nominal model used to recognise the poses.

    Returns
    -------
    AccelCalibration
        ``zero_V`` (3,) V, ``K`` (3, 3) V/(m/s²), ``method``, ``R_S_H``,
        ``residuals_V`` (K, 3); ``apply(volts) -> f_S`` m/s².

    Raises
    ------
    DegenerateInputError
        NaN, wrong shape, a rest that is not one axis up or down, or an axis
        without an up or a down pose (named).

    Examples
    --------
    >>> import numpy as np
    >>> from imubio.calibration import accel_six_position
    >>> rng = np.random.default_rng(2)
    >>> K_true = np.diag([0.101, 0.098, 0.103]) + 0.001 * rng.normal(size=(3, 3))
    >>> f = 9.81 * np.vstack([np.eye(3), -np.eye(3)])
    >>> v = 2.5 + 0.01 + f @ K_true.T
    >>> cal = accel_six_position(v)
    >>> bool(np.allclose(cal.zero_V, 2.51)), bool(np.allclose(cal.sensitivity,
    ...     np.linalg.norm(K_true, axis=1)))
    (True, True)
    """
    v = np.asarray(mean_V, dtype=float)
    if v.ndim != 2 or v.shape[1] != 3 or v.shape[0] < 1:
        raise DegenerateInputError(f"mean_V has shape {v.shape}; expected (K, 3) rest means in volts")
    if not np.all(np.isfinite(v)):
        raise DegenerateInputError("mean_V contains NaN/inf; pass the means of complete rests")
    if method not in ("paper", "six_position", "tilt_robust"):
        raise DegenerateInputError(
            f"unknown method {method!r}; use 'tilt_robust', 'six_position' or 'paper'"
        )
    axis, sign, clean, u = _classify_poses(v, spec, g)
    if not clean.all():
        i = int(np.flatnonzero(~clean)[0])
        raise DegenerateInputError(
            f"rest {i} reads {np.round(u[i], 2).tolist()} g (nominal {spec.name} model): not one axis "
            "up or down; pass only the six-orientation rests (each axis up and down)"
        )
    n = v.shape[0]
    f = np.zeros((n, 3))
    f[np.arange(n), axis] = sign * g
    if method == "paper":
        zero = np.empty(3)
        sens = np.empty(3)
        for j in range(3):
            up = (axis == j) & (sign > 0)
            hor = axis != j
            if not up.any() or not hor.any():
                what = "an 'up' pose" if not up.any() else "a pose with it horizontal"
                raise DegenerateInputError(
                    f"method 'paper' needs, for axis {_AXES[j]}, {what}; the rests are "
                    f"{[_pose_name(a, s) for a, s in zip(axis, sign)]}"
                )
            zero[j] = v[hor, j].mean()
            sens[j] = (v[up, j].mean() - zero[j]) / g
        K = np.diag(sens)
        return AccelCalibration(zero, K, method, np.eye(3), v - zero - f @ K.T)
    missing = _coverage_message(axis, sign)
    if missing:
        raise DegenerateInputError(
            f"method {method!r}: " + ", ".join(missing) + "; the static set needs each sensor axis "
            f"up and down (the rests given are {[_pose_name(a, s) for a, s in zip(axis, sign)]})"
        )
    X = np.hstack([np.ones((n, 1)), f])
    beta, *_ = np.linalg.lstsq(X, v, rcond=None)
    zero = beta[0]
    K_H = beta[1:].T
    if method == "tilt_robust":
        Vp = np.array([v[(axis == j) & (sign > 0)].mean(axis=0) for j in range(3)])
        Vm = np.array([v[(axis == j) & (sign < 0)].mean(axis=0) for j in range(3)])
        K_H = ((Vp - Vm) / (2.0 * g)).T
        zero = 0.5 * (np.diag(Vp) + np.diag(Vm))
    if np.linalg.det(K_H) <= 0:
        raise DegenerateInputError(
            "the fitted sensitivity matrix has det ≤ 0 (a channel with reversed polarity?); "
            "check the accelerometer wiring/channel order"
        )
    L, R_S_H = _lq(K_H)
    return AccelCalibration(zero, L, method, R_S_H, v - zero - f @ K_H.T)


# --------------------------------------------------------------------------------------
# gyro
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class GyroBias:
    """Gyro zero-rate output ``volts = bias_V + G @ f_S`` (at rest).

    Attributes
    ----------
    bias_V : ndarray, shape (3,)
        Zero-rate output at zero specific force [V].
    G : ndarray, shape (3, 3)
        g-sensitivity [V/(m/s²)] (zeros when not fitted).
    residuals_V : ndarray, shape (K, 3)
        Rest means minus the model [V].
    """

    bias_V: np.ndarray
    G: np.ndarray
    residuals_V: np.ndarray

    def at(self, f_S: np.ndarray) -> np.ndarray:
        """Zero-rate output at specific force ``f_S`` (N, 3) [m/s²] → (N, 3) [V]."""
        return self.bias_V + np.atleast_2d(np.asarray(f_S, dtype=float)) @ self.G.T


def gyro_bias(
    gyro_mean_V: np.ndarray, f_S: np.ndarray, *, fit_g_sensitivity: bool = True
) -> GyroBias:
    """Gyro bias and g-sensitivity from rests.

    Least squares of ``v_i = bias_V + G f_i`` per channel over the rests; with
    the six orientations the ±g pairs separate the bias from the linear
    g-sensitivity.

    Parameters
    ----------
    gyro_mean_V : array_like, shape (K, 3)
        Mean gyro output of each rest [V].
    f_S : array_like, shape (K, 3)
        Specific force of each rest in S (calibrated accelerometer) [m/s²].
    fit_g_sensitivity : bool, optional
        If False, ``bias_V`` is the plain mean and ``G`` = 0.

    Returns
    -------
    GyroBias
        ``bias_V`` (3,) V, ``G`` (3, 3) V/(m/s²), ``residuals_V`` (K, 3).

    Raises
    ------
    DegenerateInputError
        NaN, shape mismatch, or rests that do not span ±g in three directions
        when ``fit_g_sensitivity`` is True.

    Examples
    --------
    >>> import numpy as np
    >>> from imubio.calibration import gyro_bias
    >>> f = 9.81 * np.vstack([np.eye(3), -np.eye(3)])
    >>> G = np.full((3, 3), 3e-4)
    >>> gb = gyro_bias(2.45 + f @ G.T, f)
    >>> gb.bias_V.round(6), bool(np.allclose(gb.G, G))
    (array([2.45, 2.45, 2.45]), True)
    """
    v = np.asarray(gyro_mean_V, dtype=float)
    f = np.asarray(f_S, dtype=float)
    if v.ndim != 2 or v.shape[1] != 3 or f.shape != v.shape or v.shape[0] < 1:
        raise DegenerateInputError(
            f"gyro_mean_V has shape {v.shape} and f_S {f.shape}; expected both (K, 3), one row per rest"
        )
    if not (np.all(np.isfinite(v)) and np.all(np.isfinite(f))):
        raise DegenerateInputError("gyro_mean_V or f_S contains NaN/inf")
    if not fit_g_sensitivity:
        b = v.mean(axis=0)
        return GyroBias(b, np.zeros((3, 3)), v - b)
    X = np.hstack([np.ones((v.shape[0], 1)), f / np.maximum(np.abs(f).max(), 1e-300)])
    sv = np.linalg.svd(X, compute_uv=False)
    if v.shape[0] < 4 or sv[-1] < 1e-3 * sv[0]:
        raise DegenerateInputError(
            f"{v.shape[0]} rests do not separate bias from g-sensitivity (the specific force must "
            "point along ±each axis: the six orientations); pass fit_g_sensitivity=False to take "
            "the plain mean"
        )
    beta, *_ = np.linalg.lstsq(np.hstack([np.ones((v.shape[0], 1)), f]), v, rcond=None)
    b, G = beta[0], beta[1:].T
    return GyroBias(b, G, v - b - f @ G.T)


@dataclass(frozen=True)
class GyroCalibration(_SensitivityMatrix):
    """Gyro model ``volts = bias_V + K @ omega_S + G @ f_S``.

    Attributes
    ----------
    bias_V : ndarray, shape (3,)
        Zero-rate output at zero specific force [V].
    G : ndarray, shape (3, 3)
        g-sensitivity [V/(m/s²)].
    K : ndarray, shape (3, 3)
        Sensitivity matrix [V/(rad/s)]; row k = gyro k's sensitive axis in S
        × its sensitivity.
    reference_axes_S : ndarray, shape (3, 3)
        Unit rows: the accelerometer axes in S that misalignment is measured
        against (identity = the S axes when no accelerometer was given).
    turn_axes_S : ndarray, shape (n_turns, 3)
        Signed unit rotation axes of the turns used (the measured up
        direction times the turn's sense).
    """

    bias_V: np.ndarray
    G: np.ndarray
    K: np.ndarray
    reference_axes_S: np.ndarray = field(default_factory=lambda: np.eye(3))
    turn_axes_S: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))

    def misalignment_deg(self) -> np.ndarray:
        """Angle between each gyro axis and the corresponding accelerometer axis, (3,) [deg]."""
        c = np.einsum("ij,ij->i", self.axes_S, self.reference_axes_S)
        s = np.linalg.norm(np.cross(self.axes_S, self.reference_axes_S), axis=1)
        return np.degrees(np.arctan2(s, c))

    def apply(self, volts: np.ndarray, f_S: np.ndarray | None = None) -> np.ndarray:
        """Angular velocity of S (relative to G, expressed in S) from gyro volts.

        Parameters
        ----------
        volts : array_like, shape (N, 3)
            Gyro outputs [V].
        f_S : array_like, shape (N, 3), optional
            Specific force in S at the same samples [m/s²]; when given, the
            g-sensitivity ``G @ f_S`` is subtracted too (otherwise up to
            ~0.2 °/s of gravity-induced error remains).

        Returns
        -------
        ndarray, shape (N, 3)
            ``omega_S`` [rad/s].

        Examples
        --------
        >>> import numpy as np
        >>> from imubio.calibration import GyroCalibration
        >>> cal = GyroCalibration(np.full(3, 2.5), np.zeros((3, 3)), np.eye(3) * 0.7)
        >>> cal.apply(np.array([[2.5, 2.5, 3.2]]))
        array([[0., 0., 1.]])
        """
        v = np.atleast_2d(np.asarray(volts, dtype=float)) - self.bias_V
        if f_S is not None:
            v = v - np.atleast_2d(np.asarray(f_S, dtype=float)) @ self.G.T
        return np.linalg.solve(self.K, v.T).T


def _circle_axis(corr_V, f_S, fs, angle_rad, up, i):
    """Axis of a turn in S: centre of the circle gravity traces (see gyro_from_turns)."""
    d = corr_V.sum(axis=0)
    p = corr_V @ (d / np.linalg.norm(d))  # ∝ the turn rate (all of K u ω lies along d)
    total = p.sum()
    phi = angle_rad * np.cumsum(p) / total
    rate = angle_rad * fs * p / total
    box = max(int(round(0.05 * fs)), 1)
    rate = np.convolve(rate, np.ones(box) / box, mode="same")
    X = np.column_stack([np.ones_like(phi), np.cos(phi), np.sin(phi), rate**2, np.gradient(rate) * fs])
    beta, *_ = np.linalg.lstsq(X, f_S, rcond=None)
    c = beta[0] / np.linalg.norm(beta[0])
    if np.dot(c, up) < np.cos(np.radians(5.0)):
        warnings.warn(
            f"turn {i}: the fitted turn axis is {np.degrees(np.arccos(np.clip(c @ up, -1, 1))):.1f}° "
            "from the measured vertical; using the vertical (was the turn about a fixed axis?)",
            DegenerateGeometryWarning,
            stacklevel=3,
        )
        return up
    return c


def gyro_from_turns(
    gyro_V: np.ndarray,
    fs: float,
    turns: list[slice],
    up_S: np.ndarray,
    bias: GyroBias,
    angle_rad: float = 2 * np.pi,
    accel_f_S: np.ndarray | None = None,
    *,
    g: float = 9.81,
    accel: AccelCalibration | None = None,
    refine_axis: bool = True,
) -> GyroCalibration:
    """Gyro sensitivity matrix from turns of a known angle about a fixed axis.

    Over turn i the bias- (and g-sensitivity-) corrected output integrates to
    ``∫ (v − bias − G f) dt = K θ s_i u_i``, with θ = ``angle_rad``, u_i the
    turn axis in S and s_i = ±1 the sense of the turn (taken from the data:
    the sign of the integral along u_i). With three turns about independent
    axes (each sensor axis up in turn) K is solved exactly; with more, in
    least squares. The turn must end at its starting attitude.

    The turn axis u_i is ``up_S[i]`` (the vertical measured by the calibrated
    accelerometer in the rests around the turn) unless ``accel_f_S`` is given
    and ``refine_axis`` is True (and θ ≥ 270°): then it is the centre of the
    circle that gravity traces in S while the sensor turns, fitted by least
    squares ``f_S(t) = c + a cos φ(t) + b sin φ(t) + d φ̇² + e φ̈`` over the
    turn (φ = the turn angle so far, from the gyro; the φ̇², φ̈ terms absorb
    the centripetal and tangential acceleration of a sensor off the axis);
    ``u_i = c/|c|``. This is the true rotation axis as the accelerometer sees
    it, so a turn about a tilted table's normal (instead of the vertical)
    does not leak the table tilt into the gyro axes.

    Parameters
    ----------
    gyro_V : array_like, shape (N, 3)
        Gyro outputs of the recording [V].
    fs : float
        Sampling rate [Hz].
    turns : list of slice
        Sample range of each turn, from rest to rest.
    up_S : array_like, shape (n_turns, 3)
        Up direction (gravity reaction, +f at rest) in S during each turn
        (any length; normalised here).
    bias : GyroBias
        From :func:`gyro_bias`.
    angle_rad : float, optional
        Angle of each turn [rad] (2π for a full turn).
    accel_f_S : array_like, shape (N, 3), optional
        Calibrated specific force of the whole recording [m/s²] for the
        g-sensitivity correction; default ``g · up_S[i]`` during turn i.
    g : float, optional
        Local gravity [m/s²] (used only when ``accel_f_S`` is None).
    accel : AccelCalibration, optional
        Sets ``reference_axes_S`` (the accelerometer axes) for
        :meth:`GyroCalibration.misalignment_deg`.
    refine_axis : bool, optional
        Fit the turn axis from ``accel_f_S`` (see above); default True.

    Returns
    -------
    GyroCalibration
        ``bias_V``, ``G``, ``K`` [V/(rad/s)], ``reference_axes_S``, ``turn_axes_S``.

    Raises
    ------
    DegenerateInputError
        Fewer than three turns, turn axes that do not span 3-D, NaN, shapes.

    Examples
    --------
    >>> import numpy as np
    >>> from imubio.calibration import GyroBias, gyro_from_turns
    >>> fs, T = 500.0, 6.0
    >>> tau = np.arange(int(T * fs)) / (T * fs)
    >>> rate = 2 * np.pi / T * 30 * tau**2 * (1 - tau) ** 2        # min-jerk, rad/s
    >>> K = np.diag([0.70, 0.72, 0.69])
    >>> parts = [2.5 + np.outer(rate, K[:, j]) for j in range(3)]
    >>> v = np.vstack(parts)
    >>> turns = [slice(j * tau.size, (j + 1) * tau.size) for j in range(3)]
    >>> bias = GyroBias(np.full(3, 2.5), np.zeros((3, 3)), np.zeros((0, 3)))
    >>> cal = gyro_from_turns(v, fs, turns, np.eye(3), bias)
    >>> cal.sensitivity.round(3)
    array([0.7 , 0.72, 0.69])
    """
    v = np.asarray(gyro_V, dtype=float)
    if v.ndim != 2 or v.shape[1] != 3:
        raise DegenerateInputError(f"gyro_V has shape {v.shape}; expected (N, 3) volts")
    up = np.atleast_2d(np.asarray(up_S, dtype=float))
    if up.shape != (len(turns), 3):
        raise DegenerateInputError(
            f"up_S has shape {up.shape}; expected ({len(turns)}, 3), one up direction per turn"
        )
    if len(turns) < 3:
        raise DegenerateInputError(
            f"got {len(turns)} turn(s); the gyro sensitivity matrix needs three turns about the "
            "vertical with a different sensor axis up in each (x, y and z)"
        )
    if accel_f_S is not None:
        fa = np.asarray(accel_f_S, dtype=float)
        if fa.shape != v.shape:
            raise DegenerateInputError(f"accel_f_S has shape {fa.shape}; expected {v.shape}")
    u = up / np.linalg.norm(up, axis=1, keepdims=True)
    integrals = np.empty((len(turns), 3))
    for i, s in enumerate(turns):
        seg = v[s]
        if seg.shape[0] == 0 or not np.all(np.isfinite(seg)):
            raise DegenerateInputError(f"turn {i} ({s}) is empty or contains NaN")
        f = fa[s] if accel_f_S is not None else g * u[i]
        corr = seg - bias.bias_V - np.atleast_2d(f) @ bias.G.T
        integrals[i] = corr.sum(axis=0) / fs
        if accel_f_S is not None and refine_axis and abs(angle_rad) >= 1.5 * np.pi:
            u[i] = _circle_axis(corr, fa[s], fs, angle_rad, u[i], i)
    sense = np.where(np.einsum("ij,ij->i", integrals, u) >= 0, 1.0, -1.0)
    axes = sense[:, None] * u
    A = angle_rad * axes
    sv = np.linalg.svd(A, compute_uv=False)
    if sv[-1] < 0.1 * sv[0]:
        raise DegenerateInputError(
            f"the {len(turns)} turn axes {np.round(axes, 2).tolist()} do not span three directions; "
            "turn once with each sensor axis up (x, y and z)"
        )
    Kt, *_ = np.linalg.lstsq(A, integrals, rcond=None)
    ref = accel.axes_S if accel is not None else np.eye(3)
    return GyroCalibration(bias.bias_V, bias.G, Kt.T, ref, axes)


# --------------------------------------------------------------------------------------
# everything from one recording
# --------------------------------------------------------------------------------------
@dataclass(frozen=True)
class SensorCalibration:
    """Result of :func:`characterise`.

    Attributes
    ----------
    accel : AccelCalibration
    gyro : GyroCalibration
    gyro_bias : GyroBias
    rests : list of slice
        All rests found.
    pose_labels : list of str
        Per rest: ``"+x"``, ``"-z"``, …, or ``"other"`` (not one axis up/down).
    turns : list of slice
        The turns used for the gyro scale.
    turn_up_S : ndarray, shape (n_turns, 3)
        Measured up direction (unit) in S for each turn.
    """

    accel: AccelCalibration
    gyro: GyroCalibration
    gyro_bias: GyroBias
    rests: list
    pose_labels: list
    turns: list
    turn_up_S: np.ndarray

    def apply(self, acc_V: np.ndarray, gyro_V: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Calibrated ``(f_S [m/s²], omega_S [rad/s])``, both (N, 3), from volts (N, 3) each.

        The gyro's g-sensitivity is removed with the calibrated ``f_S``.
        """
        f_S = self.accel.apply(acc_V)
        return f_S, self.gyro.apply(gyro_V, f_S)

    def summary(self) -> pd.DataFrame:
        """One row per axis: zeros, sensitivities (SI and datasheet units), alignment.

        Datasheet units use the standard g = 9.80665 m/s²; angles in degrees.
        """
        acc, gyr = self.accel, self.gyro
        g_rate = np.linalg.solve(gyr.K, gyr.G) * STANDARD_GRAVITY  # (rad/s) per g
        acc_axis = np.degrees(np.arccos(np.clip(np.diag(acc.axes_S), -1, 1)))
        return pd.DataFrame(
            {
                "accel_zero_V": acc.zero_V,
                "accel_sensitivity_V_per_mps2": acc.sensitivity,
                "accel_sensitivity_mV_per_g": acc.sensitivity * STANDARD_GRAVITY * 1e3,
                "accel_axis_to_S_axis_deg": acc_axis,
                "gyro_zero_V": gyr.bias_V,
                "gyro_sensitivity_V_per_radps": gyr.sensitivity,
                "gyro_sensitivity_mV_per_dps": gyr.sensitivity * np.pi / 180 * 1e3,
                "gyro_misalignment_deg": gyr.misalignment_deg(),
                "gyro_g_sensitivity_dps_per_g": np.degrees(np.linalg.norm(g_rate, axis=1)),
            },
            index=pd.Index(list(_AXES), name="axis"),
        )


def characterise(
    acc_V: np.ndarray,
    gyro_V: np.ndarray,
    fs: float,
    turn_angle_deg: float = 360.0,
    g: float = 9.81,
    *,
    accel_method: str = "tilt_robust",
    accel_spec: AnalogSensorSpec = ADXL203,
    gyro_spec: AnalogSensorSpec = ADXRS150,
    min_rest_s: float = 1.0,
    refine_turn_axis: bool = True,
) -> SensorCalibration:
    """Characterise the sensor from one static-set recording.

    The recording (sensor alone on a levelled table) holds the six
    orientations (each axis up and down, still for ≥ ``min_rest_s``) and
    three slow turns of ``turn_angle_deg`` about the vertical with each
    sensor axis up in turn, each between two rests. Steps:

    1. :func:`find_rests`;
    2. rests whose gravity is dominantly ±one axis (nominal ``accel_spec``)
       are poses → :func:`accel_six_position`;
    3. :func:`gyro_bias` over all rests with their calibrated ``f_S``;
    4. a turn is the motion between two consecutive rests whose integrated
       gyro (nominal ``gyro_spec`` sensitivity, only to recognise it) is
       within ±25 % of the turn angle and ≥ 90 % about one axis, the axis
       that is up → :func:`gyro_from_turns` with the up direction averaged
       over the two rests, refined to the fitted turn axis.

    Parameters
    ----------
    acc_V, gyro_V : array_like, shape (N, 3)
        Accelerometer and gyro outputs [V], same samples.
    fs : float
        Sampling rate [Hz].
    turn_angle_deg : float, optional
        Angle of each hand turn [deg].
    g : float, optional
        Local gravity [m/s²].
    accel_method : str, optional
        Passed to :func:`accel_six_position`.
    accel_spec, gyro_spec : AnalogSensorSpec, optional
        Nominal models, used only to recognise poses and turns.
    min_rest_s : float, optional
        Shortest rest [s].
    refine_turn_axis : bool, optional
        Fit each turn's axis from the accelerometer (``refine_axis`` of
        :func:`gyro_from_turns`) instead of taking the vertical of the rests.

    Returns
    -------
    SensorCalibration
        ``.accel``, ``.gyro``, ``.gyro_bias``, ``.rests``, ``.pose_labels``,
        ``.turns``, ``.turn_up_S``; ``.summary()`` DataFrame; ``.apply()``.

    Raises
    ------
    DegenerateInputError
        When the recording lacks a pose or a turn (says what was found and
        what is needed), or has NaN samples.

    Warns
    -----
    SaturationWarning
        A turn that reaches the gyro rails is skipped.
    DegenerateGeometryWarning
        The rests lack ±g along some axis (e.g. ``accel_method="paper"`` with
        up poses only): the gyro g-sensitivity is not fitted (G = 0).

    Examples
    --------
    >>> import numpy as np
    >>> from imubio.calibration import characterise
    >>> rng = np.random.default_rng(3)
    >>> acc = 2.5 + 0.001 * rng.normal(size=(2000, 3))
    >>> gyro = 2.5 + 0.005 * rng.normal(size=(2000, 3))
    >>> try:
    ...     characterise(acc, gyro, 500.0)
    ... except ValueError as e:
    ...     print(str(e)[:60])
    the static set is incomplete: found rests ['other'] but no '
    """
    acc, gyr = _check_recording(acc_V, gyro_V, fs)
    rests = find_rests(acc, gyr, fs, min_duration_s=min_rest_s)
    need = (
        f"the static set needs each sensor axis up and down, still for ≥ {min_rest_s:g} s, and "
        f"three {turn_angle_deg:g}° turns about the vertical with x, y and z up in turn"
    )
    if not rests:
        raise DegenerateInputError(f"no rest of ≥ {min_rest_s:g} s found; {need}")
    acc_mean = np.array([acc[s].mean(axis=0) for s in rests])
    gyr_mean = np.array([gyr[s].mean(axis=0) for s in rests])
    axis, sign, clean, _ = _classify_poses(acc_mean, accel_spec, g)
    labels = [_pose_name(a, s) if c else "other" for a, s, c in zip(axis, sign, clean)]
    missing = _coverage_message(axis[clean], sign[clean])
    if accel_method == "paper":
        missing = [m for m in missing if "'down'" not in m]
    if missing:
        raise DegenerateInputError(
            f"the static set is incomplete: found rests {labels} but " + ", ".join(missing) + f"; {need}"
        )
    accel = accel_six_position(acc_mean[clean], method=accel_method, g=g, spec=accel_spec)
    f_rest = accel.apply(acc_mean)
    try:
        gb = gyro_bias(gyr_mean, f_rest)
    except DegenerateInputError:
        warnings.warn(
            "the rests do not include each axis up and down, so the gyro g-sensitivity is not "
            "fitted (G = 0; bias = mean of the rests, off by up to ~0.2 °/s)",
            DegenerateGeometryWarning,
            stacklevel=2,
        )
        gb = gyro_bias(gyr_mean, f_rest, fit_g_sensitivity=False)
    f_all = accel.apply(acc)
    sat = saturation_mask(gyr, gyro_spec.rails)
    angle = np.radians(turn_angle_deg)
    ext = int(round(0.5 * fs))
    turns, ups = [], []
    for i in range(len(rests) - 1):
        r0, r1 = rests[i], rests[i + 1]
        s = slice(max(r0.start, r0.stop - ext), min(r1.stop, r1.start + ext))
        rate = (gyr[s] - gb.at(f_all[s])) / gyro_spec.nominal_sensitivity
        theta = rate.sum(axis=0) / fs
        mag = np.linalg.norm(theta)
        u0, u1 = f_rest[i] / np.linalg.norm(f_rest[i]), f_rest[i + 1] / np.linalg.norm(f_rest[i + 1])
        k = int(np.argmax(np.abs(theta)))
        if not (0.75 * angle <= mag <= 1.25 * angle and abs(theta[k]) >= 0.9 * mag):
            continue
        if np.dot(u0, u1) < np.cos(np.radians(10.0)) or int(np.argmax(np.abs(u0))) != k:
            continue
        if sat[s].any():
            warnings.warn(
                f"turn {len(turns)} ({s.start / fs:.2f}–{s.stop / fs:.2f} s) reaches the gyro rails "
                f"({int(sat[s].any(axis=1).sum())} samples); skipped — turn more slowly",
                SaturationWarning,
                stacklevel=2,
            )
            continue
        d0 = r0.stop - r0.start
        d1 = r1.stop - r1.start
        u = d0 * u0 + d1 * u1
        turns.append(s)
        ups.append(u / np.linalg.norm(u))
    up_axes = sorted({_AXES[int(np.argmax(np.abs(u)))] for u in ups})
    if len(up_axes) < 3:
        raise DegenerateInputError(
            f"found {len(turns)} usable turn(s) of ~{turn_angle_deg:g}° "
            f"(with {', '.join(up_axes) or 'no axis'} up); the gyro scale and alignment need "
            f"three {turn_angle_deg:g}° turns about the vertical between rests, with x, y and z up "
            "in turn, slow enough to stay within the gyro range"
        )
    ups = np.array(ups)
    gyro = gyro_from_turns(
        gyr, fs, turns, ups, gb, angle, f_all, g=g, accel=accel, refine_axis=refine_turn_axis
    )
    return SensorCalibration(accel, gyro, gb, rests, labels, turns, ups)
