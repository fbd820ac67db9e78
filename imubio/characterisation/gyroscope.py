"""The gyroscope from rests and turns: bias, g-sensitivity, scale and axis alignment.

See the package docstring (``imubio.characterisation``) for the rules."""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from imubio.characterisation.accelerometer import AccelCalibration, _SensitivityMatrix
from imubio.errors import DegenerateGeometryWarning, DegenerateInputError
from imubio.units import LOCAL_GRAVITY

_AXES = "xyz"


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
    >>> from imubio.characterisation import gyro_bias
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
        >>> from imubio.characterisation import GyroCalibration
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


def _check_turn_sense(along: np.ndarray, angle_rad: float) -> None:
    """Whether the gyro, read with its own sign, turned the way a negative ``angle_rad`` says
    (``along``: each turn's integral along its axis). All the other way: the calibration inverts
    the gyro's sign, which a warning says; some one way, some the other: no one sign fits."""
    other = np.sign(along) != np.sign(angle_rad)
    deg = np.degrees(angle_rad)
    if other.all():
        warnings.warn(
            f"the gyro reads every turn as {-deg:+g}° about its axis where the study says {deg:+g}° "
            "(characterisation.turn_angle_deg): the calibration inverts the gyro's sign on every axis "
            "(imucal's R_g ≈ −I). That is right if the turns were made as the study says (imucal's "
            f"expected_angle convention); if they ran the other way, give turn_angle_deg = {-deg:g} "
            "(the size only: each turn's sense then read from the gyro)",
            DegenerateGeometryWarning, stacklevel=3)
    elif other.any():
        which = ", ".join(str(i + 1) for i in np.flatnonzero(other))
        raise DegenerateInputError(
            f"turn(s) {which} of {len(along)} ran the other way from the rest (the gyro's sense "
            f"of each: {' '.join('+' if a > 0 else '−' for a in along)}), where turn_angle_deg = {deg:g} "
            "says every turn goes clockwise: no one gyro sign fits. Turn the same way each time, or "
            f"give turn_angle_deg = {-deg:g} (each turn's sense then read from the gyro)")


def gyro_from_turns(
    gyro_V: np.ndarray,
    fs: float,
    turns: list[slice],
    up_S: np.ndarray,
    bias: GyroBias,
    angle_rad: float = 2 * np.pi,
    accel_f_S: np.ndarray | None = None,
    *,
    g: float = LOCAL_GRAVITY,
    accel: AccelCalibration | None = None,
    refine_axis: bool = True,
) -> GyroCalibration:
    """Gyro sensitivity matrix from turns of a known angle about a fixed axis.

    Over turn i the bias- (and g-sensitivity-) corrected output integrates to
    ``∫ (v − bias − G f) dt = K θ s_i u_i``, with θ = ``angle_rad``, u_i the
    turn axis in S and s_i = ±1 the sense of the turn. For θ > 0, s_i is taken from the data
    (the sign of the integral along u_i), so the gyro keeps its own sign and turns may go
    either way. For θ < 0 (imucal's ``expected_angle = -360``), every turn is θ about the
    sensor axis it is nearest, taken positive (imucal's x_rot is about +x): a gyro that reads
    every turn the other way is calibrated with its sign inverted (a warning says so), and
    turns read some one way and some the other are refused. With three turns about independent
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
        Angle of each turn [rad]: 2π for a full turn either way (its sense read from the
        gyro), −2π for a full clockwise turn seen from the sensor axis's tip (imucal's
        ``expected_angle``: the sense as given).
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
    >>> from imubio.characterisation import GyroBias, gyro_from_turns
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
    if angle_rad > 0:   # each turn's sense from the gyro, which keeps its own sign
        axes = np.where(np.einsum("ij,ij->i", integrals, u) >= 0, 1.0, -1.0)[:, None] * u
        A = angle_rad * axes
    else:               # imucal's convention: every turn clockwise about its sensor axis, taken positive
        axes = u * np.sign(u[np.arange(len(u)), np.argmax(np.abs(u), axis=1)])[:, None]
        _check_turn_sense(np.einsum("ij,ij->i", integrals, axes), angle_rad)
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
