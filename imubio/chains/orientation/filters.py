"""Orientation filters: VQF and Madgwick's, and the start Madgwick's 9-D filter needs.

Well-kept filters rather than our own: VQF (D. Laidig and T. Seel, "VQF: Highly accurate
IMU orientation estimation with bias estimation and magnetic disturbance rejection",
Information Fusion 91, 2023, by the authors of the BROAD benchmark) as the default, and
Madgwick's gradient-descent filter (S. Madgwick, A. Harrison, R. Vaidyanathan, IEEE ICORR
2011; the ``ahrs`` package) beside it.

Frames. S is the sensor (its calibrated axes); E the filter's earth frame: z up along
gravity; without a magnetometer (6-D) its heading is whatever the filter started with
and drifts; with one (9-D) x points east (ENU, as in BROAD). ``ahrs``'s Madgwick works in
north-west-up (NWU), turned here onto ENU. ``q_E_S`` is the orientation of S in E (scalar
first, Hamilton), so ``v_E = R_E_S @ v_S``. Arrays are time-first; SI units.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubio import rotations
from imubio.errors import DegenerateInputError

__all__ = ["orientation_vqf", "orientation_madgwick", "initial_nwu", "Q_ENU_NWU"]

#: ``q_ENU_NWU``: +90° about up, taking the north-west-up frame of Madgwick's filter to ENU.
Q_ENU_NWU = np.array([np.sqrt(0.5), 0.0, 0.0, np.sqrt(0.5)])


def _sensor_arrays(gyr_S, acc_S, fs, mag_S) -> tuple[np.ndarray, np.ndarray, np.ndarray | None]:
    """Contiguous float (N, 3) arrays, checked for shape, finiteness and rate."""
    arrays = []
    for name, x in (("gyr_S", gyr_S), ("acc_S", acc_S), ("mag_S", mag_S)):
        if x is None:
            arrays.append(None)
            continue
        a = np.ascontiguousarray(x, dtype=float)
        if a.ndim != 2 or a.shape[1] != 3:
            raise DegenerateInputError(f"{name} has shape {a.shape}; expected (N, 3), one row a sample")
        bad = ~np.isfinite(a).all(axis=1)
        if bad.any():
            k = int(np.argmax(bad))
            raise DegenerateInputError(
                f"{name} has {int(bad.sum())} non-finite sample(s), the first at sample {k}; an "
                "orientation filter integrates every sample, so fill or cut the gap first")
        arrays.append(a)
    if arrays[1].shape != arrays[0].shape or (arrays[2] is not None and arrays[2].shape != arrays[0].shape):
        named = zip(("gyr_S", "acc_S", "mag_S"), arrays, strict=True)
        shapes = ", ".join(f"{n} {a.shape}" for n, a in named if a is not None)
        raise DegenerateInputError(f"the sensor arrays differ in length ({shapes}); give the same samples")
    if arrays[0].shape[0] < 2:
        raise DegenerateInputError("an orientation filter needs at least two samples")
    if not (np.isfinite(fs) and fs > 0):
        raise DegenerateInputError(f"fs is {fs}; expected the sampling rate in Hz (> 0)")
    return arrays[0], arrays[1], arrays[2]


def orientation_vqf(gyr_S: ArrayLike, acc_S: ArrayLike, fs: float, mag_S: ArrayLike | None = None,
                    *, offline: bool = False, params: dict | None = None) -> NDArray[np.float64]:
    """Orientation of the sensor from VQF (6-D, or 9-D with a magnetometer).

    Parameters
    ----------
    gyr_S : array_like, shape (N, 3)
        Angular velocity of S relative to the earth, expressed in S [rad/s].
    acc_S : array_like, shape (N, 3)
        Specific force in S [m/s²] (reads +9.81 on the up axis at rest).
    fs : float
        Sampling rate [Hz].
    mag_S : array_like, shape (N, 3), optional
        Magnetic field in S (any unit). Without it the result is 6-D.
    offline : bool
        Use VQF's acausal offline variant (all samples known) instead of the real-time filter.
    params : dict, optional
        VQF parameters (``tauAcc``, ``tauMag``, ...); default: VQF's defaults.

    Returns
    -------
    q_E_S : ndarray, shape (N, 4)
        Orientation of S in E, scalar first. 6-D: E has z up and an arbitrary heading;
        9-D: E is ENU.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> n, fs = 1000, 100.0
    >>> gyr = 0.001 * rng.normal(size=(n, 3))
    >>> acc = np.array([0.0, 9.81 * np.sin(0.2), 9.81 * np.cos(0.2)]) + 0.01 * rng.normal(size=(n, 3))
    >>> q = orientation_vqf(gyr, acc, fs)
    >>> tilt = np.degrees(np.arccos(rotations.matrix_from_quat(q[-1])[2, 2]))  # true: 11.46°
    >>> bool(abs(tilt - np.degrees(0.2)) < 0.2)
    True
    """
    from vqf import VQF, offlineVQF  # vqf only for VQF

    gyr, acc, mag = _sensor_arrays(gyr_S, acc_S, fs, mag_S)
    if offline:
        out = offlineVQF(gyr, acc, mag, 1.0 / fs, params)
    else:
        out = VQF(1.0 / fs, **(params or {})).updateBatch(gyr, acc, mag)
    return np.asarray(out["quat6D" if mag is None else "quat9D"], float)


def initial_nwu(acc_S: ArrayLike, mag_S: ArrayLike) -> NDArray[np.float64]:
    """Orientation ``q_NWU_S`` of a still sensor in the north-west-up frame, from one sample.

    The start Madgwick's 9-D filter needs (``ahrs`` works in NWU): up along the specific
    force, west along up × magnetic field, north = west × up.

    Parameters
    ----------
    acc_S : array_like, shape (3,)
        Specific force in S [m/s²] (any scale: only its direction is used).
    mag_S : array_like, shape (3,)
        Magnetic field in S (any unit).

    Returns
    -------
    q_NWU_S : ndarray, shape (4,)
        Scalar first.

    Examples
    --------
    >>> (initial_nwu([0.0, 0.0, 9.81], [20.0, 0.0, -40.0]) + 0.0).round(6).tolist()  # x_S north
    [1.0, 0.0, 0.0, 0.0]
    """
    acc = np.asarray(acc_S, float)
    mag = np.asarray(mag_S, float)
    up = acc / np.linalg.norm(acc)
    west = np.cross(up, mag)
    if np.linalg.norm(west) < 1e-9 * np.linalg.norm(mag):
        raise DegenerateInputError("the first magnetometer sample is parallel to gravity; "
                                   "no heading can be formed from it")
    west /= np.linalg.norm(west)
    R_NWU_S = np.vstack([np.cross(west, up), west, up])  # rows: NWU's axes in S
    return rotations.quat_from_matrix(R_NWU_S)


def orientation_madgwick(gyr_S: ArrayLike, acc_S: ArrayLike, fs: float, mag_S: ArrayLike | None = None,
                         *, gain: float | None = None) -> NDArray[np.float64]:
    """Orientation of the sensor from Madgwick's gradient-descent filter (``ahrs``).

    Parameters
    ----------
    gyr_S, acc_S, fs, mag_S
        As in :func:`orientation_vqf`.
    gain : float, optional
        The filter's β [rad/s]; default: ``ahrs``'s (0.033 for 6-D, 0.041 for 9-D).

    Returns
    -------
    q_E_S : ndarray, shape (N, 4)
        6-D: E has z up, arbitrary heading. 9-D: E is ENU (the filter's north-west-up
        frame turned by 90° about up, as the BROAD benchmark does), started from the first
        sample's gravity and magnetic field.

    Examples
    --------
    >>> rng = np.random.default_rng(0)
    >>> n, fs = 1000, 100.0
    >>> acc = np.array([0.0, 9.81 * np.sin(0.2), 9.81 * np.cos(0.2)]) + 0.01 * rng.normal(size=(n, 3))
    >>> q = orientation_madgwick(0.001 * rng.normal(size=(n, 3)), acc, fs)
    >>> tilt = np.degrees(np.arccos(rotations.matrix_from_quat(q[-1])[2, 2]))  # true: 11.46°
    >>> bool(abs(tilt - np.degrees(0.2)) < 0.2)
    True
    """
    from ahrs.filters import Madgwick  # ahrs only for Madgwick (0.5 s to import)

    gyr, acc, mag = _sensor_arrays(gyr_S, acc_S, fs, mag_S)
    kwargs = {} if gain is None else {"gain": float(gain)}
    if mag is None:
        return np.asarray(Madgwick(gyr=gyr, acc=acc, frequency=float(fs), **kwargs).Q, float)
    q0 = initial_nwu(acc[0], mag[0])
    q = Madgwick(gyr=gyr, acc=acc, mag=mag, frequency=float(fs), q0=q0, **kwargs).Q
    return rotations.quat_multiply(Q_ENU_NWU, np.asarray(q, float))
