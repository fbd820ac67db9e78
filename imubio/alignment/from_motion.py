"""R_B_S from motion: paired angular velocities of the gyro and the reference (an extension
of the paper's static eq. 1–5).

:func:`align_from_motion` puts both on one time base, finds the lag (on ``|omega|``, then on
three axes), fits the rotation and the gyro offset by eq. 1–5 on ``|a||b|``-weighted
directions (:func:`~imubio.alignment.from_poses.fit_rotation`), and its uncertainty from
contiguous blocks of pairs (a block sandwich). Arrays are time-first.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np
from scipy.fft import irfft, next_fast_len, rfft
from scipy.spatial.transform import Rotation

from imubio._rows import column_means, column_sums, row_cross, row_norms, rows_finite, select_rows
from imubio.alignment.from_poses import RotationFit, fit_rotation
from imubio.errors import DegenerateInputError, ImubioWarning
from imubio.rotations import proper_rotation_svd
from imubio.signals import Resampler, estimate_lag, resample

__all__ = ["MotionAlignment", "align_from_motion"]


@dataclass(frozen=True)
class MotionAlignment:
    """Result of :func:`align_from_motion`.

    Attributes
    ----------
    R_B_S : ndarray, shape (3, 3)
        Rotation of the gyro frame S into the reference frame B
        (``omega_B ≈ R_B_S @ (omega_S − bias_S)``).
    lag_s : float
        Lag of the IMU behind the reference [s]: ``omega_S(t + lag_s)`` pairs with
        ``omega_B(t)`` (positive: the IMU's samples are late). From three axes after
        rotating (second pass).
    lag_magnitude_s : float
        The first-pass lag from ``|omega|`` alone (rotation-invariant) [s].
    bias_S : ndarray, shape (3,)
        Gyro offset in S [rad/s] (zeros when ``fit_bias=False``).
    covariance : ndarray, shape (3, 3)
        Covariance of the small-angle error δθ of ``R_B_S``, in B, from the score summed
        over contiguous blocks (see :func:`align_from_motion`),
        ``R_true = expm([δθ]×) R_B_S`` [rad²].
    predicted_error_deg : float
        ``sqrt(trace(covariance))`` in degrees: the expected (rms) total angle error.
    split_half_deg : float
        Angle between the rotations fitted on the first and on the second half of the
        pairs [deg]. If the errors are stationary it is about the rms of the two halves'
        own predicted errors combined (≥ 2 · predicted_error_deg); an
        :class:`~imubio.errors.ImubioWarning` is raised above 3 times that.
    correlation_time_s : float
        Integrated autocorrelation time of the fit's score series [s] (see Notes).
    block_s : float
        Bootstrap block length used [s].
    residual_rms : ndarray, shape (3,)
        RMS of ``R_B_S (omega_S − bias_S) − omega_B`` per axis of B [rad/s].
    residual_rms_norm : float
        RMS of the difference of the magnitudes ``|omega_S − bias_S| − |omega_B|`` [rad/s].
    fs : float
        Rate of the common time base [Hz].
    n_pairs : int
        Number of sample pairs used.
    fit : RotationFit
        The eq. 1–5 fit on the final pairs; its Markley covariance treats every sample
        as independent and so is too small on time series — use :attr:`covariance`.
    """

    R_B_S: np.ndarray
    lag_s: float
    lag_magnitude_s: float
    bias_S: np.ndarray
    covariance: np.ndarray
    predicted_error_deg: float
    split_half_deg: float
    correlation_time_s: float
    block_s: float
    residual_rms: np.ndarray
    residual_rms_norm: float
    fs: float
    n_pairs: int
    fit: RotationFit


def _check_series(t, x, name):
    t = np.asarray(t, dtype=float)
    x = np.asarray(x, dtype=float)
    if t.ndim != 1 or x.shape != (t.size, 3):
        raise DegenerateInputError(
            f"{name}: time stamps have shape {t.shape} and angular velocity {x.shape}; expected "
            "(N,) and (N, 3) (time-first, one row per sample, rad/s)")
    if t.size < 10 or not np.isfinite(t).all() or not (np.diff(t) > 0).all():
        raise DegenerateInputError(
            f"{name}: time stamps must be finite, strictly increasing and at least 10; got "
            f"{t.size}. Sort them or drop repeated samples.")
    return t, x


def _integrated_time(g: np.ndarray, fs: float) -> float:
    """Integrated autocorrelation time [s] of a (n, k) series, components pooled.

    ``τ = (1 + 2 Σ_{k≥1} ρ_k) / fs`` summed over the initial positive run of ρ
    (Geyer's initial-positive-sequence cut, so noise in the tail does not add up).
    """
    g = g - column_means(g)
    n = g.shape[0]
    m = next_fast_len(2 * n, real=True)  # any length >= 2n - 1 gives the linear (not circular) sums
    f = rfft(g, n=m, axis=0)
    acf = irfft((f * f.conj()).real, n=m, axis=0)[:n].sum(axis=1)
    rho = acf / acf[0]
    neg = np.flatnonzero(rho[1:] <= 0)
    stop = 1 + (neg[0] if neg.size else n - 1)
    return float((1.0 + 2.0 * rho[1:stop].sum()) / fs)


def _kabsch_from_sums(sa, sb, sc, n, fit_bias):
    """Centred (or not) Kabsch rotation from sums; batched over leading dims."""
    C = sc - (sb[..., :, None] * sa[..., None, :]) / n[..., None, None] if fit_bias else sc
    return proper_rotation_svd(C)[0]


def _rotvec(R):
    """Rotation vector of (..., 3, 3) proper rotations (small or large angles)."""
    shape = R.shape[:-2]
    return Rotation.from_matrix(R.reshape(-1, 3, 3)).as_rotvec().reshape(shape + (3,))


def _block_covariance(a, b, R, L, fit_bias):
    """Block-sandwich covariance of δθ (see :func:`align_from_motion`, Notes) [rad²]."""
    n = a.shape[0]
    K = n // L
    edges = np.append(np.arange(K) * L, n)
    c = (a - column_means(a) * fit_bias) @ R.T
    bb = b - column_means(b) * fit_bias
    s_k = np.add.reduceat(row_cross(c, bb - c), edges[:-1], axis=0)  # block sums of the score
    # the cost's Hessian uses c·b, not |c|²: noise on the two sides is independent, so
    # still samples (c and b pure noise) add no spurious information. Per block:
    # F_k = tr(P_k) I − sym(P_k) with P_k = Σ c bᵀ over the block
    P_k = np.add.reduceat((c[:, :, None] * bb[:, None, :]).reshape(n, 9), edges[:-1], axis=0)
    P_k = P_k.reshape(K, 3, 3)
    F_k = (np.trace(P_k, axis1=1, axis2=2)[:, None, None] * np.eye(3)
           - 0.5 * (P_k + P_k.transpose(0, 2, 1)))
    lam, V = np.linalg.eigh(F_k.sum(axis=0))
    if lam[0] <= 0:
        raise DegenerateInputError(
            "the angular velocities carry no usable information on one rotation axis (the "
            "motion is below the noise there); record turns about more than one axis")
    Fh = V @ np.diag(lam ** -0.5) @ V.T  # F^(-1/2)
    hl, hv = np.linalg.eigh(Fh @ F_k @ Fh)
    corr = np.einsum("kij,kj,klj->kil", hv, np.clip(1.0 - hl, 0.05, 1.0) ** -0.5, hv)
    u = np.einsum("kij,kj->ki", corr, s_k @ Fh)
    cov = Fh @ (u.T @ u) @ Fh
    return 0.5 * (cov + cov.T)


def _on_clock(t_ref, w_ref, t_c):
    """The reference on the common time base ``t_c`` (cubic spline, NaN kept in gaps).

    When ``t_c`` is the reference's own clock (every ``t_c`` within 1e-6 of a sample
    interval of the sample it stands for, and no sample missing), the samples themselves:
    the spline through them would return them, to the clock's rounding (a pose table
    written to 1e-10 s is ~1e-8 of an interval off the ideal grid, ~1e-10 of the values).
    """
    first = int(np.searchsorted(t_ref, t_c[0] - 1e-6 * (t_c[1] - t_c[0])))
    own = t_ref[first:first + t_c.size]
    if (own.size == t_c.size and np.abs(own - t_c).max() <= 1e-6 * (t_c[1] - t_c[0])
            and np.isfinite(w_ref[first:first + t_c.size]).all()):
        return w_ref[first:first + t_c.size].copy()
    return resample(t_ref, w_ref, t_c)


def _kabsch_at(a, b, fit_bias):
    """R_B_S alone (no checks, no covariance) from the pairs where both are finite: the
    rotation of :func:`fit_rotation` on ``|a||b|``-weighted directions, ``Σ b aᵀ``'s Kabsch
    solution, to rounding. Enough for rotating the gyro before the lag on three axes; the
    rotation that is kept is refitted, with every check, at that lag."""
    ok = rows_finite(a, b)
    a, b = select_rows(a, ok), select_rows(b, ok)
    if fit_bias:
        a, b = a - column_means(a), b - column_means(b)
    return proper_rotation_svd(np.einsum("ni,nj->ij", b, a))[0]


def align_from_motion(
    t_ref: np.ndarray,
    omega_ref_B: np.ndarray,
    t_imu: np.ndarray,
    omega_imu_S: np.ndarray,
    *,
    max_lag_s: float = 0.1,
    lag_s: float | None = None,
    fs: float | None = None,
    fit_bias: bool = True,
    block_s: float | None = None,
    imu_spline=None,
) -> MotionAlignment:
    """R_B_S, the lag and the gyro offset from angular velocities measured both ways.

    An extension of the paper's static eq. 1–5 to a moving recording: the reference's
    angular velocity ``omega_ref_B`` (e.g. from the markers' orientation, in the segment
    or rigid-body frame B) and the gyro's ``omega_imu_S`` (in the sensor frame S), each at
    its own rate and time stamps, are brought onto one time base and paired.

    1. Common time base: a uniform grid at ``fs`` (default: the reference's rate) over the
       span both signals cover; both are resampled onto it by cubic spline
       (:func:`imubio.signals.resample`; the reference keeps its NaN gaps; a gap-free
       reference whose own clock the grid is keeps its samples).
    2. Lag on ``|omega|`` (:func:`imubio.signals.estimate_lag`): the magnitude does not
       depend on the unknown rotation.
    3. Rotation by eq. 1–5 on the raw vector pairs (:func:`fit_rotation` on
       directions weighted by ``|a_i| |b_i|``, which makes its cross-dispersion matrix
       ``Σ b_i a_iᵀ``: the weighted Kabsch/Wahba solution. Directions alone would weight
       a still sample's noise like a fast turn). With ``fit_bias`` both sides are centred
       first (the bias is then ``mean(a) − R_B_Sᵀ mean(b)``).
    4. The lag again on three axes after rotating, and the rotation refitted at that lag.
    5. The uncertainty from contiguous blocks of pairs (a block sandwich, see Notes).

    Parameters
    ----------
    t_ref : array_like, shape (N,)
        Time stamps of the reference [s], strictly increasing.
    omega_ref_B : array_like, shape (N, 3)
        Reference angular velocity in B [rad/s]; NaN where the reference is missing.
    t_imu : array_like, shape (K,)
        Time stamps of the gyro samples [s] on the same clock as ``t_ref`` (up to the lag).
    omega_imu_S : array_like, shape (K, 3)
        Gyro angular velocity in S [rad/s]; finite.
    max_lag_s : float, default 0.1
        Half-width of the lag search [s].
    lag_s : float, optional
        A known lag (same sign as :attr:`MotionAlignment.lag_s`); skips both lag searches.
    fs : float, optional
        Rate of the common time base [Hz]; default the reference's median rate. When the
        gyro's rate is higher it is not low-passed here: filter both alike first if the
        gyro carries content the reference cannot follow.
    fit_bias : bool, default True
        Estimate a constant gyro offset with the rotation.
    block_s : float, optional
        Block length [s]. Default ``max(10 τ, 0.5 s)`` with τ the integrated
        autocorrelation time of the fit's score (see Notes).
    imu_spline : imubio.signals.Resampler, optional
        ``Resampler(t_imu, omega_imu_S)`` if the caller has built it (to resample the gyro
        again afterwards): used instead of building the same splines twice.

    Returns
    -------
    MotionAlignment
        ``.R_B_S``, ``.lag_s``, ``.bias_S``, ``.covariance``, ``.predicted_error_deg``,
        ``.split_half_deg`` and diagnostics.

    Raises
    ------
    DegenerateInputError
        Bad shapes or time stamps, signals that do not overlap, no motion, a lag at the
        edge of the search, or fewer than 4 blocks in the recording.

    Notes
    -----
    Why not Markley's covariance (:attr:`RotationFit.covariance`): it takes every pair's
    error as independent; on a time series neighbouring errors are alike (marker
    filtering, soft tissue, a residual lag), so it is too small by about the square root
    of the number of samples per correlation time. Here δθ ≈ F⁻¹ Σ s_t with the score
    ``s_t = c_t × r_t`` (``c_t = R_B_S a_t``, residual ``r_t = b_t − c_t``) and the cost's
    Hessian ``F = Σ (c_t·b_t I − sym(c_t b_tᵀ))``, so ``cov = F⁻¹ S F⁻¹`` with S the
    variance of Σ s_t, estimated from the scores summed over K contiguous blocks (batch
    means; Newey & West 1987 in its simplest form). Blocks of 10 τ, with τ the score's
    integrated autocorrelation time, leave neighbouring block sums correlated by about
    τ / block ≈ 0.1. A block that carries much of the information about some axis has
    its fitted residuals pulled towards the fit; each block sum is corrected for its
    leverage (HC2, MacKinnon & White 1985), clipped at a factor √20. The estimate is
    conditional on the motion as recorded (unlike a bootstrap that redraws the motion,
    which over-states the error of a recording with one movement). The lag is held at its
    estimate; its error enters through the residuals only. Checked against the twin's
    sit-to-stand trials by Monte Carlo in ``tests/test_alignment_motion.py``.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> rng = np.random.default_rng(1)
    >>> t = np.arange(3000) / 100.0
    >>> omega_B = np.stack([np.sin(1.3 * t), np.cos(0.7 * t), np.sin(2.1 * t + 1)], axis=1)
    >>> R_B_S = Rotation.from_rotvec([0.4, -0.2, 1.0]).as_matrix()
    >>> t_imu = np.arange(6000) / 200.0
    >>> om = np.stack([np.sin(1.3 * (t_imu - 0.004)), np.cos(0.7 * (t_imu - 0.004)),
    ...                np.sin(2.1 * (t_imu - 0.004) + 1)], axis=1)
    >>> omega_S = om @ R_B_S + 0.01 + 0.02 * rng.standard_normal((6000, 3))
    >>> al = align_from_motion(t, omega_B, t_imu, omega_S)
    >>> err = np.degrees(Rotation.from_matrix(al.R_B_S @ R_B_S.T).magnitude())
    >>> print(f"lag {al.lag_s * 1e3:.1f} ms; error {err:.2f}°, predicted {al.predicted_error_deg:.2f}°")
    lag 4.1 ms; error 0.04°, predicted 0.04°
    """
    t_ref, w_ref = _check_series(t_ref, omega_ref_B, "reference")
    t_imu, w_imu = _check_series(t_imu, omega_imu_S, "IMU")
    fs = float(1.0 / np.median(np.diff(t_ref))) if fs is None else float(fs)
    t0, t1 = max(t_ref[0], t_imu[0]), min(t_ref[-1], t_imu[-1])
    if t1 - t0 < 20.0 / fs:
        raise DegenerateInputError(
            f"the reference covers {t_ref[0]:.3f}–{t_ref[-1]:.3f} s and the IMU "
            f"{t_imu[0]:.3f}–{t_imu[-1]:.3f} s: they hardly overlap. Put both on one clock.")
    t_c = t0 + np.arange(int(np.floor((t1 - t0) * fs + 1e-9)) + 1) / fs
    b_c = _on_clock(t_ref, w_ref, t_c)
    gyro = Resampler(t_imu, w_imu) if imu_spline is None else imu_spline  # evaluated at every lag tried
    if gyro.t_in.shape != t_imu.shape or not np.array_equal(gyro.t_in[[0, -1]], t_imu[[0, -1]]):
        raise DegenerateInputError(
            "imu_spline is not of t_imu: build it as signals.Resampler(t_imu, omega_imu_S)")

    def imu_at(lag):
        return gyro(t_c + lag)  # NaN outside the IMU's span

    a_0 = imu_at(0.0)
    # 2. lag on |omega|
    lag0 = (estimate_lag(row_norms(b_c), row_norms(a_0), fs,
                         max_lag_s=max_lag_s) if lag_s is None else float(lag_s))

    def fit_at(lag):
        a = imu_at(lag)
        ok = rows_finite(a, b_c)
        a, b = select_rows(a, ok), select_rows(b_c, ok)  # in time order
        ma, mb = (column_means(a), column_means(b)) if fit_bias else (np.zeros(3), np.zeros(3))
        ac, bc = a - ma, b - mb
        w = row_norms(ac) * row_norms(bc)
        keep = w > 1e-12 * max(w.max(), 1e-300)
        if keep.sum() < 20:
            raise DegenerateInputError(
                f"only {int(keep.sum())} sample pairs with motion; the rotation needs a recording "
                "in which the segment turns")
        # |a||b|-weighted directions: eq. 1-5's C becomes Σ b aᵀ, the Kabsch solution
        fit = fit_rotation(select_rows(ac, keep), select_rows(bc, keep), weights=w[keep], warn_condition=1e6)
        return fit, a, b, ma - fit.R_B_S.T @ mb

    # 3.–4. rotation, then the lag on three axes, then the rotation (and its checks) again
    lag = lag0 if lag_s is not None else estimate_lag(
        b_c, a_0 @ _kabsch_at(imu_at(lag0), b_c, fit_bias).T, fs, max_lag_s=max_lag_s)
    fit, a, b, bias = fit_at(lag)
    R = fit.R_B_S
    n = a.shape[0]
    resid = (a - bias) @ R.T - b  # in B

    # the score series (torque of the residual) sets the block length
    tau = _integrated_time(row_cross(b, resid), fs)
    L = max(int(round((max(10.0 * tau, 0.5) if block_s is None else float(block_s)) * fs)), 2)
    if n // L < 4:
        raise DegenerateInputError(
            f"{n} sample pairs hold fewer than 4 jackknife blocks of {L / fs:.2f} s; record longer "
            "or give a shorter block_s")
    # 5. block sandwich F⁻¹ S F⁻¹ (conditional on the motion as recorded): S from the
    # score summed over K contiguous blocks, each block's sum corrected for its leverage
    # (HC2: (I − H_k)^(-1/2), H_k = F^(-1/2) F_k F^(-1/2)), because the fitted residuals of a
    # block that carries much of the information are shrunk towards the fit
    cov = _block_covariance(a, b, R, L, fit_bias)
    h = n // 2
    halves = [_kabsch_from_sums(column_sums(a[i:j]), column_sums(b[i:j]), np.einsum("ni,nj->ij", b[i:j], a[i:j]),
                                np.array(float(j - i)), fit_bias) for i, j in ((0, h), (h, n))]
    split = float(np.degrees(np.linalg.norm(_rotvec(halves[0] @ halves[1].T))))
    pred = float(np.degrees(np.sqrt(np.trace(cov))))
    # what the halves should differ by if the errors were stationary: each half's own
    # block covariance (halves with less motion differ more)
    try:
        expect = float(np.degrees(np.sqrt(sum(np.trace(_block_covariance(a[i:j], b[i:j], R, L, fit_bias))
                                               for i, j in ((0, h), (h, n))))))
    except (DegenerateInputError, np.linalg.LinAlgError):
        expect = 2.0 * pred
    if split > 3.0 * expect:  # rms expectation; 3× is beyond the 99th percentile of a chi
        warnings.warn(
            f"the two halves of the recording give rotations {split:.2f}° apart, against "
            f"{expect:.2f}° expected from their predicted errors: the errors are not "
            "stationary (gyro scale or axis errors, a marker cluster that deforms, a changing "
            "lag), so the rotation depends on the motion used. Take split_half_deg / 2 as "
            "the error scale.", ImubioWarning, stacklevel=2)
    return MotionAlignment(
        R_B_S=R, lag_s=float(lag), lag_magnitude_s=float(lag0), bias_S=np.asarray(bias, float),
        covariance=cov, predicted_error_deg=pred,
        split_half_deg=split, correlation_time_s=tau, block_s=L / fs,
        residual_rms=np.sqrt(column_means(resid ** 2)),
        residual_rms_norm=float(np.sqrt(np.mean(
            (row_norms(a - bias) - row_norms(b)) ** 2))),
        fs=fs, n_pairs=n, fit=fit)
