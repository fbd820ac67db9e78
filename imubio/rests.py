"""Still stretches of an IMU recording (the rests the static sets are built from).

A rest is found from the data alone: every channel's moving standard deviation within
a few times its own noise floor, so no calibration is needed to find one. Arrays are
time-first; volts (or the study's units) in.
"""

from __future__ import annotations

import numpy as np

from imubio.errors import DegenerateInputError
from imubio.signals import true_runs

__all__ = ["find_rests", "stillest_window"]


def check_recording(acc_V, gyro_V, fs):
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
    >>> from imubio.rests import find_rests
    >>> rng = np.random.default_rng(1)
    >>> fs = 500.0
    >>> t = np.arange(int(6 * fs)) / fs
    >>> gyro = 2.5 + 0.005 * rng.normal(size=(t.size, 3))
    >>> gyro[(t > 2) & (t < 4), 2] += 0.5 * np.sin(np.pi * (t[(t > 2) & (t < 4)] - 2))
    >>> acc = 2.5 + 0.001 * rng.normal(size=(t.size, 3))
    >>> [(round(s.start / fs, 2), round(s.stop / fs, 2)) for s in find_rests(acc, gyro, fs)]
    [(0.35, 1.7), (4.3, 5.65)]
    """
    acc, gyr = check_recording(acc_V, gyro_V, fs)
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
    cands = [(a + trim, b - trim) for a, b in zip(*true_runs(static), strict=True)
             if (b - trim) - (a + trim) >= min_len]
    if not cands:
        return []
    med = np.array([np.median(gyr[a:b], axis=0) for a, b in cands])
    consensus = np.median(med, axis=0)
    ok = np.all(np.abs(med - consensus) <= gyro_consensus_factor * floor[3:], axis=1)
    return [slice(int(a), int(b)) for (a, b), k in zip(cands, ok, strict=True) if k]


def stillest_window(acc_V: np.ndarray, gyro_V: np.ndarray, fs: float, window_s: float = 1.0) -> slice:
    """The ``window_s`` stretch of a recording where the sensor moves least.

    For a recording that is held still throughout but sways (a person holding a pose),
    where :func:`find_rests` has no quiet reference to compare with: the window whose
    moving standard deviation, summed over the six channels each scaled by its own median,
    is smallest. Whether that is still enough is the caller's to judge (in physical units).

    Parameters
    ----------
    acc_V, gyro_V : array_like, shape (N, 3)
        Accelerometer and gyro outputs (volts or SI), same samples.
    fs : float
        Sampling rate [Hz].
    window_s : float
        Length of the window [s].

    Returns
    -------
    slice
        The window's samples.

    Examples
    --------
    >>> rng = np.random.default_rng(2)
    >>> acc = 2.5 + 0.001 * rng.normal(size=(1500, 3))
    >>> gyro = 2.5 + 0.01 * rng.normal(size=(1500, 3))
    >>> gyro[1000:1500] = 2.5 + 0.001 * rng.normal(size=(500, 3))   # the last second is stiller
    >>> s = stillest_window(acc, gyro, 500.0)
    >>> s.start >= 1000, s.stop - s.start
    (True, 500)
    """
    acc, gyr = check_recording(acc_V, gyro_V, fs)
    w = max(int(round(window_s * fs)), 3)
    if acc.shape[0] < w:
        raise DegenerateInputError(
            f"the recording has {acc.shape[0]} samples, fewer than one {window_s} s window ({w} samples)")
    sd = _moving_std(np.hstack([acc, gyr]), w)
    finite = np.isfinite(sd).all(axis=1)
    scale = np.maximum(np.median(sd[finite], axis=0), 1e-12)
    score = np.where(finite, (sd / scale).sum(axis=1), np.inf)
    centre = int(np.argmin(score))
    start = max(centre - w // 2, 0)
    return slice(start, min(start + w, acc.shape[0]))
