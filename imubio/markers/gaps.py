"""Missing marker samples: short interior gaps filled (:func:`fill_gaps`), the fraction
missing per marker (:func:`gap_fraction`)."""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubio.errors import DegenerateInputError
from imubio.signals import true_runs
from imubio.signals.sampling import _check_fs

__all__ = ["fill_gaps", "gap_fraction"]


def fill_gaps(x: ArrayLike, fs: float, max_gap_s: float) -> NDArray[np.float64]:
    """Fill short interior gaps by cubic-spline interpolation.

    Each channel (every trailing index of ``x``) is interpolated with a
    not-a-knot cubic spline through its valid samples; only interior NaN runs
    of at most ``max_gap_s`` (a run of n missing samples lasts n / fs) are
    filled. Longer gaps, and NaN at the start or end, stay NaN.

    Parameters
    ----------
    x : array_like, shape (N, ...)
        Time series sampled at ``fs`` (e.g. markers (N, M, 3) [m]); NaN = missing.
    fs : float
        Sampling rate [Hz].
    max_gap_s : float
        Longest gap to fill [s].

    Returns
    -------
    x_filled : ndarray, shape (N, ...)
        Copy of ``x`` with the short gaps filled.

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(10) / 100.0
    >>> x = t**3
    >>> x[[3, 4]] = np.nan                       # 20 ms gap
    >>> bool(np.allclose(fill_gaps(x, 100.0, max_gap_s=0.05), t**3))
    True
    >>> int(np.isnan(fill_gaps(x, 100.0, max_gap_s=0.01)).sum())
    2
    """
    fs = _check_fs(fs)
    x = np.asarray(x, dtype=float)
    if x.ndim < 1 or x.shape[0] == 0:
        raise DegenerateInputError(f"x has shape {x.shape}; expected (N, ...) with N >= 1.")
    X = x.reshape(x.shape[0], -1).copy()
    n = X.shape[0]
    t = np.arange(n) / fs
    max_n = int(np.floor(float(max_gap_s) * fs + 1e-9))
    miss_all = np.isnan(X)
    for c in np.flatnonzero(miss_all.any(axis=0)):  # channels, not samples
        miss = miss_all[:, c]
        ok = ~miss
        if ok.sum() < 2:
            continue
        starts, stops = true_runs(miss)  # stops exclusive
        keep = (starts > 0) & (stops < n) & (stops - starts <= max_n)
        if not keep.any():
            continue
        lengths = stops[keep] - starts[keep]
        within = np.arange(lengths.sum()) - np.repeat(lengths.cumsum() - lengths, lengths)
        idx = np.repeat(starts[keep], lengths) + within
        if ok.sum() >= 3:
            # on first use: scipy.interpolate costs ~0.2 s CPU to import (as in signals.Resampler)
            from scipy import interpolate

            X[idx, c] = interpolate.CubicSpline(t[ok], X[ok, c])(t[idx])
        else:
            X[idx, c] = np.interp(t[idx], t[ok], X[ok, c])
    return X.reshape(x.shape)


def gap_fraction(x: ArrayLike) -> NDArray[np.float64]:
    """Fraction of samples missing, per marker.

    Parameters
    ----------
    x : array_like, shape (N, M, 3) or (N, 3)
        Marker trajectories; a sample is missing if any coordinate is NaN.

    Returns
    -------
    fraction : ndarray, shape (M,) (or () for (N, 3) input)
        Missing fraction in [0, 1] per marker.

    Examples
    --------
    >>> import numpy as np
    >>> x = np.zeros((4, 2, 3))
    >>> x[0, 1, 2] = np.nan
    >>> gap_fraction(x)
    array([0.  , 0.25])
    """
    x = np.asarray(x, dtype=float)
    if x.ndim < 2 or x.shape[-1] != 3 or x.shape[0] == 0:
        raise DegenerateInputError(f"x has shape {x.shape}; expected (N, M, 3) or (N, 3), N >= 1.")
    return np.isnan(x).any(axis=-1).mean(axis=0)
