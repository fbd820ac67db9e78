"""The accelerometer from static poses: offsets, sensitivities, cross-axis terms (±1 g).

See the package docstring (``imubio.characterisation``) for the rules: volts in, SI out;
S is defined by the accelerometer."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from imubio.errors import DegenerateInputError
from imubio.rotations import skew
from imubio.sensor import ADXL203, AnalogSensorSpec
from imubio.units import LOCAL_GRAVITY

_AXES = "xyz"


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
    map_covariance : ndarray, shape (9, 9), optional
        Covariance of the row-major ``vec(Δ)`` of the error this calibration
        leaves in every specific force, ``f_S,est = (I + Δ) f_S,true``: the
        placements' tilt (table, faces) estimated from the rests' residuals
        (:func:`accel_six_position`, Notes). ``None`` when unknown (the
        ``"paper"`` method, a calibration read from a file).
    """

    zero_V: np.ndarray
    K: np.ndarray
    method: str
    R_S_H: np.ndarray
    residuals_V: np.ndarray
    map_covariance: np.ndarray | None = None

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
        >>> from imubio.characterisation import AccelCalibration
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
    g: float = LOCAL_GRAVITY,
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

    Notes
    -----
    What the calibration leaves in S (``map_covariance``, ``"six_position"`` and
    ``"tilt_robust"``). Each rest stands a little off its nominal ±g along its axis j
    (table tilt, a face not square): its true force direction is ``±e_j + ε`` with ε
    tangent to ``e_j``. Column j of K_H then comes out as ``K_H (e_j + d_j)`` with
    ``d_j = (ε̄_up − ε̄_down)/2``, and every calibrated force carries the same error
    ``Δ = [φ]× − R_S_H E R_S_Hᵀ`` (E's columns the d_j; φ the turn of S that keeps K
    lower-triangular), common to every later pose, so no pose's residual shows it. The
    rests' residuals show the sum ``s_j = (ε̄_up + ε̄_down)/2`` instead, which for
    independent, zero-mean up and down placements has the variance of d_j: the six
    tangent components of the s_j (in the H-frame force K_H⁻¹ r / g) estimate d's
    variance per component, σ_d² = Σ |s_j|² / 6, and ``map_covariance`` = σ_d² T Tᵀ with
    T (9, 6) the map from E's six off-diagonal entries to vec(Δ). Sensitivity errors
    (E's diagonal, noise only: ~1e-5) are left out.

    Examples
    --------
    >>> import numpy as np
    >>> from imubio.characterisation import accel_six_position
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
                    f"{[_pose_name(a, s) for a, s in zip(axis, sign, strict=True)]}"
                )
            zero[j] = v[hor, j].mean()
            sens[j] = (v[up, j].mean() - zero[j]) / g
        K = np.diag(sens)
        return AccelCalibration(zero, K, method, np.eye(3), v - zero - f @ K.T)  # no map covariance
    missing = _coverage_message(axis, sign)
    if missing:
        raise DegenerateInputError(
            f"method {method!r}: " + ", ".join(missing) + "; the static set needs each sensor axis "
            f"up and down (the rests given are {[_pose_name(a, s) for a, s in zip(axis, sign, strict=True)]})"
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
    residuals = v - zero - f @ K_H.T
    return AccelCalibration(zero, L, method, R_S_H, residuals,
                            _map_covariance(residuals, axis, sign, K_H, R_S_H, g))


def _map_covariance(residuals_V, axis, sign, K_H, R_S_H, g) -> np.ndarray:
    """Covariance (9, 9) of vec(Δ), the error common to every calibrated force (see
    :func:`accel_six_position`, Notes), from the rests' residuals."""
    r = np.linalg.solve(K_H, residuals_V.T).T / g      # tangent placement errors, in H [rad]
    sums = []
    for j in range(3):
        s_j = 0.5 * (r[(axis == j) & (sign > 0)].mean(axis=0) + r[(axis == j) & (sign < 0)].mean(axis=0))
        sums += [s_j[k] for k in range(3) if k != j]
    var_d = float(np.mean(np.square(sums)))
    T = np.empty((9, 6))
    for n, (k, j) in enumerate((k, j) for j in range(3) for k in range(3) if k != j):
        E_S = R_S_H[:, k, None] * R_S_H[:, j][None, :]          # R_S_H e_k e_jᵀ R_S_Hᵀ
        phi = np.array([-E_S[1, 2], E_S[0, 2], -E_S[0, 1]])    # keeps L lower-triangular
        T[:, n] = (skew(phi) - E_S).ravel()
    return var_d * T @ T.T

