"""Filters, derivatives, resampling between rates, and time-lag estimation.

The first dimension of every array is time; the sampling rate ``fs`` is in Hz
and times are in seconds. Functions that cannot work through NaN (the
Butterworth filter) refuse it; the others carry NaN only to the samples whose
computation touches a NaN sample.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike, NDArray

from imubio.errors import DegenerateInputError

__all__ = [
    "lowpass",
    "derivative",
    "resample",
    "Resampler",
    "estimate_lag",
    "estimate_lag_multi",
    "residual_analysis",
]


def _check_fs(fs: float) -> float:
    fs = float(fs)
    if not np.isfinite(fs) or fs <= 0:
        raise DegenerateInputError(f"sampling rate fs = {fs!r} Hz; expected a positive number.")
    return fs


def _butter_sos(fs: float, cutoff: float, order: int, two_pass_correction: bool) -> tuple[NDArray, NDArray]:
    """(sos, zi) of the low-pass: its sections and ``signal.sosfilt_zi`` of them, read-only."""
    return _design(float(fs), float(cutoff), order, bool(two_pass_correction))


@functools.lru_cache(maxsize=512)
def _design(fs: float, cutoff: float, order, two_pass_correction: bool) -> tuple[NDArray, NDArray]:
    """(sos, zi): the Butterworth sections and ``signal.sosfilt_zi`` of them, both read-only.

    Cached: a residual analysis or a study's trials ask for the same few filters again and
    again, and designing one (``signal.butter``) costs more than running it on a trial.
    """
    nyq = fs / 2.0
    cutoff = float(cutoff)
    if not (0 < cutoff < nyq):
        raise DegenerateInputError(
            f"cutoff = {cutoff!r} Hz at fs = {fs:.6g} Hz; expected 0 < cutoff < {nyq:.6g} Hz (Nyquist)."
        )
    if int(order) != order or order < 1:
        raise DegenerateInputError(f"order = {order!r}; expected a positive integer.")
    order = int(order)
    design = cutoff
    if two_pass_correction:
        # Two passes square the gain: |H|^2 = 1 / (1 + (tan(pi f/fs)/tan(pi fd/fs))^(2n))^2.
        # That is 1/2 at f = cutoff when tan(pi fd/fs) = tan(pi cutoff/fs) / (sqrt2 - 1)^(1/(2n)).
        c = (np.sqrt(2.0) - 1.0) ** (1.0 / (2 * order))
        design = fs / np.pi * np.arctan(np.tan(np.pi * cutoff / fs) / c)
    from scipy import signal  # here: it brings scipy.stats, ~0.4 s of a kernel start that reads the shared chain

    sos = signal.butter(order, design, btype="low", fs=fs, output="sos")
    zi = signal.sosfilt_zi(sos)
    sos.setflags(write=False)
    zi.setflags(write=False)
    return sos, zi


def _filtfilt(sos: NDArray, zi: NDArray, x: NDArray) -> NDArray:
    """``signal.sosfiltfilt(sos, x, axis=0)`` with its default odd padding, given ``zi =
    signal.sosfilt_zi(sos)`` (from the design cache): the same passes with the same initial
    conditions, without solving for them at every call."""
    pad = _padlen(sos)
    return _two_passes(sos, zi, _odd_extension(x, pad))[pad:-pad]


def _odd_extension(x: NDArray, pad: int) -> NDArray:
    """``x`` extended at both ends by ``pad`` samples, odd about its end samples (sosfiltfilt's)."""
    return np.concatenate([2.0 * x[:1] - x[pad:0:-1], x, 2.0 * x[-1:] - x[-2:-pad - 2:-1]], axis=0)


def _two_passes(sos: NDArray, zi: NDArray, ext: NDArray) -> NDArray:
    """Forward and backward pass of ``sos`` over the extended signal ``ext`` (axis 0)."""
    from scipy import signal  # on first use (see _design)

    if len(sos) == 1:  # one biquad (order <= 2): lfilter runs it about twice as fast as
        # sosfilt, the same recursion (direct form II transposed), equal to ~1e-15 relative
        b, a = sos[0, :3], sos[0, 3:]
        zi = zi[0].reshape((2,) + (1,) * (ext.ndim - 1))
        y, _ = signal.lfilter(b, a, ext, axis=0, zi=zi * ext[:1])
        y, _ = signal.lfilter(b, a, y[::-1], axis=0, zi=zi * y[-1:])
        return y[::-1]
    sos = np.array(sos)  # a writable copy (scipy's sosfilt wants one; the cache's are read-only)
    zi = zi.reshape((len(sos), 2) + (1,) * (ext.ndim - 1))
    y, _ = signal.sosfilt(sos, ext, axis=0, zi=zi * ext[:1])
    y, _ = signal.sosfilt(sos, y[::-1], axis=0, zi=zi * y[-1:])
    return y[::-1]


def _padlen(sos: NDArray) -> int:
    """The edge padding ``scipy.signal.sosfiltfilt`` uses by default for ``sos`` [samples]."""
    return 3 * (2 * len(sos) + 1 - min((sos[:, 2] == 0).sum(), (sos[:, 5] == 0).sum()))


def lowpass(
    x: ArrayLike,
    fs: float,
    cutoff: float,
    order: int = 2,
    *,
    two_pass_correction: bool = True,
) -> NDArray[np.float64]:
    """Zero-phase Butterworth low-pass along axis 0 (``sosfiltfilt``).

    Cut-off convention: by default ``cutoff`` is the -3 dB frequency of the
    *whole* zero-phase filter (forward and backward pass together): the
    single-pass design frequency is raised (Winter's correction, done exactly
    for the bilinear-transform Butterworth) so that a sinusoid at ``cutoff``
    comes out at 1/sqrt(2) of its amplitude. With
    ``two_pass_correction=False`` ``cutoff`` is the single-pass design
    frequency, and the two-pass filter is at -6 dB there (its -3 dB point is
    then 0.80 x cutoff for order 2). The effective order is ``2 * order``.

    Parameters
    ----------
    x : array_like, shape (N, ...)
        Signal, time-first, any unit (the output has the same unit). No NaN.
    fs : float
        Sampling rate [Hz].
    cutoff : float
        -3 dB frequency [Hz], 0 < cutoff < fs / 2 (see above).
    order : int, default 2
        Order of the single-pass Butterworth.
    two_pass_correction : bool, default True
        See the cut-off convention above.

    Returns
    -------
    y : ndarray, shape (N, ...)
        Filtered signal, no phase shift.

    Raises
    ------
    DegenerateInputError
        If ``x`` has NaN (fill gaps first, e.g. :func:`imubio.markers.fill_gaps`),
        is too short for the filter's edge padding, or the cut-off is out of range.

    Examples
    --------
    >>> import numpy as np
    >>> fs = 100.0
    >>> t = np.arange(1000) / fs
    >>> y = lowpass(np.sin(2 * np.pi * 6.0 * t), fs, cutoff=6.0)
    >>> float(np.round(np.sqrt(2) * y[300:700].std(), 4))  # amplitude 1/sqrt(2) at the cut-off
    0.7071
    """
    fs = _check_fs(fs)
    x = np.asarray(x, dtype=float)
    nan = int(np.isnan(x).sum())
    if nan:
        raise DegenerateInputError(
            f"x has {nan} NaN values out of {x.size}; the Butterworth filter cannot "
            "pass through gaps. Fill them first (imubio.markers.fill_gaps) or filter "
            "each gap-free stretch on its own."
        )
    sos, zi = _butter_sos(fs, cutoff, order, two_pass_correction)
    _check_length(x, sos)
    return _filtfilt(sos, zi, x)


def _check_length(x: NDArray, sos: NDArray) -> None:
    padlen = _padlen(sos)
    if x.shape[0] <= padlen:
        raise DegenerateInputError(
            f"x has {x.shape[0]} samples; this filter needs more than {padlen} "
            "(its edge padding). Give a longer recording or a lower order."
        )


def true_runs(mask: ArrayLike) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Start and stop (exclusive) indices of each run of True in a 1-D boolean mask.

    The one place the suite finds stretches: gaps, rests, clipped runs, gap-free runs.

    Examples
    --------
    >>> starts, stops = true_runs([0, 1, 1, 0, 1])
    >>> starts.tolist(), stops.tolist()
    ([1, 4], [3, 5])
    """
    edges = np.diff(np.concatenate([[0], np.asarray(mask, dtype=bool).astype(np.int8), [0]]))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def lowpass_runs(x: ArrayLike, fs: float, cutoff: float, order: int = 2) -> NDArray[np.float64]:
    """:func:`lowpass` for data with gaps: each gap-free stretch of each column on its own.

    Marker data keep NaN where a gap was too long to fill; filtering stops at the gap
    instead of smearing it. Stretches too short for the filter's edge padding are left
    NaN (too little data to filter honestly).

    Parameters
    ----------
    x : array_like, shape (N, ...)
        Signal, time-first; NaN marks missing samples.
    fs, cutoff, order
        As :func:`lowpass`.

    Returns
    -------
    y : ndarray, shape (N, ...)
        Filtered signal with NaN where ``x`` had NaN (and in too-short stretches).

    Examples
    --------
    >>> import numpy as np
    >>> x = np.sin(np.linspace(0, 6, 300))
    >>> x[140:160] = np.nan
    >>> y = lowpass_runs(x, 100.0, 6.0)
    >>> int(np.isnan(y).sum()), float(np.round(np.nanmax(np.abs(y - x)), 3))
    (20, 0.003)
    """
    x = np.asarray(x, dtype=float)
    flat = x.reshape(x.shape[0], -1)
    out = np.full_like(flat, np.nan)
    sos, zi = _butter_sos(_check_fs(fs), cutoff, order, True)
    padlen = _padlen(sos)
    finite = np.isfinite(flat)
    groups: dict[bytes, list[int]] = {}  # channels with the same gaps are filtered together
    for j in range(flat.shape[1]):
        groups.setdefault(np.packbits(finite[:, j]).tobytes(), []).append(j)
    for cols in groups.values():  # loops over channel groups and gaps, never over samples
        for start, stop in zip(*true_runs(finite[:, cols[0]]), strict=True):
            if stop - start > padlen:
                out[start:stop, cols] = _filtfilt(sos, zi, flat[start:stop, cols])
    return out.reshape(x.shape)


def derivative(x: ArrayLike, fs: float, order: int = 1) -> NDArray[np.float64]:
    """Time derivative by central differences along axis 0.

    First derivative: ``(x[k+1] - x[k-1]) * fs / 2`` inside, second-order
    one-sided differences at the two ends (``numpy.gradient`` with
    ``edge_order=2``). Second derivative (``order=2``):
    ``(x[k+1] - 2 x[k] + x[k-1]) * fs**2`` inside, the four-point one-sided
    stencil ``2x0 - 5x1 + 4x2 - x3`` at the ends. Both are second-order
    accurate everywhere. A NaN sample makes NaN of the outputs whose stencil
    touches it, nothing more. Differentiation amplifies noise: low-pass first.

    Parameters
    ----------
    x : array_like, shape (N, ...)
        Signal sampled at ``fs`` (unit U).
    fs : float
        Sampling rate [Hz].
    order : {1, 2}, default 1
        Which derivative.

    Returns
    -------
    dx : ndarray, shape (N, ...)
        Derivative [U/s] or [U/s²].

    Examples
    --------
    >>> import numpy as np
    >>> t = np.arange(5) / 10.0
    >>> derivative(t**2, fs=10.0)
    array([0. , 0.2, 0.4, 0.6, 0.8])
    >>> derivative(t**2, fs=10.0, order=2)
    array([2., 2., 2., 2., 2.])
    """
    fs = _check_fs(fs)
    x = np.asarray(x, dtype=float)
    if order == 1:
        if x.shape[0] < 3:
            raise DegenerateInputError(
                f"x has {x.shape[0]} samples; a derivative needs at least 3."
            )
        return np.gradient(x, 1.0 / fs, axis=0, edge_order=2)
    if order == 2:
        if x.shape[0] < 4:
            raise DegenerateInputError(
                f"x has {x.shape[0]} samples; a second derivative needs at least 4."
            )
        out = np.empty_like(x)
        out[1:-1] = x[2:] - 2.0 * x[1:-1] + x[:-2]
        out[0] = 2.0 * x[0] - 5.0 * x[1] + 4.0 * x[2] - x[3]
        out[-1] = 2.0 * x[-1] - 5.0 * x[-2] + 4.0 * x[-3] - x[-4]
        return out * fs**2
    raise DegenerateInputError(f"order = {order!r}; expected 1 or 2.")


def resample(t_in: ArrayLike, x: ArrayLike, t_out: ArrayLike) -> NDArray[np.float64]:
    """Cubic-spline resampling of a time series onto other time stamps.

    Use it between the point rate and the analog rate (e.g. marker-derived
    ``omega_B`` at 100 Hz onto the gyro's 500 Hz time stamps). A not-a-knot
    cubic spline through the valid samples of each channel is evaluated at
    ``t_out``. Output is NaN where ``t_out`` lies outside ``[t_in[0], t_in[-1]]``
    (no extrapolation; a tolerance of 1e-9 sample intervals absorbs rounding)
    and in every input interval that has a NaN sample at either end (no
    interpolation across gaps). Going down in rate does not anti-alias:
    low-pass first.

    Parameters
    ----------
    t_in : array_like, shape (N,)
        Strictly increasing sample times [s].
    x : array_like, shape (N, ...)
        Samples at ``t_in`` (unit U); NaN = missing.
    t_out : array_like, shape (K,)
        Times to evaluate at [s], any order.

    Returns
    -------
    x_out : ndarray, shape (K, ...)
        Resampled signal [U].

    Examples
    --------
    >>> import numpy as np
    >>> t_in = np.arange(6) / 100.0
    >>> x = np.sin(t_in)
    >>> t_out = np.array([0.012, 0.031, 0.07])
    >>> np.round(resample(t_in, x, t_out), 6)
    array([0.012   , 0.030995,      nan])
    """
    return Resampler(t_in, x)(t_out)


class Resampler:
    """:func:`resample` in two steps: the splines built once, evaluated at any times.

    ``Resampler(t_in, x)(t_out)`` is ``resample(t_in, x, t_out)``, number for number; use it
    when one signal is put on several time bases (e.g. the gyro at the optical times with
    and without a lag), so its splines are built once. One not-a-knot cubic spline serves
    every channel with the same missing samples (``make_interp_spline(k=3)`` with ``axis=0``:
    the spline of ``CubicSpline``, equal to it to ~1e-15 relative, built about twice as fast).

    Parameters
    ----------
    t_in : array_like, shape (N,)
        Strictly increasing sample times [s].
    x : array_like, shape (N, ...)
        Samples at ``t_in``; NaN = missing.

    Examples
    --------
    >>> import numpy as np
    >>> t_in = np.arange(6) / 100.0
    >>> spline = Resampler(t_in, np.sin(t_in))
    >>> bool(np.array_equal(spline([0.012, 0.031]), resample(t_in, np.sin(t_in), [0.012, 0.031])))
    True
    """

    def __init__(self, t_in: ArrayLike, x: ArrayLike):
        t_in = np.asarray(t_in, dtype=float)
        x = np.asarray(x, dtype=float)
        if t_in.ndim != 1 or x.shape[:1] != t_in.shape:
            raise DegenerateInputError(
                f"t_in has shape {t_in.shape} and x {x.shape}; expected t_in (N,) and x (N, ...)."
            )
        if t_in.size < 2:
            raise DegenerateInputError(f"t_in has {t_in.size} samples; resampling needs at least 2.")
        dt = np.diff(t_in)
        if not (np.isfinite(t_in).all() and (dt > 0).all()):
            raise DegenerateInputError(
                "t_in must be finite and strictly increasing; sort it or drop repeated times."
            )
        self.t_in, self.tail, self.tol = t_in, x.shape[1:], 1e-9 * dt.min()
        X = x.reshape(x.shape[0], -1)
        self.width = X.shape[1]
        nanmask = np.isnan(X)
        groups: dict[bytes, list[int]] = {}
        for c in range(X.shape[1]):
            groups.setdefault(np.packbits(nanmask[:, c]).tobytes(), []).append(c)
        from scipy import interpolate  # on first use, like scipy.signal (see _design)

        self.groups = []  # (columns, missing mask, evaluator or None when < 2 samples)
        for cols in groups.values():
            miss = nanmask[:, cols[0]]
            ok = ~miss
            if ok.sum() < 2:
                continue
            if ok.sum() == 2:
                t2, X2 = t_in[ok], X[ok][:, cols]

                def f(te, t2=t2, X2=X2):
                    return np.stack([np.interp(te, t2, X2[:, k]) for k in range(X2.shape[1])], axis=1)
            elif ok.sum() == 3:  # not-a-knot through three points: the parabola
                f = interpolate.CubicSpline(t_in[ok], X[ok][:, cols], axis=0)
            else:  # the same not-a-knot cubic as a B-spline: built in about half the time
                f = interpolate.make_interp_spline(t_in[ok], X[ok][:, cols], k=3, axis=0)
            self.groups.append((cols, miss, f))

    def __call__(self, t_out: ArrayLike) -> NDArray[np.float64]:
        """The signal at ``t_out`` (shape (K,), any order): shape (K, ...), NaN as :func:`resample`."""
        t_out = np.asarray(t_out, dtype=float)
        if t_out.ndim != 1:
            raise DegenerateInputError(f"t_out has shape {t_out.shape}; expected (K,).")
        t_in, tol = self.t_in, self.tol
        out = np.full((t_out.size, self.width), np.nan)
        inside = (t_out >= t_in[0] - tol) & (t_out <= t_in[-1] + tol)
        te = np.clip(t_out[inside], t_in[0], t_in[-1])
        every = inside.all()
        j = None
        for cols, miss, f in self.groups:
            vals = f(te)
            if miss.any():  # NaN in every output interval with a missing sample at either end
                if j is None:  # interval index of each output time: t_in[j] <= te <= t_in[j+1]
                    j = np.clip(np.searchsorted(t_in, te, side="right") - 1, 0, t_in.size - 2)
                    on_knot = t_in[j] == te  # exactly on a knot: only that sample matters
                    on_knot_next = t_in[j + 1] == te
                bad = np.where(on_knot, miss[j], np.where(on_knot_next, miss[j + 1], miss[j] | miss[j + 1]))
                vals[bad] = np.nan
            if every:
                out[:, cols] = vals
            else:
                sub = out[inside]
                sub[:, cols] = vals
                out[inside] = sub
        return out.reshape((t_out.size,) + self.tail)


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
            from scipy import signal  # on first use (see _design)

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
    from scipy import interpolate  # on first use (see Resampler)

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


def _stop_gain_squared(scale: NDArray, tan_f: NDArray, order: int) -> NDArray:
    """``(1 − G)²`` of the two-pass bilinear Butterworth, shape (C, M), for C cut-offs given as
    ``scale = 1 / tan(pi f_design / fs)`` and M frequencies as ``tan_f = tan(pi f / fs)``:
    ``1 − G = 1 / (1 + (tan(pi f_design/fs) / tan(pi f/fs))^(2 order))``.

    In place on one (C, M) array (a trial's C × M is about 2.7 MB; temporaries cost more
    than the arithmetic), the power by repeated products (``**`` calls ``pow`` per element).
    """
    inv = np.multiply.outer(scale, tan_f)
    np.multiply(inv, inv, out=inv)
    np.reciprocal(inv, out=inv)  # (tan fd / tan f)^2
    out = inv.copy() if order > 1 else inv
    for _ in range(order - 1):
        out *= inv
    out += 1.0
    np.reciprocal(out, out=out)
    np.multiply(out, out, out=out)
    return out


def _residual_squares(x: NDArray, fs: float, grid: NDArray, order: int, min_run: int
                      ) -> tuple[NDArray, int]:
    """Sum of squares of ``x − lowpass(x, fs, fc, order)`` for every ``fc`` of ``grid``, from
    the spectrum, and the number of samples summed (``x``: shape (N, K), NaN = missing).

    Each gap-free stretch longer than ``min_run`` samples (the filter's edge padding, as
    :func:`lowpass_runs` skips shorter ones) of each column counts. The stretch is extended
    oddly about both of its end samples, as ``sosfiltfilt`` extends it at each edge, but
    without end: minus the line through its end samples, that is a sine series (DST-I),
    and the zero-phase filter multiplies each of its terms by its gain ``G(f) = |H(f)|²``
    (a line passes unchanged). So the residual's sum of squares is
    ``Σ_k (1 − G(f_k))² D_k²`` over the sine coefficients ``D_k``: one transform for every
    cut-off, instead of one filtering per cut-off. It differs from the filtered residual
    only near the stretch's ends, where ``sosfiltfilt`` pads a few samples instead.
    """
    from scipy.fft import dst

    c = (np.sqrt(2.0) - 1.0) ** (1.0 / (2 * order))  # lowpass's two-pass correction (_design)
    scale = c / np.tan(np.pi * grid / fs)  # 1 / tan(pi f_design / fs) for each cut-off
    squares, count = np.zeros(grid.size), 0
    finite = np.isfinite(x)
    groups: dict[bytes, list[int]] = {}  # columns with the same gaps transformed together
    for j in range(x.shape[1]):
        groups.setdefault(np.packbits(finite[:, j]).tobytes(), []).append(j)
    for cols in groups.values():
        for start, stop in zip(*true_runs(finite[:, cols[0]]), strict=True):
            n = stop - start
            if n <= min_run:
                continue
            run = x[start:stop, cols]
            line = run[:1] + (run[-1:] - run[:1]) * (np.arange(n) / (n - 1))[:, None]
            power = (dst(run[1:-1] - line[1:-1], type=1, axis=0, norm="ortho") ** 2).sum(axis=1)
            f = np.arange(1, n - 1) * (fs / (2.0 * (n - 1)))  # the sine terms' frequencies [Hz]
            squares += (_stop_gain_squared(scale, np.tan(np.pi * f / fs), order) * power).sum(axis=1)
            count += n * len(cols)
    return squares, count


def residual_analysis(
    x: ArrayLike,
    fs: float,
    cutoffs: ArrayLike | None = None,
    *,
    order: int = 2,
    noise_from_hz: float | None = None,
) -> tuple[NDArray[np.float64], NDArray[np.float64], float]:
    """Winter's residual analysis: pick a low-pass cut-off from the data.

    For each trial cut-off ``fc`` the residual is
    ``rms(x - lowpass(x, fs, fc))`` over all samples and channels (pooled: one
    cut-off for the whole array; call per channel for one each). At high
    ``fc`` the residual is almost pure noise and falls linearly with ``fc``; a
    straight line fitted there (cut-offs >= ``noise_from_hz``) is extended to
    ``fc = 0``, its intercept estimating the noise rms. The chosen cut-off is
    the lowest ``fc`` at which the residual curve comes down to that
    intercept (linear interpolation between grid points): the residual there is
    all noise and no signal.

    The residuals come from the signal's spectrum, not from filtering once per cut-off:
    the zero-phase filter's gain ``G(f)`` is known exactly, so the residual of each
    cut-off is the power the filter removes, ``Σ (1 − G(f))² |X(f)|²``, over the sine
    series of each stretch extended oddly about its end samples (one transform for the
    whole grid). That is :func:`lowpass`'s residual but for its edge padding: on the
    suite's data the residuals agree to 1e-6–7e-3 relative and the chosen cut-off to
    0.01 Hz (``tests/test_signals.py`` checks it against the filtered residual on the
    twin, the shipped real recordings and the motion benchmark's windows).

    Parameters
    ----------
    x : array_like, shape (N, ...)
        Signal (e.g. marker coordinates [m]). NaN marks missing samples: each gap-free
        stretch is filtered on its own (:func:`lowpass_runs`) and the residual is pooled
        over every stretch long enough to filter, so dropouts shorten the data but do
        not choose which part of it sets the cut-off.
    fs : float
        Sampling rate [Hz].
    cutoffs : array_like, shape (C,), optional
        Increasing trial cut-offs [Hz] below ``fs / 2``. Default: 0.5 Hz steps
        from 0.5 Hz to 0.45 fs.
    order : int, default 2
        Single-pass Butterworth order, as :func:`lowpass` (with its two-pass
        cut-off convention).
    noise_from_hz : float, optional
        Lower edge of the noise band used for the line fit [Hz]. Default: the
        upper half of the cut-off grid (``cutoffs >= median(cutoffs)``).

    Returns
    -------
    cutoffs : ndarray, shape (C,)
        The grid [Hz].
    residuals : ndarray, shape (C,)
        Residual rms at each cut-off [unit of x].
    chosen_cutoff : float
        The selected cut-off [Hz].

    Raises
    ------
    DegenerateInputError
        If fewer than 3 grid points lie in the noise band, or the residual
        curve never reaches the noise intercept.

    Examples
    --------
    >>> import numpy as np
    >>> rng = np.random.default_rng(0)
    >>> fs = 100.0
    >>> t = np.arange(1000) / fs
    >>> x = np.sin(2 * np.pi * 1.0 * t) + 0.002 * rng.standard_normal(t.size)
    >>> grid, res, fc = residual_analysis(x, fs, np.arange(1.0, 45.0, 1.0))
    >>> bool(1.0 < fc < 10.0)
    True
    """
    fs = _check_fs(fs)
    x = np.asarray(x, dtype=float)
    if cutoffs is None:
        cutoffs = np.arange(0.5, 0.45 * fs, 0.5)
    grid = np.asarray(cutoffs, dtype=float)
    if grid.ndim != 1 or grid.size < 4 or not (np.diff(grid) > 0).all():
        raise DegenerateInputError(
            f"cutoffs has shape {grid.shape}; expected at least 4 increasing frequencies [Hz]."
        )
    for fc in (grid[0], grid[-1]):  # the grid inside (0, fs/2) and the order valid, as lowpass checks
        sos = _butter_sos(fs, fc, order, True)[0]
    if np.isfinite(x).all():
        _check_length(x, sos)  # as lowpass: too short for the filter's edge padding
    squares, count = _residual_squares(x.reshape(len(x), -1), fs, grid, order, _padlen(sos))
    if count == 0:
        raise DegenerateInputError("x has no gap-free stretch long enough to filter; nothing "
                                   "to choose a cut-off from")
    res = np.sqrt(squares / count)
    lo = float(np.median(grid)) if noise_from_hz is None else float(noise_from_hz)
    band = grid >= lo
    if band.sum() < 3:
        raise DegenerateInputError(
            f"only {int(band.sum())} cut-offs at or above {lo} Hz for the noise line; "
            "give a grid reaching closer to fs/2 or lower noise_from_hz."
        )
    slope, intercept = np.polyfit(grid[band], res[band], 1)
    below = np.flatnonzero(res <= intercept)
    if below.size == 0 or below[0] == 0:
        if below.size and below[0] == 0:
            return grid, res, float(grid[0])
        raise DegenerateInputError(
            "the residual never comes down to the noise line's intercept; the grid may not "
            "reach the noise band, or the signal has no noise-dominated band."
        )
    i = below[0]
    f0, f1, r0, r1 = grid[i - 1], grid[i], res[i - 1], res[i]
    fc = f0 + (r0 - intercept) * (f1 - f0) / (r0 - r1)
    return grid, res, float(fc)
