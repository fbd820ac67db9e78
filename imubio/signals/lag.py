"""Sub-sample time lag between two signals (:func:`estimate_lag`), or one lag over several
recordings (:func:`estimate_lag_multi`), from the normalised cross-correlation's peak.

Lags are positive when the second signal is late.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubio.errors import DegenerateInputError
from imubio.signals.sampling import _check_fs

__all__ = ["estimate_lag", "estimate_lag_multi"]


def _running_sums(y: NDArray, m: int) -> NDArray:
    """Sums of every ``m`` consecutive samples of ``y``: ``z[j] = y[j] + … + y[j + m − 1]``."""
    c = np.concatenate([[0.0], np.cumsum(y)])
    return c[m:] - c[:-m]


def _finite_means(X: NDArray, finite: NDArray) -> NDArray:
    """Mean of each column's finite samples (NaN for a column without any), column by column
    (numpy's ``nanmean(axis=0)`` of an (N, 3) array is ~100x slower: see ``imubio._rows``)."""
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.array([X[finite[:, j], j].sum() / finite[:, j].sum() for j in range(X.shape[1])])


def _xcorr_sums(x: ArrayLike, y: ArrayLike, maxlag: int) -> tuple[NDArray, NDArray, NDArray]:
    """Covariance and variances of x(t), y(t + tau) over valid pairs, for tau in ±maxlag.

    ``t`` runs over a fixed window of x (``maxlag`` samples in from each end), so
    every lag uses the same x samples; means are removed per lag over the valid
    pairs. Sums (not means) over samples, summed over channels.
    """
    x = np.asarray(x, dtype=float)
    y = np.asarray(y, dtype=float)
    if x.shape != y.shape or x.ndim not in (1, 2):
        raise DegenerateInputError(
            f"x has shape {x.shape} and y {y.shape}; expected the same shape (N,) or (N, K), "
            "sampled at the same rate (resample one onto the other's times first)."
        )
    X = x.reshape(x.shape[0], -1)
    Y = y.reshape(y.shape[0], -1)
    n = X.shape[0]
    if n <= 2 * maxlag + 2:
        raise DegenerateInputError(
            f"signals have {n} samples; the ±{maxlag}-sample lag window needs more than "
            f"{2 * maxlag + 2}. Give longer signals or a smaller max_lag_s."
        )
    mx = np.isfinite(X)
    my = np.isfinite(Y)
    if not mx.any() or not my.any():
        raise DegenerateInputError("x or y has no finite samples; cannot estimate a lag.")
    from scipy import signal  # on first use: ~0.5 s CPU to import (see filters._design)

    # remove a rough offset first (numerical conditioning of the sums below); missing -> 0
    with np.errstate(invalid="ignore"):
        X = np.where(mx, X - _finite_means(X, mx), 0.0)
        Y = np.where(my, Y - _finite_means(Y, my), 0.0)
    w = slice(maxlag, n - maxlag)
    cov = np.zeros(2 * maxlag + 1)
    vx = np.zeros(2 * maxlag + 1)
    vy = np.zeros(2 * maxlag + 1)
    for k in range(X.shape[1]):  # channels, not samples
        xw, mw = X[w, k], mx[w, k].astype(float)
        yk, myk = Y[:, k], my[:, k].astype(float)

        def corr(yy, xx):  # z[j] = sum_t xx(t) yy(t + j - maxlag), t in the window
            return signal.correlate(yy, xx, mode="valid")

        sxy = corr(yk, xw)
        if mw.all() and myk.all():  # no gap: the other sums are the window's, or running sums of y
            m, lags = xw.size, 2 * maxlag + 1
            cnt, sx, sxx = np.full(lags, float(m)), np.full(lags, xw.sum()), np.full(lags, (xw * xw).sum())
            sy, syy = _running_sums(yk, m), _running_sums(yk * yk, m)
        else:
            cnt = np.rint(corr(myk, mw))
            sx, sxx = corr(myk, xw), corr(myk, xw * xw)
            sy, syy = corr(yk, mw), corr(yk * yk, mw)
        with np.errstate(invalid="ignore", divide="ignore"):
            inv = np.where(cnt > 0, 1.0 / cnt, 0.0)
        cov += sxy - sx * sy * inv
        vx += sxx - sx * sx * inv
        vy += syy - sy * sy * inv
    return cov, vx, vy


def _peak_lag(cov: NDArray, vx: NDArray, vy: NDArray, maxlag: int, fs: float, max_lag_s: float) -> float:
    with np.errstate(invalid="ignore", divide="ignore"):
        r = cov / np.sqrt(vx * vy)
    if not np.isfinite(r).all() or np.ptp(r) == 0:
        raise DegenerateInputError(
            "the cross-correlation is undefined or flat (constant, all-NaN or "
            "non-overlapping signals); no lag can be estimated."
        )
    k = int(np.argmax(r))
    if k == 0 or k == r.size - 1:
        raise DegenerateInputError(
            f"the cross-correlation peak is at the edge of the ±{max_lag_s} s window; "
            "the lag is larger than the window or the signals do not match. Widen max_lag_s."
        )
    # sub-sample peak: maximum of the cubic spline through the correlation values
    from scipy import interpolate  # on first use: ~0.2 s CPU to import (see Resampler)

    taus = np.arange(-maxlag, maxlag + 1, dtype=float)
    spl = interpolate.CubicSpline(taus, r)
    roots = spl.derivative().roots(extrapolate=False)
    roots = roots[(roots >= taus[k] - 1) & (roots <= taus[k] + 1)]
    if roots.size:
        tau = float(roots[np.argmax(spl(roots))])
    else:  # parabolic fallback
        a, b, cc = r[k - 1], r[k], r[k + 1]
        tau = taus[k] + 0.5 * (a - cc) / (a - 2 * b + cc)
    return tau / fs


def estimate_lag(x: ArrayLike, y: ArrayLike, fs: float, *, max_lag_s: float = 0.05) -> float:
    """Time lag of ``y`` behind ``x``, to a fraction of a sample.

    Sign: the result is positive when ``y`` lags ``x``, i.e. ``y(t) ≈ x(t - lag)``
    (e.g. ``x`` = marker ``omega_B``, ``y`` = gyro: a positive lag is the
    gyro's delay). To align, sample ``y`` at ``t + lag``.

    Method: the normalised cross-correlation
    ``r(tau) = cov(x(t), y(t + tau)) / sqrt(var x · var y)`` for integer
    ``tau`` within ``±max_lag_s``, with ``t`` over a fixed window of ``x``
    (``max_lag_s`` in from each end, so every lag sees the same ``x``
    samples), over the pairs where both are finite (NaN samples are simply
    left out), means removed per lag. Channels (and, in
    :func:`estimate_lag_multi`, trials) are pooled by summing covariances and
    variances before dividing. For a noise-free shift ``r`` reaches exactly 1
    at the true integer lag (Cauchy–Schwarz), unlike a raw correlation sum,
    which edge effects and baselines bias. The sub-sample peak is the
    maximum of a cubic spline through ``r`` (falls back to a parabola).

    Parameters
    ----------
    x, y : array_like, shape (N,) or (N, K)
        Two signals of the same quantity, same shape, both sampled at ``fs``
        (channels, e.g. the three axes, are pooled). NaN = missing.
    fs : float
        Sampling rate [Hz].
    max_lag_s : float, default 0.05
        Half-width of the search window [s].

    Returns
    -------
    lag_s : float
        Lag of ``y`` behind ``x`` [s].

    Raises
    ------
    DegenerateInputError
        On shape mismatch, all-NaN or flat signals, or a peak at the window edge.

    Examples
    --------
    >>> import numpy as np
    >>> fs = 500.0
    >>> t = np.arange(2000) / fs
    >>> x = np.exp(-((t - 2.0) / 0.3) ** 2)
    >>> y = np.exp(-((t - 2.0 - 0.0043) / 0.3) ** 2)   # y(t) = x(t - 4.3 ms)
    >>> print(f"{estimate_lag(x, y, fs) * 1e3:.2f} ms")
    4.30 ms
    """
    return estimate_lag_multi([(x, y)], fs, max_lag_s=max_lag_s)


def estimate_lag_multi(
    pairs: Sequence[tuple[ArrayLike, ArrayLike]], fs: float, *, max_lag_s: float = 0.05
) -> float:
    """One lag over several recordings that share a fixed clock offset.

    The covariances and variances of every pair (sums over samples) are
    added before the normalised correlation's peak is located, so long and
    strong trials weigh more. Sign and method as :func:`estimate_lag`.

    Parameters
    ----------
    pairs : sequence of (x, y)
        Each ``x``, ``y`` of shape (N_i,) or (N_i, K) at ``fs`` (N_i may
        differ between pairs; K must not).
    fs : float
        Sampling rate [Hz] of every pair.
    max_lag_s : float, default 0.05
        Half-width of the search window [s].

    Returns
    -------
    lag_s : float
        Lag of every ``y`` behind its ``x`` [s] (positive: ``y`` is late).

    Examples
    --------
    >>> import numpy as np
    >>> fs = 100.0
    >>> t = np.arange(600) / fs
    >>> pairs = [(np.sin(w * t), np.sin(w * (t - 0.0123))) for w in (2.0, 3.0)]
    >>> print(f"{estimate_lag_multi(pairs, fs) * 1e3:.2f} ms")
    12.30 ms
    """
    fs = _check_fs(fs)
    if len(pairs) == 0:
        raise DegenerateInputError("pairs is empty; give at least one (x, y) pair.")
    maxlag = int(np.ceil(float(max_lag_s) * fs))
    if maxlag < 2:
        raise DegenerateInputError(
            f"max_lag_s = {max_lag_s} s is fewer than 2 samples at fs = {fs:.6g} Hz; widen it."
        )
    cov = np.zeros(2 * maxlag + 1)
    vx = np.zeros(2 * maxlag + 1)
    vy = np.zeros(2 * maxlag + 1)
    for x, y in pairs:  # trials, not samples
        c, a, b = _xcorr_sums(x, y, maxlag)
        cov += c
        vx += a
        vy += b
    return _peak_lag(cov, vx, vy, maxlag, fs, max_lag_s)
