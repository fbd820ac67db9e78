"""The sensor-to-segment rotation R_B_S from paired vectors: the paper's eq. 1–5.

* :func:`fit_rotation` — the least-squares rotation between paired directions (eq. 1–5:
  SVD of the cross-dispersion matrix with the det(UVᵀ) correction), with residuals and a
  covariance (Markley's, for the unit-vector Wahba problem).
* :func:`fit_rotation_and_vertical` — the same with the lab's true vertical fitted too
  (an extension of the paper: an optical frame tilted from vertical otherwise goes
  straight into R).

Both share one batched proper-rotation SVD with the marker cluster fit
(:func:`imubio.rotations.proper_rotation_svd`). Arrays are pose-first.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass

import numpy as np

from imubio._rows import row_cross, row_norms, rows_finite
from imubio.errors import DegenerateGeometryWarning, DegenerateInputError
from imubio.rotations import proper_rotation_svd, skew

__all__ = ["RotationFit", "fit_rotation", "fit_rotation_and_vertical"]


@dataclass(frozen=True)
class RotationFit:
    """Result of :func:`fit_rotation`.

    Attributes
    ----------
    R_B_S : ndarray, shape (3, 3)
        Proper rotation with ``v_B ≈ R_B_S @ v_S`` (the paper's R in ``A_b = R A_m``).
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
        ``sqrt(trace(covariance))`` in degrees: the rms total angle of
        ``R_est⁻¹ R_true`` (not a per-axis σ: for an isotropic error that is
        ``√3 σ``, and the angle, Maxwell-distributed, stays below it with
        probability 0.61; 0.68 when one axis dominates).
    condition : float
        Ratio of the largest to the smallest eigenvalue of the geometry
        (information) matrix ``Σ w_i (I − b_i b_iᵀ)``; 1–2 for well-spread
        directions, → ∞ as the directions become parallel.
    weights : ndarray, shape (n,)
        The weights used (normalised to mean 1).
    common_covariance : ndarray, shape (3, 3), optional
        The part of ``covariance`` from an error shared by every ``v_S`` (the
        ``map_covariance_S`` given to the fit) [rad²]; ``None`` without one.
    """

    R_B_S: np.ndarray
    residuals: np.ndarray
    covariance: np.ndarray
    sigma: float
    predicted_error_deg: float
    condition: float
    weights: np.ndarray
    common_covariance: np.ndarray | None = None


def _check_pairs(v_S, v_B, weights):
    a = np.asarray(v_S, dtype=float)
    b = np.asarray(v_B, dtype=float)
    if a.ndim != 2 or a.shape[-1] != 3 or b.shape != a.shape:
        raise DegenerateInputError(
            f"v_S has shape {a.shape} and v_B has shape {b.shape}; expected two arrays of the "
            "same shape (n, 3), one row per paired observation"
        )
    n = a.shape[0]
    bad = ~rows_finite(a, b)
    if bad.any():
        raise DegenerateInputError(
            f"{bad.sum()} of {n} vector pairs contain NaN or inf (rows {np.flatnonzero(bad).tolist()}); "
            "drop those poses before fitting"
        )
    na = row_norms(a)
    nb = row_norms(b)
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
    map_covariance_S: np.ndarray | None = None,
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
    map_covariance_S : array_like, shape (9, 9), optional
        Covariance of the row-major ``vec(Δ)`` of an error common to every
        ``v_S``, ``v_S = (I + Δ) v_S,true`` (e.g. the accelerometer
        calibration's, :attr:`imubio.characterisation.AccelCalibration.map_covariance`).
        No pose's residual shows it; it is propagated into ``covariance``
        (see Notes).

    Returns
    -------
    RotationFit
        ``.R_B_S`` (3, 3) with ``v_B ≈ R_B_S @ v_S``; ``.residuals`` (n,) rad;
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

    An error Δ common to every ``v_S`` moves every ``a_i`` alike and leaves little
    in the residuals, so it is added to P by linear propagation: the fit's
    response to ``R δa_i = R Δ a_i`` is ``δθ = −F⁻¹ Σ w_i J_iᵀ (I − c_i c_iᵀ) R Δ a_i``
    (``c_i = R a_i``, ``J_i = −[c_i]×``), so ``P += G C Gᵀ`` with G (3, 9) that map
    of vec(Δ) and C ``map_covariance_S`` (:attr:`RotationFit.common_covariance`). The
    part of Δ that bends the directions apart (not a rotation) also shows in the
    residuals and so in σ²: it is counted twice, which errs on the wide side.

    Examples
    --------
    >>> import numpy as np
    >>> from scipy.spatial.transform import Rotation
    >>> from imubio.alignment import fit_rotation
    >>> rng = np.random.default_rng(0)
    >>> R_B_S = Rotation.from_rotvec([0.3, -0.5, 0.9]).as_matrix()
    >>> v_S = rng.normal(size=(5, 3))
    >>> v_B = v_S @ R_B_S.T + 1e-3 * rng.normal(size=(5, 3))
    >>> fit = fit_rotation(v_S, v_B)
    >>> bool(np.allclose(fit.R_B_S, R_B_S, atol=3e-3)), fit.residuals.shape
    (True, (5,))
    """
    a, b, w = _check_pairs(v_S, v_B, weights)
    C = np.einsum("n,ni,nj->ij", w, b, a) / w.sum()  # eq. 2–3: C = Σ w_i b_i a_iᵀ / Σ w_i
    R, W, d = proper_rotation_svd(C)  # eq. 4–5: R = U diag(1, 1, det(UVᵀ)) Vᵀ
    # geometry of the directions in B (the fitted ones, less noisy than b alone)
    bh = a @ R.T
    F = w.sum() * np.eye(3) - np.einsum("n,ni,nj->ij", w, bh, bh)  # Σ w_i (I − bh_i bh_iᵀ)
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
    cross = row_norms(row_cross(bh, b))
    residuals = np.arctan2(cross, np.einsum("ij,ij->i", bh, b))
    n = np.count_nonzero(w > 0)
    sigma2 = float(np.sum(w * residuals**2) / (2 * n - 3))
    P = sigma2 * np.linalg.inv(F)
    common = None
    if map_covariance_S is not None:
        common = _common_covariance(a, R, -skew(bh), w, map_covariance_S)
        P = P + common
    P = 0.5 * (P + P.T)
    return RotationFit(
        R_B_S=R,
        residuals=residuals,
        covariance=P,
        sigma=float(np.sqrt(sigma2)),
        predicted_error_deg=float(np.degrees(np.sqrt(np.trace(P)))),
        condition=condition,
        weights=w,
        common_covariance=common,
    )


def _common_covariance(a, R, J, w, map_covariance_S) -> np.ndarray:
    """Covariance (3, 3) of δθ from an error Δ shared by every direction ``a_i → (I + Δ) a_i``.

    ``J`` (n, 3, p): the fit's residual ``R a_i − b_i`` differentiated by its p parameters,
    δθ first; the least-squares response to ``R Δ a_i`` is linear in vec(Δ).
    """
    C = np.asarray(map_covariance_S, dtype=float)
    if C.shape != (9, 9) or not np.isfinite(C).all():
        raise DegenerateInputError(
            f"map_covariance_S has shape {C.shape}; expected a finite (9, 9) covariance of the "
            "row-major vec(Δ) of the error shared by every v_S (v_S = (I + Δ) v_S,true)")
    c = a @ R.T
    P = np.eye(3) - np.einsum("ni,nj->nij", c, c)
    info = np.einsum("n,nki,nkl,nlj->ij", w, J, P, J)
    D = np.einsum("pk,nm->npkm", R, a).reshape(a.shape[0], 3, 9)  # ∂(R Δ a_i)/∂vec(Δ)
    G = -np.linalg.solve(info, np.einsum("n,nki,nkl,nlj->ij", w, J, P, D))[:3]
    return G @ C @ G.T



def fit_rotation_and_vertical(
    v_S: np.ndarray,
    R_G_B: np.ndarray,
    weights: np.ndarray | None = None,
    *,
    max_iter: int = 500,
    tol: float = 1e-12,
    up_start: np.ndarray | None = None,
    map_covariance_S: np.ndarray | None = None,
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
    map_covariance_S : array_like, shape (9, 9), optional
        As :func:`fit_rotation`: an error common to every ``v_S``, propagated
        through the joint problem (R and the vertical).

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
    >>> bool(np.allclose(fit.R_B_S, R_B_S, atol=1e-8)), bool(np.allclose(up, up_G, atol=1e-8))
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
        new = np.einsum("nij,nj->i", R_G_B, a @ fit.R_B_S.T)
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
    c = a @ fit.R_B_S.T
    E = np.linalg.svd(np.eye(3) - np.outer(up, up))[0][:, :2]
    J = np.concatenate([-skew(c), -np.einsum("nji,jk->nik", R_G_B, E)], axis=2)  # (n, 3, 5)
    P = np.eye(3) - np.einsum("ni,nj->nij", c, c)
    info = np.einsum("n,nki,nkl,nlj->ij", fit.weights, J, P, J)
    sigma2 = float(np.sum(fit.weights * fit.residuals ** 2) / max(2 * n - 5, 1))
    covariance = sigma2 * np.linalg.inv(info)[:3, :3]
    common = None
    if map_covariance_S is not None:
        common = _common_covariance(a, fit.R_B_S, J, fit.weights, map_covariance_S)
        covariance = covariance + common
    covariance = 0.5 * (covariance + covariance.T)
    fit = RotationFit(R_B_S=fit.R_B_S, residuals=fit.residuals, covariance=covariance,
                      sigma=float(np.sqrt(sigma2)),
                      predicted_error_deg=float(np.degrees(np.sqrt(np.trace(covariance)))),
                      condition=fit.condition, weights=fit.weights, common_covariance=common)
    return fit, up
